//! The local map as KISS-ICP keeps it: a hash map of voxels, each holding at most
//! `max_points` points spaced at least `voxel / sqrt(max_points)` apart; voxels whose
//! first point is `max_range` or more from the sensor are dropped after each update.
//! Nearest neighbours are searched in the 27 voxels around a query, so a neighbour is
//! found whenever it is within one voxel. Also the voxel downsampling of a frame.
//!
//! Hash maps here never decide an order that reaches a result: downsampling keeps the
//! first point of each voxel in input order, and a neighbour search visits the 27
//! voxels in a fixed order (ties go to the first), so results are the same bits on
//! every run.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

/// Integer voxel coordinates (`floor(p / size)`).
pub type Voxel = [i32; 3];

/// A fast deterministic hasher for voxel keys (the three coordinates multiplied by
/// large primes and xor-ed, then mixed), so map lookups do not pay for SipHash.
#[derive(Default)]
pub struct VoxelHasher(u64);

impl Hasher for VoxelHasher {
    fn finish(&self) -> u64 {
        // One multiply-xorshift round spreads the low bits into the high ones.
        let h = self.0.wrapping_mul(0x9E37_79B9_7F4A_7C15);
        h ^ (h >> 29)
    }

    fn write(&mut self, bytes: &[u8]) {
        // `[i32; 3]` hashes as its 12 bytes in one call: one prime per coordinate.
        const PRIMES: [u64; 3] = [73_856_093, 19_349_669, 83_492_791];
        for (i, c) in bytes.chunks(4).enumerate() {
            let mut w = [0u8; 4];
            w[..c.len()].copy_from_slice(c);
            self.0 ^= (u32::from_le_bytes(w) as u64).wrapping_mul(PRIMES[i % 3]);
        }
    }

    fn write_usize(&mut self, _len: usize) {
        // Arrays hash their length first; it is always 3 here.
    }
}

type VoxelMapInner<V> = HashMap<Voxel, V, BuildHasherDefault<VoxelHasher>>;

/// The voxel of `p` for voxels of edge `size`.
#[inline]
pub fn voxel_of(p: [f64; 3], size: f64) -> Voxel {
    [
        (p[0] / size).floor() as i32,
        (p[1] / size).floor() as i32,
        (p[2] / size).floor() as i32,
    ]
}

/// One point per voxel of edge `size`: the first of each voxel, in input order.
pub fn downsample(points: &[[f64; 3]], size: f64) -> Vec<[f64; 3]> {
    let mut seen: VoxelMapInner<()> =
        HashMap::with_capacity_and_hasher(points.len() / 2, Default::default());
    let mut out = Vec::new();
    for &p in points {
        if seen.insert(voxel_of(p, size), ()).is_none() {
            out.push(p);
        }
    }
    out
}

/// The 27 voxel offsets searched around a query voxel, the query's own first.
const SHIFTS: [[i32; 3]; 27] = {
    let mut s = [[0i32; 3]; 27];
    let order = [0i32, 1, -1];
    let mut n = 0;
    let mut i = 0;
    while i < 3 {
        let mut j = 0;
        while j < 3 {
            let mut k = 0;
            while k < 3 {
                s[n] = [order[i], order[j], order[k]];
                n += 1;
                k += 1;
            }
            j += 1;
        }
        i += 1;
    }
    s
};

/// The voxel hash map of world points.
#[derive(Clone, Debug)]
pub struct VoxelMap {
    size: f64,
    max_range: f64,
    max_points: usize,
    voxels: VoxelMapInner<Vec<[f64; 3]>>,
}

impl VoxelMap {
    /// An empty map of voxels of edge `size` metres, at most `max_points` per voxel,
    /// voxels `max_range` or more from the pose dropped.
    pub fn new(size: f64, max_range: f64, max_points: usize) -> Self {
        VoxelMap {
            size,
            max_range,
            max_points: max_points.max(1),
            voxels: HashMap::default(),
        }
    }

    /// Edge of a voxel in metres.
    pub fn voxel_size(&self) -> f64 {
        self.size
    }

