//! Procedural indoor rooms: shell (floor, ceiling, walls), furniture, wall items and clutter.

use std::f64::consts::{PI, TAU};

use nalgebra::{Point3, Rotation3, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::primitives::{Cylinder, OrientedBox, Primitive, Rect};
use super::scene::Scene;
use super::{Result, SynthError, check_range, uniform};

/// Settings of the procedural room generator (metres).
#[derive(Clone, Debug, PartialEq)]
pub struct RoomSettings {
    /// Range of the room length along x.
    pub size_x: (f64, f64),
    /// Range of the room length along y.
    pub size_y: (f64, f64),
    /// Range of the floor-to-ceiling height.
    pub height: (f64, f64),
    /// Number of furniture items to try to place (tables, shelves, beds, ...).
    pub furniture: usize,
    /// Number of small clutter objects on furniture tops, shelves and the floor.
    pub clutter: usize,
    /// Number of wall-mounted items (pictures, doors, radiators, wall shelves).
    pub wall_items: usize,
    /// Probability of an inner partition wall or an L-shaped corner block.
    pub partition_probability: f64,
}

impl Default for RoomSettings {
    fn default() -> Self {
        Self {
            size_x: (3.0, 7.0),
            size_y: (3.0, 7.0),
            height: (2.4, 3.0),
            furniture: 10,
            clutter: 30,
            wall_items: 5,
            partition_probability: 0.5,
        }
    }
}

/// Upper bound on any object count, to keep generation time bounded.
const MAX_COUNT: usize = 10_000;

impl RoomSettings {
    /// Checks ranges and counts; returns [`SynthError::InvalidSettings`] on nonsense.
    pub fn validate(&self) -> Result<()> {
        check_range("room size_x", self.size_x, 2.0, 100.0)?;
        check_range("room size_y", self.size_y, 2.0, 100.0)?;
        check_range("room height", self.height, 1.8, 20.0)?;
        check_range("partition_probability", (self.partition_probability, self.partition_probability), 0.0, 1.0)?;
        if self.furniture.max(self.clutter).max(self.wall_items) > MAX_COUNT {
            return Err(SynthError::InvalidSettings(format!("object counts must be at most {MAX_COUNT}")));
        }
        Ok(())
    }
}

/// A horizontal surface objects can stand on.
struct Support {
    frame: Frame,
    /// Centre of the surface in the frame.
    center: Vector3<f64>,
    /// Half extents of the usable area in the frame's x and y.
    half: (f64, f64),
    /// Free height above the surface.
    headroom: f64,
}

/// A local frame on the floor: origin plus rotation about z (local +y faces the wall for wall items).
#[derive(Clone, Copy)]
pub(super) struct Frame {
    origin: Point3<f64>,
    yaw: f64,
}

impl Frame {
    /// World point of a local offset.
    fn at(&self, local: Vector3<f64>) -> Point3<f64> {
        self.origin + Rotation3::from_axis_angle(&Vector3::z_axis(), self.yaw) * local
    }
}

/// A rotated rectangle on the floor used for collision checks.
struct Footprint {
    center: (f64, f64),
    half: (f64, f64),
    yaw: f64,
}

impl Footprint {
    /// Separating-axis overlap test with an extra `margin` around both rectangles.
    fn overlaps(&self, other: &Footprint, margin: f64) -> bool {
        let axes = |yaw: f64| [(yaw.cos(), yaw.sin()), (-yaw.sin(), yaw.cos())];
        let radius = |f: &Footprint, a: (f64, f64)| {
            let [u, v] = axes(f.yaw);
            f.half.0 * (u.0 * a.0 + u.1 * a.1).abs() + f.half.1 * (v.0 * a.0 + v.1 * a.1).abs() + margin
        };
        let d = (other.center.0 - self.center.0, other.center.1 - self.center.1);
        axes(self.yaw)
            .into_iter()
            .chain(axes(other.yaw))
            .all(|a| (d.0 * a.0 + d.1 * a.1).abs() <= radius(self, a) + radius(other, a))
    }
}

/// One wall: inward normal, start corner, running direction, length.
struct Wall {
    normal: (f64, f64),
    start: (f64, f64),
    along: (f64, f64),
    length: f64,
}

impl Wall {
    /// Frame on the wall at distance `s` along it and `off` into the room, local +y facing the wall.
    fn frame(&self, s: f64, off: f64) -> Frame {
        let (n, p) = (self.normal, self.start);
        let origin = Point3::new(p.0 + self.along.0 * s + n.0 * off, p.1 + self.along.1 * s + n.1 * off, 0.0);
        Frame { origin, yaw: n.0.atan2(-n.1) }
    }
}

/// Room under construction.
pub(super) struct Builder<'r> {
    pub(super) rng: &'r mut ChaCha8Rng,
    prims: Vec<Primitive>,
    supports: Vec<Support>,
    footprints: Vec<Footprint>,
    walls: [Wall; 4],
    pub(super) size: (f64, f64, f64),
}

