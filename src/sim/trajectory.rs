//! The road centreline and the ego car's motion along it.
//!
//! The road is a planar curve given by its curvature as a function of arc length: long
//! straights joined by turns whose curvature rises and falls as a raised cosine, so the
//! heading is C1-smooth and there are no kinks a real car could not drive. The ego car
//! follows a lane at a fixed lateral offset; its speed tracks a smooth random target
//! profile, limited by a lateral-acceleration bound in turns and by finite acceleration
//! and braking, which is what makes consecutive scans differ the way KITTI's do.

use std::collections::HashMap;

use crate::rng::SplitMix64;

/// Spacing of the centreline samples in metres; fine enough that linear interpolation
/// between samples is exact to well under a millimetre for the radii used here.
const DS: f64 = 0.5;
/// Cell size of the spatial hash used for distance-to-road queries.
const HASH_CELL: f64 = 20.0;

/// Shape of the random road and speed profile for one scenario.
#[derive(Clone, Debug)]
pub(crate) struct RoadProfile {
    /// Straight length between turns, metres.
    pub straight: (f64, f64),
    /// Probability that a straight ends in a turn (otherwise another straight follows).
    pub turn_prob: f64,
    /// Turn angle magnitude in degrees.
    pub turn_deg: (f64, f64),
    /// Turn radius at the apex in metres.
    pub radius: (f64, f64),
    /// The accumulated heading stays within this many degrees of the start, so the road
    /// never turns back on itself (it is monotone along the initial direction).
    pub max_heading_deg: f64,
    /// Cruise speeds the target profile picks from, m/s.
    pub speed: (f64, f64),
    /// Probability that a speed knot is a stop (target speed 0).
    pub stop_prob: f64,
    /// Seconds between speed knots.
    pub knot_dt: (f64, f64),
    /// Lateral acceleration bound in turns, m/s^2.
    pub lat_acc: f64,
    /// Longitudinal acceleration and braking bounds, m/s^2.
    pub acc: f64,
    /// Braking bound, m/s^2.
    pub dec: f64,
}

/// One interpolated point on the centreline.
#[derive(Clone, Copy, Debug)]
pub(crate) struct RoadPoint {
    pub x: f64,
    pub y: f64,
    pub heading: f64,
}

/// A sampled centreline from `s_min` to `s_max` (extrapolated straight beyond).
#[derive(Clone, Debug)]
pub(crate) struct Road {
    s_min: f64,
    x: Vec<f64>,
    y: Vec<f64>,
    heading: Vec<f64>,
    kappa: Vec<f64>,
    /// Segment indices per hash cell, for [`Road::distance`].
    hash: HashMap<(i32, i32), Vec<u32>>,
}

impl Road {
    /// A random road covering arc lengths `[s_min, s_max]` with `s = 0` at the origin
    /// heading along +x. The part before `s = 0` is straight so the first scan starts
    /// on a plain road.
    pub fn generate(rng: &mut SplitMix64, p: &RoadProfile, s_min: f64, s_max: f64) -> Self {
        let n = ((s_max - s_min) / DS).ceil() as usize + 1;
        let mut kappa = vec![0.0; n];
        let i0 = ((-s_min) / DS).round().max(0.0) as usize;
        // Lay out straights and turns from s = 0 forward.
        let mut i = i0 + (rng.range(p.straight.0, p.straight.1) / DS) as usize;
        let mut net = 0.0f64;
        let max_h = p.max_heading_deg.to_radians();
        while i < n {
            if rng.chance(p.turn_prob) {
                let mut angle = rng.range(p.turn_deg.0, p.turn_deg.1).to_radians() * rng.sign();
                if (net + angle).abs() > max_h {
                    angle = -angle;
                }
                if (net + angle).abs() <= max_h {
                    net += angle;
                    let radius = rng.range(p.radius.0, p.radius.1);
                    // Raised cosine k(u) = k_peak (1 - cos 2 pi u) / 2 over length L has
                    // integral k_peak L / 2, which must equal the turn angle.
                    let len = 2.0 * angle.abs() * radius;
                    let m = (len / DS).ceil().max(2.0) as usize;
                    let k_peak = angle / (m as f64 * DS) * 2.0;
                    for j in 0..m {
                        if i + j >= n {
                            break;
                        }
                        let u = (j as f64 + 0.5) / m as f64;
                        kappa[i + j] = k_peak * 0.5 * (1.0 - (std::f64::consts::TAU * u).cos());
                    }
                    i += m;
                }
            }
            i += (rng.range(p.straight.0, p.straight.1) / DS) as usize;
        }
        // Integrate heading and position (midpoint rule) outward from s = 0.
        let mut x = vec![0.0; n];
        let mut y = vec![0.0; n];
        let mut heading = vec![0.0; n];
        for j in i0 + 1..n {
            let h0 = heading[j - 1];
            let h1 = h0 + 0.5 * (kappa[j - 1] + kappa[j]) * DS;
            let hm = 0.5 * (h0 + h1);
            heading[j] = h1;
            x[j] = x[j - 1] + hm.cos() * DS;
            y[j] = y[j - 1] + hm.sin() * DS;
        }
        for j in (0..i0).rev() {
            x[j] = x[j + 1] - DS;
        }
        let mut road = Self {
            s_min,
            x,
            y,
            heading,
            kappa,
            hash: HashMap::new(),
        };
        road.build_hash();
        road
    }

