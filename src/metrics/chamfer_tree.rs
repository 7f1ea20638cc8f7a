//! The previous exact search, a box tree over the Morton-sorted cloud, kept as the
//! fallback for the queries that exceed the grid search's work budget (see
//! `chamfer.rs`): its cost does not depend on how points crowd into cells, so massive
//! duplicates or far-apart clusters cannot make it quadratic.

use super::{entry, grid, LEAF};
use crate::error::Result;
use crate::gpu::{read_f32, Context};

/// Sorted target points scanned on each side of a query's Morton position for the
/// search's first bound (see `chamfer_query.wgsl`).
const WINDOW: u32 = 16;

/// For every point of `queries`, the squared distance to its nearest point of
/// `targets`, in the order of `queries`. Both must be non-empty.
pub(super) fn nearest(
    ctx: &Context,
    queries: &[[f32; 3]],
    targets: &[[f32; 3]],
) -> Result<Vec<f32>> {
    let g = Gpu::new(ctx)?;
    let mut enc = ctx.device().create_command_encoder(&Default::default());
    let tq = g.build(&mut enc, queries)?;
    let tt = g.build(&mut enc, targets)?;
    let dist = g.storage(queries.len() as u64 * 4, "chamfer dist")?;
    g.query(&mut enc, &tq, &tt, &dist, 0)?;
    ctx.queue().submit(Some(enc.finish()));
    let out = read_f32(ctx, &dist, 0, queries.len())?;
    ctx.take_error()?;
    Ok(out)
}

/// A cloud sorted along the Morton curve with its box tree, on the GPU.
struct Tree {
    n: u32,
    leaves: u32,
    /// Sorted points, `vec4` (w unused).
    pts: wgpu::Buffer,
    /// `order[i]`: index in the input of sorted point `i`.
    order: wgpu::Buffer,
    /// `2 * 2 * leaves` vec4: min and max corner of each heap node.
    nodes: wgpu::Buffer,
    /// Sorted Morton keys.
    keys: wgpu::Buffer,
    /// The Morton quantisation box: origin and cells per metre.
    lo: [f32; 3],
    scale: f32,
}

struct Gpu<'a> {
    ctx: &'a Context,
    morton: std::sync::Arc<wgpu::ComputePipeline>,
    hist: std::sync::Arc<wgpu::ComputePipeline>,
    scan: std::sync::Arc<wgpu::ComputePipeline>,
    scatter: std::sync::Arc<wgpu::ComputePipeline>,
    gather: std::sync::Arc<wgpu::ComputePipeline>,
    leaf: std::sync::Arc<wgpu::ComputePipeline>,
    internal: std::sync::Arc<wgpu::ComputePipeline>,
    nearest: std::sync::Arc<wgpu::ComputePipeline>,
}

impl<'a> Gpu<'a> {
    fn new(ctx: &'a Context) -> Result<Self> {
        let leaf = [("LEAF", LEAF as u64)];
        Ok(Self {
            ctx,
            morton: ctx.pipeline("chamfer_sort.wgsl", "morton", &[])?,
            hist: ctx.pipeline("chamfer_sort.wgsl", "radix_hist", &[])?,
            scan: ctx.pipeline("chamfer_sort.wgsl", "radix_scan", &[])?,
            scatter: ctx.pipeline("chamfer_sort.wgsl", "radix_scatter", &[])?,
            gather: ctx.pipeline("chamfer_sort.wgsl", "gather", &[])?,
            leaf: ctx.pipeline("chamfer_query.wgsl", "leaf_bounds", &leaf)?,
            internal: ctx.pipeline("chamfer_query.wgsl", "internal_bounds", &leaf)?,
            nearest: ctx.pipeline("chamfer_query.wgsl", "nearest", &leaf)?,
        })
    }

    fn storage(&self, size: u64, label: &str) -> Result<wgpu::Buffer> {
        crate::gpu::storage_buffer(self.ctx, size, label)
    }

    fn uniform(&self, bytes: &[u8]) -> wgpu::Buffer {
        crate::gpu::uniform_buffer(self.ctx, bytes, "chamfer params")
    }

    fn max_groups(&self) -> u32 {
        self.ctx.limits().max_compute_workgroups_per_dimension
    }

