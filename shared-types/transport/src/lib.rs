//! The transport: iceoryx2 services for every topic, created the same way by every node.
//!
//! Each topic is a publish-subscribe service paired with an event service: a publisher
//! sends, then notifies; a subscriber's listener is attached to a [`WaitSet`] so nodes
//! block until data arrives (no polling). All services of one stack share a prefix
//! ([`ServiceNames`]), so stacks (and tests) run side by side. Panoramas travel as a
//! `[u8]` slice with a [`PanoramaHeader`] user header, written in place in shared memory;
//! the cognitive map the same way, records with a [`MapHeader`].
//!
//! # The step protocol
//!
//! One agent step: control reports a [`MotionResult`](aifnav_messages::MotionResult)
//! (or the stack starts); the simulator (or gateway) captures a panorama at once and
//! publishes it; perception turns it, with the latest scan and odometry, into an
//! observation; inference publishes the next goal; control drives to it.
//!
//! **Lock-step simulated time** (the simulator's default for experiments): the simulator
//! publishes odom and then scan at every control tick, stamped with the simulated time
//! (`stamps.sensor_ns`), and waits for the [`CmdVel`](aifnav_messages::CmdVel) whose
//! `stamps.sensor_ns` equals that tick's before it integrates the tick. Control answers
//! every scan with exactly one command carrying the scan's stamps; while it has no goal
//! to drive to it holds its answer until one arrives, so no simulated time passes while
//! the agent perceives and decides. In **real time** the simulator ticks on the wall
//! clock with the latest command, and control answers at once (zero velocity when idle).

use std::fmt::Debug;
use std::mem::MaybeUninit;
use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

mod error;
mod goal_service;
mod run_loop;
pub use error::{
    IpcError, NodeCreateError, PortCreateError, ReceiveFailure, SendFailure, ServiceOpenError,
    WaitSetFailure,
};
pub use goal_service::{GoalClient, GoalRequestError, GoalServer};
pub use run_loop::{Flow, LoopExit, Supervision, Wake, run_loop, termination_requested};

use aifnav_messages::{CognitiveMap, MapHeader, PanoramaHeader};
use aifnav_messages::{ServiceNames, Topic};

/// The iceoryx2 service flavour used between processes.
pub type Service = ipc::Service;

type EventFactory = iceoryx2::service::port_factory::event::PortFactory<Service>;
type PubSubFactory<T, H> =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<Service, T, H>;

/// Subscriber queue depth of every topic.
const BUFFER: usize = 16;
/// Samples kept for late joiners (a restarted node sees the last message).
const HISTORY: usize = 1;
const MAX_PUBLISHERS: usize = 4;
const MAX_SUBSCRIBERS: usize = 16;
const MAX_NODES: usize = 32;
/// Readers of a slice topic: panorama (perception, a gateway, a recorder, a viewer), map
/// (a gateway, monitoring).
const SLICE_SUBSCRIBERS: usize = 4;

/// What [`remove_dead_nodes`] found.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DeadNodeCleanup {
    /// Dead nodes whose stale resources were removed.
    pub removed: usize,
    /// Dead nodes whose resources could not be removed (another process is cleaning them
    /// up, or this one lacks the permission).
    pub failed: usize,
}

/// The iceoryx2 nodes of one name on this machine, by the state of their process.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct NodeCount {
    pub alive: usize,
    pub dead: usize,
}

/// Counts the iceoryx2 nodes called `name` whose process is alive and whose process
/// died without cleaning up (their resources are stale until [`remove_dead_nodes`]).
pub fn count_nodes_named(name: &str) -> Result<NodeCount, IpcError> {
    use iceoryx2::node::NodeView;
    set_log_level_from_env_or(LogLevel::Error);
    let mut out = NodeCount::default();
    Node::<Service>::list(Config::global_config(), |state| {
        let named = |d: &Option<iceoryx2::node::NodeDetails>| {
            d.as_ref().is_some_and(|d| d.name().as_str() == name)
        };
        match &state {
            NodeState::Alive(v) if named(v.details()) => out.alive += 1,
            NodeState::Dead(v) if named(v.details()) => out.dead += 1,
            _ => {}
        }
        CallbackProgression::Continue
    })
    .map_err(|source| IpcError::NodeList { source })?;
    Ok(out)
}

