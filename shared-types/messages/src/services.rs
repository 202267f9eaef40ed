//! Names of the iceoryx2 services. Every topic is a publish-subscribe service
//! `<prefix><topic>` paired with an event service `<prefix><topic>/event` that the
//! publisher notifies after each send, so subscribers can block in a WaitSet.
//!
//! The prefix (default `aifnav/`) lets two stacks run side by side.

use std::fmt;

/// The topics of the stack, one per pub/sub service.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Topic {
    /// [`crate::Scan`], sim/gateway -> perception, control.
    Scan,
    /// [`crate::Odom`], sim/gateway -> inference, control.
    Odom,
    /// `[u8]` pixels with a [`crate::PanoramaHeader`] user header, sim/gateway ->
    /// perception.
    Panorama,
    /// [`crate::Observation`], perception -> inference.
    Observation,
    /// [`crate::Belief`], inference -> gateway, monitoring, `aifnav`.
    Belief,
    /// `[u8]` records with a [`crate::MapHeader`] user header (the cognitive map),
    /// inference -> gateway.
    Map,
    /// [`crate::Goal`], inference -> control.
    Goal,
    /// [`crate::MotionResult`], control -> inference.
    MotionResult,
    /// [`crate::CmdVel`], control -> sim/gateway.
    CmdVel,
    /// [`crate::SimStatus`], sim -> `aifnav` (ground truth and run statistics;
    /// never read by the agent).
    SimStatus,
    /// `[u8]` pixels with a [`crate::PanoramaHeader`] user header: a picture of the
    /// place to go (`aifnav goal --image`, the gateway's `/aifnav/goal_image`) ->
    /// perception, which matches it to a view and asks inference for that view as the
    /// goal. The header's heading is ignored: a goal picture may face any way.
    GoalImage,
}

impl Topic {
    /// Every topic.
    pub const ALL: [Topic; 11] = [
        Topic::Scan,
        Topic::Odom,
        Topic::Panorama,
        Topic::Observation,
        Topic::Belief,
        Topic::Map,
        Topic::Goal,
        Topic::MotionResult,
        Topic::CmdVel,
        Topic::SimStatus,
        Topic::GoalImage,
    ];

    /// The topic's name after the prefix, e.g. `"motion_result"`.
    pub const fn as_str(self) -> &'static str {
        match self {
            Topic::Scan => "scan",
            Topic::Odom => "odom",
            Topic::Panorama => "panorama",
            Topic::Observation => "observation",
            Topic::Belief => "belief",
            Topic::Map => "map",
            Topic::Goal => "goal",
            Topic::MotionResult => "motion_result",
            Topic::CmdVel => "cmd_vel",
            Topic::SimStatus => "sim_status",
            Topic::GoalImage => "goal_image",
        }
    }
}

impl fmt::Display for Topic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Suffix of a topic's event service.
pub const EVENT_SUFFIX: &str = "/event";

/// The goal service's name after the prefix.
pub const GOAL_SERVICE: &str = "goal_request";

/// A prefix that cannot name services.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PrefixError {
    /// The prefix is empty (or only `/`).
    #[error("service prefix is empty")]
    Empty,
    /// The prefix has a character outside `A-Z a-z 0-9 _ - . /`.
    #[error(
        "service prefix {prefix:?} has the invalid character {character:?} (allowed: A-Z a-z 0-9 _ - . /)"
    )]
    InvalidCharacter { prefix: String, character: char },
    /// The prefix is longer than [`ServiceNames::MAX_PREFIX_LEN`].
    #[error("service prefix {prefix:?} is {len} bytes long, more than {max}", max = ServiceNames::MAX_PREFIX_LEN)]
    TooLong { prefix: String, len: usize },
    /// The prefix contains `//` or starts with `/`.
    #[error("service prefix {prefix:?} must not start with '/' or contain an empty segment '//'")]
    EmptySegment { prefix: String },
}

/// The service names of one stack, from a validated prefix that ends with `/`.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct ServiceNames {
    prefix: String,
}

impl ServiceNames {
    /// The default prefix.
    pub const DEFAULT_PREFIX: &str = "aifnav/";
    /// Longest accepted prefix: leaves room for the longest topic and `/event` within
    /// iceoryx2's 255-byte service names.
    pub const MAX_PREFIX_LEN: usize = 200;