    fn dispatch(
        &self,
        enc: &mut wgpu::CommandEncoder,
        pipeline: &wgpu::ComputePipeline,
        entries: &[wgpu::BindGroupEntry<'_>],
        groups: (u32, u32),
    ) {
        crate::gpu::dispatch_once(self.ctx, enc, pipeline, entries, groups);
    }

    /// Uploads `points`, sorts them along the Morton curve and builds the box tree.
    fn build(&self, enc: &mut wgpu::CommandEncoder, points: &[[f32; 3]]) -> Result<Tree> {
        let n = points.len() as u32;
        let data: Vec<[f32; 4]> = points.iter().map(|p| [p[0], p[1], p[2], 0.0]).collect();
        let bytes = n as u64 * 16;
        let input = self.storage(bytes, "chamfer points")?;
        self.ctx
            .queue()
            .write_buffer(&input, 0, bytemuck::cast_slice(&data));
        let tiles = n.div_ceil(256);
        let (gx, gy) = grid(tiles, self.max_groups(), "Chamfer sort")?;
        let (lo, scale) = quantisation_box(points);
        let keys = [
            self.storage(n as u64 * 4, "keys0")?,
            self.storage(n as u64 * 4, "keys1")?,
        ];
        let vals = [
            self.storage(n as u64 * 4, "vals0")?,
            self.storage(n as u64 * 4, "vals1")?,
        ];
        let hist = self.storage(16 * tiles as u64 * 4, "radix hist")?;
        let sorted = self.storage(bytes, "sorted points")?;
        let params = |shift: u32| {
            let mut w = [0u32; 12];
            w[0] = n;
            w[1] = shift;
            w[2] = tiles;
            w[3] = gx;
            for k in 0..3 {
                w[4 + k] = lo[k].to_bits();
                w[8 + k] = scale.to_bits();
            }
            self.uniform(bytemuck::cast_slice(&w))
        };
        let p0 = params(0);
        self.dispatch(
            enc,
            &self.morton,
            &[
                entry(0, &p0),
                entry(1, &input),
                entry(2, &keys[0]),
                entry(3, &vals[0]),
            ],
            (gx, gy),
        );
        for pass in 0..8u32 {
            let (src, dst) = ((pass % 2) as usize, ((pass + 1) % 2) as usize);
            let p = params(4 * pass);
            self.dispatch(
                enc,
                &self.hist,
                &[entry(0, &p), entry(4, &keys[src]), entry(6, &hist)],
                (gx, gy),
            );
            self.dispatch(enc, &self.scan, &[entry(0, &p), entry(6, &hist)], (1, 1));
            self.dispatch(
                enc,
                &self.scatter,
                &[
                    entry(0, &p),
                    entry(4, &keys[src]),
                    entry(5, &vals[src]),
                    entry(6, &hist),
                    entry(2, &keys[dst]),
                    entry(3, &vals[dst]),
                ],
                (gx, gy),
            );
        }
        // 8 passes: the sorted order is back in keys[0] / vals[0].
        self.dispatch(
            enc,
            &self.gather,
            &[
                entry(0, &p0),
                entry(1, &input),
                entry(5, &vals[0]),
                entry(7, &sorted),
            ],
            (gx, gy),
        );
        let [order, _] = vals;
        let [keys, _] = keys;

        let leaves = n.div_ceil(LEAF).next_power_of_two();
        let nodes = self.storage(leaves as u64 * 2 * 2 * 16, "tree nodes")?;
        let tparams = |level_start: u32, groups_x: u32| {
            let w = [
                n,
                leaves,
                level_start,
                groups_x,
                0,
                0,
                0,
                0,
                0,
                0,
                0,
                0,
                0,
                0,
                0,
                0,
            ];
            self.uniform(bytemuck::cast_slice(&w))
        };
        let (lx, ly) = grid(leaves.div_ceil(64), self.max_groups(), "Chamfer tree")?;
        let tp = tparams(0, lx);
        self.dispatch(
            enc,
            &self.leaf,
            &[entry(0, &tp), entry(1, &sorted), entry(2, &nodes)],
            (lx, ly),
        );
        let mut level = leaves / 2;
        while level >= 1 {
            let (ix, iy) = grid(level.div_ceil(64), self.max_groups(), "Chamfer tree")?;
            let tp = tparams(level, ix);
            self.dispatch(
                enc,
                &self.internal,
                &[entry(0, &tp), entry(2, &nodes)],
                (ix, iy),
            );
            level /= 2;
        }
        Ok(Tree {
            n,
            leaves,
            pts: sorted,
            order,
            nodes,
            keys,
            lo,
            scale,
        })
    }

    /// For every point of `q`, the nearest squared distance in `t`, written to
    /// `dist[offset/4 + original index]`.
    fn query(
        &self,
        enc: &mut wgpu::CommandEncoder,
        q: &Tree,
        t: &Tree,
        dist: &wgpu::Buffer,
        offset: u64,
    ) -> Result<()> {
        let (gx, gy) = grid(q.n.div_ceil(64), self.max_groups(), "Chamfer query")?;
        let mut w = [
            t.n, t.leaves, 0, gx, q.n, WINDOW, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
        ];
        for k in 0..3 {
            w[8 + k] = t.lo[k].to_bits();
            w[12 + k] = t.scale.to_bits();
        }
        let tp = self.uniform(bytemuck::cast_slice(&w));
        let out = wgpu::BindGroupEntry {
            binding: 4,
            resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                buffer: dist,
                offset,
                size: wgpu::BufferSize::new(q.n as u64 * 4),
            }),
        };
        self.dispatch(
            enc,
            &self.nearest,
            &[
                entry(0, &tp),
                entry(1, &t.pts),
                entry(2, &t.nodes),
                entry(3, &q.pts),
                out,
                entry(5, &q.order),
                entry(6, &t.keys),
            ],
            (gx, gy),
        );
        Ok(())
    }
}

/// The Morton quantisation cube: origin and cells per metre (1024 cells on its side).
///
/// The cube spans the 0.1..99.9 percentile of each axis of a strided sample, so a few
/// far outliers cannot stretch the cells until all real points share one code; the
/// outliers are clamped into border cells. This only affects how tight the tree's
/// boxes are (speed), never which neighbour is found.
fn quantisation_box(points: &[[f32; 3]]) -> ([f32; 3], f32) {
    let n = points.len();
    let step = (n / 4096).max(1);
    let mut lo = [0f32; 3];
    let mut side = 0f32;
    for (k, l) in lo.iter_mut().enumerate() {
        let mut s: Vec<f32> = points.iter().step_by(step).map(|p| p[k]).collect();
        s.sort_by(f32::total_cmp);
        let m = s.len();
        let a = s[(m - 1) / 1000];
        let b = s[m - 1 - (m - 1) / 1000];
        *l = a;
        side = side.max(b - a);
    }
    // A little margin so the upper percentile itself falls inside the last cell.
    let side = side * 1.001;
    let scale = if side > 0.0 && side.is_finite() {
        1024.0 / side
    } else {
        0.0
    };
    (lo, scale)
}
