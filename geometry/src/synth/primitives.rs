//! Scene primitives (boxes, vertical cylinders, rectangles, planes) with ray
//! intersection, unsigned surface distance and solid containment.

use nalgebra::{Point3, Rotation3, Vector3};

/// Hits closer than this (metres) are ignored, so rays leaving a surface do not re-hit it.
const T_MIN: f64 = 1e-7;
/// Direction components below this are treated as parallel.
const PARALLEL: f64 = 1e-12;

/// Smallest of the two slab/root parameters that lies in front of the ray.
fn first_ahead(t0: f64, t1: f64) -> Option<f64> {
    if t0 > T_MIN {
        Some(t0)
    } else if t1 > T_MIN {
        Some(t1)
    } else {
        None
    }
}

/// A solid box with arbitrary orientation.
#[derive(Clone, Debug, PartialEq)]
pub struct OrientedBox {
    /// Centre of the box in world coordinates (metres).
    pub center: Point3<f64>,
    /// Half side lengths along the box's own axes (metres).
    pub half_extents: Vector3<f64>,
    /// Rotation from box axes to world axes.
    pub rotation: Rotation3<f64>,
}

impl OrientedBox {
    /// Box with the given centre, half extents and orientation.
    pub fn new(center: Point3<f64>, half_extents: Vector3<f64>, rotation: Rotation3<f64>) -> Self {
        Self { center, half_extents, rotation }
    }

    /// Box rotated by `yaw` radians about the world z axis.
    pub fn with_yaw(center: Point3<f64>, half_extents: Vector3<f64>, yaw: f64) -> Self {
        Self::new(center, half_extents, Rotation3::from_axis_angle(&Vector3::z_axis(), yaw))
    }

    /// Axis-aligned box spanning `min..max`.
    pub fn axis_aligned(min: Point3<f64>, max: Point3<f64>) -> Self {
        let center = nalgebra::center(&min, &max);
        Self::new(center, (max - min).abs() * 0.5, Rotation3::identity())
    }

    /// Point expressed in the box frame.
    fn local(&self, p: &Point3<f64>) -> Vector3<f64> {
        self.rotation.inverse_transform_vector(&(p - self.center))
    }

    /// Per-axis signed excess of `|local| - half_extents`.
    fn excess(&self, p: &Point3<f64>) -> Vector3<f64> {
        self.local(p).abs() - self.half_extents
    }

    /// Distance along the unit ray to the first surface hit (slab test).
    pub fn intersect(&self, origin: &Point3<f64>, dir: &Vector3<f64>) -> Option<f64> {
        let o = self.local(origin);
        let d = self.rotation.inverse_transform_vector(dir);
        let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
        for i in 0..3 {
            let h = self.half_extents[i];
            if d[i].abs() < PARALLEL {
                // parallel to this slab: miss unless inside it
                if o[i].abs() > h {
                    return None;
                }
                continue;
            }
            let (a, b) = ((-h - o[i]) / d[i], (h - o[i]) / d[i]);
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        }
        if t0 > t1 { None } else { first_ahead(t0, t1) }
    }

    /// Unsigned distance from `p` to the box surface.
    pub fn surface_distance(&self, p: &Point3<f64>) -> f64 {
        let q = self.excess(p);
        let outside = q.sup(&Vector3::zeros()).norm();
        let inside = q.max().min(0.0);
        (outside + inside).abs()
    }

    /// Whether `p` lies strictly inside the solid box.
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        self.excess(p).max() < 0.0
    }

    /// World-space axis-aligned bounds `(min, max)`.
    pub fn aabb(&self) -> (Point3<f64>, Point3<f64>) {
        let m = self.rotation.matrix().abs() * self.half_extents;
        (self.center - m, self.center + m)
    }
}

/// A solid cylinder with a vertical (world z) axis and flat caps.
#[derive(Clone, Debug, PartialEq)]
pub struct Cylinder {
    /// Centre of the cylinder (mid-height on the axis), metres.
    pub center: Point3<f64>,
    /// Radius in metres.
    pub radius: f64,
    /// Half of the height in metres.
    pub half_height: f64,
}

