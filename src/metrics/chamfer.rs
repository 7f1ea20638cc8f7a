//! Exact Chamfer distance on the GPU.
//!
//! Both clouds are counting-sorted together into the cells of one grid
//! (`shaders/chamfer_grid.wgsl`: atomic counts, a prefix sum, a scatter; five
//! dispatches in all, no per-cloud passes). The grid is rectilinear: along each axis
//! the box is cut into slabs that are thinner where the points are dense (slab
//! boundaries follow a blend of the points' and a uniform distribution), so the cells
//! near a LiDAR sensor stay small without the sparse far field needing millions of
//! empty cells. Every point of each cloud (in cell order, so neighbouring SIMD lanes
//! touch the same cells) then searches the other cloud's cells: its own cell first,
//! then the block of cells that covers the best distance found, which makes the result
//! exact (see the shader for the argument, including f32 rounding). Points outside
//! the grid's box (far outliers) sit in one list per cloud that a query scans only
//! when the box's surface is nearer than its best distance.
//!
//! A query whose search would take more than its work budget of loop iterations (cells
//! crowded by massive duplicates, far-apart clusters: where a grid turns quadratic)
//! stops and is answered afterwards on the host by an exact box tree
//! (`chamfer_cpu.rs`). The budget also keeps every shader invocation under software
//! adapters' silent cap on loop iterations (llvmpipe ends all loops of a SIMD group
//! after 65535 iterations in total): before it was counted, crowded clouds came back
//! with some queries unanswered (3e38) or answered by a farther point.
//!
//! Squared distances are computed in f32 from the f32 coordinates (as the reference's
//! CUDA kernel does); the per-point values are read back and summed in f64 on the host,
//! so the means carry ~1e-7 relative error regardless of the cloud size.

use crate::error::{Error, Result};
use crate::gpu::{read_f32, Context};

#[path = "chamfer_cpu.rs"]
mod cpu;
#[path = "chamfer_spec.rs"]
mod spec;

use spec::{GridCounts, GridSpec};

/// Loop iterations (points scanned, rows and passes) after which a grid query gives up
/// and is answered by the host's box tree instead, on adapters without a loop cap.
/// Queries of the simulated 120k pair scan ~120 points on average, but a few (far from
/// the other cloud, next to dense walls) scan thousands: with this budget almost none
/// is handed over (4096 hands over ~1300, 8192 ~130).
const WORK_BUDGET: u32 = 16384;

/// Loop iterations a software adapter runs per SIMD group and shader invocation before
/// it silently ends every loop (llvmpipe's `LP_MAX_TGSI_LOOP_ITERATIONS` is 65535;
/// some margin kept).
const SOFTWARE_LOOP_CAP: u32 = 60_000;

/// The per-query budget on `ctx`: on CPU adapters the SIMD group's lanes share the
/// loop cap, so each lane gets `cap / lanes` (lavapipe: 8 lanes, 7500 iterations).
fn work_budget(ctx: &Context) -> u32 {
    let info = ctx.info();
    if info.device_type != wgpu::DeviceType::Cpu {
        return WORK_BUDGET;
    }
    // Unknown width (0, e.g. the GL backend): assume the widest workgroup.
    let lanes = match info.subgroup_max_size {
        0 => 64,
        n => n.max(4),
    };
    (SOFTWARE_LOOP_CAP / lanes).min(WORK_BUDGET)
}

/// The Chamfer distance between clouds `a` and `b`.
///
/// Empty clouds: both empty gives all zeros (two empty clouds are identical); exactly
/// one empty gives `total = +inf`, the empty side's mean `0` (no terms) and the other
/// side's mean `+inf` (no neighbour exists).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct ChamferResult {
    /// `mean_{p in a} min_{q in b} |p - q|^2`.
    pub a_to_b_mean: f64,
    /// `mean_{q in b} min_{p in a} |q - p|^2`.
    pub b_to_a_mean: f64,
    /// `a_to_b_mean + b_to_a_mean` (squared metres, no 1/2, as the reference reports).
    pub total: f64,
    /// Points of `a` used.
    pub a_points: usize,
    /// Points of `b` used.
    pub b_points: usize,
}