/// Removes the stale resources (shared memory, service entries) of every iceoryx2 node
/// on this machine whose process died without cleaning up, for example a stack killed
/// with SIGKILL. Nodes of live processes are not touched.
pub fn remove_dead_nodes() -> Result<DeadNodeCleanup, IpcError> {
    set_log_level_from_env_or(LogLevel::Error);
    let mut out = DeadNodeCleanup::default();
    Node::<Service>::list(Config::global_config(), |state| {
        if let NodeState::Dead(view) = state {
            match view.try_remove_stale_resources() {
                Ok(()) => out.removed += 1,
                Err(_) => out.failed += 1,
            }
        }
        CallbackProgression::Continue
    })
    .map_err(|source| IpcError::NodeList { source })?;
    Ok(out)
}

fn port_error(port: &'static str, service: &str, e: impl Into<PortCreateError>) -> IpcError {
    IpcError::Port {
        port,
        service: service.to_string(),
        source: e.into(),
    }
}

fn service_error(service: &str, e: impl Into<ServiceOpenError>) -> IpcError {
    IpcError::Service {
        service: service.to_string(),
        source: e.into(),
    }
}

/// One process's connection to a stack: an iceoryx2 node and the stack's names.
pub struct Bus {
    node: Node<Service>,
    names: ServiceNames,
}

impl Bus {
    /// Connects to the stack whose services start with `names`' prefix.
    pub fn new(names: ServiceNames, node_name: &str) -> Result<Self, IpcError> {
        // iceoryx2's own log: errors only, unless IOX2_LOG_LEVEL says otherwise.
        set_log_level_from_env_or(LogLevel::Error);
        let err = |e: NodeCreateError| IpcError::Node {
            name: node_name.to_string(),
            source: e,
        };
        let name = NodeName::new(node_name).map_err(|e| err(e.into()))?;
        let node = NodeBuilder::new()
            .name(&name)
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<Service>()
            .map_err(|e| err(e.into()))?;
        Ok(Self { node, names })
    }

    pub fn names(&self) -> &ServiceNames {
        &self.names
    }

    pub fn node(&self) -> &Node<Service> {
        &self.node
    }

    /// A listener on the event service `name` (what a WaitSet waits on).
    fn listener(&self, name: String) -> Result<Listener<Service>, IpcError> {
        let (ename, esvc) = self.event_service(name)?;
        esvc.listener_builder()
            .create()
            .map_err(|e| port_error("listener", &ename, e))
    }

    /// A notifier on the event service `name`, with the service (for its connections).
    fn notifier(&self, name: String) -> Result<(Notifier<Service>, EventFactory), IpcError> {
        let (ename, esvc) = self.event_service(name)?;
        let notifier = esvc
            .notifier_builder()
            .create()
            .map_err(|e| port_error("notifier", &ename, e))?;
        Ok((notifier, esvc))
    }

    fn event_service(&self, name: String) -> Result<(String, EventFactory), IpcError> {
        let sn = ServiceName::new(&name).map_err(|e| service_error(&name, e))?;
        let svc = self
            .node
            .service_builder(&sn)
            .event()
            .max_nodes(MAX_NODES)
            .max_listeners(MAX_SUBSCRIBERS)
            .max_notifiers(MAX_PUBLISHERS * 2)
            .open_or_create()
            .map_err(|e| service_error(&name, e))?;
        Ok((name, svc))
    }