impl Cylinder {
    /// Cylinder standing on `z_min` and reaching `z_max`, axis through `(x, y)`.
    pub fn standing(x: f64, y: f64, z_min: f64, z_max: f64, radius: f64) -> Self {
        let center = Point3::new(x, y, 0.5 * (z_min + z_max));
        Self { center, radius, half_height: 0.5 * (z_max - z_min).abs() }
    }

    /// Distance along the unit ray to the first surface hit (side or cap).
    pub fn intersect(&self, origin: &Point3<f64>, dir: &Vector3<f64>) -> Option<f64> {
        let o = origin - self.center;
        let (r2, hh) = (self.radius * self.radius, self.half_height);
        let mut best = f64::INFINITY;
        // side: solve |o_xy + t d_xy|^2 = r^2
        let a = dir.x * dir.x + dir.y * dir.y;
        if a > PARALLEL {
            let b = 2.0 * (o.x * dir.x + o.y * dir.y);
            let c = o.x * o.x + o.y * o.y - r2;
            let disc = b * b - 4.0 * a * c;
            if disc >= 0.0 {
                let s = disc.sqrt();
                for t in [(-b - s) / (2.0 * a), (-b + s) / (2.0 * a)] {
                    if t > T_MIN && t < best && (o.z + t * dir.z).abs() <= hh {
                        best = t;
                    }
                }
            }
        }
        // caps: planes z = +-hh inside the disc
        if dir.z.abs() > PARALLEL {
            for zc in [-hh, hh] {
                let t = (zc - o.z) / dir.z;
                let (x, y) = (o.x + t * dir.x, o.y + t * dir.y);
                if t > T_MIN && t < best && x * x + y * y <= r2 {
                    best = t;
                }
            }
        }
        best.is_finite().then_some(best)
    }

    /// Radial and axial signed excess of `p` over the cylinder.
    fn excess(&self, p: &Point3<f64>) -> (f64, f64) {
        let o = p - self.center;
        ((o.x * o.x + o.y * o.y).sqrt() - self.radius, o.z.abs() - self.half_height)
    }

    /// Unsigned distance from `p` to the cylinder surface.
    pub fn surface_distance(&self, p: &Point3<f64>) -> f64 {
        let (er, ez) = self.excess(p);
        let outside = er.max(0.0).hypot(ez.max(0.0));
        let inside = er.max(ez).min(0.0);
        (outside + inside).abs()
    }

    /// Whether `p` lies strictly inside the solid cylinder.
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        let (er, ez) = self.excess(p);
        er < 0.0 && ez < 0.0
    }

    /// World-space axis-aligned bounds `(min, max)`.
    pub fn aabb(&self) -> (Point3<f64>, Point3<f64>) {
        let e = Vector3::new(self.radius, self.radius, self.half_height);
        (self.center - e, self.center + e)
    }
}

/// A two-sided finite rectangle (wall, floor or ceiling patch).
#[derive(Clone, Debug, PartialEq)]
pub struct Rect {
    /// Centre of the rectangle (metres).
    pub center: Point3<f64>,
    /// Unit in-plane axis `u`.
    pub u: Vector3<f64>,
    /// Unit in-plane axis `v`, orthogonal to `u`.
    pub v: Vector3<f64>,
    /// Half length along `u` (metres).
    pub half_u: f64,
    /// Half length along `v` (metres).
    pub half_v: f64,
}

impl Rect {
    /// Rectangle spanned by `u` and `v` (normalised, `v` orthogonalised against `u`).
    pub fn new(center: Point3<f64>, u: Vector3<f64>, v: Vector3<f64>, half_u: f64, half_v: f64) -> Self {
        let u = u.normalize();
        let v = (v - u * u.dot(&v)).normalize();
        Self { center, u, v, half_u: half_u.abs(), half_v: half_v.abs() }
    }

    /// Unit normal `u x v`.
    pub fn normal(&self) -> Vector3<f64> {
        self.u.cross(&self.v)
    }