    /// True when the map holds no point.
    pub fn is_empty(&self) -> bool {
        self.voxels.is_empty()
    }

    /// Number of occupied voxels.
    pub fn voxel_count(&self) -> usize {
        self.voxels.len()
    }

    /// The points of voxel `v` (empty when it is not occupied).
    pub fn voxel_points(&self, v: &Voxel) -> &[[f64; 3]] {
        self.voxels.get(v).map(|p| p.as_slice()).unwrap_or(&[])
    }

    /// Adds `points` (world frame), then drops voxels `max_range` or more from `origin`.
    pub fn update(&mut self, points: &[[f64; 3]], origin: [f64; 3]) {
        let min_gap2 = self.size * self.size / self.max_points as f64;
        for &p in points {
            let pts = self
                .voxels
                .entry(voxel_of(p, self.size))
                .or_insert_with(|| Vec::with_capacity(4));
            if pts.len() >= self.max_points || pts.iter().any(|&q| dist2(p, q) < min_gap2) {
                continue;
            }
            pts.push(p);
        }
        let r2 = self.max_range * self.max_range;
        // `retain` keeps a voxel by its own first point: the order of the walk does
        // not change which survive.
        self.voxels.retain(|_, pts| dist2(pts[0], origin) < r2);
    }

    /// The closest map point to `q` within the 27 voxels around it, and the distance;
    /// `None` when those voxels are empty.
    #[inline]
    pub fn closest(&self, q: [f64; 3]) -> Option<([f64; 3], f64)> {
        let v = voxel_of(q, self.size);
        let mut best: Option<([f64; 3], f64)> = None;
        for s in &SHIFTS {
            let Some(pts) = self.voxels.get(&[v[0] + s[0], v[1] + s[1], v[2] + s[2]]) else {
                continue;
            };
            for &p in pts {
                let d2 = dist2(p, q);
                if best.is_none_or(|(_, b)| d2 < b) {
                    best = Some((p, d2));
                }
            }
        }
        best.map(|(p, d2)| (p, d2.sqrt()))
    }
}

/// Squared distance.
#[inline]
pub(crate) fn dist2(a: [f64; 3], b: [f64; 3]) -> f64 {
    let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn downsample_keeps_first_per_voxel_in_order() {
        let pts = [
            [0.1, 0.1, 0.1],
            [0.2, 0.2, 0.2],
            [-0.1, 0.0, 0.0],
            [1.5, 0.0, 0.0],
        ];
        // -0.1 floors to voxel -1: a voxel of its own (not truncated towards 0).
        assert_eq!(
            downsample(&pts, 1.0),
            vec![[0.1, 0.1, 0.1], [-0.1, 0.0, 0.0], [1.5, 0.0, 0.0]]
        );
    }

    #[test]
    fn map_caps_points_spacing_and_range() {
        let mut m = VoxelMap::new(1.0, 10.0, 4);
        // Spacing: 1/sqrt(4) = 0.5 m; 0.3 m from the first is refused.
        let pts = [
            [0.1, 0.1, 0.1],
            [0.4, 0.1, 0.1],
            [0.9, 0.9, 0.1],
            [0.1, 0.9, 0.9],
        ];
        m.update(&pts, [0.0; 3]);
        assert_eq!(m.voxel_points(&[0, 0, 0]).len(), 3);
        m.update(&[[0.9, 0.1, 0.9], [0.9, 0.9, 0.9]], [0.0; 3]);
        assert_eq!(m.voxel_points(&[0, 0, 0]).len(), 4, "at most 4 per voxel");
        // Moving 20 m away drops everything.
        m.update(&[[20.5, 0.0, 0.0]], [20.0, 0.0, 0.0]);
        assert_eq!(m.voxel_count(), 1);
        // The closest point is found in a neighbouring voxel, not in farther ones.
        let (p, d) = m.closest([21.2, 0.0, 0.0]).unwrap();
        assert_eq!(p, [20.5, 0.0, 0.0]);
        assert!((d - 0.7).abs() < 1e-12);
        assert!(m.closest([25.0, 0.0, 0.0]).is_none());
    }
}
