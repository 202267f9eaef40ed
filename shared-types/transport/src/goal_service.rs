//! The goal service: an iceoryx2 request-response service (`<prefix>goal_request`) plus an
//! event service (`<prefix>goal_request/event`) that each client notifies after sending,
//! so the server (inference) blocks in its WaitSet like on any topic.

use std::time::{Duration, Instant};

use aifnav_messages::{GoalReply, GoalRequest, MessageError};
use iceoryx2::port::client::Client;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::server::Server;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;

use crate::{
    Bus, IpcError, MAX_NODES, ReceiveFailure, SendFailure, Service, port_error, service_error,
};

type RequestResponseFactory = iceoryx2::service::port_factory::request_response::PortFactory<
    Service,
    GoalRequest,
    (),
    GoalReply,
    (),
>;

/// Clients of one stack's goal service at once (CLI invocations, gateways, tools).
const MAX_CLIENTS: usize = 8;

/// Why a goal request got no reply.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GoalRequestError {
    /// No server (inference) is connected to the service.
    #[error("no inference node serves `{service}`: is the stack running with this prefix?")]
    NoServer { service: String },
    /// The server did not answer in time.
    #[error("inference did not answer on `{service}` within {timeout:?}")]
    Timeout { service: String, timeout: Duration },
    /// The server went away before answering.
    #[error("inference left `{service}` before answering")]
    Disconnected { service: String },
    /// The reply broke its contract.
    #[error("malformed reply on `{service}`: {source}")]
    BadReply {
        service: String,
        #[source]
        source: MessageError,
    },
    /// The transport failed.
    #[error(transparent)]
    Ipc(#[from] IpcError),
}

impl Bus {
    fn goal_services(&self) -> Result<(String, RequestResponseFactory), IpcError> {
        let name = self.names().goal_service();
        let sn = ServiceName::new(&name).map_err(|e| service_error(&name, e))?;
        let svc = self
            .node()
            .service_builder(&sn)
            .request_response::<GoalRequest, GoalReply>()
            .max_servers(1)
            .max_clients(MAX_CLIENTS)
            .max_nodes(MAX_NODES)
            .max_active_requests_per_client(2)
            .max_response_buffer_size(2)
            .open_or_create()
            .map_err(|e| service_error(&name, e))?;
        Ok((name, svc))
    }

    /// The goal service's server (inference), with the listener to attach to a WaitSet.
    pub fn goal_server(&self) -> Result<GoalServer, IpcError> {
        // The listener first: a client that sees the server can always wake it.
        let listener = self.listener(self.names().goal_service_event())?;
        let (name, svc) = self.goal_services()?;
        let server = svc
            .server_builder()
            .create()
            .map_err(|e| port_error("server", &name, e))?;
        Ok(GoalServer {
            name,
            server,
            listener,
        })
    }

    /// A client of the goal service (the CLI, the gateway).
    pub fn goal_client(&self) -> Result<GoalClient, IpcError> {
        let (name, svc) = self.goal_services()?;
        let client = svc
            .client_builder()
            .create()
            .map_err(|e| port_error("client", &name, e))?;
        let (notifier, _) = self.notifier(self.names().goal_service_event())?;
        Ok(GoalClient {
            name,
            client,
            notifier,
            svc,
        })
    }
}

/// The server side of the goal service.
pub struct GoalServer {
    name: String,
    server: Server<Service, GoalRequest, (), GoalReply, ()>,
    listener: Listener<Service>,
}

impl GoalServer {
    /// The listener, to attach to a WaitSet: it fires when a client has sent a request.
    pub fn listener(&self) -> &Listener<Service> {
        &self.listener
    }

    /// Consumes pending wake-ups and answers every pending request with `f`, oldest
    /// first. Returns how many were answered.
    pub fn serve(&self, mut f: impl FnMut(&GoalRequest) -> GoalReply) -> Result<usize, IpcError> {
        let _ = self.listener.try_wait(|_| {});
        // A request from a client this server has not connected to yet would be dropped
        // unanswered by `receive`: connect to every client first.
        self.server
            .update_connections()
            .map_err(|e| IpcError::Receive {
                service: self.name.clone(),
                source: ReceiveFailure::Connections(e),
            })?;
        let mut n = 0;
        loop {
            let request = self.server.receive().map_err(|e| IpcError::Receive {
                service: self.name.clone(),
                source: e.into(),
            })?;
            let Some(request) = request else {
                return Ok(n);
            };
            // (`receive` skips requests whose client has gone: timed out, Ctrl-C.)
            let reply = f(request.payload());
            n += 1;
            request
                .loan_uninit()
                .map_err(|e| self.send_error(e))?
                .write_payload(reply)
                .send()
                .map_err(|e| self.send_error(e))?;
        }
    }

    pub fn service(&self) -> &str {
        &self.name
    }

    fn send_error(&self, e: impl Into<SendFailure>) -> IpcError {
        IpcError::Send {
            service: self.name.clone(),
            source: e.into(),
        }
    }
}

/// The client side of the goal service.
pub struct GoalClient {
    name: String,
    client: Client<Service, GoalRequest, (), GoalReply, ()>,
    notifier: Notifier<Service>,
    svc: RequestResponseFactory,
}

impl GoalClient {
    /// Whether a server (inference) is connected now.
    pub fn has_server(&self) -> bool {
        self.svc.dynamic_config().number_of_servers() > 0
    }

    /// Waits up to `timeout` for a server to be connected; whether one is.
    pub fn wait_for_server(&self, timeout: Duration) -> bool {
        let end = Instant::now() + timeout;
        while !self.has_server() {
            if Instant::now() >= end {
                return false;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        true
    }

    /// Sends `request` and waits up to `timeout` for the reply (validated).
    pub fn request(
        &self,
        request: &GoalRequest,
        timeout: Duration,
    ) -> Result<GoalReply, GoalRequestError> {
        let no_server = || GoalRequestError::NoServer {
            service: self.name.clone(),
        };
        if !self.has_server() {
            return Err(no_server());
        }
        let pending = self
            .client
            .send_copy(*request)
            .map_err(|e| IpcError::Send {
                service: self.name.clone(),
                source: e.into(),
            })?;
        if pending.number_of_server_connections() == 0 {
            return Err(no_server());
        }
        self.notifier.notify().map_err(|e| IpcError::Send {
            service: self.name.clone(),
            source: e.into(),
        })?;
        let end = Instant::now() + timeout;
        loop {
            let response = pending.receive().map_err(|e| IpcError::Receive {
                service: self.name.clone(),
                source: e.into(),
            })?;
            if let Some(r) = response {
                let reply = *r.payload();
                reply.validate().map_err(|e| GoalRequestError::BadReply {
                    service: self.name.clone(),
                    source: e,
                })?;
                return Ok(reply);
            }
            if !pending.is_connected() {
                return Err(GoalRequestError::Disconnected {
                    service: self.name.clone(),
                });
            }
            if Instant::now() >= end {
                return Err(GoalRequestError::Timeout {
                    service: self.name.clone(),
                    timeout,
                });
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    pub fn service(&self) -> &str {
        &self.name
    }
}
