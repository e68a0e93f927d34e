//! Wire types shared by the cofinet service and its clients.
//!
//! One registration is one iceoryx2 request-response round trip on the service
//! [`ServiceNames::register`] (`cofinet/register/v3` by default):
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
mod names;
mod options;
mod preset;
mod request;
mod response;
mod status_code;
mod status_report;
mod timings;

pub use correspondence::Correspondence;
pub use fixed_text::FixedText;
pub use iox::{IOX2_PREFIX_ENV, iox_config};
pub use names::{NameError, SERVICE_PREFIX_ENV, ServiceNames};
pub use options::{RegisterOptions, check_rigid};
pub use preset::Preset;
pub use request::{RequestFlags, RequestHeader};
pub use response::{IDENTITY, ResponseFlags, ResponseHeader};
pub use status_code::StatusCode;
pub use status_report::{StageStats, StatusReport, StatusRequest};
pub use timings::{STAGE_NAMES, StageTimings};

/// Version of this wire format. A request with another version is answered with
/// [`StatusCode::VersionMismatch`]. Bump it with any change of a `#[repr(C)]` type below, which also renames
/// the services (`/v{PROTOCOL_VERSION}`).
pub const PROTOCOL_VERSION: u32 = 3;

/// Floats per point in the request payload.
pub const FLOATS_PER_POINT: usize = 3;
