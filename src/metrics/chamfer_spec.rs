//! The grid the exact Chamfer search shares between both clouds (`chamfer.rs`): its
//! box, slab boundaries per axis and the uniform block of `chamfer_grid.wgsl`.

/// Grid cells allowed per point of both clouds together (the prefix sum runs over all
/// cells, empty or not). Measured on the simulated 120k-point pair on lavapipe: 2..8
/// are within noise of each other; 16 is ~10% slower (more prefix sum and more rows of
/// cells per query), 1 leaves cells too full near the sensor.
const CELLS_PER_POINT: f32 = 4.0;

/// Weight of the points' own distribution against a uniform one when placing slab
/// boundaries (0: a uniform grid, 1: equal point counts per slab). On the simulated
/// pair: 0 (uniform) takes ~1.5x as long as 0.5..0.8, which are within noise.
const DENSITY_MIX: f32 = 0.6;

/// Sizes of one search, for the uniform block.
pub(super) struct GridCounts {
    /// Points of `a` (sorted first).
    pub na: u32,
    /// Points of both clouds.
    pub total: u32,
    /// Queries answered.
    pub nq: u32,
    /// Cells per cloud plus its outlier list.
    pub k: u32,
    /// Prefix-sum length.
    pub m: u32,
    /// Prefix-sum blocks.
    pub blocks: u32,
    /// Loop iterations per query.
    pub budget: u32,
}

/// The grid shared by both clouds: a box cut into slabs along each axis, finer where
/// the points are dense; a cell is one slab of each axis.
pub(super) struct GridSpec {
    /// Box origin.
    pub(super) g0: [f32; 3],
    /// Table bin width per axis (slab boundaries fall on bin boundaries).
    pub(super) w: [f32; 3],
    /// Table bins per axis.
    pub(super) bins: [u32; 3],
    /// Slabs per axis.
    pub(super) dims: [u32; 3],
    /// The uniform cell size the slab counts were derived from (about the typical
    /// nearest-neighbour distance of a surface-like cloud).
    pub(super) h: f32,
    /// Slab of each bin, the three axes back to back.
    pub(super) tables: Vec<u32>,
    pub(super) table_offset: [u32; 3],
}

impl GridSpec {
    pub(super) fn new(a: &[[f32; 3]], b: &[[f32; 3]]) -> Self {
        let (g0, ext) = grid_box(a, b);
        let (h, mag, target) = cell_size(a.len(), b.len(), g0, ext);
        let (w, bins, dims, tables, table_offset) = slab_tables(a, b, g0, ext, mag, target);
        Self {
            g0,
            w,
            bins,
            dims,
            h,
            tables,
            table_offset,
        }
    }
}

