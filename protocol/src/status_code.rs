//! Status codes of a response.

/// Outcome of a request. Every failure comes with [`ResponseHeader::message`](crate::ResponseHeader)
/// saying what exactly went wrong.
///
/// ```
/// use cofinet_protocol::StatusCode;
/// assert_eq!(StatusCode::from_wire(4), Some(StatusCode::DeadlineExceeded));
/// assert!(StatusCode::Busy.is_retryable());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u32)]
pub enum StatusCode {
    /// Registered; the transform is in the header.
    Ok = 0,
    /// The request failed a check (the message names it): counts vs payload, too few points,
    /// non-finite coordinates, all points identical, unknown preset or option.
    InvalidInput = 1,
    /// More points than the service's limit.
    TooLarge = 2,
    /// The queue is full; retry later.
    Busy = 3,
    /// The request's deadline passed before it was processed.
    DeadlineExceeded = 4,
    /// The request's protocol version differs from the service's.
    VersionMismatch = 5,
    /// The engine failed (the message has its error).
    Internal = 6,
}

impl StatusCode {
    /// Every code, in wire order.
    pub const ALL: [Self; 7] = [
        Self::Ok,
        Self::InvalidInput,
        Self::TooLarge,
        Self::Busy,
        Self::DeadlineExceeded,
        Self::VersionMismatch,
        Self::Internal,
    ];

    /// Decodes the header field.
    pub fn from_wire(value: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|c| *c as u32 == value)
    }

    /// A generic explanation of the code.
    pub fn message(self) -> &'static str {
        match self {
            Self::Ok => "ok",
            Self::InvalidInput => "the request failed validation",
            Self::TooLarge => "the clouds have more points than the service accepts",
            Self::Busy => "the service's queue is full, retry later",
            Self::DeadlineExceeded => "the request's deadline passed before it could be processed",
            Self::VersionMismatch => "client and service speak different protocol versions",
            Self::Internal => "the registration engine failed",
        }
    }

    /// A short, stable name (`ok`, `invalid_input`, ...), for JSON and logs.
    pub fn name(self) -> &'static str {
        match self {
            Self::Ok => "ok",
            Self::InvalidInput => "invalid_input",
            Self::TooLarge => "too_large",
            Self::Busy => "busy",
            Self::DeadlineExceeded => "deadline_exceeded",
            Self::VersionMismatch => "version_mismatch",
            Self::Internal => "internal",
        }
    }

    /// Whether the same request may succeed later.
    pub fn is_retryable(self) -> bool {
        matches!(self, Self::Busy | Self::DeadlineExceeded)
    }
}

impl std::fmt::Display for StatusCode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} ({})", self.name(), self.message())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wire_values_round_trip() {
        for code in StatusCode::ALL {
            assert_eq!(StatusCode::from_wire(code as u32), Some(code));
        }
        assert_eq!(StatusCode::from_wire(99), None);
    }
}
