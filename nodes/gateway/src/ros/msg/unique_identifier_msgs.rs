//! `unique_identifier_msgs`: `UUID` (action goal ids).

use serde::{Deserialize, Serialize};

use super::ros_message;

/// `unique_identifier_msgs/msg/UUID`: `uint8[16]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub struct UUID {
    /// The 16 bytes (a fixed array: no length on the wire).
    pub uuid: [u8; 16],
}
ros_message!(UUID, "unique_identifier_msgs", "msg", "UUID");