    fn data_service<T: Debug + ZeroCopySend + 'static>(
        &self,
        topic: Topic,
    ) -> Result<(String, PubSubFactory<T, ()>), IpcError> {
        let name = self.names.data(topic);
        let sn = ServiceName::new(&name).map_err(|e| service_error(&name, e))?;
        let svc = self
            .node
            .service_builder(&sn)
            .publish_subscribe::<T>()
            .max_publishers(MAX_PUBLISHERS)
            .max_subscribers(MAX_SUBSCRIBERS)
            .max_nodes(MAX_NODES)
            .history_size(HISTORY)
            .subscriber_max_buffer_size(BUFFER)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(|e| service_error(&name, e))?;
        Ok((name, svc))
    }

    /// A publisher of `T` on `topic`, with its notifier.
    pub fn publisher<T: Debug + Copy + ZeroCopySend + 'static>(
        &self,
        topic: Topic,
    ) -> Result<Pub<T>, IpcError> {
        let (name, svc) = self.data_service::<T>(topic)?;
        let publisher = svc
            .publisher_builder()
            .create()
            .map_err(|e| port_error("publisher", &name, e))?;
        let (notifier, esvc) = self.notifier(self.names.event(topic))?;
        Ok(Pub {
            name,
            publisher,
            notifier,
            svc,
            esvc,
        })
    }

    /// A subscriber of `T` on `topic`, with its listener.
    pub fn subscriber<T: Debug + Copy + ZeroCopySend + 'static>(
        &self,
        topic: Topic,
    ) -> Result<Sub<T>, IpcError> {
        let (name, svc) = self.data_service::<T>(topic)?;
        let subscriber = svc
            .subscriber_builder()
            .create()
            .map_err(|e| port_error("subscriber", &name, e))?;
        let listener = self.listener(self.names.event(topic))?;
        Ok(Sub {
            name,
            subscriber,
            listener,
        })
    }

    /// A `[u8]` slice service with the user header `H` (panorama, map).
    fn slice_service<H: Debug + ZeroCopySend + 'static>(
        &self,
        topic: Topic,
    ) -> Result<(String, PubSubFactory<[u8], H>), IpcError> {
        let name = self.names.data(topic);
        let sn = ServiceName::new(&name).map_err(|e| service_error(&name, e))?;
        let svc = self
            .node
            .service_builder(&sn)
            .publish_subscribe::<[u8]>()
            .user_header::<H>()
            // Few readers and a short queue: each slot is a whole image (or map).
            .max_publishers(2)
            .max_subscribers(SLICE_SUBSCRIBERS)
            .max_nodes(MAX_NODES)
            .history_size(HISTORY)
            .subscriber_max_buffer_size(2)
            .subscriber_max_borrowed_samples(1)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(|e| service_error(&name, e))?;
        Ok((name, svc))
    }

    /// A publisher of `[u8]` slices with header `H` on `topic`; slices up to
    /// `initial_max_len` bytes without reallocation (larger ones grow the shared-memory
    /// pool by powers of two).
    fn slice_publisher<H: Debug + ZeroCopySend + 'static>(
        &self,
        topic: Topic,
        initial_max_len: usize,
    ) -> Result<SlicePub<H>, IpcError> {
        let (name, svc) = self.slice_service::<H>(topic)?;
        let publisher = svc
            .publisher_builder()
            .initial_max_slice_len(initial_max_len.max(1))
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(|e| port_error("publisher", &name, e))?;
        let (notifier, esvc) = self.notifier(self.names.event(topic))?;
        Ok(SlicePub {
            name,
            publisher,
            notifier,
            svc,
            esvc,
        })
    }

    fn slice_subscriber<H: Debug + ZeroCopySend + 'static>(
        &self,
        topic: Topic,
    ) -> Result<SliceSub<H>, IpcError> {
        let (name, svc) = self.slice_service::<H>(topic)?;
        let subscriber = svc
            .subscriber_builder()
            .create()
            .map_err(|e| port_error("subscriber", &name, e))?;
        let listener = self.listener(self.names.event(topic))?;
        Ok(SliceSub {
            name,
            subscriber,
            listener,
        })
    }

    /// The panorama publisher; slices up to `initial_max_len` bytes without reallocation
    /// (larger ones grow the shared-memory pool by powers of two).
    pub fn panorama_publisher(&self, initial_max_len: usize) -> Result<PanoramaPub, IpcError> {
        self.slice_publisher(Topic::Panorama, initial_max_len)
    }

    /// The panorama subscriber.
    pub fn panorama_subscriber(&self) -> Result<PanoramaSub, IpcError> {
        self.slice_subscriber(Topic::Panorama)
    }

    /// The publisher of goal pictures ([`Topic::GoalImage`]), `[u8]` pixels with a
    /// [`PanoramaHeader`] as on the panorama topic.
    pub fn goal_image_publisher(&self, initial_max_len: usize) -> Result<PanoramaPub, IpcError> {
        self.slice_publisher(Topic::GoalImage, initial_max_len)
    }

    /// The subscriber of goal pictures (perception).
    pub fn goal_image_subscriber(&self) -> Result<PanoramaSub, IpcError> {
        self.slice_subscriber(Topic::GoalImage)
    }

    /// The cognitive map's publisher (room for the largest map message from the start).
    pub fn map_publisher(&self) -> Result<MapPub, IpcError> {
        self.slice_publisher(Topic::Map, MapHeader::MAX_PAYLOAD_BYTES)
    }

    /// The cognitive map's subscriber.
    pub fn map_subscriber(&self) -> Result<MapSub, IpcError> {
        self.slice_subscriber(Topic::Map)
    }
}

