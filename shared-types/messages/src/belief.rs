//! `belief`: what the agent believes after a step (for the gateway, monitoring, `aifnav`).

use crate::zero_copy::ZeroCopySend;

use super::error::{FieldName, MessageError, check};
use super::stamp::StampChain;

code_enum! {
    /// What the agent is doing.
    pub enum Mode in "Belief.mode" {
        /// No goal: exploring.
        Explore = 1,
        /// Pursuing a goal.
        Goal = 2,
        /// Lost (kidnapped, or the map no longer explains what it sees): relocalising,
        /// learning stopped.
        Lost = 3,
        /// Exploration is complete: nothing reachable is left worth visiting; the agent
        /// holds its position.
        Complete = 4,
    }
}

/// The agent's belief over states and its believed pose.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("aifnav::Belief")]
pub struct Belief {
    /// Stamps: the observation's chain, with `decision_ns` set.
    pub stamps: StampChain,
    /// Step counter of the agent.
    pub step: u64,
    /// Believed position, metres (the believed frame: odometry corrected onto the map).
    pub x: f64,
    /// Believed position, metres.
    pub y: f64,
    /// Believed heading, radians (the agent's frame: odometry yaw minus `heading_offset`).
    pub yaw: f64,
    /// Most likely state, or [`Belief::NO_STATE`] while the map is empty.
    pub state: u32,
    /// Its probability, `[0, 1]`.
    pub probability: f32,
    /// [`Mode`] code.
    pub mode: u32,
    /// Bit set of `Belief::FLAG_*`.
    pub flags: u32,
    /// States in the map (visited and imagined).
    pub state_count: u32,
    /// Distinct visual observations so far.
    pub observation_count: u32,
    /// Entropy of the belief over states, nats, finite, `>= 0`.
    pub entropy: f32,
    /// Observation surprise of the step, nats, `>= 0` (`+inf` allowed: impossible view).
    pub surprise: f32,
    /// Valid entries of `top_states` / `top_probabilities`, `0..=TOP_K`.
    pub top_len: u32,
    /// Explicit padding; write 0.
    pub _reserved: u32,
    /// The most likely states, most likely first.
    pub top_states: [u32; Belief::TOP_K],
    /// Their probabilities, non-increasing.
    pub top_probabilities: [f32; Belief::TOP_K],
    /// The agent's heading offset after this step: odometry yaw minus the agent's yaw,
    /// radians (perception computes the next observation in the frame it gives).
    pub heading_offset: f64,
    /// The odometry position of the observation this belief answers, metres (with `x`,
    /// `y` and `heading_offset` it carries a later odometry position into the believed
    /// frame).
    pub odom_x: f64,
    /// Its y, metres.
    pub odom_y: f64,
}

const _: () = assert!(size_of::<Belief>() == 40 + 32 + 40 + 8 * Belief::TOP_K + 24);
const _: () = assert!(size_of::<Belief>() == 200);
const _: () = assert!(align_of::<Belief>() == 8);

impl Belief {
    /// Capacity of the top-k lists.
    pub const TOP_K: usize = 8;
    /// `state` when there is no state yet.
    pub const NO_STATE: u32 = u32::MAX;
    /// The goal is reached (the agent stays or goes back to exploring, as configured).
    pub const FLAG_GOAL_REACHED: u32 = 1;
    /// The agent's own verdict: no reachable imagined state is worth its expected free
    /// energy (exploration is complete).
    pub const FLAG_EXPLORATION_COMPLETE: u32 = 2;
    /// Every flag this version knows.
    pub const KNOWN_FLAGS: u32 = Self::FLAG_GOAL_REACHED | Self::FLAG_EXPLORATION_COMPLETE;

    /// The odometry position `odom` carried into the agent's believed frame: from the
    /// odometry position this belief answered (`odom_x`, `odom_y`) to its believed position
    /// (`x`, `y`), turned by `−heading_offset`.
    pub fn agent_position(&self, odom: [f64; 2]) -> [f64; 2] {
        odometry_to_agent(
            odom,
            [self.odom_x, self.odom_y],
            [self.x, self.y],
            self.heading_offset,
        )
    }

    /// The mode, if its code is known.
    pub fn mode(&self) -> Result<Mode, MessageError> {
        Mode::try_from(self.mode)
    }

    /// Sets the mode.
    pub fn set_mode(&mut self, mode: Mode) {
        self.mode = mode.code();
    }

    /// Whether [`Belief::FLAG_GOAL_REACHED`] is set.
    pub fn goal_reached(&self) -> bool {
        self.flags & Self::FLAG_GOAL_REACHED != 0
    }

