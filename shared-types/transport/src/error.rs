//! The transport's errors: [`IpcError`] names the operation and the service; its source,
//! one enum per operation, holds iceoryx2's own error.
//!
//! Each operation enum displays the iceoryx2 error it holds in iceoryx2's debug form
//! (`ExceedsMaxSupportedSubscribers`), so a logged [`IpcError`] reads
//! "cannot create subscriber on `aifnav/scan`: ExceedsMaxSupportedSubscribers".

use iceoryx2::node::{NodeCreationFailure, NodeListFailure};
use iceoryx2::port::client::RequestSendError;
use iceoryx2::port::listener::ListenerCreateError;
use iceoryx2::port::notifier::{NotifierCreateError, NotifierNotifyError};
use iceoryx2::port::publisher::PublisherCreateError;
use iceoryx2::port::subscriber::SubscriberCreateError;
use iceoryx2::port::update_connections::ConnectionFailure;
use iceoryx2::port::{LoanError, ReceiveError, SendError};
use iceoryx2::prelude::SemanticStringError;
use iceoryx2::service::builder::event::EventOpenOrCreateError;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError;
use iceoryx2::service::builder::request_response::RequestResponseOpenOrCreateError;
use iceoryx2::service::port_factory::client::ClientCreateError;
use iceoryx2::service::port_factory::server::ServerCreateError;
use iceoryx2::service::service_name::ServiceNameError;
use iceoryx2::waitset::{WaitSetAttachmentError, WaitSetCreateError, WaitSetRunError};

/// A transport failure: which operation, on which service, and iceoryx2's reason (the
/// source).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum IpcError {
    /// Creating the iceoryx2 node failed.
    #[error("cannot create iceoryx2 node `{name}`: {source}")]
    Node {
        name: String,
        #[source]
        source: NodeCreateError,
    },
    /// Creating or opening a service failed (for example a stack with other settings
    /// already uses the name).
    #[error("cannot open service `{service}`: {source}")]
    Service {
        service: String,
        #[source]
        source: ServiceOpenError,
    },
    /// Creating a port (publisher, subscriber, notifier, listener, server, client)
    /// failed.
    #[error("cannot create {port} on `{service}`: {source}")]
    Port {
        port: &'static str,
        service: String,
        #[source]
        source: PortCreateError,
    },
    /// Sending failed.
    #[error("cannot send on `{service}`: {source}")]
    Send {
        service: String,
        #[source]
        source: SendFailure,
    },
    /// Receiving failed.
    #[error("cannot receive on `{service}`: {source}")]
    Receive {
        service: String,
        #[source]
        source: ReceiveFailure,
    },
    /// The waitset failed.
    #[error("waitset: {0}")]
    WaitSet(#[source] WaitSetFailure),
    /// Listing the iceoryx2 nodes of this machine failed.
    #[error("cannot list iceoryx2 nodes: {source:?}")]
    NodeList {
        #[source]
        source: NodeListFailure,
    },
}

/// Why the iceoryx2 node of a [`Bus`](crate::Bus) could not be created.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NodeCreateError {
    /// The name is not a valid iceoryx2 node name.
    #[error("{0:?}")]
    Name(#[source] SemanticStringError),
    /// iceoryx2 could not create the node.
    #[error("{0:?}")]
    Create(#[source] NodeCreationFailure),
}

/// Why a service could not be opened or created.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ServiceOpenError {
    /// The name is not a valid iceoryx2 service name.
    #[error("{0:?}")]
    Name(#[source] ServiceNameError),
    /// Opening or creating a publish-subscribe service failed.
    #[error("{0:?}")]
    PublishSubscribe(#[source] PublishSubscribeOpenOrCreateError),
    /// Opening or creating an event service failed.
    #[error("{0:?}")]
    Event(#[source] EventOpenOrCreateError),
    /// Opening or creating a request-response service failed.
    #[error("{0:?}")]
    RequestResponse(#[source] RequestResponseOpenOrCreateError),
}

/// Why a port could not be created.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PortCreateError {
    /// Creating a publisher failed.
    #[error("{0:?}")]
    Publisher(#[source] PublisherCreateError),
    /// Creating a subscriber failed.
    #[error("{0:?}")]
    Subscriber(#[source] SubscriberCreateError),
    /// Creating a notifier failed.
    #[error("{0:?}")]
    Notifier(#[source] NotifierCreateError),
    /// Creating a listener failed.
    #[error("{0:?}")]
    Listener(#[source] ListenerCreateError),
    /// Creating a request-response server failed.
    #[error("{0:?}")]
    Server(#[source] ServerCreateError),
    /// Creating a request-response client failed.
    #[error("{0:?}")]
    Client(#[source] ClientCreateError),
}

/// Why a send (loan, send, wake-up) failed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SendFailure {
    /// No sample (or response) could be loaned.
    #[error("{0:?}")]
    Loan(#[source] LoanError),
    /// The loaned sample (or response) could not be delivered.
    #[error("{0:?}")]
    Send(#[source] SendError),
    /// A request could not be sent.
    #[error("{0:?}")]
    Request(#[source] RequestSendError),
    /// The subscribers could not be woken.
    #[error("{0:?}")]
    Notify(#[source] NotifierNotifyError),
    /// Connecting to new counterparts failed.
    #[error("{0:?}")]
    Connections(#[source] ConnectionFailure),
}

/// Why a receive failed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ReceiveFailure {
    /// Taking the next sample (request, response) failed.
    #[error("{0:?}")]
    Receive(#[source] ReceiveError),
    /// Connecting to new counterparts failed.
    #[error("{0:?}")]
    Connections(#[source] ConnectionFailure),
}

/// Why a waitset operation failed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WaitSetFailure {
    /// Creating the waitset failed.
    #[error("{0:?}")]
    Create(#[source] WaitSetCreateError),
    /// Attaching a listener, deadline or interval failed.
    #[error("{0:?}")]
    Attach(#[source] WaitSetAttachmentError),
    /// Waiting failed.
    #[error("{0:?}")]
    Run(#[source] WaitSetRunError),
}

macro_rules! from_iceoryx2 {
    ($($target:ident :: $variant:ident ( $source:ty ),)*) => {
        $(impl From<$source> for $target {
            fn from(e: $source) -> Self {
                $target::$variant(e)
            }
        })*
    };
}

from_iceoryx2! {
    NodeCreateError::Name(SemanticStringError),
    NodeCreateError::Create(NodeCreationFailure),
    ServiceOpenError::Name(ServiceNameError),
    ServiceOpenError::PublishSubscribe(PublishSubscribeOpenOrCreateError),
    ServiceOpenError::Event(EventOpenOrCreateError),
    ServiceOpenError::RequestResponse(RequestResponseOpenOrCreateError),
    PortCreateError::Publisher(PublisherCreateError),
    PortCreateError::Subscriber(SubscriberCreateError),
    PortCreateError::Notifier(NotifierCreateError),
    PortCreateError::Listener(ListenerCreateError),
    PortCreateError::Server(ServerCreateError),
    PortCreateError::Client(ClientCreateError),
    SendFailure::Loan(LoanError),
    SendFailure::Send(SendError),
    SendFailure::Request(RequestSendError),
    SendFailure::Notify(NotifierNotifyError),
    SendFailure::Connections(ConnectionFailure),
    ReceiveFailure::Receive(ReceiveError),
    WaitSetFailure::Create(WaitSetCreateError),
    WaitSetFailure::Attach(WaitSetAttachmentError),
    WaitSetFailure::Run(WaitSetRunError),
}
