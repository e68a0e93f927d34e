//! Furniture catalogue: tables, desks, chairs, shelves, beds, cabinets, sofas, columns, bins, lamps.

use rand::RngExt;

use super::room::Builder;

/// Furniture categories, drawn with weights.
#[derive(Clone, Copy)]
enum Kind {
    Table,
    Desk,
    Chair,
    Shelf,
    Bed,
    Cabinet,
    Sofa,
    Column,
    Bin,
    Lamp,
}

/// Kinds with their relative frequency.
const KINDS: [(Kind, u32); 10] = [
    (Kind::Table, 3),
    (Kind::Desk, 2),
    (Kind::Chair, 3),
    (Kind::Shelf, 3),
    (Kind::Bed, 1),
    (Kind::Cabinet, 3),
    (Kind::Sofa, 1),
    (Kind::Column, 1),
    (Kind::Bin, 2),
    (Kind::Lamp, 1),
];

impl Builder<'_> {
    /// Draws a furniture kind by weight and builds it.
    pub(super) fn furniture(&mut self) {
        let total: u32 = KINDS.iter().map(|k| k.1).sum();
        let mut pick = self.rng.random_range(0..total);
        let mut kind = Kind::Table;
        for (k, w) in KINDS {
            if pick < w {
                kind = k;
                break;
            }
            pick -= w;
        }
        match kind {
            Kind::Table => self.table(false),
            Kind::Desk => self.table(true),
            Kind::Chair => self.chair(),
            Kind::Shelf => self.shelf(),
            Kind::Bed => self.bed(),
            Kind::Cabinet => self.cabinet(),
            Kind::Sofa => self.sofa(),
            Kind::Column => self.column(),
            Kind::Bin => self.bin(),
            Kind::Lamp => self.lamp(),
        }
    }

    /// Table (top and four legs) or desk (against a wall, with a drawer unit).
    fn table(&mut self, desk: bool) {
        let (w, d, ht) = (self.u(0.8, 1.8), self.u(0.6, 1.0), self.u(0.7, 0.78));
        let wall = desk || self.rng.random_bool(0.3);
        let Some(f) = self.place(w / 2.0, d / 2.0, wall) else {
            return;
        };
        let (leg, round) = (self.u(0.02, 0.04), self.rng.random_bool(0.3));
        self.part(&f, [0.0, 0.0, ht - 0.02], [w / 2.0, d / 2.0, 0.02]);
        for (sx, sy) in [(-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0)] {
            let (x, y) = (sx * (w / 2.0 - 0.06), sy * (d / 2.0 - 0.06));
            if round {
                self.post(&f, [x, y], [0.0, ht - 0.04], leg);
            } else {
                self.part(&f, [x, y, (ht - 0.04) / 2.0], [leg, leg, (ht - 0.04) / 2.0]);
            }
        }
        if desk {
            let side = if self.rng.random_bool(0.5) { 1.0 } else { -1.0 };
            self.part(&f, [side * (w / 2.0 - 0.24), 0.0, (ht - 0.04) / 2.0], [0.2, d / 2.0 - 0.04, (ht - 0.04) / 2.0]);
        }
        self.support(&f, [0.0, 0.0, ht], (w / 2.0 - 0.05, d / 2.0 - 0.05), 0.45);
    }

    /// Chair: seat, legs and backrest.
    fn chair(&mut self) {
        let (s, seat, back) = (self.u(0.4, 0.5), self.u(0.42, 0.48), self.u(0.35, 0.5));
        let Some(f) = self.place(s / 2.0, s / 2.0, false) else {
            return;
        };
        self.part(&f, [0.0, 0.0, seat - 0.02], [s / 2.0, s / 2.0, 0.02]);
        for (sx, sy) in [(-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0)] {
            self.part(
                &f,
                [sx * (s / 2.0 - 0.03), sy * (s / 2.0 - 0.03), (seat - 0.04) / 2.0],
                [0.015, 0.015, (seat - 0.04) / 2.0],
            );
        }
        self.part(&f, [0.0, s / 2.0 - 0.015, seat + back / 2.0], [s / 2.0, 0.015, back / 2.0]);
    }

    /// Bookshelf: sides, back, boards and blocks of books.
    fn shelf(&mut self) {
        let (w, d, ht) = (self.u(0.6, 1.2), self.u(0.28, 0.4), self.u(1.2, 2.0));
        let Some(f) = self.place(w / 2.0, d / 2.0, true) else {
            return;
        };
        let t = 0.02;
        for sx in [-1.0, 1.0] {
            self.part(&f, [sx * (w / 2.0 - t / 2.0), 0.0, ht / 2.0], [t / 2.0, d / 2.0, ht / 2.0]);
        }
        self.part(&f, [0.0, d / 2.0 - 0.01, ht / 2.0], [w / 2.0 - t, 0.01, ht / 2.0]);
        let n = self.rng.random_range(3..=5usize);
        let gap = (ht - 0.07) / n as f64;
        let inner = w / 2.0 - t;
        for k in 0..=n {
            let z = 0.05 + k as f64 * gap;
            self.part(&f, [0.0, 0.0, z], [inner, d / 2.0 - 0.02, 0.01]);
            if k == n {
                break;
            }
            // a few blocks of books leaning on the back
            let mut x = -inner + self.u(0.0, 0.1);
            while x < inner - 0.06 && self.rng.random_bool(0.8) {
                let bw = self.u(0.05, 0.3).min(inner - x);
                let (bh, bd) = (self.u(0.15, 0.9) * (gap - 0.03), self.u(0.15, d - 0.06));
                self.part(
                    &f,
                    [x + bw / 2.0, d / 2.0 - 0.02 - bd / 2.0, z + 0.01 + bh / 2.0],
                    [bw / 2.0, bd / 2.0, bh / 2.0],
                );
                x += bw + self.u(0.01, 0.25);
            }
        }
        self.support(&f, [0.0, 0.0, ht - 0.01], (inner - 0.02, d / 2.0 - 0.04), 0.4);
    }

    /// Bed: base, mattress, headboard, pillows and blanket.
    fn bed(&mut self) {
        let (w, l) = (self.u(0.9, 1.8), self.u(1.9, 2.1));
        let Some(f) = self.place(w / 2.0, l / 2.0, true) else {
            return;
        };
        self.part(&f, [0.0, 0.0, 0.15], [w / 2.0, l / 2.0, 0.15]);
        self.part(&f, [0.0, -0.02, 0.38], [w / 2.0 - 0.03, l / 2.0 - 0.05, 0.08]);
        let hb = self.u(0.9, 1.2);
        self.part(&f, [0.0, l / 2.0 - 0.03, hb / 2.0], [w / 2.0 + 0.02, 0.03, hb / 2.0]);
        let pillows = if w > 1.3 { [-w / 4.0, w / 4.0].to_vec() } else { vec![0.0] };
        let pw = (w / pillows.len() as f64) / 2.0 - 0.08;
        for px in pillows {
            self.part(&f, [px, l / 2.0 - 0.32, 0.51], [pw, 0.18, 0.05]);
        }
        self.part(&f, [0.0, -l / 6.0, 0.47], [w / 2.0 - 0.01, l / 3.0, 0.02]);
    }

    /// Cabinet: body on a plinth with door handles.
    fn cabinet(&mut self) {
        let (w, d, ht) = (self.u(0.4, 1.2), self.u(0.35, 0.6), self.u(0.5, 1.2));
        let wall = self.rng.random_bool(0.8);
        let Some(f) = self.place(w / 2.0, d / 2.0, wall) else {
            return;
        };
        self.part(&f, [0.0, 0.0, 0.05 + (ht - 0.05) / 2.0], [w / 2.0, d / 2.0, (ht - 0.05) / 2.0]);
        self.part(&f, [0.0, 0.02, 0.025], [w / 2.0 - 0.03, d / 2.0 - 0.03, 0.025]);
        let doors = if w > 0.7 { [-0.04, 0.04].to_vec() } else { vec![w / 2.0 - 0.06] };
        for hx in doors {
            self.part(&f, [hx, -d / 2.0 - 0.012, ht * 0.75], [0.01, 0.012, 0.06]);
        }
        self.support(&f, [0.0, 0.0, ht], (w / 2.0 - 0.03, d / 2.0 - 0.03), 0.5);
    }

    /// Sofa: base, backrest, arms and seat cushions.
    fn sofa(&mut self) {
        let (w, d) = (self.u(1.4, 2.2), self.u(0.8, 0.95));
        let Some(f) = self.place(w / 2.0, d / 2.0, true) else {
            return;
        };
        self.part(&f, [0.0, 0.0, 0.2], [w / 2.0, d / 2.0, 0.2]);
        self.part(&f, [0.0, d / 2.0 - 0.1, 0.62], [w / 2.0, 0.1, 0.22]);
        for sx in [-1.0, 1.0] {
            self.part(&f, [sx * (w / 2.0 - 0.09), -0.05, 0.52], [0.09, d / 2.0 - 0.05, 0.12]);
        }
        let n = self.rng.random_range(2..=3usize);
        let cw = (w - 0.18) / n as f64;
        for i in 0..n {
            let x = -w / 2.0 + 0.09 + cw * (i as f64 + 0.5);
            self.part(&f, [x, -0.08, 0.45], [cw / 2.0 - 0.01, d / 2.0 - 0.15, 0.05]);
        }
    }

    /// Floor-to-ceiling column, round or square.
    fn column(&mut self) {
        let (r, h) = (self.u(0.12, 0.3), self.size.2);
        let wall = self.rng.random_bool(0.5);
        let Some(f) = self.place(r, r, wall) else {
            return;
        };
        if self.rng.random_bool(0.5) {
            self.post(&f, [0.0, 0.0], [0.0, h], r);
        } else {
            self.part(&f, [0.0, 0.0, h / 2.0], [r, r, h / 2.0]);
        }
    }

    /// Waste bin or planter: short cylinder.
    fn bin(&mut self) {
        let (r, h) = (self.u(0.12, 0.25), self.u(0.3, 0.6));
        let Some(f) = self.place(r, r, false) else {
            return;
        };
        self.post(&f, [0.0, 0.0], [0.0, h], r);
    }

    /// Floor lamp: base, pole and shade.
    fn lamp(&mut self) {
        let (h, r) = (self.u(1.3, 1.7), self.u(0.15, 0.25));
        let Some(f) = self.place(r, r, false) else {
            return;
        };
        self.post(&f, [0.0, 0.0], [0.0, 0.03], 0.15);
        self.post(&f, [0.0, 0.0], [0.03, h], 0.015);
        self.post(&f, [0.0, 0.0], [h, h + 0.25], r);
    }
}