/// A new waitset that returns on SIGINT / SIGTERM.
pub fn waitset() -> Result<WaitSet<Service>, IpcError> {
    WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<Service>()
        .map_err(|e| IpcError::WaitSet(e.into()))
}

/// Publisher of one fixed-size message type, plus the event that wakes subscribers.
pub struct Pub<T: Debug + ZeroCopySend + 'static> {
    name: String,
    publisher: Publisher<Service, T, ()>,
    notifier: Notifier<Service>,
    svc: PubSubFactory<T, ()>,
    esvc: EventFactory,
}

impl<T: Debug + Copy + ZeroCopySend + 'static> Pub<T> {
    /// Sends `value` and wakes the subscribers.
    pub fn send(&self, value: T) -> Result<(), IpcError> {
        let sample = self
            .publisher
            .loan_uninit()
            .map_err(|e| self.send_error(e))?;
        sample
            .write_payload(value)
            .send()
            .map_err(|e| self.send_error(e))?;
        self.notifier.notify().map_err(|e| self.send_error(e))?;
        Ok(())
    }

    pub fn service(&self) -> &str {
        &self.name
    }

    /// Connects subscribers that appeared since the last send and hands them the
    /// history (the last message), without sending: for a publisher that has nothing
    /// new to say for a while (a simulator waiting for its command) but whose latest
    /// message late joiners need (`aifnav goal --frame map` reads the simulator's status).
    pub fn deliver_history(&self) -> Result<(), IpcError> {
        use iceoryx2::port::update_connections::UpdateConnections;
        self.publisher
            .update_connections()
            .map_err(|e| self.send_error(e))
    }

    /// Who would receive a send now (see [`Connections`]).
    pub fn connections(&self) -> Connections {
        Connections::of(self.svc.dynamic_config(), self.esvc.dynamic_config())
    }

    fn send_error(&self, e: impl Into<SendFailure>) -> IpcError {
        IpcError::Send {
            service: self.name.clone(),
            source: e.into(),
        }
    }
}

/// Subscriber of one fixed-size message type, with the listener to wait on.
pub struct Sub<T: Debug + ZeroCopySend + 'static> {
    name: String,
    subscriber: Subscriber<Service, T, ()>,
    listener: Listener<Service>,
}

