//! The pure core of the inference node, the generative model of SPEC §1–§8: no I/O,
//! clock, threads or IPC. [`Model::update`] is a pure function of the model and its
//! input, deterministic given the seed.
//!
//! - `action`: the action space (headings + STAY).
//! - `belief`: the sparse belief over states.
//! - `consistency`: the scan-to-scan check, whether a step's lidar can have been measured
//!   where the odometry says the robot went since the previous step's (SPEC §6).
//! - `model`: the [`Model`] and its one-step update (SPEC §3, §6).
//! - `observation_model`: the Dirichlet counts of `A_o`.
//! - `transition_model`: the Dirichlet counts of `B`, one CSC matrix per heading.
//! - `growth`: imagined states from the lidar (SPEC §4, §5).
//! - `planner`: Monte-Carlo tree search on expected free energy (SPEC §7), on a
//!   `PlanView` the model lends it (the planner does not import the model).
//! - `spatial`: the uniform-grid index over state poses.
//! - `successors`: every state's successors in one record, the cache the planner's value
//!   estimate walks (derived from `transition_model`, refreshed at every step).
//! - `state`: state ids, their status and goals, shared by the model and the planner.
//! - `snapshot`: the versioned, checksummed snapshot of the whole model.
//! - `error`: the core's errors, one enum per operation.

pub(crate) mod action;
pub(crate) mod belief;
pub(crate) mod consistency;
pub(crate) mod error;
pub(crate) mod growth;
pub(crate) mod model;
pub(crate) mod observation_model;
pub(crate) mod planner;
pub(crate) mod seen;
pub(crate) mod snapshot;
pub(crate) mod spatial;
pub(crate) mod state;
pub(crate) mod successors;
pub(crate) mod transition_model;

pub use action::Action;
pub use belief::Belief;
pub use error::{GoalError, NewModelError, SnapshotError, StepError};
pub use growth::ExpansionEfe;
pub use model::{Decision, MAX_OBSERVATION_ID, Mode, Model, ModelStats, MotionOutcome, StepInput};
pub use planner::{ExplorationStatus, PlanChild};
pub use snapshot::SNAPSHOT_VERSION;
pub use state::{Goal, StateId, StateStatus};
