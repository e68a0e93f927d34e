//! The ports of a raw client, on iceoryx2 directly rather than through the client library: for the tests
//! that break the protocol's rules on purpose. The namespace comes from `COFINET_SERVICE_PREFIX` and
//! `COFINET_IOX2_PREFIX`, as for `t-client`.

use cofinet_protocol::{Correspondence, RequestHeader, ResponseHeader, ServiceNames, iox_config};
use iceoryx2::port::client::Client;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;

/// A register client, the service's wake notifier and a reply listener. Field order is drop order.
pub struct RawPorts {
    /// The register client (requests of `[f32]` with a cofinet `RequestHeader`).
    pub client: Client<ipc::Service, [f32], RequestHeader, [Correspondence], ResponseHeader>,
    /// Wakes the service after a send.
    pub wake: Notifier<ipc::Service>,
    /// Woken when the service answers a request naming it in `reply_to`.
    pub reply: Listener<ipc::Service>,
    _node: Node<ipc::Service>,
}

impl RawPorts {
    /// Opens the ports; the client's requests start at `initial_max_slice_len` floats.
    pub fn open(initial_max_slice_len: usize) -> Result<Self, String> {
        let e = |what: &'static str| move |err: &dyn std::fmt::Debug| format!("{what}: {err:?}");
        let names = ServiceNames::resolve(std::env::var("COFINET_SERVICE_PREFIX").ok().as_deref());
        let config = iox_config(std::env::var("COFINET_IOX2_PREFIX").ok().as_deref()).map_err(|x| e("config")(&x))?;
        let node = NodeBuilder::new()
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|x| e("node")(&x))?;
        let iox = |n: &str| ServiceNames::iox(n).map_err(|x| e("name")(&x));
        let register = node
            .service_builder(&iox(&names.register)?)
            .request_response::<[f32], [Correspondence]>()
            .request_user_header::<RequestHeader>()
            .response_user_header::<ResponseHeader>()
            .open()
            .map_err(|x| e("register service")(&x))?;
        let wake = node.service_builder(&iox(&names.wake)?).event().open().map_err(|x| e("wake")(&x))?;
        let reply = node.service_builder(&iox(&names.reply)?).event().open().map_err(|x| e("reply")(&x))?;
        Ok(Self {
            client: register
                .client_builder()
                .initial_max_slice_len(initial_max_slice_len)
                .create()
                .map_err(|x| e("client")(&x))?,
            wake: wake.notifier_builder().create().map_err(|x| e("notifier")(&x))?,
            reply: reply.listener_builder().create().map_err(|x| e("listener")(&x))?,
            _node: node,
        })
    }

    /// The id to put in `reply_to`.
    pub fn reply_to(&self) -> u128 {
        self.reply.id().value()
    }

    /// A loaned request of `floats` floats, each from `coordinate`, under a cofinet header for `n_src` +
    /// `n_tgt` points (request id 1) that names this client's listener.
    pub fn request(
        &self,
        floats: usize,
        (n_src, n_tgt): (u32, u32),
        coordinate: impl FnMut(usize) -> f32,
    ) -> Result<RawRequest, String> {
        let mut request = self.client.loan_slice_uninit(floats).map_err(|x| format!("loan: {x:?}"))?;
        let mut header = RequestHeader::new(1, n_src, n_tgt);
        header.reply_to = self.reply_to();
        *request.user_header_mut() = header;
        Ok(request.write_from_fn(coordinate))
    }
}

/// A written request of a raw client, not sent yet.
pub type RawRequest =
    iceoryx2::request_mut::RequestMut<ipc::Service, [f32], RequestHeader, [Correspondence], ResponseHeader>;

/// The optional point count of a raw client's command line (its first argument), `default` without one.
pub fn points_arg(default: u32) -> Option<u32> {
    std::env::args().nth(1).map_or(Some(default), |a| a.parse().ok())
}