/// The grid's origin and extent per axis, outliers clipped (see the comment inside).
fn grid_box(a: &[[f32; 3]], b: &[[f32; 3]]) -> ([f32; 3], [f32; 3]) {
    let mut lo = [f32::MAX; 3];
    let mut hi = [f32::MIN; 3];
    for p in a.iter().chain(b) {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    // The box: the true bounds, but no more than half the 0.1..99.9 percentile span
    // beyond those percentiles (of a strided sample), so a few far outliers cannot
    // stretch the cells until all real points share a few of them; points outside
    // go to the outlier lists, which stay exact but are scanned brute force.
    let sa = (a.len() / 2048).max(1);
    let sb = (b.len() / 2048).max(1);
    let mut g0 = [0f32; 3];
    let mut ext = [0f32; 3];
    for k in 0..3 {
        let mut s: Vec<f32> = a
            .iter()
            .step_by(sa)
            .chain(b.iter().step_by(sb))
            .map(|p| p[k])
            .collect();
        s.sort_by(f32::total_cmp);
        let m = s.len();
        let (pl, ph) = (s[(m - 1) / 1000], s[m - 1 - (m - 1) / 1000]);
        let span = ph - pl;
        let blo = lo[k].max(pl - 0.5 * span);
        let bhi = hi[k].min(ph + 0.5 * span);
        g0[k] = blo;
        ext[k] = (bhi - blo).max(0.0);
    }
    (g0, ext)
}

/// The uniform cell size `h`, the coordinates' magnitude and the slab counts per axis
/// that size gives under the cell cap.
fn cell_size(na: usize, nb: usize, g0: [f32; 3], ext: [f32; 3]) -> (f32, f32, [u32; 3]) {
    // A uniform cell size ~ the point spacing of a surface spanning the two largest
    // extents (LiDAR scans are surfaces; a volume would get coarser cells from the
    // cap below), at least 1/65536 of the box and 1e-6 of the coordinates (f32).
    let n = na.max(nb) as f32;
    let mut e = ext;
    e.sort_by(|x, y| y.total_cmp(x));
    let mut h = (e[0] * e[1] / n).sqrt();
    if h.is_nan() || h <= 0.0 {
        h = e[0] / n;
    }
    let mag = g0
        .iter()
        .zip(&ext)
        .map(|(&o, &x)| o.abs().max((o + x).abs()))
        .fold(0f32, f32::max);
    h = h.max(e[0] / 65536.0).max(mag * 1e-6);
    if h.is_nan() || h <= 0.0 || h.is_infinite() {
        h = 1.0;
    }
    let cap = ((CELLS_PER_POINT * (na + nb) as f32) as u64).clamp(4096, 1 << 22);
    let target = loop {
        let d = ext.map(|x| (x / h).floor() as u32 + 1);
        if d.iter().map(|&x| x as u64).product::<u64>() <= cap {
            break d;
        }
        h *= 1.2;
    };
    (h, mag, target)
}

/// Per-axis bin widths, bin counts, slab counts, the bin -> slab tables and each axis'
/// offset into them.
type SlabTables = ([f32; 3], [u32; 3], [u32; 3], Vec<u32>, [u32; 3]);

/// The slab boundaries per axis on 16x finer bins ([`SlabTables`]).
fn slab_tables(
    a: &[[f32; 3]],
    b: &[[f32; 3]],
    g0: [f32; 3],
    ext: [f32; 3],
    mag: f32,
    target: [u32; 3],
) -> SlabTables {
    // Per axis: the slab count the uniform size gives, boundaries placed on 16x finer
    // bins by the blended cumulative distribution; bins are numbered into slabs
    // without gaps, so a bin holding many points does not leave empty slab numbers.
    let mix = DENSITY_MIX;
    let mut w = [1f32; 3];
    let mut bins = [1u32; 3];
    let mut dims = [1u32; 3];
    let mut tables = Vec::new();
    let mut table_offset = [0u32; 3];
    for k in 0..3 {
        table_offset[k] = tables.len() as u32;
        let nbin = (target[k] * 16).min(65536);
        bins[k] = nbin;
        w[k] = (ext[k] * 1.0001 / nbin as f32).max(mag * 1e-6).max(1e-30);
        if ext[k] == 0.0 {
            w[k] = w[k].max(1.0);
        }
        let inv = 1.0 / w[k];
        let mut hist = vec![0u32; nbin as usize];
        for p in a.iter().chain(b) {
            let c = ((p[k] - g0[k]) * inv).floor();
            if c >= 0.0 && c < nbin as f32 {
                hist[c as usize] += 1;
            }
        }
        let total: u64 = hist.iter().map(|&c| c as u64).sum::<u64>().max(1);
        let mut cum = 0u64;
        let mut prev = u32::MAX;
        let mut slab = 0u32;
        for (i, &c) in hist.iter().enumerate() {
            let f = (1.0 - mix) * (i as f32 / nbin as f32) + mix * (cum as f32 / total as f32);
            let raw = ((f * target[k] as f32) as u32).min(target[k] - 1);
            if prev != u32::MAX && raw != prev {
                slab += 1;
            }
            prev = raw;
            tables.push(slab);
            cum += c as u64;
        }
        dims[k] = slab + 1;
    }
    (w, bins, dims, tables, table_offset)
}

impl GridSpec {
    /// The `Grid` uniform block of `chamfer_grid.wgsl` (32 words).
    pub(super) fn uniforms(&self, c: &GridCounts) -> [u32; 32] {
        let mut u = [0u32; 32];
        for i in 0..3 {
            u[i] = self.g0[i].to_bits();
            u[4 + i] = (1.0 / self.w[i]).to_bits();
            u[8 + i] = (self.bins[i] as f32).to_bits();
            u[12 + i] = self.dims[i];
            u[24 + i] = self.table_offset[i];
        }
        u[15] = self.dims[0] * self.dims[1] * self.dims[2];
        u[16] = c.na;
        u[17] = c.total;
        u[18] = c.nq;
        u[19] = c.k;
        u[20] = c.m;
        u[21] = c.blocks;
        u[22] = c.budget;
        // First pass: the query's own cell (radius 0); if that is empty, grow from h / 4.
        u[28] = (self.h * 0.25).to_bits();
        u
    }
}