impl ChamferResult {
    fn from_sums(sa: f64, na: usize, sb: f64, nb: usize) -> Self {
        let a = sa / na as f64;
        let b = sb / nb as f64;
        Self {
            a_to_b_mean: a,
            b_to_a_mean: b,
            total: a + b,
            a_points: na,
            b_points: nb,
        }
    }

    fn empty_case(na: usize, nb: usize) -> Option<Self> {
        let (a, b) = match (na == 0, nb == 0) {
            (true, true) => (0.0, 0.0),
            (true, false) => (0.0, f64::INFINITY),
            (false, true) => (f64::INFINITY, 0.0),
            (false, false) => return None,
        };
        Some(Self {
            a_to_b_mean: a,
            b_to_a_mean: b,
            total: a + b,
            a_points: na,
            b_points: nb,
        })
    }
}

/// Coordinates beyond this would overflow f32 squared distances.
const MAX_COORD: f32 = 1.0e15;

fn check_points(points: &[[f32; 3]], which: &str) -> Result<()> {
    if let Some(i) = points
        .iter()
        .position(|p| !p.iter().all(|c| c.is_finite() && c.abs() <= MAX_COORD))
    {
        return Err(Error::Input(format!(
            "Chamfer cloud {which}: point {i} is {:?} (coordinates must be finite and within ±{MAX_COORD:e} m)",
            points[i]
        )));
    }
    if points.len() > u32::MAX as usize / 2 {
        return Err(Error::Input(format!(
            "Chamfer cloud {which}: {} points is more than this kernel indexes",
            points.len()
        )));
    }
    Ok(())
}

/// Exact Chamfer distance between `a` and `b` on the GPU (see the module docs).
/// Coordinates must be finite (else [`Error::Input`]).
pub fn chamfer(ctx: &Context, a: &[[f32; 3]], b: &[[f32; 3]]) -> Result<ChamferResult> {
    check_points(a, "a")?;
    check_points(b, "b")?;
    if let Some(r) = ChamferResult::empty_case(a.len(), b.len()) {
        return Ok(r);
    }
    let (da, db) = chamfer_per_point(ctx, a, b)?;
    Ok(ChamferResult::from_sums(
        sum_f64(&da),
        a.len(),
        sum_f64(&db),
        b.len(),
    ))
}

/// Both directions' per-point squared distances in one submission (the reference's
/// CUDA module's `dist1, dist2`): for every point of `a` its squared distance to the
/// nearest point of `b`, and for every point of `b` to `a`, each in input order. An
/// empty cloud gives the other side `+inf` per point (no neighbour exists), as
/// [`chamfer`]'s means do.
pub fn chamfer_per_point(
    ctx: &Context,
    a: &[[f32; 3]],
    b: &[[f32; 3]],
) -> Result<(Vec<f32>, Vec<f32>)> {
    check_points(a, "a")?;
    check_points(b, "b")?;
    if a.is_empty() || b.is_empty() {
        return Ok((vec![f32::INFINITY; a.len()], vec![f32::INFINITY; b.len()]));
    }
    let mut d = nearest_grid(ctx, a, b, true)?;
    let db = d.split_off(a.len());
    Ok((d, db))
}