    fn build_hash(&mut self) {
        for j in 0..self.x.len().saturating_sub(1) {
            let (ax, ay, bx, by) = (self.x[j], self.y[j], self.x[j + 1], self.y[j + 1]);
            let cx0 = (ax.min(bx) / HASH_CELL).floor() as i32;
            let cx1 = (ax.max(bx) / HASH_CELL).floor() as i32;
            let cy0 = (ay.min(by) / HASH_CELL).floor() as i32;
            let cy1 = (ay.max(by) / HASH_CELL).floor() as i32;
            for cx in cx0..=cx1 {
                for cy in cy0..=cy1 {
                    self.hash.entry((cx, cy)).or_default().push(j as u32);
                }
            }
        }
    }

    /// Sample index and fraction for arc length `s`, clamped to the sampled range.
    fn locate(&self, s: f64) -> (usize, f64) {
        let f = (s - self.s_min) / DS;
        let last = self.x.len() - 1;
        if f <= 0.0 {
            (0, 0.0)
        } else if f >= last as f64 {
            (last, 0.0)
        } else {
            let j = f.floor() as usize;
            (j, f - j as f64)
        }
    }

    /// The lowest and highest sampled arc length.
    pub fn s_range(&self) -> (f64, f64) {
        (self.s_min, self.s_min + (self.x.len() - 1) as f64 * DS)
    }

    /// The centreline point at arc length `s` (straight extrapolation outside the range).
    pub fn at(&self, s: f64) -> RoadPoint {
        let (s_lo, s_hi) = self.s_range();
        let (j, f) = self.locate(s);
        let (mut x, mut y, h);
        if f == 0.0 || j + 1 >= self.x.len() {
            x = self.x[j];
            y = self.y[j];
            h = self.heading[j];
        } else {
            x = self.x[j] + f * (self.x[j + 1] - self.x[j]);
            y = self.y[j] + f * (self.y[j + 1] - self.y[j]);
            h = self.heading[j] + f * (self.heading[j + 1] - self.heading[j]);
        }
        let beyond = if s < s_lo {
            s - s_lo
        } else if s > s_hi {
            s - s_hi
        } else {
            0.0
        };
        x += beyond * h.cos();
        y += beyond * h.sin();
        RoadPoint { x, y, heading: h }
    }

    /// The point `lateral` metres to the left of the centreline at `s`, with the road heading.
    pub fn offset(&self, s: f64, lateral: f64) -> RoadPoint {
        let p = self.at(s);
        RoadPoint {
            x: p.x - lateral * p.heading.sin(),
            y: p.y + lateral * p.heading.cos(),
            heading: p.heading,
        }
    }

    /// Curvature (1/m, positive = left) at `s`.
    pub fn curvature(&self, s: f64) -> f64 {
        let (j, _) = self.locate(s);
        self.kappa[j]
    }

