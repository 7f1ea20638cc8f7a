//! KISS-ICP's adaptive correspondence threshold: the root mean square of the model
//! deviation (how far the registration moved the constant-velocity guess), measured as
//! the displacement of a point at `max_range` (`|t| + 2 max_range sin(angle / 2)`), over
//! the frames that moved more than `min_motion`, starting from `initial` as one sample.

use super::se3::Pose;

/// Running estimate of the correspondence threshold.
#[derive(Clone, Debug)]
pub struct AdaptiveThreshold {
    min_motion: f64,
    max_range: f64,
    sse: f64,
    samples: u64,
}

impl AdaptiveThreshold {
    /// Starts at `initial` metres.
    pub fn new(initial: f64, min_motion: f64, max_range: f64) -> Self {
        AdaptiveThreshold {
            min_motion,
            max_range,
            sse: initial * initial,
            samples: 1,
        }
    }

    /// The current threshold sigma in metres (correspondences are kept within 3 sigma).
    pub fn sigma(&self) -> f64 {
        (self.sse / self.samples as f64).sqrt()
    }

    /// Adds one frame's model deviation `guess^-1 * estimate`.
    pub fn update(&mut self, deviation: &Pose) {
        let err =
            deviation.translation_norm() + 2.0 * self.max_range * (deviation.angle() / 2.0).sin();
        if err > self.min_motion {
            self.sse += err * err;
            self.samples += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn threshold_is_rms_of_moving_frames() {
        let mut t = AdaptiveThreshold::new(2.0, 0.1, 100.0);
        assert_eq!(t.sigma(), 2.0);
        // Below min_motion: ignored.
        t.update(&Pose::exp(&[0.05, 0.0, 0.0, 0.0, 0.0, 0.0]));
        assert_eq!(t.sigma(), 2.0);
        // 1 m: sqrt((4 + 1) / 2).
        t.update(&Pose::exp(&[1.0, 0.0, 0.0, 0.0, 0.0, 0.0]));
        assert!((t.sigma() - 2.5f64.sqrt()).abs() < 1e-15);
        // A rotation of 0.01 rad is 2 * 100 * sin(0.005) m at max range.
        let mut r = AdaptiveThreshold::new(0.0, 0.1, 100.0);
        r.update(&Pose::exp(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.01]));
        let want = 200.0 * 0.005f64.sin();
        assert!((r.sigma() - want / 2f64.sqrt()).abs() < 1e-12);
    }
}