/// The reference's sampled Chamfer distance: `k = min(samples, |a|, |b|)` points drawn
/// uniformly without replacement from each cloud (independent draws, reproducible from
/// `seed`), then the exact Chamfer distance of the two samples.
pub fn chamfer_sampled(
    ctx: &Context,
    a: &[[f32; 3]],
    b: &[[f32; 3]],
    samples: usize,
    seed: u64,
) -> Result<ChamferResult> {
    let k = samples.min(a.len()).min(b.len());
    let mut rng = crate::rng::SplitMix64::new(seed);
    let ia = super::sample::sample_indices(&mut rng, a.len(), k);
    let ib = super::sample::sample_indices(&mut rng, b.len(), k);
    let sa: Vec<[f32; 3]> = ia.iter().map(|&i| a[i]).collect();
    let sb: Vec<[f32; 3]> = ib.iter().map(|&i| b[i]).collect();
    chamfer(ctx, &sa, &sb)
}

/// The Chamfer distance by the all-pairs GPU kernel: the oracle for tests (O(|a| |b|)).
pub fn chamfer_brute(ctx: &Context, a: &[[f32; 3]], b: &[[f32; 3]]) -> Result<ChamferResult> {
    check_points(a, "a")?;
    check_points(b, "b")?;
    if let Some(r) = ChamferResult::empty_case(a.len(), b.len()) {
        return Ok(r);
    }
    let da = brute_nearest(ctx, a, b)?;
    let db = brute_nearest(ctx, b, a)?;
    Ok(ChamferResult::from_sums(
        sum_f64(&da),
        a.len(),
        sum_f64(&db),
        b.len(),
    ))
}

/// For every point of `queries`, the squared distance to its nearest point of
/// `targets` (grid search), in the order of `queries`. `targets` must not be empty.
pub fn nearest_sq_distances(
    ctx: &Context,
    queries: &[[f32; 3]],
    targets: &[[f32; 3]],
) -> Result<Vec<f32>> {
    check_points(queries, "queries")?;
    check_points(targets, "targets")?;
    if targets.is_empty() {
        return Err(Error::Input("nearest neighbours in an empty cloud".into()));
    }
    if queries.is_empty() {
        return Ok(Vec::new());
    }
    nearest_grid(ctx, queries, targets, false)
}

fn sum_f64(v: &[f32]) -> f64 {
    v.iter().map(|&x| x as f64).sum()
}

