//! The reference's own training and benchmark data: a pair list (`train_info.pkl`, `3DMatch.pkl`, ...; see
//! `cofinet_io::read_pair_list`) over a data root of fragments (`.pth` NumPy arrays, or any cloud format
//! `cofinet_io::read_points` reads). Pairs are loaded one at a time, so the 20,642 training pairs of
//! 3DMatch need no more memory than one pair.

use super::folder::read_cloud;
use super::{PairSource, TrainPair};
use crate::error::DataError;
use cofinet_io::{ListedPair, read_pair_list};
use std::path::{Path, PathBuf};

/// A pair list over a data root.
#[derive(Debug, Clone)]
pub struct ListSource {
    root: PathBuf,
    list: PathBuf,
    pairs: Vec<ListedPair>,
    voxel: f32,
}

impl ListSource {
    /// Reads the list (not the fragments). Pairs below `min_overlap` are left out (the reference trains on
    /// pairs above 0.3 overlap; its lists hold only such pairs); pairs whose first fragment is missing make it
    /// an error here, naming the path, rather than at some later training step.
    pub fn open(root: &Path, list: &Path, voxel: f32, min_overlap: f64) -> Result<Self, DataError> {
        let pairs: Vec<ListedPair> = read_pair_list(list)
            .map_err(|e| DataError::File { path: list.to_path_buf(), message: e.to_string() })?
            .into_iter()
            .filter(|p| p.overlap.is_none_or(|o| o >= min_overlap))
            .collect();
        let Some(first) = pairs.first() else {
            return Err(DataError::Empty(format!("{}: no pair with overlap >= {min_overlap}", list.display())));
        };
        let probe = root.join(&first.src);
        if !probe.is_file() {
            return Err(DataError::File {
                path: probe,
                message: format!("the first fragment of {} is not under --data {}", list.display(), root.display()),
            });
        }
        Ok(Self { root: root.to_path_buf(), list: list.to_path_buf(), pairs, voxel })
    }

    /// The listed pairs.
    pub fn listed(&self) -> &[ListedPair] {
        &self.pairs
    }
}

impl PairSource for ListSource {
    fn len(&self) -> Option<usize> {
        Some(self.pairs.len())
    }

    fn pair(&self, index: u64) -> Result<TrainPair, DataError> {
        let p = &self.pairs[(index % self.pairs.len() as u64) as usize];
        let stem = |s: &str| Path::new(s).file_stem().map(|f| f.to_string_lossy().into_owned()).unwrap_or_default();
        let scene = Path::new(&p.src)
            .parent()
            .and_then(|d| d.file_name())
            .map(|d| d.to_string_lossy().into_owned())
            .unwrap_or_default();
        Ok(TrainPair {
            name: format!("{scene}_{}_to_{}", stem(&p.src), stem(&p.tgt)),
            src: read_cloud(&self.root.join(&p.src), self.voxel)?,
            tgt: read_cloud(&self.root.join(&p.tgt), self.voxel)?,
            gt: cofinet_geometry::cloud::se3::from_matrix(&p.transform),
        })
    }

    fn describe(&self) -> String {
        format!("{} pairs of {} over {}", self.pairs.len(), self.list.display(), self.root.display())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The fixture list of the cofinet crate over a root holding copies of its
    /// `torch.save` fragment.
    #[test]
    fn loads_listed_pairs_from_the_root() {
        let list = Path::new(env!("CARGO_MANIFEST_DIR")).join("../io/testdata/pickle/info_p4.pkl");
        let root = std::env::temp_dir().join(format!("cofinet-list-{}", std::process::id()));
        let scene = root.join("train/scene-a");
        std::fs::create_dir_all(&scene).expect("dir");
        // The list names .pth fragments; the fixture's own .pth is a real torch.save NumPy file.
        let pth = Path::new(env!("CARGO_MANIFEST_DIR")).join("../io/testdata/pickle/cloud_bin_0.pth");
        for k in 0..3 {
            std::fs::copy(&pth, scene.join(format!("cloud_bin_{k}.pth"))).expect("copy");
        }
        let s = ListSource::open(&root, &list, 0.0, 0.3).expect("opens");
        assert_eq!(s.len(), Some(2));
        let p = s.pair(1).expect("pair");
        assert_eq!(p.name, "scene-a_cloud_bin_2_to_cloud_bin_0");
        assert_eq!(p.src.len(), 4);
        assert_eq!(p.gt, cofinet_geometry::cloud::se3::from_matrix(&s.listed()[1].transform));
        // Overlap filter: only the 0.75 pair is above 0.5.
        assert_eq!(ListSource::open(&root, &list, 0.0, 0.5).expect("opens").len(), Some(1));
        // A root without the fragments is refused up front.
        let e = ListSource::open(&root.join("nowhere"), &list, 0.0, 0.0).expect_err("missing");
        assert!(e.to_string().contains("is not under --data"), "{e}");
        let _ = std::fs::remove_dir_all(&root);
    }
}
