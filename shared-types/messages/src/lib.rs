//! What crosses a process boundary in aifnav: the payload of every iceoryx2 service and
//! the service names ([`services`]). No clock, no iceoryx2 node: only the layouts, their
//! validation and the `ZeroCopySend` marker (from iceoryx2's small elementary crates).
//!
//! All payloads are `#[repr(C)]`, fixed-size, `Copy`, free of pointers, `bool`s and Rust
//! enums (enums travel as `u32` codes with typed accessors and `TryFrom<u32>`), with
//! explicit padding fields so no byte is uninitialised and a C or Python (ctypes) reader
//! sees the same layout. Each has a stable iceoryx2 type name `aifnav::<Type>` and its
//! size is asserted at compile time: changing a layout is a breaking change of the wire
//! format and must change the size assert on purpose.
//!
//! Every message carries a [`StampChain`]: the stamp of the sensor data it derives from and
//! the host time of every hop it went through, for live per-hop latency.
//!
//! Every message has `validate()`, returning a [`MessageError`] that names the field and the
//! value. Nodes validate what they receive and drop (and count) what fails.

/// Defines a `u32`-coded enum: `#[repr(u32)]`, `code()`, `ALL`, `From<E> for u32` and
/// `TryFrom<u32>` whose error names the message field the code travels in.
macro_rules! code_enum {
    (
        $(#[$meta:meta])*
        pub enum $name:ident in $field:literal {
            $( $(#[$vmeta:meta])* $variant:ident = $code:literal ),+ $(,)?
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        #[repr(u32)]
        pub enum $name {
            $( $(#[$vmeta])* $variant = $code ),+
        }

        impl $name {
            /// Every variant, in code order.
            pub const ALL: &'static [$name] = &[$($name::$variant),+];

            /// The code this variant travels as.
            pub const fn code(self) -> u32 {
                self as u32
            }
        }

        impl From<$name> for u32 {
            fn from(v: $name) -> u32 {
                v as u32
            }
        }

        impl TryFrom<u32> for $name {
            type Error = $crate::MessageError;

            fn try_from(code: u32) -> Result<Self, Self::Error> {
                match code {
                    $( $code => Ok($name::$variant), )+
                    _ => Err($crate::MessageError::UnknownCode {
                        field: $crate::FieldName::new($field),
                        code,
                        kind: stringify!($name),
                    }),
                }
            }
        }
    };
}

/// The `ZeroCopySend` trait and its derive (one name in two namespaces), as the derive
/// expects to find them.
mod zero_copy {
    pub use iceoryx2_bb_derive_macros::ZeroCopySend;
    pub use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
}

mod belief;
mod cmd_vel;
mod error;
mod goal_request;
mod map;
mod motion;
mod observation;
mod odom;
mod panorama;
mod scan;
mod sim_status;
mod stamp;

pub mod services;

pub use belief::{Belief, Mode, odometry_to_agent};
pub use cmd_vel::CmdVel;
pub use error::{FieldName, MessageError};
pub use goal_request::{GoalCommand, GoalReply, GoalRequest, GoalStatus};
pub use map::{CognitiveMap, MapEdge, MapFrame, MapHeader, MapState, MapStateStatus};
pub use motion::{Goal, MotionOutcome, MotionResult};
pub use observation::Observation;
pub use odom::{Odom, OdomFrame};
pub use panorama::{ByteSink, PanoramaHeader, PixelEncoding};
pub use scan::Scan;
pub use services::{PrefixError, ServiceNames, Topic};
pub use sim_status::SimStatus;
pub use stamp::StampChain;

/// `a` wrapped to `(-π, π]`.
pub fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let w = a.rem_euclid(TAU);
    if w > PI { w - TAU } else { w }
}

#[cfg(test)]
mod tests {
    use crate::zero_copy::ZeroCopySend;

    use super::*;

    fn type_name<T: ZeroCopySend>() -> &'static str {
        // SAFETY: reading the name has no precondition; the layout guarantee the trait
        // demands is the size asserts and `#[repr(C)]` of each type.
        unsafe { <T as ZeroCopySend>::type_name() }
    }

    #[test]
    fn stable_type_names() {
        assert_eq!(type_name::<Scan>(), "aifnav::Scan");
        assert_eq!(type_name::<Odom>(), "aifnav::Odom");
        assert_eq!(type_name::<PanoramaHeader>(), "aifnav::PanoramaHeader");
        assert_eq!(type_name::<MapHeader>(), "aifnav::MapHeader");
        assert_eq!(type_name::<Observation>(), "aifnav::Observation");
        assert_eq!(type_name::<Belief>(), "aifnav::Belief");
        assert_eq!(type_name::<Goal>(), "aifnav::Goal");
        assert_eq!(type_name::<MotionResult>(), "aifnav::MotionResult");
        assert_eq!(type_name::<CmdVel>(), "aifnav::CmdVel");
        assert_eq!(type_name::<StampChain>(), "aifnav::StampChain");
        assert_eq!(type_name::<GoalRequest>(), "aifnav::GoalRequest");
        assert_eq!(type_name::<GoalReply>(), "aifnav::GoalReply");
    }

    #[test]
    fn sizes() {
        // Also asserted at compile time next to each type.
        assert_eq!(size_of::<Scan>(), 8256);
        assert_eq!(size_of::<Odom>(), 88);
        assert_eq!(size_of::<PanoramaHeader>(), 64);
        assert_eq!(size_of::<MapHeader>(), 80);
        assert_eq!(size_of::<Observation>(), 360);
        assert_eq!(size_of::<Belief>(), 200);
        assert_eq!(size_of::<Goal>(), 88);
        assert_eq!(size_of::<GoalRequest>(), 32);
        assert_eq!(size_of::<GoalReply>(), 256);
        assert_eq!(size_of::<MotionResult>(), 88);
        assert_eq!(size_of::<CmdVel>(), 56);
    }

    #[test]
    fn wrap() {
        use std::f64::consts::PI;
        assert_eq!(wrap_angle(PI), PI);
        assert!((wrap_angle(-PI) - PI).abs() < 1e-12);
        assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert_eq!(wrap_angle(0.5), 0.5);
    }
}