/// Nearest squared distances from every point of `a` to `b` and, when `both`, from
/// every point of `b` to `a`, in one submission: `[a's..., b's...]` in input order.
fn nearest_grid(ctx: &Context, a: &[[f32; 3]], b: &[[f32; 3]], both: bool) -> Result<Vec<f32>> {
    if a.len() + b.len() > (u32::MAX / 4) as usize {
        return Err(Error::Input(format!(
            "Chamfer: {} + {} points is more than this kernel indexes",
            a.len(),
            b.len()
        )));
    }
    let g = Gpu::new(ctx)?;
    let spec = GridSpec::new(a, b);
    let (na, nb) = (a.len() as u32, b.len() as u32);
    let total = na + nb;
    let nq = if both { total } else { na };
    let ncells = spec.dims[0] * spec.dims[1] * spec.dims[2];
    let k = ncells + 1;
    // Both clouds' cells and outlier lists, plus a last zero count whose prefix is the total.
    let m = 2 * k + 1;
    let blocks = m.div_ceil(SCAN_BLOCK);

    let data: Vec<[f32; 4]> = a.iter().chain(b).map(|p| [p[0], p[1], p[2], 0.0]).collect();
    let pts = g.storage(total as u64 * 16, "chamfer points")?;
    ctx.queue()
        .write_buffer(&pts, 0, bytemuck::cast_slice(&data));
    let counts = g.storage(m as u64 * 4, "chamfer cell starts")?;
    let cellv = g.storage(total as u64 * 4, "chamfer cells")?;
    let rankv = g.storage(total as u64 * 4, "chamfer ranks")?;
    let bsum = g.storage(blocks as u64 * 4, "chamfer block sums")?;
    let sorted = g.storage(total as u64 * 16, "chamfer sorted points")?;
    let sidx = g.storage(total as u64 * 4, "chamfer sorted index")?;
    let dist = g.storage(nq as u64 * 4, "chamfer dist")?;

    let sizes = GridCounts {
        na,
        total,
        nq,
        k,
        m,
        blocks,
        budget: work_budget(ctx),
    };
    let u = spec.uniforms(&sizes);
    let axes = g.storage(spec.tables.len() as u64 * 4, "chamfer slab tables")?;
    ctx.queue()
        .write_buffer(&axes, 0, bytemuck::cast_slice(&spec.tables));
    let gp = g.uniform(bytemuck::cast_slice(&u));

    let max = g.max_groups();
    let per_point = grid(total.div_ceil(256), max, "Chamfer grid")?;
    let per_block = grid(blocks, max, "Chamfer prefix sum")?;
    let per_query = grid(nq.div_ceil(64), max, "Chamfer query")?;
    let mut enc = ctx.device().create_command_encoder(&Default::default());
    enc.clear_buffer(&counts, 0, None);
    g.dispatch(
        &mut enc,
        &g.count,
        &[
            entry(0, &gp),
            entry(1, &pts),
            entry(15, &axes),
            entry(2, &counts),
            entry(3, &cellv),
            entry(4, &rankv),
        ],
        per_point,
    );
    g.prefix_sum(&mut enc, &gp, &counts, &bsum, per_block);
    g.dispatch(
        &mut enc,
        &g.scatter,
        &[
            entry(0, &gp),
            entry(1, &pts),
            entry(7, &cellv),
            entry(8, &rankv),
            entry(9, &counts),
            entry(10, &sorted),
            entry(11, &sidx),
        ],
        per_point,
    );
    g.dispatch(
        &mut enc,
        &g.nearest,
        &[
            entry(0, &gp),
            entry(9, &counts),
            entry(15, &axes),
            entry(12, &sorted),
            entry(13, &sidx),
            entry(14, &dist),
        ],
        per_query,
    );
    ctx.queue().submit(Some(enc.finish()));
    let mut out = read_f32(ctx, &dist, 0, nq as usize)?;
    ctx.take_error()?;
    answer_over_budget(&mut out, a, b);
    Ok(out)
}

/// Queries over budget came back negative (and anything not a distance, which would
/// mean the search was cut short): answers them exactly on the host.
fn answer_over_budget(out: &mut [f32], a: &[[f32; 3]], b: &[[f32; 3]]) {
    let unanswered = |v: f32| !(0.0..BIG_DISTANCE).contains(&v);
    let over_a: Vec<usize> = (0..a.len()).filter(|&i| unanswered(out[i])).collect();
    let over_b: Vec<usize> = (a.len()..out.len())
        .filter(|&i| unanswered(out[i]))
        .collect();
    for (over, queries, targets, first) in [(over_a, a, b, 0), (over_b, b, a, a.len())] {
        if over.is_empty() {
            continue;
        }
        let qs: Vec<[f32; 3]> = over.iter().map(|&i| queries[i - first]).collect();
        for (&i, v) in over.iter().zip(cpu::nearest(&qs, targets)) {
            out[i] = v;
        }
    }
}

/// The shaders' "nothing found yet" (3e38): no real squared distance comes near it,
/// as coordinates are within ±1e15 m.
const BIG_DISTANCE: f32 = 1.0e38;

/// Elements per workgroup of the prefix sum (`BLOCK` in `chamfer_grid.wgsl`).
const SCAN_BLOCK: u32 = 4096;

struct Gpu<'a> {
    ctx: &'a Context,
    count: std::sync::Arc<wgpu::ComputePipeline>,
    reduce: std::sync::Arc<wgpu::ComputePipeline>,
    blocks: std::sync::Arc<wgpu::ComputePipeline>,
    apply: std::sync::Arc<wgpu::ComputePipeline>,
    scatter: std::sync::Arc<wgpu::ComputePipeline>,
    nearest: std::sync::Arc<wgpu::ComputePipeline>,
}