    /// Distance along the unit ray to the rectangle, if it is hit inside its extent.
    pub fn intersect(&self, origin: &Point3<f64>, dir: &Vector3<f64>) -> Option<f64> {
        let n = self.normal();
        let denom = n.dot(dir);
        if denom.abs() < PARALLEL {
            return None;
        }
        let t = n.dot(&(self.center - origin)) / denom;
        if t <= T_MIN {
            return None;
        }
        let hit = origin + dir * t - self.center;
        (hit.dot(&self.u).abs() <= self.half_u && hit.dot(&self.v).abs() <= self.half_v).then_some(t)
    }

    /// Distance from `p` to the closest point of the rectangle.
    pub fn surface_distance(&self, p: &Point3<f64>) -> f64 {
        let l = p - self.center;
        let a = l.dot(&self.u).clamp(-self.half_u, self.half_u);
        let b = l.dot(&self.v).clamp(-self.half_v, self.half_v);
        (p - (self.center + self.u * a + self.v * b)).norm()
    }

    /// World-space axis-aligned bounds `(min, max)`.
    pub fn aabb(&self) -> (Point3<f64>, Point3<f64>) {
        let e = self.u.abs() * self.half_u + self.v.abs() * self.half_v;
        (self.center - e, self.center + e)
    }
}

/// An infinite two-sided plane.
#[derive(Clone, Debug, PartialEq)]
pub struct Plane {
    /// Any point on the plane.
    pub point: Point3<f64>,
    /// Unit normal.
    pub normal: Vector3<f64>,
}

impl Plane {
    /// Plane through `point` with the (normalised) `normal`.
    pub fn new(point: Point3<f64>, normal: Vector3<f64>) -> Self {
        Self { point, normal: normal.normalize() }
    }

    /// Distance along the unit ray to the plane.
    pub fn intersect(&self, origin: &Point3<f64>, dir: &Vector3<f64>) -> Option<f64> {
        let denom = self.normal.dot(dir);
        if denom.abs() < PARALLEL {
            return None;
        }
        let t = self.normal.dot(&(self.point - origin)) / denom;
        (t > T_MIN).then_some(t)
    }

    /// Distance from `p` to the plane.
    pub fn surface_distance(&self, p: &Point3<f64>) -> f64 {
        self.normal.dot(&(p - self.point)).abs()
    }
}

/// Any primitive a [`Scene`](crate::synth::Scene) can hold.
#[derive(Clone, Debug, PartialEq)]
pub enum Primitive {
    /// Solid oriented box.
    Box(OrientedBox),
    /// Solid vertical cylinder.
    Cylinder(Cylinder),
    /// Finite two-sided rectangle.
    Rect(Rect),
    /// Infinite two-sided plane.
    Plane(Plane),
}

impl Primitive {
    /// Distance along the unit-length ray `dir` to the first hit, if any.
    pub fn intersect(&self, origin: &Point3<f64>, dir: &Vector3<f64>) -> Option<f64> {
        match self {
            Self::Box(b) => b.intersect(origin, dir),
            Self::Cylinder(c) => c.intersect(origin, dir),
            Self::Rect(r) => r.intersect(origin, dir),
            Self::Plane(p) => p.intersect(origin, dir),
        }
    }

    /// Unsigned distance from `p` to the primitive's surface.
    pub fn surface_distance(&self, p: &Point3<f64>) -> f64 {
        match self {
            Self::Box(b) => b.surface_distance(p),
            Self::Cylinder(c) => c.surface_distance(p),
            Self::Rect(r) => r.surface_distance(p),
            Self::Plane(pl) => pl.surface_distance(p),
        }
    }

    /// Whether `p` is inside a solid (always false for rectangles and planes).
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        match self {
            Self::Box(b) => b.contains(p),
            Self::Cylinder(c) => c.contains(p),
            Self::Rect(_) | Self::Plane(_) => false,
        }
    }

    /// World-space axis-aligned bounds, `None` for unbounded planes.
    pub fn aabb(&self) -> Option<(Point3<f64>, Point3<f64>)> {
        match self {
            Self::Box(b) => Some(b.aabb()),
            Self::Cylinder(c) => Some(c.aabb()),
            Self::Rect(r) => Some(r.aabb()),
            Self::Plane(_) => None,
        }
    }
}

impl From<OrientedBox> for Primitive {
    fn from(b: OrientedBox) -> Self {
        Self::Box(b)
    }
}

