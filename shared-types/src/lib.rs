//! Everything that crosses a process boundary in aifnav: the messages of every iceoryx2
//! service, the service names, and the configuration schema (robot profiles).

pub mod config;
