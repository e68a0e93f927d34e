//! A scene: a flat list of primitives answering nearest-hit ray queries.

use nalgebra::{Point3, Vector3};

use super::primitives::Primitive;

/// A collection of primitives (world frame, metres).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Scene {
    primitives: Vec<Primitive>,
}

impl Scene {
    /// Empty scene.
    pub fn new() -> Self {
        Self::default()
    }

    /// Scene made of the given primitives.
    pub fn from_primitives(primitives: Vec<Primitive>) -> Self {
        Self { primitives }
    }

    /// Adds one primitive.
    pub fn push(&mut self, primitive: impl Into<Primitive>) {
        self.primitives.push(primitive.into());
    }

    /// All primitives, in insertion order.
    pub fn primitives(&self) -> &[Primitive] {
        &self.primitives
    }

    /// Distance (metres) to the nearest surface hit by the ray, if within `max_range`.
    ///
    /// `ray_dir` need not be unit length; a zero or non-finite direction never hits.
    pub fn cast(&self, ray_origin: &Point3<f64>, ray_dir: &Vector3<f64>, max_range: f64) -> Option<f64> {
        let n = ray_dir.norm();
        if !(n.is_finite() && n > 0.0) {
            return None;
        }
        let d = ray_dir / n;
        self.primitives
            .iter()
            .filter_map(|p| p.intersect(ray_origin, &d))
            .filter(|&t| t <= max_range)
            .min_by(f64::total_cmp)
    }

    /// Unsigned distance from `p` to the nearest primitive surface (infinite if empty).
    pub fn surface_distance(&self, p: &Point3<f64>) -> f64 {
        self.primitives.iter().map(|q| q.surface_distance(p)).fold(f64::INFINITY, f64::min)
    }

    /// Whether `p` lies inside any solid primitive.
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        self.primitives.iter().any(|q| q.contains(p))
    }

    /// Axis-aligned bounds of all bounded primitives, `None` if there are none.
    pub fn bounds(&self) -> Option<(Point3<f64>, Point3<f64>)> {
        self.primitives.iter().filter_map(Primitive::aabb).reduce(|(a0, a1), (b0, b1)| (a0.inf(&b0), a1.sup(&b1)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::primitives::{OrientedBox, Rect};

    #[test]
    fn nearest_hit_and_range() {
        let mut s = Scene::new();
        s.push(Rect::new(Point3::new(4.0, 0.0, 0.0), Vector3::y(), Vector3::z(), 2.0, 2.0));
        s.push(OrientedBox::axis_aligned(Point3::new(2.0, -0.5, -0.5), Point3::new(2.5, 0.5, 0.5)));
        let o = Point3::origin();
        // the box occludes the wall behind it
        assert_eq!(s.cast(&o, &Vector3::new(3.0, 0.0, 0.0), 10.0), Some(2.0));
        // beside the box the wall is visible
        let d = Vector3::new(4.0, 1.5, 0.0);
        assert!((s.cast(&o, &d, 10.0).unwrap_or(0.0) - d.norm()).abs() < 1e-9);
        assert_eq!(s.cast(&o, &Vector3::x(), 1.5), None);
        assert_eq!(s.cast(&o, &Vector3::zeros(), 10.0), None);
        assert!(s.contains(&Point3::new(2.2, 0.0, 0.0)));
        assert!((s.surface_distance(&Point3::new(3.0, 0.0, 0.0)) - 0.5).abs() < 1e-12);
    }
}
