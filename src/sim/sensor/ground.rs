//! The ground of a [`LocalScene`](super::LocalScene) in the sensor frame: a height field
//! (plane waves plus a road crown along a centreline polyline) and the intersection of
//! a beam with it.

/// One plane wave `amp * sin(k . p + phase)` of the height field, sensor frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LocalWave {
    /// Wave vector, radians per metre.
    pub k: [f64; 2],
    /// Phase at the sensor origin, radians.
    pub phase: f64,
    /// Amplitude, metres.
    pub amp: f64,
}

/// A height field `z = base + sum of waves + crown(distance to the centreline)` in the
/// sensor frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LocalTerrain {
    /// Constant term: the world datum's height in the sensor frame.
    pub base: f64,
    /// The waves; the first `grade_waves` are the long ones used for the first guess.
    pub waves: Vec<LocalWave>,
    /// How many leading waves are long (grade).
    pub grade_waves: usize,
    /// The road centreline sampled every few metres, sensor frame (empty: no crown).
    pub centreline: Vec<[f64; 2]>,
    /// Index of the centreline sample nearest the sensor.
    pub centre_index: usize,
    /// Half-width of the crowned carriageway, metres.
    pub crown_half_width: f64,
}

/// Newton steps per ground intersection, at most.
const NEWTON_STEPS: usize = 8;

impl LocalTerrain {
    /// The waves' height and gradient at `(x, y)`, over waves `from..`.
    fn waves(&self, x: f64, y: f64, to: usize) -> (f64, [f64; 2]) {
        let (mut h, mut g) = (0.0, [0.0, 0.0]);
        for w in &self.waves[..to] {
            let (s, c) = (w.k[0] * x + w.k[1] * y + w.phase).sin_cos();
            h += w.amp * s;
            g[0] += w.amp * c * w.k[0];
            g[1] += w.amp * c * w.k[1];
        }
        (h, g)
    }

    /// Distance from `p` to the centreline polyline, searched from sample `hint` (updated)
    /// downhill: the polyline is smooth and the callers' points move little between calls.
    pub fn lateral(&self, p: [f64; 2], hint: &mut usize) -> f64 {
        let c = &self.centreline;
        if c.len() < 2 {
            return f64::INFINITY;
        }
        let d2 = |i: usize| (c[i][0] - p[0]).powi(2) + (c[i][1] - p[1]).powi(2);
        let mut i = (*hint).min(c.len() - 1);
        loop {
            if i + 1 < c.len() && d2(i + 1) < d2(i) {
                i += 1;
            } else if i > 0 && d2(i - 1) < d2(i) {
                i -= 1;
            } else {
                break;
            }
        }
        *hint = i;
        let seg = |a: usize| {
            let (ax, ay) = (c[a][0], c[a][1]);
            let (dx, dy) = (c[a + 1][0] - ax, c[a + 1][1] - ay);
            let len2 = (dx * dx + dy * dy).max(1e-12);
            let t = (((p[0] - ax) * dx + (p[1] - ay) * dy) / len2).clamp(0.0, 1.0);
            (ax + t * dx - p[0]).hypot(ay + t * dy - p[1])
        };
        let mut best = seg(i.min(c.len() - 2));
        if i > 0 {
            best = best.min(seg(i - 1));
        }
        best
    }

    /// Ground height at `(x, y)` (crown searched from `hint`).
    pub fn height(&self, x: f64, y: f64, hint: &mut usize) -> f64 {
        let crown = crate::sim::scene::crown(self.crown_half_width, self.lateral([x, y], hint));
        self.base + self.waves(x, y, self.waves.len()).0 + crown
    }

    /// Lower bound of the ground height anywhere (the crown only lowers it).
    pub fn height_floor(&self, x: f64, y: f64) -> f64 {
        self.base + self.waves(x, y, self.waves.len()).0
            - crate::sim::scene::CROWN_SLOPE * self.crown_half_width / 2.0
    }

    /// Where a beam from the origin along `(cos * ux, cos * uy, sin)` (`tan` its slope)
    /// meets the ground: `(horizontal distance, unit normal)`, or `None` when it points
    /// above the ground's tangent plane. Newton's method on `rho * tan - h(rho)`, the
    /// crown taken at the first estimate (it changes by well under a millimetre over the
    /// last steps).
    pub fn intersect(
        &self,
        tan: f64,
        ux: f64,
        uy: f64,
        hint: &mut usize,
    ) -> Option<(f64, [f64; 3])> {
        let (h0, g0) = self.waves(0.0, 0.0, self.grade_waves);
        let slope0 = g0[0] * ux + g0[1] * uy;
        let mut h_base = self.base + h0;
        let denom = tan - slope0;
        if denom >= -1e-6 || h_base >= 0.0 {
            return None;
        }
        let mut rho = h_base / denom;
        let mut crown = 0.0;
        let all = self.waves.len();
        for step in 0..NEWTON_STEPS {
            let (x, y) = (rho * ux, rho * uy);
            if step == 1 {
                crown = crate::sim::scene::crown(self.crown_half_width, self.lateral([x, y], hint));
            }
            let (h, g) = self.waves(x, y, all);
            h_base = self.base + h + crown;
            let f = rho * tan - h_base;
            let df = tan - (g[0] * ux + g[1] * uy);
            if f.abs() < 1e-4 || df >= -1e-6 {
                break;
            }
            let next = rho - f / df;
            rho = next.clamp(0.7 * rho, 1.3 * rho);
        }
        let (_, g) = self.waves(rho * ux, rho * uy, all);
        let n = [-g[0], -g[1], 1.0];
        let l = (n[0] * n[0] + n[1] * n[1] + 1.0).sqrt();
        (rho > 0.0).then_some((rho, [n[0] / l, n[1] / l, n[2] / l]))
    }
}