impl Scene {
    /// Builds a random furnished room (deterministic in `seed`) spanning `[0, x] x [0, y] x [0, height]`.
    pub fn room(seed: u64, settings: &RoomSettings) -> Result<Scene> {
        settings.validate()?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let size = (
            uniform(&mut rng, settings.size_x.0, settings.size_x.1),
            uniform(&mut rng, settings.size_y.0, settings.size_y.1),
            uniform(&mut rng, settings.height.0, settings.height.1),
        );
        let mut b = Builder::new(&mut rng, size);
        // shell and optional inner wall
        b.shell();
        if b.rng.random_bool(settings.partition_probability) {
            b.partition();
        }
        // wall items, furniture, then clutter on the resulting supports
        for _ in 0..settings.wall_items {
            b.wall_item();
        }
        for _ in 0..settings.furniture {
            b.furniture();
        }
        for _ in 0..settings.clutter {
            b.clutter();
        }
        Ok(Scene::from_primitives(b.prims))
    }
}

impl<'r> Builder<'r> {
    /// Empty builder for a room of `size` (x, y, height).
    fn new(rng: &'r mut ChaCha8Rng, size: (f64, f64, f64)) -> Self {
        let (lx, ly, _) = size;
        let walls = [
            Wall { normal: (0.0, 1.0), start: (0.0, 0.0), along: (1.0, 0.0), length: lx },
            Wall { normal: (0.0, -1.0), start: (0.0, ly), along: (1.0, 0.0), length: lx },
            Wall { normal: (1.0, 0.0), start: (0.0, 0.0), along: (0.0, 1.0), length: ly },
            Wall { normal: (-1.0, 0.0), start: (lx, 0.0), along: (0.0, 1.0), length: ly },
        ];
        Self { rng, prims: Vec::new(), supports: Vec::new(), footprints: Vec::new(), walls, size }
    }

    /// Uniform sample in `lo..hi`.
    pub(super) fn u(&mut self, lo: f64, hi: f64) -> f64 {
        uniform(self.rng, lo, hi)
    }

    /// Adds a box given in a local frame (centre and half extents).
    pub(super) fn part(&mut self, f: &Frame, c: [f64; 3], h: [f64; 3]) {
        let b = OrientedBox::with_yaw(f.at(Vector3::from(c)), Vector3::from(h), f.yaw);
        self.prims.push(b.into());
    }

    /// Adds a vertical cylinder at local `(x, y)` between heights `z0..z1` above the frame.
    pub(super) fn post(&mut self, f: &Frame, xy: [f64; 2], z: [f64; 2], r: f64) {
        let p = f.at(Vector3::new(xy[0], xy[1], 0.0));
        self.prims.push(Cylinder::standing(p.x, p.y, p.z + z[0], p.z + z[1], r).into());
    }

    /// Records a support surface (local centre and half extents).
    pub(super) fn support(&mut self, f: &Frame, c: [f64; 3], half: (f64, f64), headroom: f64) {
        if half.0 > 0.02 && half.1 > 0.02 && headroom > 0.03 {
            self.supports.push(Support { frame: *f, center: Vector3::from(c), half, headroom });
        }
    }

    /// Floor, ceiling, four walls and skirting boards.
    fn shell(&mut self) {
        let (lx, ly, h) = self.size;
        let (x, y, z) = (Vector3::x(), Vector3::y(), Vector3::z());
        let e = 0.01;
        self.prims.push(Rect::new(Point3::new(lx / 2.0, ly / 2.0, 0.0), x, y, lx / 2.0 + e, ly / 2.0 + e).into());
        self.prims.push(Rect::new(Point3::new(lx / 2.0, ly / 2.0, h), x, y, lx / 2.0 + e, ly / 2.0 + e).into());
        self.prims.push(Rect::new(Point3::new(lx / 2.0, 0.0, h / 2.0), x, z, lx / 2.0 + e, h / 2.0 + e).into());
        self.prims.push(Rect::new(Point3::new(lx / 2.0, ly, h / 2.0), x, z, lx / 2.0 + e, h / 2.0 + e).into());
        self.prims.push(Rect::new(Point3::new(0.0, ly / 2.0, h / 2.0), y, z, ly / 2.0 + e, h / 2.0 + e).into());
        self.prims.push(Rect::new(Point3::new(lx, ly / 2.0, h / 2.0), y, z, ly / 2.0 + e, h / 2.0 + e).into());
        // skirting boards along each wall
        let skirt = self.u(0.05, 0.12);
        for i in 0..4 {
            let len = self.walls[i].length;
            let f = self.walls[i].frame(len / 2.0, 0.0);
            self.part(&f, [0.0, -0.006, skirt / 2.0], [len / 2.0, 0.006, skirt / 2.0]);
        }
    }

