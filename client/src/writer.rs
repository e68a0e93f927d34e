//! Writing points straight into a loaned request buffer, without zeroing it first.

use std::mem::MaybeUninit;

/// Appends points to a request's shared-memory buffer, source points first, then target points.
/// [`Client::register_with`](crate::Client::register_with) hands one to its `fill` closure and sends the
/// request only if exactly `n_src + n_tgt` points were written.
///
/// ```no_run
/// # let mut client = cofinet_ipc_client::Client::connect(Default::default())?;
/// # let (src, tgt) = (vec![[0.0f32; 3]; 100], vec![[1.0f32; 3]; 100]);
/// let r = client.register_with(src.len(), tgt.len(), &Default::default(), |w| {
///     w.extend_from_slice(&src);
///     for p in &tgt {
///         w.push(*p);
///     }
/// })?;
/// # Ok::<(), cofinet_ipc_client::ClientError>(())
/// ```
pub struct PointWriter<'a> {
    buf: &'a mut [MaybeUninit<f32>],
    written: usize,
}

impl<'a> PointWriter<'a> {
    pub(crate) fn new(buf: &'a mut [MaybeUninit<f32>]) -> Self {
        Self { buf, written: 0 }
    }

    /// Appends one point; false (and nothing written) when the buffer is full.
    pub fn push(&mut self, p: [f32; 3]) -> bool {
        match self.buf.get_mut(self.written..self.written + 3) {
            Some(slot) => {
                slot.write_copy_of_slice(&p);
                self.written += 3;
                true
            }
            None => false,
        }
    }

    /// Appends as many of `points` as fit (one memcpy); returns how many.
    pub fn extend_from_slice(&mut self, points: &[[f32; 3]]) -> usize {
        let n = points.len().min(self.remaining());
        let floats = &points[..n].as_flattened();
        self.buf[self.written..self.written + floats.len()].write_copy_of_slice(floats);
        self.written += floats.len();
        n
    }

    /// Points written so far.
    pub fn written(&self) -> usize {
        self.written / 3
    }

    /// Points that still fit.
    pub fn remaining(&self) -> usize {
        (self.buf.len() - self.written) / 3
    }

    /// True when every float of the buffer has been written.
    pub(crate) fn is_full(&self) -> bool {
        self.written == self.buf.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_in_order_and_stops_at_the_end() {
        let mut buf = [MaybeUninit::<f32>::uninit(); 12];
        let mut w = PointWriter::new(&mut buf);
        assert!(w.push([1.0, 2.0, 3.0]));
        assert_eq!(w.extend_from_slice(&[[4.0, 5.0, 6.0], [7.0, 8.0, 9.0], [10.0, 11.0, 12.0], [0.0; 3]]), 3);
        assert!(w.is_full() && w.remaining() == 0 && w.written() == 4);
        assert!(!w.push([0.0; 3]));
        // SAFETY: all 12 floats were written above.
        let values: Vec<f32> = buf.iter().map(|v| unsafe { v.assume_init() }).collect();
        assert_eq!(values, (1..=12).map(|i| i as f32).collect::<Vec<_>>());
    }
}
