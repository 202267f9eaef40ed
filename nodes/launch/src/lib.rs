//! How an aifnav stack is run: [`supervisor`] launches the node processes of one
//! exploration run, watches them, and writes its summary and images ([`render`]).

pub mod render;
pub mod supervisor;