impl From<Cylinder> for Primitive {
    fn from(c: Cylinder) -> Self {
        Self::Cylinder(c)
    }
}

impl From<Rect> for Primitive {
    fn from(r: Rect) -> Self {
        Self::Rect(r)
    }
}

impl From<Plane> for Primitive {
    fn from(p: Plane) -> Self {
        Self::Plane(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: Option<f64>, b: f64) -> bool {
        a.is_some_and(|a| (a - b).abs() < 1e-9)
    }

    #[test]
    fn ray_hits_axis_aligned_box() {
        let b = OrientedBox::axis_aligned(Point3::new(1.0, -1.0, -1.0), Point3::new(3.0, 1.0, 1.0));
        let o = Point3::origin();
        assert!(close(b.intersect(&o, &Vector3::x()), 1.0));
        assert_eq!(b.intersect(&o, &-Vector3::x()), None);
        assert_eq!(b.intersect(&o, &Vector3::y()), None);
        // from inside the box the exit face is reported
        assert!(close(b.intersect(&Point3::new(2.0, 0.0, 0.0), &Vector3::x()), 1.0));
        // diagonal ray hits the near face x = 1 at t = sqrt(2)
        let d = Vector3::new(1.0, 0.5, 0.0).normalize();
        assert!(close(b.intersect(&o, &d), (1.0f64 + 0.25).sqrt()));
    }

    #[test]
    fn ray_hits_rotated_box() {
        // unit cube rotated 45 degrees: its corner points along -x towards the ray
        let b =
            OrientedBox::with_yaw(Point3::new(5.0, 0.0, 0.0), Vector3::new(0.5, 0.5, 0.5), std::f64::consts::FRAC_PI_4);
        let t = b.intersect(&Point3::origin(), &Vector3::x());
        assert!(close(t, 5.0 - 0.5 * 2f64.sqrt()));
        assert!(b.contains(&Point3::new(5.6, 0.0, 0.0)));
        assert!(b.contains(&Point3::new(5.0, 0.69, 0.0)));
        assert!(!b.contains(&Point3::new(5.0, 0.72, 0.0)));
    }

    #[test]
    fn ray_hits_cylinder_side_and_cap() {
        let c = Cylinder::standing(4.0, 0.0, 0.0, 2.0, 0.5);
        let o = Point3::new(0.0, 0.0, 1.0);
        assert!(close(c.intersect(&o, &Vector3::x()), 3.5));
        // off-axis ray: x = 4 - sqrt(0.25 - 0.09) = 3.6
        assert!(close(c.intersect(&Point3::new(0.0, 0.3, 1.0), &Vector3::x()), 3.6));
        // straight down onto the top cap
        assert!(close(c.intersect(&Point3::new(4.1, 0.0, 5.0), &-Vector3::z()), 3.0));
        assert_eq!(c.intersect(&o, &Vector3::y()), None);
        assert!((c.surface_distance(&Point3::new(4.0, 1.5, 1.0)) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn ray_hits_plane_and_rect() {
        let p = Plane::new(Point3::new(0.0, 0.0, 2.0), Vector3::z());
        let d = Vector3::new(0.0, 0.6, 0.8);
        assert!(close(p.intersect(&Point3::origin(), &d), 2.5));
        assert_eq!(p.intersect(&Point3::origin(), &-d), None);
        let r = Rect::new(Point3::new(3.0, 0.0, 0.0), Vector3::y(), Vector3::z(), 1.0, 1.0);
        assert!(close(r.intersect(&Point3::origin(), &Vector3::x()), 3.0));
        assert_eq!(r.intersect(&Point3::new(0.0, 1.5, 0.0), &Vector3::x()), None);
        assert!((r.surface_distance(&Point3::new(3.0, 2.0, 0.0)) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn box_surface_distance_inside_and_outside() {
        let b = OrientedBox::axis_aligned(Point3::new(-1.0, -1.0, -1.0), Point3::new(1.0, 1.0, 1.0));
        assert!((b.surface_distance(&Point3::new(0.2, 0.0, 0.0)) - 0.8).abs() < 1e-12);
        assert!((b.surface_distance(&Point3::new(2.0, 2.0, 0.0)) - 2f64.sqrt()).abs() < 1e-12);
    }
}