    /// Distance from `(px, py)` to the centreline, or `f64::INFINITY` when no sample lies
    /// within `reach` metres (callers only care about nearby road).
    pub fn distance(&self, px: f64, py: f64, reach: f64) -> f64 {
        let c0x = ((px - reach) / HASH_CELL).floor() as i32;
        let c1x = ((px + reach) / HASH_CELL).floor() as i32;
        let c0y = ((py - reach) / HASH_CELL).floor() as i32;
        let c1y = ((py + reach) / HASH_CELL).floor() as i32;
        let mut best = f64::INFINITY;
        for cx in c0x..=c1x {
            for cy in c0y..=c1y {
                let Some(segs) = self.hash.get(&(cx, cy)) else {
                    continue;
                };
                for &j in segs {
                    let j = j as usize;
                    let (ax, ay) = (self.x[j], self.y[j]);
                    let (dx, dy) = (self.x[j + 1] - ax, self.y[j + 1] - ay);
                    let len2 = dx * dx + dy * dy;
                    let t = (((px - ax) * dx + (py - ay) * dy) / len2).clamp(0.0, 1.0);
                    let (qx, qy) = (ax + t * dx - px, ay + t * dy - py);
                    best = best.min((qx * qx + qy * qy).sqrt());
                }
            }
        }
        best
    }
}

/// The ego car's arc length and speed at each frame.
#[derive(Clone, Debug)]
pub(crate) struct EgoTrack {
    /// Arc length along the road at each frame.
    pub s: Vec<f64>,
    /// Speed at each frame, m/s.
    pub v: Vec<f64>,
}

/// The largest cruise speed the profile can ask for: sizes the road before driving it.
pub(crate) fn max_speed(p: &RoadProfile) -> f64 {
    p.speed.1
}

/// A start from an on-ramp: the car enters at `v0` (m/s) and accelerates at `acc`
/// (m/s^2, instead of the profile's bound) until it reaches the target speed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Launch {
    pub v0: f64,
    pub acc: f64,
}

/// Drives `frames` frames at `rate_hz` along `road` starting at `s = 0`, at the first
/// target speed or, with a `launch`, from its entry speed.
pub(crate) fn drive(
    rng: &mut SplitMix64,
    p: &RoadProfile,
    road: &Road,
    frames: usize,
    rate_hz: f64,
    launch: Option<Launch>,
) -> EgoTrack {
    let duration = frames as f64 / rate_hz;
    // Speed knots: (time, target speed). The first is never a stop so scan 0 moves.
    let mut knots = vec![(0.0, rng.range(p.speed.0, p.speed.1))];
    let mut t = 0.0;
    while t <= duration + 10.0 {
        t += rng.range(p.knot_dt.0, p.knot_dt.1);
        let v = if rng.chance(p.stop_prob) {
            0.0
        } else {
            rng.range(p.speed.0, p.speed.1)
        };
        knots.push((t, v));
    }
    let target = |t: f64| -> f64 {
        let k = knots.partition_point(|&(kt, _)| kt <= t).max(1);
        let (t0, v0) = knots[k - 1];
        let (t1, v1) = knots[k.min(knots.len() - 1)];
        if t1 <= t0 {
            return v0;
        }
        let u = ((t - t0) / (t1 - t0)).clamp(0.0, 1.0);
        v0 + (v1 - v0) * u * u * (3.0 - 2.0 * u)
    };
    // Speed limit along the road: lateral acceleration in turns, then a backward pass so
    // the car can always brake in time for the next turn.
    let (_, s_hi) = road.s_range();
    let n = (s_hi / DS).floor().max(1.0) as usize + 1;
    let mut vlim: Vec<f64> = (0..n)
        .map(|j| {
            let k = road.curvature(j as f64 * DS).abs();
            // 100 m/s stands for "no limit" and keeps the interpolation below finite.
            (p.lat_acc / k.max(1e-9)).sqrt().min(100.0)
        })
        .collect();
    // Plan with 80% of the braking bound: the margin absorbs the discretisation, so the
    // car never brakes harder than `dec`.
    for j in (0..n - 1).rev() {
        let reach = (vlim[j + 1] * vlim[j + 1] + 1.6 * p.dec * DS).sqrt();
        vlim[j] = vlim[j].min(reach);
    }
    // Linear in v^2 between samples (constant deceleration), so the cap is continuous.
    let vlim_at = |s: f64| {
        let f = (s / DS).max(0.0);
        let j = (f.floor() as usize).min(n - 1);
        let (a, b) = (vlim[j], vlim[(j + 1).min(n - 1)]);
        let u = (f - j as f64).min(1.0);
        (a * a + u * (b * b - a * a)).max(0.0).sqrt()
    };

    let dt = 0.01;
    let steps_per_frame = ((1.0 / rate_hz) / dt).round().max(1.0) as usize;
    let dt = 1.0 / rate_hz / steps_per_frame as f64;
    let mut s = 0.0;
    let mut v = launch.map_or(target(0.0), |l| l.v0).min(vlim_at(0.0));
    let mut launching = launch;
    let mut track = EgoTrack {
        s: Vec::with_capacity(frames),
        v: Vec::with_capacity(frames),
    };
    let mut time = 0.0;
    for _ in 0..frames {
        track.s.push(s);
        track.v.push(v);
        for _ in 0..steps_per_frame {
            let want = target(time);
            let acc = match launching {
                Some(l) if v < want => l.acc,
                _ => {
                    launching = None;
                    p.acc
                }
            };
            v += (want - v).clamp(-p.dec * dt, acc * dt);
            v = v.min(vlim_at(s)).max(0.0);
            s += v * dt;
            time += dt;
        }
    }
    track
}

