//! The aifnav inference core: the generative model of SPEC §1–§8.
//!
//! A topological map of places (states with a pose, visited or imagined), sparse
//! Dirichlet counts for the observation model `A_o` and the transition model `B` (one
//! faer CSC matrix per heading), joint inference of state and pose, growth with imagined
//! states from the lidar, transition learning with the paper's rate table, surprise /
//! kidnapping / relocalisation, Monte-Carlo tree search on expected free energy, goals,
//! and versioned snapshots.
//!
//! - [`core`]: the pure model (no I/O, clock, threads or IPC): [`Model::update`] is a pure
//!   function of the model and its input, deterministic given the seed.
//! - [`adapter`]: [`InferenceNode`], messages in, goal and belief out, the goal sequence
//!   and checkpoints (clock injected).
//! - [`map_message`]: the cognitive map as a message for the gateway, rate-limited.
//! - [`persist`]: the step journal and checkpoint compaction of the process (file I/O).
//! - [`process`]: the iceoryx2 process loop; `src/main.rs` only calls it.
//!
//! ```
//! use aifnav_inference::{Model, MotionOutcome, StepInput};
//! use aifnav_config::ModelParams;
//!
//! let params = ModelParams { n_headings: 4, ..ModelParams::default() };
//! let mut model = Model::new(params, 7).unwrap();
//! let free = [5.0, 0.1, 0.1, 0.1]; // open towards +x only
//! let d = model
//!     .update(&StepInput {
//!         observation: 0,
//!         free_distance: &free,
//!         sensor_range: 5.0,
//!         odometry_delta: [0.0, 0.0],
//!         heading_offset: 0.0,
//!         heading_error: None,
//!         motion: MotionOutcome::None,
//!     })
//!     .unwrap();
//! assert!(model.n_states() > 1); // imagined states ahead
//! assert_eq!(d.action, aifnav_inference::Action::Heading(0));
//! ```

#![forbid(unsafe_code)]

pub mod adapter;
pub mod core;
pub mod map_message;
pub mod persist;
pub mod process;

pub use crate::adapter::{InferenceNode, NodeError, journal_path};
pub use crate::core::{
    Action, Belief, Decision, ExpansionEfe, ExplorationStatus, Goal, GoalError, MAX_OBSERVATION_ID,
    Mode, Model, ModelStats, MotionOutcome, NewModelError, PlanChild, SNAPSHOT_VERSION,
    SnapshotError, StateId, StateStatus, StepError, StepInput,
};
