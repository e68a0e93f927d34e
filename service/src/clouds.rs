//! The two point clouds of a job: owned, or a view of the shared memory the client wrote them into. The
//! server thread never reads the points; the pipeline's first stage copies them out of shared memory once
//! ([`Clouds::into_owned`], through the kernel, so that a length running past the client's memory is an
//! error and not a fault) and every check and stage reads that copy, so a client writing its request after
//! sending it cannot change what was checked.

use crate::shared_read::{Unreadable, copy_points};
use std::fmt;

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

impl Clouds {
    /// The points in memory of the service's own: shared clouds are copied (one copy per cloud), owned
    /// ones returned as they are; [`Unreadable`] when the shared range is not all readable memory.
    pub(crate) fn into_owned(self) -> Result<Self, Unreadable> {
        match self {
            Clouds::Shared(s) => {
                Ok(Clouds::Owned { src: copy_points(s.src, s.n_src)?, tgt: copy_points(s.tgt, s.n_tgt)? })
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
        let seen = std::thread::scope(|s| s.spawn(move || shared.into_owned()).join()).expect("thread");
        let copied = seen.expect("readable");
        assert_eq!((copied.src(), copied.tgt()), (owned.src(), owned.tgt()));
        assert_eq!(format!("{owned:?}"), "Clouds(owned, 4 + 6 points)");
    }
}
