//! The aifnav inference core: the generative model of SPEC §1–§8.
//!
//! A topological map of places (states with a pose, visited or imagined), sparse
//! Dirichlet counts for the observation model `A_o` and the transition model `B` (one
//! faer CSC matrix per heading), joint inference of state and pose, growth with imagined
//! states from the lidar, transition learning with the paper's rate table, surprise /
//! kidnapping / relocalisation, Monte-Carlo tree search on expected free energy, goals,
//! and versioned snapshots.
//!
//! The core has no I/O, no clock and no threads: [`Model::update`] is a pure function of
//! the model and its input, deterministic given the seed. The [`node`] module is the
//! process around it (messages, goal sequence, checkpoint files) and [`persist`] its
//! journal of steps, used by `main.rs`.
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
//!         motion: MotionOutcome::None,
//!     })
//!     .unwrap();
//! assert!(model.n_states() > 1); // imagined states ahead
//! assert_eq!(d.action, aifnav_inference::Action::Heading(0));
//! ```

#![forbid(unsafe_code)]

mod action;
mod belief;
mod error;
mod growth;
mod model;
pub mod node;
mod observation_model;
pub mod persist;
mod planner;
pub mod runner;
mod snapshot;
mod spatial;
mod transition_model;

pub use action::Action;
pub use belief::Belief;
pub use error::{GoalError, NewModelError, SnapshotError, StepError};
pub use growth::ExpansionEfe;
pub use model::{
    Decision, Goal, MAX_OBSERVATION_ID, Mode, Model, ModelStats, MotionOutcome, StateId,
    StateStatus, StepInput,
};
pub use planner::{ExplorationStatus, PlanChild};
pub use snapshot::SNAPSHOT_VERSION;
