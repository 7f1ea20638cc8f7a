//! Exact nearest neighbours on the host, for the queries the GPU grid hands back (over
//! its work budget: massive duplicates, crowded cells, far-apart clusters).
//!
//! A box tree: the target cloud is split recursively at the median of its longest
//! axis (by position, so duplicates cannot unbalance it), every node keeps the bounding
//! box of its points, and a query descends nearest box first and skips every box not
//! nearer than its best distance. Boxes of identical or tightly clustered points are
//! single points or tiny boxes, so crowding does not make it quadratic. It runs on the
//! host because software adapters cut long shader loops short (see `chamfer.rs`).
//!
//! Exactness: a box's bound uses the same f32 subtractions and the same summation
//! order as a point's distance, and rounding is monotone, so the bound is never larger
//! than the distance to any point inside; no nearer point is ever skipped.

/// Points per leaf.
const LEAF: usize = 8;

struct Node {
    lo: [f32; 3],
    hi: [f32; 3],
    /// Points `start..end` of the reordered cloud.
    start: u32,
    end: u32,
    /// Index of the first child (the second follows it); 0 for a leaf.
    child: u32,
}

/// A box tree over one cloud.
pub(super) struct BoxTree {
    pts: Vec<[f32; 3]>,
    nodes: Vec<Node>,
}

fn sq(d: [f32; 3]) -> f32 {
    d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
}

impl BoxTree {
    /// Builds the tree over `targets` (must not be empty).
    pub(super) fn new(targets: &[[f32; 3]]) -> Self {
        let mut t = Self {
            pts: targets.to_vec(),
            nodes: Vec::with_capacity(2 * targets.len() / LEAF + 2),
        };
        t.nodes.push(t.leaf(0, targets.len()));
        let mut todo = vec![0usize];
        while let Some(i) = todo.pop() {
            let (s, e) = (t.nodes[i].start as usize, t.nodes[i].end as usize);
            if e - s <= LEAF {
                continue;
            }
            let (lo, hi) = (t.nodes[i].lo, t.nodes[i].hi);
            let axis = (0..3)
                .max_by(|&x, &y| (hi[x] - lo[x]).total_cmp(&(hi[y] - lo[y])))
                .unwrap_or(0);
            let mid = s + (e - s) / 2;
            t.pts[s..e].select_nth_unstable_by(mid - s, |p, q| p[axis].total_cmp(&q[axis]));
            let c = t.nodes.len();
            t.nodes[i].child = c as u32;
            let (l, r) = (t.leaf(s, mid), t.leaf(mid, e));
            t.nodes.push(l);
            t.nodes.push(r);
            todo.push(c);
            todo.push(c + 1);
        }
        t
    }

    fn leaf(&self, start: usize, end: usize) -> Node {
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        for p in &self.pts[start..end] {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        Node {
            lo,
            hi,
            start: start as u32,
            end: end as u32,
            child: 0,
        }
    }

    fn box_d2(&self, q: &[f32; 3], n: &Node) -> f32 {
        let mut d = [0f32; 3];
        for k in 0..3 {
            d[k] = (n.lo[k] - q[k]).max(q[k] - n.hi[k]).max(0.0);
        }
        sq(d)
    }

    /// The squared distance from `q` to its nearest target point.
    pub(super) fn nearest(&self, q: &[f32; 3]) -> f32 {
        let mut best = f32::INFINITY;
        let mut stack: Vec<(f32, u32)> = Vec::with_capacity(64);
        stack.push((0.0, 0));
        while let Some((d, i)) = stack.pop() {
            if d >= best {
                continue;
            }
            let n = &self.nodes[i as usize];
            if n.child == 0 {
                for p in &self.pts[n.start as usize..n.end as usize] {
                    best = best.min(sq([q[0] - p[0], q[1] - p[1], q[2] - p[2]]));
                }
                if best == 0.0 {
                    break;
                }
                continue;
            }
            let (a, b) = (n.child, n.child + 1);
            let da = self.box_d2(q, &self.nodes[a as usize]);
            let db = self.box_d2(q, &self.nodes[b as usize]);
            // Nearer child on top of the stack.
            if da <= db {
                stack.push((db, b));
                stack.push((da, a));
            } else {
                stack.push((da, a));
                stack.push((db, b));
            }
        }
        best
    }
}

/// For every point of `queries`, the squared distance to its nearest point of
/// `targets` (non-empty), on all host threads.
pub(super) fn nearest(queries: &[[f32; 3]], targets: &[[f32; 3]]) -> Vec<f32> {
    let tree = BoxTree::new(targets);
    let mut out = vec![0f32; queries.len()];
    let threads = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1)
        .min(queries.len().div_ceil(1024))
        .max(1);
    let per = queries.len().div_ceil(threads).max(1);
    std::thread::scope(|s| {
        for (qs, os) in queries.chunks(per).zip(out.chunks_mut(per)) {
            let tree = &tree;
            s.spawn(move || {
                for (q, o) in qs.iter().zip(os) {
                    *o = tree.nearest(q);
                }
            });
        }
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brute(q: &[f32; 3], t: &[[f32; 3]]) -> f32 {
        t.iter()
            .map(|p| sq([q[0] - p[0], q[1] - p[1], q[2] - p[2]]))
            .fold(f32::INFINITY, f32::min)
    }

    #[test]
    fn equals_brute_force_with_duplicates_and_clusters() {
        let mut r = crate::rng::SplitMix64::new(5);
        let mut u = || crate::rng::unit_f64(r.next_u64()) as f32;
        let mut t: Vec<[f32; 3]> = (0..500).map(|_| [u() * 10.0, u() * 10.0, u()]).collect();
        t.extend(std::iter::repeat_n([1.0, 2.0, 3.0], 300));
        t.extend(std::iter::repeat_n([-50.0, 2.0, 3.0], 300));
        let qs: Vec<[f32; 3]> = (0..300)
            .map(|_| [u() * 80.0 - 60.0, u() * 20.0, u()])
            .collect();
        let got = nearest(&qs, &t);
        for (q, g) in qs.iter().zip(&got) {
            assert_eq!(*g, brute(q, &t), "{q:?}");
        }
        assert_eq!(nearest(&[[1.0, 2.0, 3.0]], &t), vec![0.0]);
        assert_eq!(nearest(&[[0.0, 0.0, 0.0]], &[[3.0, 4.0, 0.0]]), vec![25.0]);
    }
}
