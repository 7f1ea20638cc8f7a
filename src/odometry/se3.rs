//! Rigid motions in f64: [`Pose`] (rotation matrix + translation), composition, inverse,
//! the exponential map of a 6-vector (translation first, then rotation) and the angle of
//! a rotation.

/// A rigid motion `x -> R x + t` in f64.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Rotation matrix, row-major.
    pub r: [[f64; 3]; 3],
    /// Translation in metres.
    pub t: [f64; 3],
}

impl Default for Pose {
    fn default() -> Self {
        Pose::IDENTITY
    }
}

impl Pose {
    /// No motion.
    pub const IDENTITY: Pose = Pose {
        r: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        t: [0.0; 3],
    };

    /// From KITTI's 12 numbers (the first three rows of the 4x4 matrix, row-major).
    pub fn from_row_major(m: &[f64; 12]) -> Pose {
        Pose {
            r: [[m[0], m[1], m[2]], [m[4], m[5], m[6]], [m[8], m[9], m[10]]],
            t: [m[3], m[7], m[11]],
        }
    }

    /// KITTI's 12 numbers (the first three rows of the 4x4 matrix, row-major).
    pub fn to_row_major(&self) -> [f64; 12] {
        let (r, t) = (&self.r, &self.t);
        [
            r[0][0], r[0][1], r[0][2], t[0], r[1][0], r[1][1], r[1][2], t[1], r[2][0], r[2][1],
            r[2][2], t[2],
        ]
    }

    /// From the `[[f64; 4]; 3]` layout the simulator reports.
    pub fn from_rows(m: &[[f64; 4]; 3]) -> Pose {
        let mut a = [0.0; 12];
        for (i, row) in m.iter().enumerate() {
            a[4 * i..4 * i + 4].copy_from_slice(row);
        }
        Pose::from_row_major(&a)
    }

    /// `self * o` (apply `o` first, then `self`).
    pub fn compose(&self, o: &Pose) -> Pose {
        let mut r = [[0.0; 3]; 3];
        for (i, row) in r.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = (0..3).map(|k| self.r[i][k] * o.r[k][j]).sum();
            }
        }
        Pose {
            r,
            t: self.apply(o.t),
        }
    }

    /// The inverse motion.
    pub fn inverse(&self) -> Pose {
        let mut r = [[0.0; 3]; 3];
        for (i, row) in r.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = self.r[j][i];
            }
        }
        let t = self.t;
        let mut ti = [0.0; 3];
        for (i, v) in ti.iter_mut().enumerate() {
            *v = -(r[i][0] * t[0] + r[i][1] * t[1] + r[i][2] * t[2]);
        }
        Pose { r, t: ti }
    }

    /// `R p + t`.
    #[inline]
    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        let r = &self.r;
        [
            r[0][0] * p[0] + r[0][1] * p[1] + r[0][2] * p[2] + self.t[0],
            r[1][0] * p[0] + r[1][1] * p[1] + r[1][2] * p[2] + self.t[1],
            r[2][0] * p[0] + r[2][1] * p[1] + r[2][2] * p[2] + self.t[2],
        ]
    }

    /// Length of the translation in metres.
    pub fn translation_norm(&self) -> f64 {
        norm(self.t)
    }

    /// Rotation angle in radians (0..pi).
    pub fn angle(&self) -> f64 {
        let tr = self.r[0][0] + self.r[1][1] + self.r[2][2];
        ((tr - 1.0) / 2.0).clamp(-1.0, 1.0).acos()
    }

    /// The exponential map of SE(3): `dx = [rho; phi]` (translation part, rotation
    /// vector), `R = exp(phi^)`, `t = V(phi) rho`.
    pub fn exp(dx: &[f64; 6]) -> Pose {
        let rho = [dx[0], dx[1], dx[2]];
        let phi = [dx[3], dx[4], dx[5]];
        let th2 = phi[0] * phi[0] + phi[1] * phi[1] + phi[2] * phi[2];
        let th = th2.sqrt();
        // Coefficients of I, K, K^2 in R (a, b) and V (c), with Taylor forms near 0.
        let (a, b, c) = if th < 1e-8 {
            (1.0 - th2 / 6.0, 0.5 - th2 / 24.0, 1.0 / 6.0 - th2 / 120.0)
        } else {
            (
                th.sin() / th,
                (1.0 - th.cos()) / th2,
                (th - th.sin()) / (th2 * th),
            )
        };
        let k = hat(phi);
        let k2 = mat_mul(&k, &k);
        let mut r = [[0.0; 3]; 3];
        let mut v = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                let id = if i == j { 1.0 } else { 0.0 };
                r[i][j] = id + a * k[i][j] + b * k2[i][j];
                v[i][j] = id + b * k[i][j] + c * k2[i][j];
            }
        }
        let t = [0, 1, 2].map(|i| v[i][0] * rho[0] + v[i][1] * rho[1] + v[i][2] * rho[2]);
        Pose { r, t }
    }

    /// The same pose with its rotation pulled back onto SO(3): one Newton step of the
    /// polar decomposition, `R (3 I - R^T R) / 2`, which squares the error `R^T R - I`
    /// (1e-14 becomes 1e-28). [`Pose::inverse`] is the transpose, so a matrix that is a
    /// little off SO(3) makes `last^-1 * pose` and the constant-velocity guess
    /// `pose * delta` multiply the error: unchecked it grew 2.4x per scan, from 1e-14 to
    /// 2% by scan 36 of a simulated drive, and the odometry diverged (scan 44-45 of
    /// every 150-scan drive tried) where KISS-ICP, whose Sophus poses keep a unit
    /// quaternion, tracks. The pipeline applies it to every pose and velocity it keeps.
    pub fn orthonormalized(&self) -> Pose {
        let r = &self.r;
        let rtr = mat_mul(&self.inverse().r, r); // R^T R: the inverse's rotation is R^T
        let mut c = [[0.0; 3]; 3];
        for (i, row) in c.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = (if i == j { 3.0 } else { 0.0 } - rtr[i][j]) / 2.0;
            }
        }
        Pose {
            r: mat_mul(r, &c),
            t: self.t,
        }
    }
}

