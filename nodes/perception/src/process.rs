//! The perception process loop: [`PerceptionNode`](crate::PerceptionNode) behind iceoryx2.

pub use crate::adapter::{Args, main_with_args, run};
