//! The ROS node the robot's nodes run on: a ros2-client node on a DDS domain, its
//! spinner on a thread of its own (discovery, the ROS graph), and an orderly shutdown.

use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use aifnav_gateway::process::{GatewayError, with_termination_signals_blocked};
use ros2_client::{Context, ContextOptions, Node, NodeName, NodeOptions};

/// How long the shutdown waits for the spinner thread.
const JOIN_TIMEOUT: Duration = Duration::from_secs(3);

/// A ROS node and its spinner.
pub struct RosNode {
    /// The node (its endpoints are created on it).
    pub node: Node,
    spinner: Option<JoinHandle<()>>,
}

impl RosNode {
    /// Joins `domain_id` as node `/name` (SIGINT/SIGTERM blocked in the DDS threads, so
    /// they interrupt the caller's loop).
    pub fn open(domain_id: u16, name: &str) -> Result<Self, GatewayError> {
        let node_name = NodeName::new("/", name).map_err(|source| GatewayError::Name {
            field: "--node-name",
            name: name.to_owned(),
            source,
        })?;
        with_termination_signals_blocked(|| {
            let context = Context::with_options(ContextOptions::new().domain_id(domain_id))
                .map_err(|source| GatewayError::Ros {
                    what: format!("join DDS domain {domain_id} (ros2-client context)"),
                    source,
                })?;
            let node = context
                .new_node(node_name, NodeOptions::new())
                .map_err(GatewayError::Node)?;
            Ok(Self {
                node,
                spinner: None,
            })
        })
    }

    /// Starts the spinner (after the endpoints are made).
    pub fn spin(&mut self) -> Result<(), GatewayError> {
        let spinner = self.node.spinner().map_err(|source| GatewayError::Ros {
            what: "start the ROS spinner".into(),
            source,
        })?;
        let handle = with_termination_signals_blocked(|| {
            std::thread::Builder::new()
                .name("ros-spin".into())
                .spawn(move || {
                    if let Err(e) = futures::executor::block_on(spinner.spin()) {
                        tracing::warn!("ros2-client spinner ended: {e}");
                    }
                })
        })
        .map_err(|source| GatewayError::Thread {
            name: "ros-spin",
            source,
        })?;
        self.spinner = Some(handle);
        Ok(())
    }

    /// Drops the node (the caller has dropped its endpoints), which ends the spinner, and
    /// waits a little for its thread.
    pub fn shutdown(self) {
        let Self { node, spinner } = self;
        drop(node);
        let Some(t) = spinner else { return };
        let deadline = Instant::now() + JOIN_TIMEOUT;
        while !t.is_finished() && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(10));
        }
        if t.is_finished() {
            let _ = t.join();
        } else {
            tracing::warn!("the ROS spinner did not end in time; leaving it");
        }
    }
}

/// The DDS domain from `--ros-domain-id`, else `ROS_DOMAIN_ID`, else 0 (as the gateway).
pub fn domain_id(arg: Option<u16>) -> Result<u16, GatewayError> {
    match arg {
        Some(d) => aifnav_gateway::process::domain_id_from_env(Some(&d.to_string())),
        None => aifnav_gateway::process::domain_id_from_env(
            std::env::var("ROS_DOMAIN_ID").ok().as_deref(),
        ),
    }
}

/// Why a robot node cannot run.
#[derive(Debug, thiserror::Error)]
pub enum RobotError {
    /// The ROS side (names, node, endpoints, threads) or the arguments.
    #[error(transparent)]
    Ros(#[from] GatewayError),
    /// The iceoryx2 side.
    #[error(transparent)]
    Ipc(#[from] aifnav_transport::IpcError),
    /// The DDS poll failed.
    #[error("DDS poll: {0}")]
    Poll(#[source] std::io::Error),
    /// The DDS poll has no file descriptor to attach to the WaitSet.
    #[error("waitset: the DDS poll has no valid file descriptor")]
    NoDdsDescriptor,
    /// The action server could not be made.
    #[error("cannot create the action server {name}: {source}")]
    ActionServer {
        /// Its name.
        name: String,
        /// ros2-client's error.
        #[source]
        source: ros2_client::CreateError,
    },
}