    /// An inner partition wall or an L-shaped corner block, full height.
    fn partition(&mut self) {
        let (lx, ly, h) = self.size;
        if self.rng.random_bool(0.5) {
            // corner block making the room L-shaped
            let (bx, by) = (self.u(0.2, 0.35) * lx, self.u(0.2, 0.35) * ly);
            let cx = if self.rng.random_bool(0.5) { bx / 2.0 } else { lx - bx / 2.0 };
            let cy = if self.rng.random_bool(0.5) { by / 2.0 } else { ly - by / 2.0 };
            self.prims.push(
                OrientedBox::with_yaw(Point3::new(cx, cy, h / 2.0), Vector3::new(bx / 2.0, by / 2.0, h / 2.0), 0.0)
                    .into(),
            );
            self.footprints.push(Footprint { center: (cx, cy), half: (bx / 2.0, by / 2.0), yaw: 0.0 });
        } else {
            // thin wall sticking out of a wall into the room
            let w = self.rng.random_range(0..4usize);
            let (len, deep) = (self.walls[w].length, if w < 2 { ly } else { lx });
            let (s, l) = (self.u(0.3, 0.7) * len, self.u(0.3, 0.55) * deep);
            let f = self.walls[w].frame(s, l / 2.0);
            self.part(&f, [0.0, 0.0, h / 2.0], [0.05, l / 2.0, h / 2.0]);
            self.footprints.push(Footprint { center: (f.origin.x, f.origin.y), half: (0.05, l / 2.0), yaw: f.yaw });
        }
    }

    /// Finds a collision-free frame for a footprint of half size `(hx, hy)`.
    pub(super) fn place(&mut self, hx: f64, hy: f64, against_wall: bool) -> Option<Frame> {
        let (lx, ly, _) = self.size;
        let margin = 0.05;
        for _ in 0..40 {
            let f = if against_wall {
                // back (+y) against a wall, a little off it, slight angle jitter
                let w = self.rng.random_range(0..4usize);
                let len = self.walls[w].length;
                if len < 2.0 * (hx + margin) {
                    continue;
                }
                let s = self.u(hx + margin, len - hx - margin);
                let jitter = self.u(-0.04, 0.04);
                let off = hy + hx * jitter.abs() + self.u(0.01, 0.05);
                let mut f = self.walls[w].frame(s, off);
                f.yaw += jitter;
                f
            } else {
                // free-standing: any yaw, fully inside the room
                let yaw = self.u(0.0, TAU);
                let ex = hx * yaw.cos().abs() + hy * yaw.sin().abs() + margin;
                let ey = hx * yaw.sin().abs() + hy * yaw.cos().abs() + margin;
                if lx < 2.0 * ex || ly < 2.0 * ey {
                    continue;
                }
                Frame { origin: Point3::new(self.u(ex, lx - ex), self.u(ey, ly - ey), 0.0), yaw }
            };
            let fp = Footprint { center: (f.origin.x, f.origin.y), half: (hx, hy), yaw: f.yaw };
            if !self.footprints.iter().any(|o| o.overlaps(&fp, margin)) {
                self.footprints.push(fp);
                return Some(f);
            }
        }
        None
    }

    /// Picture, door, radiator or wall shelf on a random wall.
    fn wall_item(&mut self) {
        let h = self.size.2;
        let w = self.rng.random_range(0..4usize);
        let len = self.walls[w].length;
        // (width, proud depth, bottom, height) per kind
        let (iw, depth, z0, ih) = match self.rng.random_range(0..4u8) {
            0 => (self.u(0.3, 1.2), self.u(0.02, 0.05), self.u(1.0, 1.5), self.u(0.3, 0.9)),
            1 => (self.u(0.8, 1.0), self.u(0.02, 0.05), 0.0, self.u(2.0, 2.1).min(h - 0.2)),
            2 => (self.u(0.6, 1.4), self.u(0.08, 0.12), self.u(0.1, 0.2), self.u(0.4, 0.6)),
            _ => (self.u(0.6, 1.2), self.u(0.15, 0.25), self.u(1.2, 1.8), 0.03),
        };
        if len < iw + 0.2 || z0 + ih > h - 0.05 {
            return;
        }
        let s = self.u(iw / 2.0 + 0.1, len - iw / 2.0 - 0.1);
        let f = self.walls[w].frame(s, 0.0);
        self.part(&f, [0.0, -depth / 2.0, z0 + ih / 2.0], [iw / 2.0, depth / 2.0, ih / 2.0]);
        if ih < 0.05 {
            // wall shelf: things can stand on it
            self.support(&f, [0.0, -depth / 2.0, z0 + ih], (iw / 2.0 - 0.02, depth / 2.0 - 0.02), 0.3);
        }
    }