    /// Sets or clears [`Belief::FLAG_GOAL_REACHED`].
    pub fn set_goal_reached(&mut self, reached: bool) {
        if reached {
            self.flags |= Self::FLAG_GOAL_REACHED;
        } else {
            self.flags &= !Self::FLAG_GOAL_REACHED;
        }
    }

    /// Whether [`Belief::FLAG_EXPLORATION_COMPLETE`] is set.
    pub fn exploration_complete(&self) -> bool {
        self.flags & Self::FLAG_EXPLORATION_COMPLETE != 0
    }

    /// Sets or clears [`Belief::FLAG_EXPLORATION_COMPLETE`].
    pub fn set_exploration_complete(&mut self, complete: bool) {
        if complete {
            self.flags |= Self::FLAG_EXPLORATION_COMPLETE;
        } else {
            self.flags &= !Self::FLAG_EXPLORATION_COMPLETE;
        }
    }

    /// The most likely state, if any.
    pub fn most_likely(&self) -> Option<(u32, f32)> {
        (self.state != Self::NO_STATE).then_some((self.state, self.probability))
    }

    /// `(state, probability)` of the top-k, most likely first.
    pub fn top(&self) -> impl ExactSizeIterator<Item = (u32, f32)> + '_ {
        let n = (self.top_len as usize).min(Self::TOP_K);
        self.top_states[..n]
            .iter()
            .copied()
            .zip(self.top_probabilities[..n].iter().copied())
    }

    /// Sets the top-k from `(state, probability)` pairs, most likely first; keeps at most
    /// [`Belief::TOP_K`] and sets `state` / `probability` from the first (or clears them).
    pub fn set_top(&mut self, top: impl IntoIterator<Item = (u32, f32)>) {
        self.top_states = [0; Self::TOP_K];
        self.top_probabilities = [0.0; Self::TOP_K];
        let mut n = 0;
        for (i, (s, p)) in top.into_iter().take(Self::TOP_K).enumerate() {
            self.top_states[i] = s;
            self.top_probabilities[i] = p;
            n = i + 1;
        }
        self.top_len = n as u32;
        (self.state, self.probability) = if n > 0 {
            (self.top_states[0], self.top_probabilities[0])
        } else {
            (Self::NO_STATE, 0.0)
        };
    }

    /// Checks pose, probabilities, counts, codes and flags.
    pub fn validate(&self) -> Result<(), MessageError> {
        let f = FieldName::new;
        check::finite(f("Belief.x"), self.x)?;
        check::finite(f("Belief.y"), self.y)?;
        check::finite(f("Belief.yaw"), self.yaw)?;
        check::finite(f("Belief.heading_offset"), self.heading_offset)?;
        check::finite(f("Belief.odom_x"), self.odom_x)?;
        check::finite(f("Belief.odom_y"), self.odom_y)?;
        self.mode()?;
        check::flags(f("Belief.flags"), self.flags, Self::KNOWN_FLAGS)?;
        check::within(f("Belief.probability"), self.probability.into(), 0.0, 1.0)?;
        check::non_negative(f("Belief.entropy"), self.entropy.into())?;
        if self.surprise.is_nan() || self.surprise < 0.0 {
            return Err(check::out_of_range(
                f("Belief.surprise"),
                self.surprise.into(),
                ">= 0 (not NaN)",
            ));
        }
        if self.state != Self::NO_STATE && self.state >= self.state_count {
            return Err(MessageError::Inconsistent {
                field: f("Belief.state"),
                value: self.state.into(),
                reason: format!("not below Belief.state_count = {}", self.state_count),
            });
        }
        let n = self.top_len as usize;
        check::capacity(f("Belief.top_len"), n, Self::TOP_K)?;
        let mut previous = 1.0f32;
        let mut sum = 0.0f64;
        for (i, (s, p)) in self.top().enumerate() {
            if s >= self.state_count {
                return Err(MessageError::Inconsistent {
                    field: FieldName::at("Belief.top_states", i),
                    value: s.into(),
                    reason: format!("not below Belief.state_count = {}", self.state_count),
                });
            }
            let field = FieldName::at("Belief.top_probabilities", i);
            check::within(field, p.into(), 0.0, 1.0)?;
            if p > previous {
                return Err(MessageError::Inconsistent {
                    field,
                    value: p.into(),
                    reason: format!("greater than the previous entry {previous}"),
                });
            }
            previous = p;
            sum += f64::from(p);
        }
        if sum > 1.0 + 1e-3 {
            return Err(MessageError::Inconsistent {
                field: f("Belief.top_probabilities"),
                value: sum,
                reason: "the probabilities sum to more than 1".into(),
            });
        }
        Ok(())
    }
}