fn entry(binding: u32, buf: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
    wgpu::BindGroupEntry {
        binding,
        resource: buf.as_entire_binding(),
    }
}

/// Workgroup grid for `groups` workgroups: at most `max` wide, then rows.
fn grid(groups: u32, max: u32, what: &str) -> Result<(u32, u32)> {
    let groups = groups.max(1);
    let x = groups.min(max);
    let y = groups.div_ceil(x);
    if y > max {
        return Err(Error::Limit {
            limit: "max_compute_workgroups_per_dimension",
            have: max as u64,
            need: y as u64,
            what: what.to_string(),
        });
    }
    Ok((x, y))
}

impl<'a> Gpu<'a> {
    fn new(ctx: &'a Context) -> Result<Self> {
        let f = "chamfer_grid.wgsl";
        Ok(Self {
            ctx,
            count: ctx.pipeline(f, "grid_count", &[])?,
            reduce: ctx.pipeline(f, "scan_reduce", &[])?,
            blocks: ctx.pipeline(f, "scan_blocks", &[])?,
            apply: ctx.pipeline(f, "scan_apply", &[])?,
            scatter: ctx.pipeline(f, "grid_scatter", &[])?,
            nearest: ctx.pipeline(f, "grid_nearest", &[])?,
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

    /// The exclusive prefix sum of the cell counts, in place (three dispatches).
    fn prefix_sum(
        &self,
        enc: &mut wgpu::CommandEncoder,
        gp: &wgpu::Buffer,
        counts: &wgpu::Buffer,
        bsum: &wgpu::Buffer,
        per_block: (u32, u32),
    ) {
        let scan = [entry(0, gp), entry(5, counts), entry(6, bsum)];
        self.dispatch(enc, &self.reduce, &scan, per_block);
        self.dispatch(enc, &self.blocks, &[entry(0, gp), entry(6, bsum)], (1, 1));
        self.dispatch(enc, &self.apply, &scan, per_block);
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
}

/// Targets per all-pairs dispatch (`CHUNK` in `chamfer_brute.wgsl`).
const BRUTE_CHUNK: usize = 16384;

fn brute_nearest(ctx: &Context, queries: &[[f32; 3]], targets: &[[f32; 3]]) -> Result<Vec<f32>> {
    let g = Gpu::new(ctx)?;
    let pipeline = ctx.pipeline("chamfer_brute.wgsl", "brute_nearest", &[])?;
    let up = |pts: &[[f32; 3]], label: &str| -> Result<wgpu::Buffer> {
        let data: Vec<[f32; 4]> = pts.iter().map(|p| [p[0], p[1], p[2], 0.0]).collect();
        let b = g.storage(pts.len() as u64 * 16, label)?;
        ctx.queue().write_buffer(&b, 0, bytemuck::cast_slice(&data));
        Ok(b)
    };
    let qb = up(queries, "brute queries")?;
    let tb = up(targets, "brute targets")?;
    let dist = g.storage(queries.len() as u64 * 4, "brute dist")?;
    let nq = queries.len() as u32;
    let (gx, gy) = grid(nq.div_ceil(256), g.max_groups(), "Chamfer brute force")?;
    let mut enc = ctx.device().create_command_encoder(&Default::default());
    for t0 in (0..targets.len()).step_by(BRUTE_CHUNK) {
        let params = g.uniform(bytemuck::cast_slice(&[
            nq,
            targets.len() as u32,
            gx,
            t0 as u32,
        ]));
        g.dispatch(
            &mut enc,
            &pipeline,
            &[
                entry(0, &params),
                entry(1, &qb),
                entry(2, &tb),
                entry(3, &dist),
            ],
            (gx, gy),
        );
    }
    ctx.queue().submit(Some(enc.finish()));
    let out = read_f32(ctx, &dist, 0, queries.len())?;
    ctx.take_error()?;
    Ok(out)
}
