//! How the confidence flag splits the scored poses, per scene: the flag as the service answered it, and with
//! `--calibrate SCENES` the rule chosen on those scenes' answers (the grid of `cofinet_registrar::calibration`:
//! the highest recall at the precision asked), applied to every scene. Scenes the rule was chosen on are
//! marked; the others say how it transfers to rooms it has not seen.

use super::layout::{BENCHMARKS, Scene};
use crate::table::Table;
use cofinet_registrar::ConfidenceRule;
use cofinet_registrar::calibration::{Judged, Scored, choose, score, sweep};
use serde_json::{Value, json};

/// What `--calibrate` asks for.
#[derive(Debug, Clone)]
pub struct Calibration {
    /// Scenes whose name contains one of these choose the rule.
    pub scenes: Vec<String>,
    /// The precision the chosen rule must reach on them.
    pub precision: f64,
}

impl Calibration {
    fn chooses_on(&self, scene: &Scene) -> bool {
        self.scenes.iter().any(|n| scene.name.contains(n.as_str()))
    }
}

/// The rule chosen on the calibration scenes' poses, if any rule of the grid reaches the precision.
pub fn chosen(calibration: &Calibration, scenes: &[Scene], judged: &[Vec<(bool, Judged)>]) -> Option<Scored> {
    let pool: Vec<Judged> = scenes
        .iter()
        .zip(judged)
        .filter(|(s, _)| calibration.chooses_on(s))
        .flat_map(|(_, j)| j.iter().map(|p| p.1))
        .collect();
    choose(&sweep(&pool), calibration.precision)
}

/// One line of a rule: its thresholds.
pub fn describe(rule: &ConfidenceRule) -> String {
    format!(
        "agreeing correspondences >= {}, their fraction >= {}, clique >= {}, verified overlap >= {}{}",
        rule.min_inliers,
        rule.min_inlier_fraction,
        rule.min_clique,
        rule.min_overlap,
        if rule.require_geometric_agreement { ", the geometric candidate at the same pose" } else { "" }
    )
}

/// Flagged, right, wrong, registered, precision and recall of a split of the poses.
fn cells(flagged: usize, right: usize, registered: usize) -> Vec<Value> {
    let precision = if flagged == 0 { 1.0 } else { right as f64 / flagged as f64 };
    let recall = if registered == 0 { 0.0 } else { right as f64 / registered as f64 };
    vec![
        json!(flagged),
        json!(right),
        json!(flagged - right),
        json!(registered),
        json!(format!("{precision:.3}")),
        json!(format!("{recall:.3}")),
    ]
}

/// The service's own flags, (flagged, right) per pose: flagged, right and registered counts.
fn flag_counts(flags: &[(bool, bool)]) -> (usize, usize, usize) {
    let count = |f: fn(&(bool, bool)) -> bool| flags.iter().filter(|x| f(x)).count();
    (count(|f| f.0), count(|f| f.0 && f.1), count(|f| f.1))
}

/// The table: per benchmark, each scene and all, the service's flag and (calibrating) the chosen rule.
/// `judged[i]` holds the service's flag and the judged pose of each scored pair of `scenes[i]`.
pub fn table(
    scenes: &[Scene],
    judged: &[Vec<(bool, Judged)>],
    calibration: Option<(&Calibration, Option<Scored>)>,
) -> Table {
    let mut t = Table::new(
        "confidence flag",
        &["benchmark", "scene", "rule", "flagged", "right", "wrong", "registered", "precision", "recall"],
    );
    for benchmark in BENCHMARKS {
        let idx: Vec<usize> = (0..scenes.len()).filter(|&i| scenes[i].benchmark == benchmark).collect();
        let mut groups: Vec<(String, Vec<usize>)> = idx.iter().map(|&i| (scenes[i].name.clone(), vec![i])).collect();
        if idx.len() > 1 {
            groups.push(("all".into(), idx.clone()));
        }
        for (name, members) in &groups {
            let seen = calibration.is_some_and(|(c, _)| members.iter().all(|&i| c.chooses_on(&scenes[i])));
            let label = if seen { format!("{name} (calibration)") } else { name.clone() };
            let f: Vec<(bool, bool)> =
                members.iter().flat_map(|&i| judged[i].iter().map(|p| (p.0, p.1.right))).collect();
            let mut row = vec![json!(benchmark), json!(label), json!("the service's flag")];
            let (flagged, right, registered) = flag_counts(&f);
            row.extend(cells(flagged, right, registered));
            t.push(row);
            if let Some((_, Some(rule))) = calibration {
                let j: Vec<Judged> = members.iter().flat_map(|&i| judged[i].iter().map(|p| p.1)).collect();
                let mut row = vec![json!(benchmark), json!(label), json!("chosen")];
                let s = score(&rule.rule(), &j);
                row.extend(cells(s.flagged, s.right, s.registered));
                t.push(row);
            }
        }
    }
    t.caption = Some(
        "Over the scored pairs: flagged poses, of them right (registered by the benchmark's rule) and wrong; \
         precision = right / flagged, recall = right / registered."
            .into(),
    );
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_service_flags_score_like_a_rule() {
        let (flagged, right, registered) = flag_counts(&[(true, true), (true, false), (false, true), (false, false)]);
        assert_eq!((flagged, right, registered), (2, 1, 2));
        assert_eq!(cells(flagged, right, registered)[4..], [json!("0.500"), json!("0.500")]);
    }
}