impl<T: Debug + Copy + ZeroCopySend + 'static> Sub<T> {
    /// The listener, to attach to a [`WaitSet`].
    pub fn listener(&self) -> &Listener<Service> {
        &self.listener
    }

    /// Consumes pending wake-ups and calls `f` on every received message, oldest first.
    pub fn drain(&self, mut f: impl FnMut(T)) -> Result<usize, IpcError> {
        // Wake-ups carry no data; clear them so the waitset blocks again.
        let _ = self.listener.try_wait(|_| {});
        let mut n = 0;
        loop {
            match self.subscriber.receive() {
                Ok(Some(sample)) => {
                    f(*sample.payload());
                    n += 1;
                }
                Ok(None) => return Ok(n),
                Err(e) => {
                    return Err(IpcError::Receive {
                        service: self.name.clone(),
                        source: e.into(),
                    });
                }
            }
        }
    }

    /// The newest pending message, if any (older ones are dropped).
    pub fn latest(&self) -> Result<Option<T>, IpcError> {
        let mut last = None;
        self.drain(|v| last = Some(v))?;
        Ok(last)
    }

    /// Blocks up to `timeout` for the next message (for tools and tests).
    pub fn recv_timeout(&self, timeout: Duration) -> Result<Option<T>, IpcError> {
        let deadline = std::time::Instant::now() + timeout;
        loop {
            if let Some(v) = self.next()? {
                return Ok(Some(v));
            }
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            if left.is_zero() {
                return Ok(None);
            }
            let _ = self
                .listener
                .timed_wait(|_| {}, left.min(Duration::from_millis(50)));
        }
    }

    /// The oldest pending message, if any.
    pub fn next(&self) -> Result<Option<T>, IpcError> {
        match self.subscriber.receive() {
            Ok(s) => Ok(s.map(|s| *s.payload())),
            Err(e) => Err(IpcError::Receive {
                service: self.name.clone(),
                source: e.into(),
            }),
        }
    }

    pub fn service(&self) -> &str {
        &self.name
    }
}

/// Publisher of `[u8]` slices with a user header `H`: the bytes are written in place in
/// shared memory.
pub struct SlicePub<H: Debug + ZeroCopySend + 'static> {
    name: String,
    publisher: Publisher<Service, [u8], H>,
    notifier: Notifier<Service>,
    svc: PubSubFactory<[u8], H>,
    esvc: EventFactory,
}

/// Panorama publisher: the pixels are written in place in shared memory.
pub type PanoramaPub = SlicePub<PanoramaHeader>;
/// The cognitive map's publisher ([`MapPub::send_map`]).
pub type MapPub = SlicePub<MapHeader>;

/// The ports on the other side of a topic: the subscribers a send reaches and the
/// listeners its wake-up reaches (a node creates each subscriber's listener right after
/// it). Lock-step start-up waits for the expected counts before the first publish.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Connections {
    /// Ids of the connected subscribers, sorted.
    pub subscribers: Vec<u128>,
    /// Number of event listeners.
    pub listeners: usize,
}

impl Connections {
    fn of(
        data: &iceoryx2::service::dynamic_config::publish_subscribe::DynamicConfig<
            <Service as iceoryx2::service::Service>::Bag,
        >,
        event: &iceoryx2::service::dynamic_config::event::DynamicConfig<
            <Service as iceoryx2::service::Service>::Bag,
        >,
    ) -> Self {
        let mut subscribers = Vec::new();
        data.list_subscribers(|d| {
            subscribers.push(d.subscriber_id.value());
            CallbackProgression::Continue
        });
        subscribers.sort_unstable();
        Self {
            subscribers,
            listeners: event.number_of_listeners(),
        }
    }

    /// Whether at least `n` subscribers and `n` listeners are connected.
    pub fn at_least(&self, n: usize) -> bool {
        self.subscribers.len() >= n && self.listeners >= n
    }
}

impl<H: Debug + Copy + Default + ZeroCopySend + 'static> SlicePub<H> {
    /// Who would receive a send now (see [`Connections`]).
    pub fn connections(&self) -> Connections {
        Connections::of(self.svc.dynamic_config(), self.esvc.dynamic_config())
    }

    pub fn service(&self) -> &str {
        &self.name
    }

    /// Loans `len` bytes in shared memory, lets `fill` write the bytes (pixels, records)
    /// in place and sends them with `header`. The buffer is handed over uninitialised
    /// (clearing 1 MiB would cost more than the send): `fill` must write every byte.
    pub fn send_with(
        &self,
        header: H,
        len: usize,
        fill: impl FnOnce(&mut [MaybeUninit<u8>]),
    ) -> Result<(), IpcError> {
        let mut loan = self.loan(len)?;
        fill(loan.payload_mut());
        loan.send(header)
    }

    /// Loans `len` bytes in shared memory to be written in place and sent with
    /// [`SliceLoan::send`] (the header given then, so it can be stamped after the
    /// bytes are written). Dropping the loan sends nothing.
    pub fn loan(&self, len: usize) -> Result<SliceLoan<'_, H>, IpcError> {
        let sample = self
            .publisher
            .loan_slice_uninit(len)
            .map_err(|e| self.send_error(e.into()))?;
        Ok(SliceLoan {
            publisher: self,
            sample,
        })
    }

    fn send_error(&self, source: SendFailure) -> IpcError {
        IpcError::Send {
            service: self.name.clone(),
            source,
        }
    }
}