    /// Names under `prefix`; a missing trailing `/` is added (`"test1"` -> `"test1/"`).
    pub fn new(prefix: &str) -> Result<Self, PrefixError> {
        let trimmed = prefix.strip_suffix('/').unwrap_or(prefix);
        if trimmed.is_empty() {
            return Err(PrefixError::Empty);
        }
        if let Some(character) = trimmed
            .chars()
            .find(|c| !(c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.' | '/')))
        {
            return Err(PrefixError::InvalidCharacter {
                prefix: prefix.to_owned(),
                character,
            });
        }
        if trimmed.starts_with('/') || trimmed.contains("//") {
            return Err(PrefixError::EmptySegment {
                prefix: prefix.to_owned(),
            });
        }
        let prefix = format!("{trimmed}/");
        if prefix.len() > Self::MAX_PREFIX_LEN {
            return Err(PrefixError::TooLong {
                len: prefix.len(),
                prefix,
            });
        }
        Ok(Self { prefix })
    }

    /// The normalised prefix (ends with `/`).
    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    /// Name of the topic's pub/sub service, e.g. `aifnav/scan`.
    pub fn data(&self, topic: Topic) -> String {
        format!("{}{}", self.prefix, topic.as_str())
    }

    /// Name of the topic's event service, e.g. `aifnav/scan/event`.
    pub fn event(&self, topic: Topic) -> String {
        format!("{}{}{EVENT_SUFFIX}", self.prefix, topic.as_str())
    }

    /// Name of the goal service (request-response: [`crate::GoalRequest`] ->
    /// [`crate::GoalReply`], served by inference), e.g. `aifnav/goal_request`.
    pub fn goal_service(&self) -> String {
        format!("{}{GOAL_SERVICE}", self.prefix)
    }

    /// Name of the goal service's event service, which clients notify after a request.
    pub fn goal_service_event(&self) -> String {
        format!("{}{GOAL_SERVICE}{EVENT_SUFFIX}", self.prefix)
    }
}

impl Default for ServiceNames {
    fn default() -> Self {
        Self {
            prefix: Self::DEFAULT_PREFIX.to_owned(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_names() {
        let n = ServiceNames::default();
        assert_eq!(n, ServiceNames::new("aifnav/").unwrap());
        assert_eq!(n.data(Topic::Scan), "aifnav/scan");
        assert_eq!(n.event(Topic::Scan), "aifnav/scan/event");
        assert_eq!(n.data(Topic::MotionResult), "aifnav/motion_result");
        assert_eq!(n.event(Topic::CmdVel), "aifnav/cmd_vel/event");
        assert_eq!(n.data(Topic::Panorama), "aifnav/panorama");
    }

    #[test]
    fn names_are_distinct() {
        let n = ServiceNames::default();
        let mut all: Vec<String> = Topic::ALL
            .iter()
            .flat_map(|&t| [n.data(t), n.event(t)])
            .chain([n.goal_service(), n.goal_service_event()])
            .collect();
        all.sort();
        all.dedup();
        assert_eq!(all.len(), 2 * Topic::ALL.len() + 2);
        assert_eq!(n.goal_service(), "aifnav/goal_request");
    }

    #[test]
    fn prefix_is_normalised_and_validated() {
        assert_eq!(ServiceNames::new("test-1").unwrap().prefix(), "test-1/");
        assert_eq!(
            ServiceNames::new("a/b/").unwrap().data(Topic::Goal),
            "a/b/goal"
        );
        assert_eq!(ServiceNames::new(""), Err(PrefixError::Empty));
        assert_eq!(ServiceNames::new("/"), Err(PrefixError::Empty));
        assert!(matches!(
            ServiceNames::new("my stack"),
            Err(PrefixError::InvalidCharacter { character: ' ', .. })
        ));
        assert!(matches!(
            ServiceNames::new("ü/"),
            Err(PrefixError::InvalidCharacter { .. })
        ));
        assert!(matches!(
            ServiceNames::new("iox2://x"),
            Err(PrefixError::InvalidCharacter { character: ':', .. })
        ));
        assert!(matches!(
            ServiceNames::new("a//b"),
            Err(PrefixError::EmptySegment { .. })
        ));
        assert!(matches!(
            ServiceNames::new(&"x".repeat(300)),
            Err(PrefixError::TooLong { len: 301, .. })
        ));
        // The longest prefix still fits iceoryx2's 255-byte names (the transport's tests
        // open services under it).
        let long = ServiceNames::new(&"x".repeat(ServiceNames::MAX_PREFIX_LEN - 1)).unwrap();
        for t in Topic::ALL {
            assert!(long.event(t).len() <= 255);
        }
        assert!(long.goal_service_event().len() <= 255);
    }
}
