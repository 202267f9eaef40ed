//! Experiments the paper reports, reproducible from a seed.

pub mod rooms;
pub mod tolman;
