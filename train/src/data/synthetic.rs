//! Endless synthetic indoor pairs from `cofinet_geometry::synth` (pair i = `make_pair(seed + i)`).

use super::{PairSource, TrainPair};
use crate::error::DataError;
use cofinet_geometry::synth::{PairSettings, make_pair};

/// Synthetic pairs, deterministic by index.
#[derive(Debug, Clone)]
pub struct SyntheticSource {
    /// Generator settings.
    pub settings: PairSettings,
    /// Seed of index 0.
    pub seed: u64,
}

impl SyntheticSource {
    /// The default generator (about 25k points per fragment, 0.5 s per pair).
    pub fn new(seed: u64) -> Self {
        Self { settings: PairSettings::default(), seed }
    }
}

impl PairSource for SyntheticSource {
    fn len(&self) -> Option<usize> {
        None
    }

    fn pair(&self, index: u64) -> Result<TrainPair, DataError> {
        let seed = self.seed.wrapping_add(index);
        let p = make_pair(seed, &self.settings).map_err(|e| DataError::Synthetic { index, message: e.to_string() })?;
        Ok(TrainPair { name: format!("synth-{seed}"), src: p.src, tgt: p.tgt, gt: p.gt })
    }

    fn describe(&self) -> String {
        format!(
            "synthetic rooms (endless, seed {}, overlap {}-{})",
            self.seed, self.settings.overlap_range.0, self.settings.overlap_range.1
        )
    }
}