/// A slice loaned in shared memory ([`SlicePub::loan`]): the writer fills it in place
/// (a camera driver writing its pixels into shared memory), then sends it with its
/// header, which it can stamp after the bytes are written.
pub struct SliceLoan<'a, H: Debug + ZeroCopySend + 'static> {
    publisher: &'a SlicePub<H>,
    sample: iceoryx2::sample_mut_uninit::SampleMutUninit<Service, [MaybeUninit<u8>], H>,
}

impl<H: Debug + Copy + Default + ZeroCopySend + 'static> SliceLoan<'_, H> {
    /// The loaned bytes, uninitialised: the writer must write every byte before
    /// [`SliceLoan::send`].
    pub fn payload_mut(&mut self) -> &mut [MaybeUninit<u8>] {
        self.sample.payload_mut()
    }

    /// Sends the bytes with `header` and wakes the subscribers. Every byte must have
    /// been written (the contract of [`SlicePub::send_with`]'s `fill`).
    pub fn send(mut self, header: H) -> Result<(), IpcError> {
        *self.sample.user_header_mut() = header;
        // SAFETY: the writer wrote every byte (this method's contract). A byte it skipped
        // would still not be an undefined value at the machine level: the payload lives
        // in a shared-memory segment mapped from a file (zero pages or an earlier
        // sample's bytes), so a careless writer sends old bytes, never heap garbage.
        let sample = unsafe { self.sample.assume_init() };
        let p = self.publisher;
        sample.send().map_err(|e| p.send_error(e.into()))?;
        p.notifier.notify().map_err(|e| p.send_error(e.into()))?;
        Ok(())
    }
}

impl MapPub {
    /// Sends `map` (its header and records, see [`CognitiveMap::write_payload`]). The map
    /// is not validated here: the publisher builds valid maps, the readers check them.
    pub fn send_map(&self, map: &CognitiveMap) -> Result<(), IpcError> {
        self.send_with(map.header(), map.payload_len(), |buf| {
            map.write_payload(buf)
        })
    }
}

/// Subscriber of `[u8]` slices with a user header `H`.
pub struct SliceSub<H: Debug + ZeroCopySend + 'static> {
    name: String,
    subscriber: Subscriber<Service, [u8], H>,
    listener: Listener<Service>,
}

/// Panorama subscriber.
pub type PanoramaSub = SliceSub<PanoramaHeader>;
/// The cognitive map's subscriber (decode with [`CognitiveMap::decode`]).
pub type MapSub = SliceSub<MapHeader>;

impl<H: Debug + ZeroCopySend + 'static> SliceSub<H> {
    pub fn listener(&self) -> &Listener<Service> {
        &self.listener
    }

    /// Consumes wake-ups and calls `f(header, bytes)` on every pending sample, the bytes
    /// borrowed from shared memory (zero-copy).
    pub fn drain(&self, mut f: impl FnMut(&H, &[u8])) -> Result<usize, IpcError> {
        let _ = self.listener.try_wait(|_| {});
        let mut n = 0;
        loop {
            match self.subscriber.receive() {
                Ok(Some(sample)) => {
                    f(sample.user_header(), sample.payload());
                    n += 1;
                }
                Ok(None) => return Ok(n),
                Err(e) => {
                    return Err(IpcError::Receive {
                        service: self.name.clone(),
                        source: e.into(),
                    });
                }
            }
        }
    }
}