impl Default for Belief {
    /// Exploring, empty map, at the origin.
    fn default() -> Self {
        Self {
            stamps: StampChain::default(),
            step: 0,
            x: 0.0,
            y: 0.0,
            yaw: 0.0,
            state: Self::NO_STATE,
            probability: 0.0,
            mode: Mode::Explore.code(),
            flags: 0,
            state_count: 0,
            observation_count: 0,
            entropy: 0.0,
            surprise: 0.0,
            top_len: 0,
            _reserved: 0,
            top_states: [0; Self::TOP_K],
            top_probabilities: [0.0; Self::TOP_K],
            heading_offset: 0.0,
            odom_x: 0.0,
            odom_y: 0.0,
        }
    }
}

/// The odometry position `odom` carried into the agent's frame by one step of the agent:
/// from the odometry position `odom_at` of that step to the position `believed_at` the
/// agent believed then, turned by `−heading_offset` (the agent's frame is the odometry's
/// turned by the heading offset). The one place this carry is written: the [`Belief`]'s
/// [`Belief::agent_position`] and inference's goals in the odometry frame use it.
pub fn odometry_to_agent(
    odom: [f64; 2],
    odom_at: [f64; 2],
    believed_at: [f64; 2],
    heading_offset: f64,
) -> [f64; 2] {
    let (s, c) = (-heading_offset).sin_cos();
    let (dx, dy) = (odom[0] - odom_at[0], odom[1] - odom_at[1]);
    [
        believed_at[0] + c * dx - s * dy,
        believed_at[1] + s * dx + c * dy,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn belief() -> Belief {
        let mut b = Belief {
            state_count: 20,
            ..Belief::default()
        };
        b.set_top([(4, 0.6), (7, 0.3), (1, 0.05)]);
        b
    }

    #[test]
    fn top_k() {
        let b = belief();
        b.validate().unwrap();
        assert_eq!(b.most_likely(), Some((4, 0.6)));
        assert_eq!(
            b.top().collect::<Vec<_>>(),
            vec![(4, 0.6), (7, 0.3), (1, 0.05)]
        );
        let mut b2 = b;
        b2.set_top((0..20).map(|s| (s, 0.01)));
        assert_eq!(b2.top().len(), Belief::TOP_K);
        b2.set_top([]);
        assert_eq!(b2.most_likely(), None);
        Belief::default().validate().unwrap();
    }

    #[test]
    fn mode_and_flags() {
        let mut b = belief();
        b.set_mode(Mode::Lost);
        assert_eq!(b.mode().unwrap(), Mode::Lost);
        b.set_goal_reached(true);
        assert!(b.goal_reached());
        b.set_exploration_complete(true);
        assert!(b.exploration_complete() && b.goal_reached());
        b.validate().unwrap();
        b.set_exploration_complete(false);
        assert!(!b.exploration_complete() && b.goal_reached());
        b.mode = 0;
        let e = b.validate().unwrap_err();
        assert!(
            e.to_string().contains("Belief.mode = 0: unknown Mode code"),
            "{e}"
        );
        b.mode = 2;
        b.flags = 5;
        assert!(matches!(
            b.validate(),
            Err(MessageError::UnknownFlags { .. })
        ));
    }

    #[test]
    fn inconsistent_beliefs() {
        let mut b = belief();
        b.top_probabilities[1] = 0.9;
        let e = b.validate().unwrap_err();
        assert_eq!(e.field(), FieldName::at("Belief.top_probabilities", 1));
        let mut b = belief();
        b.top_states[2] = 20;
        assert!(
            b.validate()
                .unwrap_err()
                .to_string()
                .contains("Belief.top_states[2] = 20")
        );
        let mut b = belief();
        b.top_len = 9;
        assert!(matches!(
            b.validate(),
            Err(MessageError::OverCapacity { .. })
        ));
        let mut b = belief();
        b.x = f64::NAN;
        assert_eq!(
            b.validate().unwrap_err().field(),
            FieldName::new("Belief.x")
        );
        let mut b = belief();
        b.surprise = f32::INFINITY;
        b.validate().unwrap();
        b.surprise = f32::NAN;
        assert_eq!(
            b.validate().unwrap_err().field(),
            FieldName::new("Belief.surprise")
        );
        let mut b = belief();
        b.state = 25;
        assert_eq!(
            b.validate().unwrap_err().field(),
            FieldName::new("Belief.state")
        );
    }
}
