//! The iceoryx2 ports of one connected client.

use crate::{ClientError, ClientOptions, error::ipc};
use cofinet_protocol::{
    Correspondence, RequestHeader, ResponseHeader, ServiceNames, StatusReport, StatusRequest, iox_config,
};
use iceoryx2::port::client::Client as IoxClient;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::event::EventOpenError;
use iceoryx2::service::builder::request_response::RequestResponseOpenError;
use iceoryx2::service::port_factory::client::ClientCreateError;

pub(crate) type RegClient = IoxClient<ipc::Service, [f32], RequestHeader, [Correspondence], ResponseHeader>;
pub(crate) type StatusClient = IoxClient<ipc::Service, StatusRequest, (), StatusReport, ()>;

/// Which ports a connection opens.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Ports {
    /// Every port: registrations and status queries.
    Register,
    /// Status queries alone: no register client, so a probe needs none of the `max_clients` slots that
    /// registering clients hold (the service reserves a few status slots for probes).
    StatusOnly,
}

/// Ports on the four services. Field order is drop order: the node goes last.
pub(crate) struct Connection {
    /// `None` for a [`Ports::StatusOnly`] connection.
    pub register: Option<RegClient>,
    pub status: StatusClient,
    pub wake: Notifier<ipc::Service>,
    pub reply: Listener<ipc::Service>,
    _node: Node<ipc::Service>,
}

fn not_running(names: &ServiceNames) -> ClientError {
    ClientError::NotRunning { service: names.register.clone() }
}

impl Connection {
    pub fn open(names: &ServiceNames, options: &ClientOptions, ports: Ports) -> Result<Self, ClientError> {
        let node = NodeBuilder::new()
            .config(&iox_config(options.iox_prefix.as_deref())?)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(ipc("creating the node"))?;
        // A SIGKILLed service leaves its resources behind; whoever comes first cleans them.
        node.try_cleanup_dead_nodes();
        let register = node
            .service_builder(&ServiceNames::iox(&names.register)?)
            .request_response::<[f32], [Correspondence]>()
            .request_user_header::<RequestHeader>()
            .response_user_header::<ResponseHeader>()
            .open()
            .map_err(|e| match e {
                RequestResponseOpenError::DoesNotExist => not_running(names),
                e => ipc("opening the register service")(e),
            })?;
        let status = node
            .service_builder(&ServiceNames::iox(&names.status)?)
            .request_response::<StatusRequest, StatusReport>()
            .open()
            .map_err(|e| match e {
                RequestResponseOpenError::DoesNotExist => not_running(names),
                e => ipc("opening the status service")(e),
            })?;
        let open_event = |name: &str, what: &'static str| {
            let n = ServiceNames::iox(name)?;
            node.service_builder(&n).event().open().map_err(|e| match e {
                EventOpenError::DoesNotExist => not_running(names),
                e => ipc(what)(e),
            })
        };
        let wake = open_event(&names.wake, "opening the wake event")?;
        let reply = open_event(&names.reply, "opening the reply event")?;
        let max = register.static_config().max_clients();
        let too_many = |e: ClientCreateError| match e {
            ClientCreateError::ExceedsMaxSupportedClients => {
                ClientError::TooManyClients { service: names.register.clone(), max }
            }
            e => ipc("creating the register client")(e),
        };
        let initial = options.initial_points.max(1).saturating_mul(2 * cofinet_protocol::FLOATS_PER_POINT);
        let register = match ports {
            Ports::Register => Some(
                register
                    .client_builder()
                    .initial_max_slice_len(initial)
                    .allocation_strategy(AllocationStrategy::PowerOfTwo)
                    .create()
                    .map_err(too_many)?,
            ),
            Ports::StatusOnly => None,
        };
        Ok(Self {
            register,
            status: status.client_builder().create().map_err(|e| match e {
                ClientCreateError::ExceedsMaxSupportedClients => {
                    ClientError::TooManyClients { service: names.register.clone(), max }
                }
                e => ipc("creating the status client")(e),
            })?,
            wake: wake.notifier_builder().create().map_err(ipc("creating the wake notifier"))?,
            reply: reply.listener_builder().create().map_err(ipc("creating the reply listener"))?,
            _node: node,
        })
    }

    /// The register client (a [`Ports::StatusOnly`] connection has none; [`crate::Client`] reopens
    /// with every port before it registers).
    pub fn register(&self) -> Result<&RegClient, ClientError> {
        self.register.as_ref().ok_or_else(|| ClientError::Protocol("a status-only connection cannot register".into()))
    }

    /// The id the service notifies when it answers us.
    pub fn reply_to(&self) -> u128 {
        self.reply.id().value()
    }
}
