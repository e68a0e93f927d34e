//! The service's request/response headers as bytes, for the Unix-socket baseline: the same header sizes
//! as iceoryx2 carries (`size_of::<RequestHeader>()`, `size_of::<ResponseHeader>()`), fields written in
//! order, little endian, the rest zero. No `unsafe` casts: every field is encoded explicitly.

use cofinet_protocol::{RequestHeader, ResponseHeader};

/// Bytes of a request header on the socket.
pub const REQUEST_BYTES: usize = size_of::<RequestHeader>();
/// Bytes of a response header on the socket.
pub const RESPONSE_BYTES: usize = size_of::<ResponseHeader>();

/// Writes sequential little-endian fields into a zeroed buffer.
struct Writer<'a> {
    buf: &'a mut [u8],
    at: usize,
}

impl Writer<'_> {
    fn put(&mut self, bytes: &[u8]) {
        self.buf[self.at..self.at + bytes.len()].copy_from_slice(bytes);
        self.at += bytes.len();
    }
}

/// Reads sequential little-endian fields.
struct Reader<'a> {
    buf: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take<const N: usize>(&mut self) -> [u8; N] {
        let mut out = [0u8; N];
        out.copy_from_slice(&self.buf[self.at..self.at + N]);
        self.at += N;
        out
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
    fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take())
    }
}

/// Encodes `h` into `out[..REQUEST_BYTES]`.
pub fn encode_request(h: &RequestHeader, out: &mut [u8]) {
    out[..REQUEST_BYTES].fill(0);
    let mut w = Writer { buf: &mut out[..REQUEST_BYTES], at: 0 };
    w.put(&h.version.to_le_bytes());
    w.put(&h.flags.to_le_bytes());
    w.put(&h.request_id.to_le_bytes());
    w.put(&h.reply_to.to_le_bytes());
    for v in [h.n_src, h.n_tgt, h.preset, h.voxel_size.to_bits(), h.samples, h.deadline_ms] {
        w.put(&v.to_le_bytes());
    }
}

/// Decodes what [`encode_request`] wrote.
pub fn decode_request(b: &[u8; REQUEST_BYTES]) -> RequestHeader {
    let mut r = Reader { buf: b, at: 0 };
    let mut h = RequestHeader::new(0, 0, 0);
    h.version = r.u32();
    h.flags = r.u32();
    h.request_id = r.u64();
    h.reply_to = u128::from_le_bytes(r.take());
    h.n_src = r.u32();
    h.n_tgt = r.u32();
    h.preset = r.u32();
    h.voxel_size = f32::from_bits(r.u32());
    h.samples = r.u32();
    h.deadline_ms = r.u32();
    h
}

/// Encodes the fields a client reads (status, id, transform, scores, timings, service time) into
/// `out[..RESPONSE_BYTES]`.
pub fn encode_response(h: &ResponseHeader, out: &mut [u8]) {
    out[..RESPONSE_BYTES].fill(0);
    let mut w = Writer { buf: &mut out[..RESPONSE_BYTES], at: 0 };
    w.put(&h.version.to_le_bytes());
    w.put(&h.status.to_le_bytes());
    w.put(&h.request_id.to_le_bytes());
    for t in h.transform {
        w.put(&t.to_le_bytes());
    }
    for v in
        [h.inliers, h.n_correspondences, h.overlap.to_bits(), h.inlier_rmse.to_bits(), h.confidence.to_bits(), h.flags]
    {
        w.put(&v.to_le_bytes());
    }
    for v in h.timings_us {
        w.put(&v.to_le_bytes());
    }
    w.put(&h.queue_us.to_le_bytes());
    w.put(&h.service_us.to_le_bytes());
}

/// The part of a response the benchmark checks.
#[derive(Debug, Clone, Copy)]
pub struct ResponseSummary {
    /// Status code.
    pub status: u32,
    /// Request id echoed.
    pub request_id: u64,
    /// Translation column of the transform.
    pub translation: [f64; 3],
    /// The engine's total (echo: the centroid computation), microseconds.
    pub total_us: u64,
    /// Receipt to response in the server, microseconds.
    pub service_us: u64,
}

/// Decodes what [`encode_response`] wrote.
pub fn decode_response(b: &[u8; RESPONSE_BYTES]) -> ResponseSummary {
    let mut r = Reader { buf: b, at: 0 };
    let _version = r.u32();
    let status = r.u32();
    let request_id = r.u64();
    let t: [f64; 16] = std::array::from_fn(|_| f64::from_le_bytes(r.take()));
    for _ in 0..6 {
        r.u32();
    }
    let timings: [u64; 11] = std::array::from_fn(|_| r.u64());
    let _queue = r.u64();
    let service_us = r.u64();
    ResponseSummary { status, request_id, translation: [t[3], t[7], t[11]], total_us: timings[10], service_us }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn headers_round_trip() {
        let mut h = RequestHeader::new(77, 5, 9);
        h.deadline_ms = 3;
        let mut b = [0u8; REQUEST_BYTES];
        encode_request(&h, &mut b);
        assert_eq!(decode_request(&b), h);
        let mut r = ResponseHeader { request_id: 9, service_us: 12, ..ResponseHeader::default() };
        r.transform[3] = 1.5;
        r.timings_us[10] = 4;
        let mut rb = [0u8; RESPONSE_BYTES];
        encode_response(&r, &mut rb);
        let s = decode_response(&rb);
        assert_eq!((s.request_id, s.service_us, s.total_us, s.translation[0]), (9, 12, 4, 1.5));
    }
}