    /// Small box or cylinder on a random support surface or on the floor.
    fn clutter(&mut self) {
        let (lx, ly, _) = self.size;
        let on_floor = self.supports.is_empty() || self.rng.random_bool(0.2);
        let (frame, center, half, headroom) = if on_floor {
            let f = Frame { origin: Point3::origin(), yaw: 0.0 };
            (f, Vector3::new(lx / 2.0, ly / 2.0, 0.0), (lx / 2.0 - 0.2, ly / 2.0 - 0.2), 0.5)
        } else {
            let s = &self.supports[self.rng.random_range(0..self.supports.len())];
            (s.frame, s.center, s.half, s.headroom)
        };
        // object size clipped to the support
        let sx = self.u(0.04, 0.35).min(half.0 * 2.0);
        let sy = self.u(0.04, 0.35).min(half.1 * 2.0);
        let sz = self.u(0.03, 0.4).min(headroom - 0.01);
        // turn it a little on the surface unless the turned footprint no longer fits
        let mut turn = self.u(-PI / 6.0, PI / 6.0);
        let extent = |a: f64| {
            (sx / 2.0 * a.cos().abs() + sy / 2.0 * a.sin().abs(), sx / 2.0 * a.sin().abs() + sy / 2.0 * a.cos().abs())
        };
        if extent(turn).0 > half.0 || extent(turn).1 > half.1 {
            turn = 0.0;
        }
        let (ex, ey) = extent(turn);
        let x = center.x + self.u(-(half.0 - ex), half.0 - ex);
        let y = center.y + self.u(-(half.1 - ey), half.1 - ey);
        let p = frame.at(Vector3::new(x, y, center.z));
        if self.rng.random_bool(0.35) {
            // cup, bottle or vase
            let r = sx.min(sy) / 2.0;
            self.prims.push(Cylinder::standing(p.x, p.y, p.z, p.z + sz, r).into());
        } else {
            // book, box or monitor
            let yaw = frame.yaw + turn;
            let b = OrientedBox::with_yaw(
                Point3::new(p.x, p.y, p.z + sz / 2.0),
                Vector3::new(sx / 2.0, sy / 2.0, sz / 2.0),
                yaw,
            );
            self.prims.push(b.into());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rooms_are_deterministic_and_varied() {
        let s = RoomSettings::default();
        let (a, b, c) = (Scene::room(1, &s), Scene::room(1, &s), Scene::room(2, &s));
        let (a, b, c) = (a.expect("room"), b.expect("room"), c.expect("room"));
        assert_eq!(a, b);
        assert_ne!(a, c);
        // shell + skirting + furniture parts + clutter: far more than an empty box
        assert!(a.primitives().len() > 40, "only {} primitives", a.primitives().len());
        let boxes = a.primitives().iter().filter(|p| matches!(p, Primitive::Box(_))).count();
        let cyls = c.primitives().iter().chain(a.primitives()).filter(|p| matches!(p, Primitive::Cylinder(_))).count();
        assert!(boxes > 20 && cyls > 0);
    }

    #[test]
    fn room_stays_inside_its_walls() {
        let s = RoomSettings::default();
        for seed in 0..5 {
            let r = Scene::room(seed, &s).expect("room");
            let (lo, hi) = r.bounds().expect("bounded");
            assert!(lo.x > -0.02 && lo.y > -0.02 && lo.z > -0.02, "{lo:?}");
            assert!(hi.x < 7.02 && hi.y < 7.02 && hi.z < 3.02, "{hi:?}");
        }
    }

    #[test]
    fn bad_room_settings_are_rejected() {
        let bad = [
            RoomSettings { size_x: (5.0, 3.0), ..Default::default() },
            RoomSettings { height: (f64::NAN, 3.0), ..Default::default() },
            RoomSettings { size_y: (0.5, 1.0), ..Default::default() },
            RoomSettings { partition_probability: 1.5, ..Default::default() },
            RoomSettings { clutter: usize::MAX, ..Default::default() },
        ];
        for s in bad {
            assert!(matches!(Scene::room(0, &s), Err(SynthError::InvalidSettings(_))), "{s:?}");
        }
    }
}
