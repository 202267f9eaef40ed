//! Time stamps and the stamp chain every message carries.

use std::time::{Duration, SystemTime, UNIX_EPOCH};

use iceoryx2::prelude::*;

/// Nanoseconds since the UNIX epoch on the host's system clock (`CLOCK_REALTIME`, the clock
/// ROS 2 stamps messages with), the clock of every hop stamp. Never 0 on a sane host.
pub fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(1, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

/// Where a message's data came from and when it passed each process, for per-hop latency.
///
/// - `sensor_ns` is the stamp of the sensor data (scan, odometry or panorama) the message
///   derives from, in the *sensor's* clock: the ROS header stamp from the gateway, or the
///   simulated time from the simulator (lock-step runs start at 0, so 0 is a valid value).
/// - The hop stamps are host times ([`now_ns`]) at which each process published; **0 means
///   "this hop has not happened"**. A process copies the chain of its input and sets its own
///   hop: sim/gateway set `ingest_ns`, perception `observation_ns`, inference `decision_ns`
///   (belief and goal), control `control_ns` (motion result and cmd_vel).
///
/// Latencies between hops are meaningful across processes of one host; `sensor -> ingest`
/// only when the sensor clock is the host clock (a real robot, no simulated time).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, ZeroCopySend)]
#[type_name("aifnav::StampChain")]
pub struct StampChain {
    /// Stamp of the originating sensor data, ns, in the sensor's clock.
    pub sensor_ns: u64,
    /// Host time the sensor data was published into the stack (sim or gateway); 0 = unset.
    pub ingest_ns: u64,
    /// Host time perception published the observation; 0 = unset.
    pub observation_ns: u64,
    /// Host time inference published its decision (belief, goal); 0 = unset.
    pub decision_ns: u64,
    /// Host time control published (motion result, cmd_vel); 0 = unset.
    pub control_ns: u64,
}

const _: () = assert!(size_of::<StampChain>() == 40);
const _: () = assert!(align_of::<StampChain>() == 8);

/// `later - earlier` when both hops are set and in order.
fn hop(earlier: u64, later: u64) -> Option<Duration> {
    (earlier != 0 && later != 0 && later >= earlier).then(|| Duration::from_nanos(later - earlier))
}

impl StampChain {
    /// A fresh chain for sensor data stamped `sensor_ns`, ingested now.
    pub fn ingest(sensor_ns: u64) -> Self {
        Self::ingest_at(sensor_ns, now_ns())
    }

    /// A fresh chain for sensor data stamped `sensor_ns`, ingested at host time `now_ns`.
    pub fn ingest_at(sensor_ns: u64, now_ns: u64) -> Self {
        Self {
            sensor_ns,
            ingest_ns: now_ns,
            ..Self::default()
        }
    }

    /// This chain with the observation hop stamped now.
    #[must_use]
    pub fn observed(self) -> Self {
        self.observed_at(now_ns())
    }

    /// This chain with the observation hop stamped `now_ns`.
    #[must_use]
    pub fn observed_at(self, now_ns: u64) -> Self {
        Self {
            observation_ns: now_ns,
            ..self
        }
    }

    /// This chain with the decision hop stamped now.
    #[must_use]
    pub fn decided(self) -> Self {
        self.decided_at(now_ns())
    }

    /// This chain with the decision hop stamped `now_ns`.
    #[must_use]
    pub fn decided_at(self, now_ns: u64) -> Self {
        Self {
            decision_ns: now_ns,
            ..self
        }
    }

    /// This chain with the control hop stamped now.
    #[must_use]
    pub fn controlled(self) -> Self {
        self.controlled_at(now_ns())
    }

    /// This chain with the control hop stamped `now_ns`.
    #[must_use]
    pub fn controlled_at(self, now_ns: u64) -> Self {
        Self {
            control_ns: now_ns,
            ..self
        }
    }

    /// The latest hop stamp that is set (0 if none).
    pub fn last_hop_ns(&self) -> u64 {
        [
            self.control_ns,
            self.decision_ns,
            self.observation_ns,
            self.ingest_ns,
        ]
        .into_iter()
        .find(|&t| t != 0)
        .unwrap_or(0)
    }

    /// Sensor stamp to ingestion (only meaningful when the sensor clock is the host clock).
    pub fn sensor_to_ingest(&self) -> Option<Duration> {
        // sensor_ns == 0 is a valid simulated time, but then the clocks differ anyway.
        hop(self.sensor_ns, self.ingest_ns)
    }

    /// Ingestion to observation (perception's latency).
    pub fn ingest_to_observation(&self) -> Option<Duration> {
        hop(self.ingest_ns, self.observation_ns)
    }

    /// Observation to decision (inference's latency).
    pub fn observation_to_decision(&self) -> Option<Duration> {
        hop(self.observation_ns, self.decision_ns)
    }

    /// Decision to control (control's reaction, or the whole motion for a motion result).
    pub fn decision_to_control(&self) -> Option<Duration> {
        hop(self.decision_ns, self.control_ns)
    }

    /// Ingestion to decision: the sensor -> goal latency of the pipeline.
    pub fn ingest_to_decision(&self) -> Option<Duration> {
        hop(self.ingest_ns, self.decision_ns)
    }

    /// Ingestion to the latest hop that is set.
    pub fn total(&self) -> Option<Duration> {
        hop(self.ingest_ns, self.last_hop_ns())
    }

    /// Age of the chain's latest hop at host time `now_ns`.
    pub fn age(&self, now_ns: u64) -> Option<Duration> {
        hop(self.last_hop_ns(), now_ns)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hops_in_order() {
        let c = StampChain {
            sensor_ns: 100,
            ingest_ns: 1_000,
            observation_ns: 3_000,
            decision_ns: 10_000,
            control_ns: 0,
        };
        assert_eq!(c.ingest_to_observation(), Some(Duration::from_nanos(2_000)));
        assert_eq!(
            c.observation_to_decision(),
            Some(Duration::from_nanos(7_000))
        );
        assert_eq!(c.ingest_to_decision(), Some(Duration::from_nanos(9_000)));
        assert_eq!(c.decision_to_control(), None);
        assert_eq!(c.total(), Some(Duration::from_nanos(9_000)));
        assert_eq!(c.last_hop_ns(), 10_000);
    }

    #[test]
    fn unset_or_reversed_hops_give_none() {
        let c = StampChain {
            ingest_ns: 5_000,
            observation_ns: 4_000,
            ..Default::default()
        };
        assert_eq!(c.ingest_to_observation(), None);
        assert_eq!(StampChain::default().total(), None);
    }

    #[test]
    fn builders_stamp_now() {
        let c = StampChain::ingest(42).observed().decided().controlled();
        assert_eq!(c.sensor_ns, 42);
        assert!(c.ingest_ns > 0 && c.ingest_ns <= c.observation_ns);
        assert!(c.observation_ns <= c.decision_ns && c.decision_ns <= c.control_ns);
        assert!(c.total().is_some());
    }
}
