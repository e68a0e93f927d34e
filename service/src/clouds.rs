//! The two point clouds of a job: owned, or a view of the shared memory the client wrote them into. The
//! server thread never reads the points; the pipeline's first stage copies them out of shared memory once
//! ([`Clouds::into_owned`], checked against the client's mapping and with its faults caught, so that a
//! length running past the client's memory is an error and not a crash) and every check and stage reads that copy, so a client writing its request after
//! sending it cannot change what was checked. The copies go into buffers of finished jobs ([`Spare`]).

use crate::shared_read::{Unreadable, copy_clouds};
use std::fmt;
use std::sync::Mutex;

/// A job's source and target points.
pub enum Clouds {
    /// Points the job owns (tests, tools, any caller without shared memory).
    Owned {
        /// Source points.
        src: Vec<[f32; 3]>,
        /// Target points.
        tgt: Vec<[f32; 3]>,
    },
    /// Points in a request's shared-memory payload, not copied.
    Shared(SharedClouds),
}

impl Default for Clouds {
    /// No points.
    fn default() -> Self {
        Clouds::Owned { src: Vec::new(), tgt: Vec::new() }
    }
}

impl Clouds {
    /// The points in memory of the service's own: shared clouds are copied (one copy per cloud, into
    /// buffers taken from `spare`), owned ones returned as they are; [`Unreadable`] when the shared range
    /// is not all readable memory.
    pub(crate) fn into_owned(self, spare: &Spare) -> Result<Self, Unreadable> {
        match self {
            Clouds::Shared(s) => {
                let (mut src, mut tgt) = (spare.take(), spare.take());
                let copied = copy_clouds([(s.src, s.n_src, &mut src), (s.tgt, s.n_tgt, &mut tgt)]);
                match copied {
                    Ok(()) => Ok(Clouds::Owned { src, tgt }),
                    Err(e) => {
                        spare.give(Clouds::Owned { src, tgt });
                        Err(e)
                    }
                }
            }
            owned => Ok(owned),
        }
    }

    /// The number of source and target points (shared ones not read).
    pub fn counts(&self) -> (usize, usize) {
        match self {
            Clouds::Owned { src, tgt } => (src.len(), tgt.len()),
            Clouds::Shared(s) => (s.n_src, s.n_tgt),
        }
    }

    /// Source points.
    pub fn src(&self) -> &[[f32; 3]] {
        match self {
            Clouds::Owned { src, .. } => src,
            Clouds::Shared(s) => s.src(),
        }
    }

    /// Target points.
    pub fn tgt(&self) -> &[[f32; 3]] {
        match self {
            Clouds::Owned { tgt, .. } => tgt,
            Clouds::Shared(s) => s.tgt(),
        }
    }
}

impl fmt::Debug for Clouds {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let kind = if matches!(self, Clouds::Owned { .. }) { "owned" } else { "shared" };
        let (n_src, n_tgt) = self.counts();
        write!(f, "Clouds({kind}, {n_src} + {n_tgt} points)")
    }
}

/// Point buffers of finished jobs, kept for the next copies: a copy into a fresh allocation of a large
/// cloud takes a page fault on every page it writes, into a kept buffer none. At most [`Spare::KEEP`]
/// buffers are kept, each as large as the largest cloud it held.
#[derive(Debug, Default)]
pub(crate) struct Spare(Mutex<Vec<Vec<[f32; 3]>>>);

impl Spare {
    /// Buffers kept (two jobs' source and target).
    pub(crate) const KEEP: usize = 4;

    /// No buffer yet.
    pub(crate) fn new() -> Self {
        Self::default()
    }

    /// A kept buffer (empty), or a new one.
    pub(crate) fn take(&self) -> Vec<[f32; 3]> {
        self.0.lock().map(|mut v| v.pop()).ok().flatten().unwrap_or_default()
    }

    /// Keeps the buffers of `clouds` (owned ones) while fewer than [`Spare::KEEP`] are kept.
    pub(crate) fn give(&self, clouds: Clouds) {
        let Clouds::Owned { src, tgt } = clouds else { return };
        if let Ok(mut kept) = self.0.lock() {
            for mut v in [src, tgt] {
                if kept.len() < Self::KEEP && v.capacity() > 0 {
                    v.clear();
                    kept.push(v);
                }
            }
        }
    }
}

/// Two point slices borrowed from memory that outlives this value by a promise of its creator, not by the
/// borrow checker: the iceoryx2 `ActiveRequest` that owns the payload stays with the server thread (its
/// ports are not `Send`), while the pipeline threads read the points.
pub struct SharedClouds {
    src: *const [f32; 3],
    n_src: usize,
    tgt: *const [f32; 3],
    n_tgt: usize,
}

// SAFETY: the value only reads `f32`s (which are `Sync`) through `&self`; `SharedClouds::new`'s caller
// guarantees the memory stays valid and unchanged while any thread holds the value.
unsafe impl Send for SharedClouds {}
// SAFETY: as for `Send`: shared access is read-only.
unsafe impl Sync for SharedClouds {}

impl SharedClouds {
    /// Borrows `src` and `tgt` beyond their lifetime.
    ///
    /// # Safety
    /// The memory behind both slices must stay valid and must not be written until this value and every
    /// value moved out of it are dropped. The server keeps the request's `ActiveRequest` alive until the
    /// pipeline has handed the job back (or its threads have stopped), which is what makes this hold.
    pub unsafe fn new(src: &[[f32; 3]], tgt: &[[f32; 3]]) -> Self {
        Self { src: src.as_ptr(), n_src: src.len(), tgt: tgt.as_ptr(), n_tgt: tgt.len() }
    }

    fn src(&self) -> &[[f32; 3]] {
        // SAFETY: pointer and length come from a valid slice that `new`'s contract keeps alive.
        unsafe { std::slice::from_raw_parts(self.src, self.n_src) }
    }

    fn tgt(&self) -> &[[f32; 3]] {
        // SAFETY: as in `src`.
        unsafe { std::slice::from_raw_parts(self.tgt, self.n_tgt) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shared_reads_the_same_points_as_owned_across_threads() {
        let payload: Vec<[f32; 3]> = (0..10).map(|i| [i as f32, 1.0, 2.0]).collect();
        let (a, b) = payload.split_at(4);
        // SAFETY: `payload` outlives the thread, which is joined before it is dropped.
        let shared = Clouds::Shared(unsafe { SharedClouds::new(a, b) });
        let owned = Clouds::Owned { src: a.to_vec(), tgt: b.to_vec() };
        let spare = Spare::new();
        let seen = std::thread::scope(|s| s.spawn(|| shared.into_owned(&spare)).join()).expect("thread");
        let copied = seen.expect("readable");
        assert_eq!((copied.src(), copied.tgt()), (owned.src(), owned.tgt()));
        assert_eq!(format!("{owned:?}"), "Clouds(owned, 4 + 6 points)");
    }

    #[test]
    fn spare_buffers_are_reused_and_bounded() {
        let spare = Spare::new();
        let big = Vec::with_capacity(1000);
        let addr = big.as_ptr();
        spare.give(Clouds::Owned { src: big, tgt: Vec::new() });
        let again = spare.take();
        assert_eq!((again.as_ptr(), again.len(), again.capacity()), (addr, 0, 1000), "the buffer comes back empty");
        for _ in 0..5 {
            spare.give(Clouds::Owned { src: vec![[1.0; 3]; 8], tgt: vec![[2.0; 3]; 8] });
        }
        assert_eq!(spare.0.lock().map(|v| v.len()).ok(), Some(Spare::KEEP));
        assert!(spare.take().is_empty());
    }
}