/// The skew-symmetric matrix of `v` (`hat(v) x = v x x`).
pub(crate) fn hat(v: [f64; 3]) -> [[f64; 3]; 3] {
    [[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]]
}

fn mat_mul(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut r = [[0.0; 3]; 3];
    for (i, row) in r.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    r
}

/// Euclidean length.
#[inline]
pub(crate) fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orthonormalized_squares_the_error() {
        let mut p = Pose::exp(&[1.0, -2.0, 0.5, 0.1, -0.2, 0.3]);
        p.r[0][1] += 1e-6;
        let off = |p: &Pose| {
            let mut m = 0.0f64;
            for i in 0..3 {
                for j in 0..3 {
                    let s: f64 = (0..3).map(|k| p.r[k][i] * p.r[k][j]).sum();
                    m = m.max((s - if i == j { 1.0 } else { 0.0 }).abs());
                }
            }
            m
        };
        assert!(off(&p) > 5e-7);
        let q = p.orthonormalized();
        assert!(off(&q) < 1e-11, "{}", off(&q));
        assert_eq!(q.t, p.t);
        // A rotation already on SO(3) stays where it is (to rounding).
        let e = Pose::exp(&[0.0, 0.0, 0.0, 0.3, 0.1, -0.2]);
        let f = e.orthonormalized();
        for i in 0..3 {
            for j in 0..3 {
                assert!((e.r[i][j] - f.r[i][j]).abs() < 1e-15);
            }
        }
    }

    #[test]
    fn exp_inverse_and_angle() {
        let p = Pose::exp(&[1.0, -2.0, 0.5, 0.1, -0.2, 0.3]);
        let id = p.compose(&p.inverse());
        for i in 0..3 {
            for j in 0..3 {
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((id.r[i][j] - want).abs() < 1e-12);
            }
            assert!(id.t[i].abs() < 1e-12);
        }
        // |phi| = sqrt(0.14): the angle of exp is the length of the rotation vector.
        assert!((p.angle() - 0.14f64.sqrt()).abs() < 1e-12);
        // A pure rotation about z by 90 degrees maps x to y.
        let rz = Pose::exp(&[0.0, 0.0, 0.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2]);
        let y = rz.apply([1.0, 0.0, 0.0]);
        assert!((y[0]).abs() < 1e-15 && (y[1] - 1.0).abs() < 1e-15);
        let rows = p.to_row_major();
        assert_eq!(Pose::from_row_major(&rows), p);
    }
}