#[cfg(test)]
mod tests {
    use super::*;

    fn profile() -> RoadProfile {
        RoadProfile {
            straight: (40.0, 100.0),
            turn_prob: 0.8,
            turn_deg: (40.0, 90.0),
            radius: (20.0, 40.0),
            max_heading_deg: 90.0,
            speed: (5.0, 14.0),
            stop_prob: 0.1,
            knot_dt: (3.0, 8.0),
            lat_acc: 2.0,
            acc: 2.0,
            dec: 3.0,
        }
    }

    #[test]
    fn road_is_continuous_and_bounded_in_heading() {
        let mut rng = SplitMix64::new(3);
        let road = Road::generate(&mut rng, &profile(), -100.0, 2000.0);
        let mut prev = road.at(-100.0);
        let mut s = -99.0;
        while s < 2000.0 {
            let p = road.at(s);
            let step = ((p.x - prev.x).powi(2) + (p.y - prev.y).powi(2)).sqrt();
            assert!((step - 1.0).abs() < 1e-3, "step {step} at {s}");
            assert!(p.heading.abs() <= 90f64.to_radians() + 1e-6);
            prev = p;
            s += 1.0;
        }
        let p = road.offset(0.0, 3.0);
        assert!((p.y - 3.0).abs() < 1e-9 && p.x.abs() < 1e-9);
        assert!(road.distance(10.0, 4.0, 10.0) - 4.0 < 1e-6);
    }

    #[test]
    fn ego_respects_limits() {
        let p = profile();
        let mut rng = SplitMix64::new(5);
        let road = Road::generate(&mut rng, &p, -100.0, 3000.0);
        let track = drive(&mut rng, &p, &road, 600, 10.0, None);
        for w in track.v.windows(2) {
            let a = (w[1] - w[0]) * 10.0;
            assert!(a <= p.acc + 1e-6 && a >= -p.dec - 1e-6, "accel {a}");
        }
        for (s, v) in track.s.iter().zip(&track.v) {
            let lat = v * v * road.curvature(*s).abs();
            assert!(lat <= p.lat_acc * 1.05 + 1e-6, "lateral {lat} at {s}");
        }
        assert!(track.s.windows(2).all(|w| w[1] >= w[0]));
    }

    #[test]
    fn launch_enters_at_its_speed_and_merges_at_its_rate() {
        let p = RoadProfile {
            turn_prob: 0.0,
            speed: (22.0, 30.0),
            stop_prob: 0.0,
            acc: 1.0,
            ..profile()
        };
        let mut rng = SplitMix64::new(9);
        let road = Road::generate(&mut rng, &p, -100.0, 3000.0);
        let launch = Launch { v0: 10.0, acc: 1.5 };
        let track = drive(&mut rng, &p, &road, 200, 10.0, Some(launch));
        assert_eq!(track.v[0], 10.0);
        let a: Vec<f64> = track.v.windows(2).map(|w| (w[1] - w[0]) * 10.0).collect();
        // Faster than the profile's bound while merging, never faster than the launch's.
        assert!(a[..20].iter().all(|&a| a > 1.4 && a <= 1.5 + 1e-9), "{a:?}");
        assert!(a.iter().all(|&a| a <= 1.5 + 1e-9));
        assert!(track.v[199] > 21.0, "still merging at {} m/s", track.v[199]);
    }
}
