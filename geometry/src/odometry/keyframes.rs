//! Keyframes and loop candidates: a scan becomes a keyframe once the sensor has travelled `spacing` metres
//! along the trajectory since the last one; a new keyframe's loop candidates are the earlier keyframes
//! within `radius` of it in the current estimate and at least `min_gap` scans before it.

use nalgebra::Isometry3;

/// A keyframe: a scan's index and its pose when it became one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Keyframe {
    pub index: usize,
    pub pose: Isometry3<f64>,
}

/// The keyframes of a sequence.
#[derive(Debug, Clone)]
pub struct Keyframes {
    spacing: f64,
    travelled: f64,
    last: Option<Isometry3<f64>>,
    frames: Vec<Keyframe>,
}

impl Keyframes {
    /// No keyframe yet; one every `spacing` metres travelled.
    pub fn new(spacing: f64) -> Self {
        Self { spacing, travelled: 0.0, last: None, frames: Vec::new() }
    }

    /// Offers the next scan's pose; returns it as a keyframe when it becomes one (the first scan does).
    pub fn offer(&mut self, index: usize, pose: Isometry3<f64>) -> Option<Keyframe> {
        if let Some(last) = self.last {
            self.travelled += (pose.translation.vector - last.translation.vector).norm();
        }
        self.last = Some(pose);
        if !self.frames.is_empty() && self.travelled < self.spacing {
            return None;
        }
        self.travelled = 0.0;
        let k = Keyframe { index, pose };
        self.frames.push(k);
        Some(k)
    }

    /// Earlier keyframes within `radius` of `k` and at least `min_gap` scans before it, nearest first.
    pub fn loop_candidates(&self, k: &Keyframe, radius: f64, min_gap: usize) -> Vec<Keyframe> {
        let distance = |o: &Keyframe| (o.pose.translation.vector - k.pose.translation.vector).norm();
        let mut c: Vec<Keyframe> =
            self.frames.iter().filter(|o| o.index + min_gap <= k.index && distance(o) <= radius).copied().collect();
        c.sort_by(|a, b| distance(a).total_cmp(&distance(b)));
        c
    }

    /// Every keyframe so far.
    pub fn all(&self) -> &[Keyframe] {
        &self.frames
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keyframes_every_spacing_and_loops_back_to_the_start() {
        let mut k = Keyframes::new(2.0);
        // Out along x and back: 0, 1, ..., 5, 4, ..., 0.
        let xs: Vec<f64> = (0..=5).chain((0..5).rev()).map(f64::from).collect();
        let made: Vec<usize> = xs
            .iter()
            .enumerate()
            .filter_map(|(i, &x)| k.offer(i, Isometry3::translation(x, 0.0, 0.0)).map(|f| f.index))
            .collect();
        assert_eq!(made, [0, 2, 4, 6, 8, 10]);
        let last = *k.all().last().expect("keyframes");
        let c = k.loop_candidates(&last, 2.5, 5);
        assert_eq!(
            c.iter().map(|f| f.index).collect::<Vec<_>>(),
            [0, 2],
            "x = 0 and x = 2, nearest first; scans 6 and 8 are too recent"
        );
        assert!(k.loop_candidates(&last, 2.5, 11).is_empty(), "all too recent");
    }
}
