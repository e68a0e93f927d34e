"""The service's wire types as ctypes structures, field for field the `#[repr(C)]` types of the Rust crate
`cofinet-protocol` (protocol/src/*.rs). iceoryx2 refuses to connect when a type's name, size or alignment
differs from the service's, and the tests pin the field offsets (every one here, the landmarks on the Rust
side), so a drift shows at once."""

import ctypes as C

#: Version of the wire format; the services are named `<prefix>/<what>/v<PROTOCOL_VERSION>`.
PROTOCOL_VERSION = 5

# Request flags (protocol/src/request.rs).
FLAG_ICP = 1
FLAG_CORRESPONDENCES = 1 << 1
FLAG_NO_ICP = 1 << 2
FLAG_KEEP_INVALID = 1 << 3
FLAG_GUESS = 1 << 4

# Response flags (protocol/src/response.rs).
FLAG_CONFIDENT = 1
FLAG_LATE = 1 << 1
FLAG_GEOMETRIC_AGREES = 1 << 2

PRESETS = {"default": 0, "indoor_3dmatch": 1, "outdoor_kitti": 2, "indoor_light": 3}
# protocol/src/match_source.rs, estimator.rs and pose_source.rs.
MATCH_SOURCES = {"default": 0, "learned": 1, "geometric": 2, "both": 3}
ESTIMATORS = {"default": 0, "ransac": 1, "clique": 2}
POSE_SOURCES = {0: "learned", 1: "geometric", 2: "both", 3: "guess"}

# Status codes: (name, what it means when the service sent no message), protocol/src/status_code.rs.
STATUS = {
    0: ("ok", "ok"),
    1: ("invalid_input", "the request failed validation"),
    2: ("too_large", "the clouds have more points than the service accepts"),
    3: ("busy", "the service's queue is full, retry later"),
    4: ("deadline_exceeded", "the request's deadline passed before it could be processed"),
    5: ("version_mismatch", "client and service speak different protocol versions"),
    6: ("internal", "the registration engine failed"),
}

STAGE_NAMES = (
    "pyramid",
    "upload",
    "encoder",
    "coarse",
    "selection",
    "decoder",
    "patches",
    "fine",
    "extraction",
    "ransac",
    "total",
)

# Rust's u128 is 16-byte aligned on x86_64 and aarch64; ctypes has no 128-bit integer, so a u128 is two
# u64 halves (little-endian) and a zero-length array of long double (16-byte aligned there) gives the
# structure its alignment.
_ALIGN16 = C.c_longdouble * 0
if C.alignment(_ALIGN16) != 16:
    raise ImportError(
        "cofinet_client needs a platform where ctypes' long double is 16-byte aligned (x86_64 or aarch64 "
        f"Linux) to lay out the u128 fields of the wire types; here it is {C.alignment(_ALIGN16)}"
    )


def _text(raw: bytes) -> str:
    """A NUL-padded UTF-8 `FixedText` as a str (empty when not UTF-8, as the Rust side reads it)."""
    try:
        return bytes(raw).split(b"\0", 1)[0].decode("utf-8")
    except UnicodeDecodeError:
        return ""


class RequestHeader(C.Structure):
    """`cofinet_protocol::RequestHeader`: the user header of a registration request."""

    _fields_ = [
        ("_align", _ALIGN16),
        ("version", C.c_uint32),
        ("flags", C.c_uint32),
        ("request_id", C.c_uint64),
        ("reply_to_lo", C.c_uint64),
        ("reply_to_hi", C.c_uint64),
        ("n_src", C.c_uint32),
        ("n_tgt", C.c_uint32),
        ("preset", C.c_uint32),
        ("voxel_size", C.c_float),
        ("samples", C.c_uint32),
        ("deadline_ms", C.c_uint32),
        ("matches", C.c_uint32),
        ("estimator", C.c_uint32),
        ("guess", C.c_double * 16),
    ]

    @staticmethod
    def type_name() -> str:
        return "cofinet::RequestHeader"


class StageTimings(C.Structure):
    """`cofinet_protocol::StageTimings`: microseconds per engine stage."""

    _fields_ = [(name, C.c_uint64) for name in STAGE_NAMES]


class ResponseHeader(C.Structure):
    """`cofinet_protocol::ResponseHeader`: the user header of a registration response."""

    _fields_ = [
        ("version", C.c_uint32),
        ("status", C.c_uint32),
        ("request_id", C.c_uint64),
        ("transform", C.c_double * 16),
        ("inliers", C.c_uint32),
        ("n_correspondences", C.c_uint32),
        ("overlap", C.c_float),
        ("inlier_rmse", C.c_float),
        ("confidence", C.c_float),
        ("flags", C.c_uint32),
        ("timings", StageTimings),
        ("queue_us", C.c_uint64),
        ("service_us", C.c_uint64),
        ("message", C.c_uint8 * 192),
        ("information", C.c_double * 36),
        ("dropped", C.c_uint32 * 2),
        ("pose_source", C.c_uint32),
        ("clique", C.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "cofinet::ResponseHeader"


class Correspondence(C.Structure):
    """`cofinet_protocol::Correspondence`: one element of the response payload."""

    _fields_ = [("src", C.c_uint32), ("tgt", C.c_uint32), ("confidence", C.c_float)]

    @staticmethod
    def type_name() -> str:
        return "cofinet::Correspondence"


class StatusRequest(C.Structure):
    """`cofinet_protocol::StatusRequest`."""

    _fields_ = [
        ("_align", _ALIGN16),
        ("version", C.c_uint32),
        ("reserved", C.c_uint32),
        ("_pad", C.c_uint64),
        ("reply_to_lo", C.c_uint64),
        ("reply_to_hi", C.c_uint64),
    ]

    @staticmethod
    def type_name() -> str:
        return "cofinet::StatusRequest"


class StageStats(C.Structure):
    """`cofinet_protocol::StageStats`."""

    _fields_ = [("p50_us", C.c_uint64), ("p99_us", C.c_uint64)]


class StatusReport(C.Structure):
    """`cofinet_protocol::StatusReport`."""

    _fields_ = [
        ("version", C.c_uint32),
        ("ready", C.c_uint32),
        ("pid", C.c_uint32),
        ("queue_depth", C.c_uint32),
        ("queue_capacity", C.c_uint32),
        ("max_points", C.c_uint32),
        ("uptime_s", C.c_double),
        ("requests_ok", C.c_uint64),
        ("requests_failed", C.c_uint64),
        ("requests_busy", C.c_uint64),
        ("engine", C.c_uint8 * 32),
        ("device", C.c_uint8 * 64),
        ("weights", C.c_uint8 * 256),
        ("stages", StageStats * 11),
        ("queue", StageStats),
        ("service", StageStats),
    ]

    @staticmethod
    def type_name() -> str:
        return "cofinet::StatusReport"


def split_u128(value: int) -> tuple:
    """(low, high) u64 halves of a u128."""
    return value & 0xFFFF_FFFF_FFFF_FFFF, value >> 64
