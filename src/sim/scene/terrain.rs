//! The ground of the realistic model: a height field that is a sum of plane waves (a
//! gentle grade of hundreds of metres, undulations of tens of metres, a few centimetres
//! of roughness) plus a road crown (the carriageway falls off to both sides), fixed in
//! the world so that it moves past the sensor like real ground does.

use std::f64::consts::TAU;

use crate::rng::SplitMix64;

/// One plane wave `amp * sin(k . p + phase)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Wave {
    /// Wave vector `[kx, ky]`, radians per metre.
    pub k: [f64; 2],
    /// Phase, radians.
    pub phase: f64,
    /// Amplitude, metres.
    pub amp: f64,
}

/// Bands of the height field: (count, wavelength range m, slope or amplitude range).
/// Grades are drawn by slope (`amp = slope * wavelength / 2 pi`), the rest by amplitude.
const GRADE: (usize, (f64, f64), (f64, f64)) = (2, (400.0, 900.0), (0.006, 0.014));
const UNDULATION: (usize, (f64, f64), (f64, f64)) = (3, (25.0, 70.0), (0.02, 0.05));
const ROUGHNESS: (usize, (f64, f64), (f64, f64)) = (5, (1.5, 6.0), (0.004, 0.012));
/// Cross slope of the crown at the carriageway's edge (2%, a common design value).
pub const CROWN_SLOPE: f64 = 0.02;

/// The world's ground: `height(x, y) = sum of waves + crown(lateral)`.
#[derive(Clone, Debug, PartialEq)]
pub struct Terrain {
    /// The waves, the grade first (their number is `grade_waves`).
    pub waves: Vec<Wave>,
    /// How many leading waves are the long-wavelength grade.
    pub grade_waves: usize,
    /// Half-width of the crowned carriageway, metres (0: no crown).
    pub crown_half_width: f64,
}

impl Terrain {
    /// A random ground for drive `seed` (its own stream, so the street is unchanged).
    pub fn generate(seed: u64, crown_half_width: f64) -> Self {
        let mut rng = SplitMix64::stream(seed, "terrain");
        let mut waves = Vec::new();
        for (band, (n, lambda, size)) in [GRADE, UNDULATION, ROUGHNESS].into_iter().enumerate() {
            for _ in 0..n {
                let l = rng.range(lambda.0, lambda.1);
                let dir = rng.range(0.0, TAU);
                let s = rng.range(size.0, size.1);
                let amp = if band == 0 { s * l / TAU } else { s };
                let k = TAU / l;
                waves.push(Wave {
                    k: [k * dir.cos(), k * dir.sin()],
                    phase: rng.range(0.0, TAU),
                    amp,
                });
            }
        }
        Self {
            waves,
            grade_waves: GRADE.0,
            crown_half_width,
        }
    }

    /// The waves' height at world `(x, y)` (no crown).
    pub fn waves_at(&self, x: f64, y: f64) -> f64 {
        self.waves
            .iter()
            .map(|w| w.amp * (w.k[0] * x + w.k[1] * y + w.phase).sin())
            .sum()
    }

    /// Gradient of the grade and the undulations at `(x, y)`: the slope a car's
    /// wheelbase feels (it rides over the roughness).
    pub fn attitude_gradient(&self, x: f64, y: f64) -> [f64; 2] {
        let mut g = [0.0, 0.0];
        for w in &self.waves[..(GRADE.0 + UNDULATION.0).min(self.waves.len())] {
            let c = w.amp * (w.k[0] * x + w.k[1] * y + w.phase).cos();
            g[0] += c * w.k[0];
            g[1] += c * w.k[1];
        }
        g
    }

    /// Slope of the crown `lateral` metres left of the centreline, `d crown / d lateral`.
    pub fn crown_slope(&self, lateral: f64) -> f64 {
        let w = self.crown_half_width;
        if w <= 0.0 || lateral.abs() >= w {
            0.0
        } else {
            -CROWN_SLOPE * lateral / w
        }
    }

    /// Height of the crown `lateral` metres from the centreline.
    pub fn crown(&self, lateral: f64) -> f64 {
        crown(self.crown_half_width, lateral)
    }
}

/// A parabolic crown: 0 on the centreline, falling to `-CROWN_SLOPE * w / 2` at the
/// edge `w` (where its slope is `CROWN_SLOPE`), flat beyond.
pub fn crown(w: f64, lateral: f64) -> f64 {
    if w <= 0.0 {
        return 0.0;
    }
    let l = lateral.abs().min(w);
    -CROWN_SLOPE * l * l / (2.0 * w)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn terrain_is_deterministic_gentle_and_not_flat() {
        let t = Terrain::generate(7, 9.5);
        assert_eq!(t, Terrain::generate(7, 9.5));
        assert_ne!(t, Terrain::generate(8, 9.5));
        // Slopes along a 1 km line: a grade of at most a few percent, never flat.
        let h: Vec<f64> = (0..1000)
            .map(|i| t.waves_at(i as f64, 0.3 * i as f64))
            .collect();
        let max_step = h
            .windows(2)
            .map(|w| (w[1] - w[0]).abs())
            .fold(0.0, f64::max);
        assert!(max_step < 0.06, "{max_step} m per metre");
        let span =
            h.iter().cloned().fold(f64::MIN, f64::max) - h.iter().cloned().fold(f64::MAX, f64::min);
        assert!(span > 0.3, "only {span} m of relief over 1 km");
        assert_eq!(crown(9.5, 0.0), 0.0);
        assert!((crown(9.5, 20.0) + 0.095).abs() < 1e-12);
    }
}
