//! `cofinet-client batch`: registers every pair of a pair set through the service, several in flight, and
//! writes the 3DMatch `est.log` the benchmark tools read, plus one JSON line per pair.
//!
//! Pair sets: a folder with `pairs.json` (entries `name`, `src`, `tgt`, optional `T_src_to_tgt`; the layout
//! of the project's example data), a 3DMatch scene folder with `gt.log` (fragments `cloud_bin_<i>.ply`), or a
//! text file with `SRC TGT` a line.

use crate::pool::Job;
use cofinet_geometry::cloud::se3;
use nalgebra::{Isometry3, Matrix4};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One pair of the set, with its fragment ids for `est.log` and the ground truth when the set has it.
#[derive(Debug, Clone)]
pub struct BatchPair {
    /// Name of the pair (the `pairs.json` name, or `src -> tgt`).
    pub name: String,
    /// The files.
    pub job: Job,
    /// Fragment ids: `[tgt, src]`, the `i j` of an est.log record.
    pub ids: [usize; 2],
    /// Ground truth `tgt = T src`, when known.
    pub gt: Option<Isometry3<f64>>,
}

/// One of `count` parts of a pair set: every `count`-th pair from the `index`-th (1-based), so that shards
/// on several machines together register each pair once. Written `K/N`.
///
/// ```
/// use cofinet_ipc_client::batch::Shard;
/// let s: Shard = "2/3".parse().expect("a shard");
/// assert_eq!((0..7).filter(|&i| s.takes(i)).collect::<Vec<_>>(), [1, 4]);
/// assert!("0/3".parse::<Shard>().is_err() && "4/3".parse::<Shard>().is_err() && "1".parse::<Shard>().is_err());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    index: usize,
    count: usize,
}

impl Shard {
    /// Whether the pair at `position` (0-based, in the set's order) belongs to this shard.
    pub fn takes(&self, position: usize) -> bool {
        position % self.count == self.index - 1
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl std::str::FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("shard {s:?}: expected K/N with 1 <= K <= N (e.g. 2/8)");
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count) = (k.trim().parse().map_err(|_| bad())?, n.trim().parse().map_err(|_| bad())?);
        if index == 0 || index > count {
            return Err(bad());
        }
        Ok(Self { index, count })
    }
}

/// The pairs of `input` and the number of distinct fragments.
pub fn read_pairs(input: &Path) -> Result<(Vec<BatchPair>, usize), String> {
    let pairs = if input.join("pairs.json").is_file() {
        number_by_file(from_pairs_json(input)?)
    } else if input.join("gt.log").is_file() {
        from_gt_log(input)?
    } else if input.is_file() {
        number_by_file(from_list(input)?)
    } else {
        return Err(format!(
            "{}: not a folder with pairs.json or gt.log, nor a list of `src tgt` lines",
            input.display()
        ));
    };
    if pairs.is_empty() {
        return Err(format!("{}: no pairs", input.display()));
    }
    let fragments = pairs.iter().flat_map(|p| p.ids).max().map_or(0, |m| m + 1);
    Ok((pairs, fragments))
}

/// Gives every distinct file an id in order of first appearance (a 3DMatch scene has its own).
fn number_by_file(mut pairs: Vec<BatchPair>) -> Vec<BatchPair> {
    let mut ids: BTreeMap<PathBuf, usize> = BTreeMap::new();
    let mut next = |p: &Path| {
        let n = ids.len();
        *ids.entry(p.to_path_buf()).or_insert(n)
    };
    for p in &mut pairs {
        p.ids = [next(&p.job.tgt), next(&p.job.src)];
    }
    pairs
}

fn from_pairs_json(dir: &Path) -> Result<Vec<BatchPair>, String> {
    let path = dir.join("pairs.json");
    let text = std::fs::read_to_string(&path).map_err(|e| format!("reading {}: {e}", path.display()))?;
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    let entries =
        v.as_array().or_else(|| v["pairs"].as_array()).ok_or(format!("{}: no list of pairs", path.display()))?;
    entries
        .iter()
        .enumerate()
        .map(|(k, e)| {
            let field = |key: &str| e[key].as_str().ok_or(format!("{}: pair {k} has no {key:?}", path.display()));
            let (src, tgt) = (dir.join(field("src")?), dir.join(field("tgt")?));
            let name = e["name"].as_str().map_or_else(|| format!("pair {k}"), str::to_string);
            let gt = e["T_src_to_tgt"].as_array().and_then(|rows| {
                let m: Vec<f64> =
                    rows.iter().flat_map(|r| r.as_array().into_iter().flatten()).filter_map(|x| x.as_f64()).collect();
                (m.len() == 16).then(|| se3::from_matrix(&Matrix4::from_fn(|i, j| m[i * 4 + j])))
            });
            Ok(BatchPair { name, job: Job { src, tgt }, ids: [0; 2], gt })
        })
        .collect()
}

fn from_gt_log(dir: &Path) -> Result<Vec<BatchPair>, String> {
    let log = cofinet_io::read_gt_log(dir.join("gt.log")).map_err(|e| e.to_string())?;
    Ok(log
        .into_iter()
        .map(|e| {
            let file = |i: usize| dir.join(format!("cloud_bin_{i}.ply"));
            BatchPair {
                name: format!("{} -> {}", e.src(), e.tgt()),
                job: Job { src: file(e.src()), tgt: file(e.tgt()) },
                ids: [e.tgt(), e.src()],
                gt: Some(se3::from_matrix(&e.transform)),
            }
        })
        .collect())
}

fn from_list(path: &Path) -> Result<Vec<BatchPair>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("reading {}: {e}", path.display()))?;
    let base = path.parent().unwrap_or(Path::new("."));
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'))
        .map(|(n, l)| match l.split_whitespace().collect::<Vec<_>>()[..] {
            [src, tgt] => Ok(BatchPair {
                name: format!("{src} -> {tgt}"),
                job: Job { src: base.join(src), tgt: base.join(tgt) },
                ids: [0; 2],
                gt: None,
            }),
            _ => Err(format!("{}: line {}: expected `SRC TGT`", path.display(), n + 1)),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_list_numbers_each_file_once_and_bad_lines_are_named() {
        let dir = std::env::temp_dir().join(format!("cofinet-batch-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let list = dir.join("pairs.txt");
        std::fs::write(&list, "# scans\na.ply b.ply\nc.ply a.ply\n").expect("write");
        let (pairs, n) = read_pairs(&list).expect("pairs");
        assert_eq!(n, 3);
        assert_eq!(pairs[0].ids, [0, 1], "tgt b first, then src a");
        assert_eq!(pairs[1].ids, [1, 2], "a keeps its id");
        assert_eq!(pairs[1].job.src, dir.join("c.ply"));
        std::fs::write(&list, "a.ply\n").expect("write");
        assert!(read_pairs(&list).expect_err("one path").contains("line 1"));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
