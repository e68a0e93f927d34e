//! Wire types shared by the cofinet service and its clients.
//!
//! One registration is one iceoryx2 request-response round trip on the service
//! [`ServiceNames::register`] (`cofinet/register/v5` by default):
//!
//! * request: a [`RequestHeader`] user header and an `[f32]` payload holding the `n_src` source points
//!   followed by the `n_tgt` target points, `x y z` each (metres);
//! * response: a [`ResponseHeader`] user header and a `[Correspondence]` payload (empty unless asked for).
//!
//! Request-response has no wake-up of its own, so two event services go with it: clients notify
//! [`ServiceNames::wake`] after sending, the service notifies exactly the listener whose id the client put
//! in [`RequestHeader::reply_to`] on [`ServiceNames::reply`]. Status queries use [`StatusRequest`] /
//! [`StatusReport`] on [`ServiceNames::status`] with the same two event services.
//!
//! Transforms are 4x4 row-major and map source into target: `tgt = T * src`.

mod correspondence;
mod fixed_text;
mod iox;
mod ipc_error;
mod names;
mod options;
mod request;
mod response;
mod status_code;
mod status_report;

/// The choices and timings a registration names, carried here as they are (the choices as their `u32` codes).
pub use cofinet_vocab::{Estimator, MatchSource, PoseSource, Preset, STAGE_NAMES, StageTimings, UnknownName};
pub use correspondence::Correspondence;
pub use fixed_text::FixedText;
pub use iox::{IOX2_PREFIX_ENV, iox_config};
pub use ipc_error::IpcError;
pub use names::{NameError, SERVICE_PREFIX_ENV, ServiceNames};
pub use options::{MAX_SAMPLES, RegisterOptions, check_rigid};
pub use request::{RequestFlags, RequestHeader};
pub use response::{IDENTITY, ResponseFlags, ResponseHeader};
pub use status_code::StatusCode;
pub use status_report::{StageStats, StatusReport, StatusRequest};

/// Version of this wire format. A request with another version is answered with
/// [`StatusCode::VersionMismatch`]. Bump it with any change of a `#[repr(C)]` type below, which also renames
/// the services (`/v{PROTOCOL_VERSION}`).
pub const PROTOCOL_VERSION: u32 = 5;

/// Floats per point in the request payload.
pub const FLOATS_PER_POINT: usize = 3;

/// The wire layout, pinned: the Python client (python/cofinet_client/_wire.py) mirrors these types with
/// ctypes and its tests pin the same offsets, so a change here that is not made there fails a test.
#[cfg(test)]
mod layout {
    use super::*;
    use std::mem::{align_of, offset_of, size_of};

    #[test]
    fn wire_types_have_the_layout_the_python_client_mirrors() {
        assert_eq!((size_of::<RequestHeader>(), align_of::<RequestHeader>()), (192, 16));
        let r = [
            offset_of!(RequestHeader, request_id),
            offset_of!(RequestHeader, reply_to),
            offset_of!(RequestHeader, n_src),
            offset_of!(RequestHeader, preset),
            offset_of!(RequestHeader, deadline_ms),
            offset_of!(RequestHeader, matches),
            offset_of!(RequestHeader, estimator),
            offset_of!(RequestHeader, guess),
        ];
        assert_eq!(r, [8, 16, 32, 40, 52, 56, 60, 64]);
        assert_eq!((size_of::<ResponseHeader>(), align_of::<ResponseHeader>()), (768, 8));
        let r = [
            offset_of!(ResponseHeader, transform),
            offset_of!(ResponseHeader, inliers),
            offset_of!(ResponseHeader, flags),
            offset_of!(ResponseHeader, timings_us),
            offset_of!(ResponseHeader, queue_us),
            offset_of!(ResponseHeader, message),
            offset_of!(ResponseHeader, information),
            offset_of!(ResponseHeader, dropped),
            offset_of!(ResponseHeader, pose_source),
            offset_of!(ResponseHeader, clique),
        ];
        assert_eq!(r, [16, 144, 164, 168, 256, 272, 464, 752, 760, 764]);
        assert_eq!((size_of::<Correspondence>(), align_of::<Correspondence>()), (12, 4));
        assert_eq!((size_of::<StatusRequest>(), align_of::<StatusRequest>()), (32, 16));
        assert_eq!(offset_of!(StatusRequest, reply_to), 16);
        assert_eq!((size_of::<StatusReport>(), align_of::<StatusReport>()), (616, 8));
        let r = [
            offset_of!(StatusReport, uptime_s),
            offset_of!(StatusReport, engine),
            offset_of!(StatusReport, device),
            offset_of!(StatusReport, weights),
            offset_of!(StatusReport, stages),
            offset_of!(StatusReport, queue),
            offset_of!(StatusReport, service),
        ];
        assert_eq!(r, [24, 56, 88, 152, 408, 584, 600]);
        assert_eq!(size_of::<StageTimings>(), 8 * STAGE_NAMES.len());
    }
}
