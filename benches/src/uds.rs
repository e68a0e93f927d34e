//! The Unix-domain-socket baseline: one stream per client, each request framed as the request header
//! bytes then the `f32` payload, each answer as the response header bytes. The server (hidden `uds-echo`
//! subcommand, a child process like the iceoryx2 service) copies the floats out into point vectors, as
//! the service does (its own `check_header` and `check_cloud`, on the floats it decoded), runs the same [`EchoEngine`] and answers.

use crate::error::{BenchError, io};
use crate::wire::{
    REQUEST_BYTES, RESPONSE_BYTES, ResponseSummary, decode_request, decode_response, encode_request, encode_response,
};
use cofinet_daemon::Limits;
use cofinet_daemon::engine::{EchoEngine, Engine, RegisterInput};
use cofinet_daemon::validate::{check_cloud, check_header};
use cofinet_protocol::{FLOATS_PER_POINT, RequestHeader, ResponseHeader, StageTimings, StatusCode};
use std::io::{Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::Path;
use std::time::{Duration, Instant};

/// Most points per request the echo server accepts (the service's default limit, both clouds).
const MAX_POINTS: usize = 1_000_000;

/// Serves clients one after another until the listener fails; removes the socket file first.
pub fn serve(socket: &Path) -> Result<(), BenchError> {
    let _ = std::fs::remove_file(socket);
    let listener = UnixListener::bind(socket).map_err(io(format!("binding {}", socket.display())))?;
    for stream in listener.incoming() {
        let stream = stream.map_err(io("accepting a connection"))?;
        if let Err(e) = serve_client(stream) {
            eprintln!("uds-echo: client dropped: {e}");
        }
    }
    Ok(())
}

/// Answers one client until it hangs up.
fn serve_client(mut stream: UnixStream) -> Result<(), BenchError> {
    let mut head = [0u8; REQUEST_BYTES];
    let mut payload: Vec<f32> = Vec::new();
    let mut answer = vec![0u8; RESPONSE_BYTES];
    let mut echo = EchoEngine::new();
    let limits = Limits { max_points: MAX_POINTS as u32, ..Limits::default() };
    loop {
        match stream.read_exact(&mut head) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => return Ok(()),
            Err(e) => return Err(io("reading a request header")(e)),
        }
        let h = decode_request(&head);
        let points = h.n_src as usize + h.n_tgt as usize;
        if points > MAX_POINTS {
            return Err(BenchError::Child(format!("request of {points} points, more than {MAX_POINTS}")));
        }
        // The payload read straight into the floats' bytes (whole buffer, no per-float decoding).
        payload.resize(points * FLOATS_PER_POINT, 0.0);
        stream.read_exact(bytemuck::cast_slice_mut(&mut payload)).map_err(io("reading a request payload"))?;
        let received = Instant::now();
        let floats = &payload[..];
        let (src, tgt) = floats.split_at((h.n_src as usize * FLOATS_PER_POINT).min(floats.len()));
        let checked = check_header(&h, floats.len(), &limits)
            .and_then(|_| check_cloud("src", src))
            .and_then(|()| check_cloud("tgt", tgt));
        if let Err(r) = checked {
            return Err(BenchError::Child(format!("uds-echo rejected a request: {}", r.message)));
        }
        let (src, tgt) = (src.as_chunks::<FLOATS_PER_POINT>().0, tgt.as_chunks::<FLOATS_PER_POINT>().0);
        let input = RegisterInput {
            job_id: h.request_id,
            request_id: h.request_id,
            src,
            tgt,
            options: Default::default(),
            prepared: None,
        };
        let mut r = match echo.register(&input).map(|o| o.output) {
            Ok(out) => {
                let mut r = ResponseHeader { request_id: h.request_id, ..out.header };
                // As the service's stages: the checks and the engine (its copy of the points was the read).
                r.timings_us = StageTimings { total: micros(received.elapsed()), ..out.timings }.as_array();
                r
            }
            Err(e) => ResponseHeader::failure(h.request_id, StatusCode::Internal, &e.to_string()),
        };
        r.service_us = micros(received.elapsed());
        encode_response(&r, &mut answer);
        stream.write_all(&answer).map_err(io("writing a response"))?;
    }
}

fn micros(d: Duration) -> u64 {
    u64::try_from(d.as_micros()).unwrap_or(u64::MAX)
}

/// A client of the echo server.
pub struct UdsClient {
    stream: UnixStream,
    buf: Vec<u8>,
    next_id: u64,
}

impl UdsClient {
    /// Connects, retrying for up to `within` while the server starts.
    pub fn connect(socket: &Path, within: Duration) -> Result<Self, BenchError> {
        let start = Instant::now();
        loop {
            match UnixStream::connect(socket) {
                Ok(stream) => return Ok(Self { stream, buf: Vec::new(), next_id: 1 }),
                Err(e) if start.elapsed() >= within => {
                    return Err(io(format!("connecting to {}", socket.display()))(e));
                }
                Err(_) => std::thread::sleep(Duration::from_millis(20)),
            }
        }
    }

    /// One round trip: serialises header and points into the socket, reads the answer.
    pub fn register(&mut self, src: &[[f32; 3]], tgt: &[[f32; 3]]) -> Result<ResponseSummary, BenchError> {
        let count =
            |n: usize| u32::try_from(n).map_err(|_| BenchError::Data(format!("{n} points do not fit the header")));
        let h = RequestHeader::new(self.next_id, count(src.len())?, count(tgt.len())?);
        self.next_id += 1;
        // Header, then both clouds as whole byte buffers (one memcpy each; floats in native byte order, as the
        // server reads them).
        self.buf.resize(REQUEST_BYTES, 0);
        encode_request(&h, &mut self.buf);
        self.buf.extend_from_slice(bytemuck::cast_slice(src.as_flattened()));
        self.buf.extend_from_slice(bytemuck::cast_slice(tgt.as_flattened()));
        self.stream.write_all(&self.buf).map_err(io("writing a request"))?;
        let mut answer = [0u8; RESPONSE_BYTES];
        self.stream.read_exact(&mut answer).map_err(io("reading a response"))?;
        let s = decode_response(&answer);
        if s.request_id != h.request_id || s.status != StatusCode::Ok as u32 {
            return Err(BenchError::Child(format!(
                "uds-echo answered request {} with status {} (sent {})",
                s.request_id, s.status, h.request_id
            )));
        }
        Ok(s)
    }
}
