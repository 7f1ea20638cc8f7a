// Exact nearest-neighbour search for the Chamfer distance on a uniform grid shared by
// both clouds.
//
// Layout: the two clouds are uploaded back to back (a first, then b) and counting-sorted
// together by cell: cloud c's cell g gets the global cell id c * K + g (K = ncells + 1),
// where local cell ncells holds the cloud's points outside the grid box (far outliers).
// Cells are numbered x fastest, so the cells of one (y, z) row of any block are one
// contiguous range of the sorted array: a block of cells costs two reads per row.
//
//   grid_count   : cell of every point, and its rank in the cell (atomicAdd)
//   scan_reduce, scan_blocks, scan_apply : exclusive prefix sum of the counts (in place),
//                  giving every cell's first sorted position (the extra last count is 0,
//                  so the final entry is the total)
//   grid_scatter : sorted[start[cell] + rank] = point, and its input index
//   grid_nearest : per sorted query, the exact nearest squared distance in the other
//                  cloud, written at the query's input index
//
// Exactness of grid_nearest: a block is scanned that contains every grid point within r
// of the query (the cell bounds get a margin that covers f32 rounding); once the best
// squared distance found is <= r^2, no point outside the block can be nearer. Until then
// r grows to the best distance found (one more pass is then final) or doubles. Points
// outside the grid box are only scanned when the query is closer to the box's surface
// than its best distance. Duplicates, one point and outliers need no special case.

struct Grid {
    g0: vec4<f32>,    // xyz: grid box origin
    inv_w: vec4<f32>, // xyz: 1 / table bin width per axis
    nbf: vec4<f32>,   // xyz: table bins per axis, as f32; w: first search radius
    dims: vec4<u32>,  // slabs per axis (cells = their product), w: ncells
    cnt: vec4<u32>,   // na, total points, queries, K = ncells + 1
    misc: vec4<u32>,  // scan length M (= 2K + 1), scan blocks, work budget per query, _
    tab: vec4<u32>,   // xyz: offset of each axis' table in `axes`
    grow: vec4<f32>,  // x: smallest radius step when nothing is found yet
}

@group(0) @binding(0) var<uniform> gp: Grid;
@group(0) @binding(1) var<storage, read> pts: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read_write> counts: array<atomic<u32>>;
@group(0) @binding(3) var<storage, read_write> cellv: array<u32>;
@group(0) @binding(4) var<storage, read_write> rankv: array<u32>;
@group(0) @binding(5) var<storage, read_write> scan: array<u32>;
@group(0) @binding(6) var<storage, read_write> bsum: array<u32>;
@group(0) @binding(7) var<storage, read> cell_in: array<u32>;
@group(0) @binding(8) var<storage, read> rank_in: array<u32>;
@group(0) @binding(9) var<storage, read> start_in: array<u32>;
@group(0) @binding(10) var<storage, read_write> sorted_out: array<vec4<f32>>;
@group(0) @binding(11) var<storage, read_write> sidx_out: array<u32>;
@group(0) @binding(12) var<storage, read> sorted: array<vec4<f32>>;
@group(0) @binding(13) var<storage, read> sidx: array<u32>;
@group(0) @binding(14) var<storage, read_write> dist: array<f32>;
// Per axis and table bin: the slab (cell coordinate) the bin belongs to, non-decreasing.
@group(0) @binding(15) var<storage, read> axes: array<u32>;

const BIG: f32 = 3.0e38;
// Elements per thread and per workgroup of the prefix sum.
const PER: u32 = 16u;
const BLOCK: u32 = 4096u;

var<workgroup> sums: array<u32, 256>;

fn linear_id(wid: vec3<u32>, nwg: vec3<u32>, lid: u32, wg: u32) -> u32 {
    return (wid.x + wid.y * nwg.x) * wg + lid;
}

@compute @workgroup_size(256)
fn grid_count(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let i = linear_id(wid, nwg, lid, 256u);
    if (i >= gp.cnt.y) {
        return;
    }
    let c = floor((pts[i].xyz - gp.g0.xyz) * gp.inv_w.xyz);
    var local = gp.dims.w; // outside the grid box
    if (all(c >= vec3<f32>(0.0)) && all(c < gp.nbf.xyz)) {
        let s = slabs(vec3<u32>(c));
        local = s.x + gp.dims.x * (s.y + gp.dims.y * s.z);
    }
    let cell = local + select(0u, gp.cnt.w, i >= gp.cnt.x);
    cellv[i] = cell;
    rankv[i] = atomicAdd(&counts[cell], 1u);
}

// Inclusive scan of sums[0..256) in place (Hillis-Steele; all 256 threads call it).
fn wg_scan(lid: u32) {
    for (var off = 1u; off < 256u; off = off << 1u) {
        var v = sums[lid];
        if (lid >= off) {
            v += sums[lid - off];
        }
        workgroupBarrier();
        sums[lid] = v;
        workgroupBarrier();
    }
}

// Thread `lid` of block `w` sums its PER entries of `scan`; afterwards `sums` holds the
// workgroup's inclusive scan of those partial sums. Returns the thread's own partial.
// Shared by scan_reduce (block totals) and scan_apply (per-thread offsets).
fn block_prefix(w: u32, lid: u32) -> u32 {
    let begin = min(w * BLOCK + lid * PER, gp.misc.x);
    let end = min(begin + PER, gp.misc.x);
    var s = 0u;
    for (var i = begin; i < end; i++) {
        s += scan[i];
    }
    sums[lid] = s;
    workgroupBarrier();
    wg_scan(lid);
    return s;
}

// bsum[w] = sum of scan[w * BLOCK .. (w + 1) * BLOCK).
@compute @workgroup_size(256)
fn scan_reduce(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let w = wid.x + wid.y * nwg.x;
    block_prefix(w, lid);
    if (lid == 255u && w < gp.misc.y) {
        bsum[w] = sums[255];
    }
}

// One workgroup: exclusive scan of the block sums in place.
@compute @workgroup_size(256)
fn scan_blocks(@builtin(local_invocation_index) lid: u32) {
    let total = gp.misc.y;
    let chunk = (total + 255u) / 256u;
    let begin = min(lid * chunk, total);
    let end = min(begin + chunk, total);
    var s = 0u;
    for (var i = begin; i < end; i++) {
        s += bsum[i];
    }
    sums[lid] = s;
    workgroupBarrier();
    wg_scan(lid);
    var run = sums[lid] - s;
    for (var i = begin; i < end; i++) {
        let h = bsum[i];
        bsum[i] = run;
        run += h;
    }
}

// scan[i] = exclusive prefix sum, block offsets from scan_blocks.
@compute @workgroup_size(256)
fn scan_apply(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let w = wid.x + wid.y * nwg.x;
    let begin = min(w * BLOCK + lid * PER, gp.misc.x);
    let end = min(begin + PER, gp.misc.x);
    let s = block_prefix(w, lid);
    if (w >= gp.misc.y) {
        return;
    }
    var run = bsum[w] + sums[lid] - s;
    for (var i = begin; i < end; i++) {
        let h = scan[i];
        scan[i] = run;
        run += h;
    }
}

@compute @workgroup_size(256)
fn grid_scatter(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let i = linear_id(wid, nwg, lid, 256u);
    if (i >= gp.cnt.y) {
        return;
    }
    let pos = start_in[cell_in[i]] + rank_in[i];
    sorted_out[pos] = pts[i];
    sidx_out[pos] = i;
}

fn slabs(bin: vec3<u32>) -> vec3<u32> {
    return vec3<u32>(axes[gp.tab.x + bin.x], axes[gp.tab.y + bin.y], axes[gp.tab.z + bin.z]);
}

// The slabs of the table bins holding q + off, clamped into the grid. Bins and tables
// are monotone, so every grid point with coordinates in [q - m, q + m] lies in the
// slabs between those of q - m and q + m.
fn slab_at(q: vec3<f32>, off: vec3<f32>) -> vec3<u32> {
    let b = clamp(floor((q + off - gp.g0.xyz) * gp.inv_w.xyz), vec3<f32>(0.0), gp.nbf.xyz - 1.0);
    return slabs(vec3<u32>(b));
}

@compute @workgroup_size(64)
fn grid_nearest(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) lid: u32,
) {
    let j = linear_id(wid, nwg, lid, 64u);
    if (j >= gp.cnt.z) {
        return;
    }
    let q = sorted[j].xyz;
    // Queries of a (sorted first) search b's cells, and the other way round.
    let base = select(0u, gp.cnt.w, j < gp.cnt.x);
    let last = gp.dims.xyz - vec3<u32>(1u);
    let slop = 1.0e-5 * (abs(q) + abs(gp.g0.xyz)) + vec3<f32>(1.0e-30);
    var st = Scan(BIG, gp.misc.z);
    var r = gp.nbf.w;
    // The previous pass's block (none yet: an empty range).
    var plo = vec3<u32>(1u);
    var phi = vec3<u32>(0u);
    loop {
        let m = vec3<f32>(r * 1.0001) + slop;
        let lo = slab_at(q, -m);
        let hi = slab_at(q, m);
        // Blocks only grow, so rows through the previous block only need the parts
        // on either side of it (the previous pass scanned the middle).
        // Every loop iteration is charged to the budget (rows and passes too, not only
        // points): see `Scan`.
        st.left -= min(st.left, 2u);
        for (var z = lo.z; z <= hi.z && st.left > 0u; z++) {
            st.left -= 1u;
            for (var y = lo.y; y <= hi.y && st.left > 0u; y++) {
                st.left -= min(st.left, 3u);
                let row = base + (z * gp.dims.y + y) * gp.dims.x;
                let inside = y >= plo.y && y <= phi.y && z >= plo.z && z <= phi.z;
                let e1 = select(hi.x + 1u, plo.x, inside);
                let s2 = select(hi.x + 1u, phi.x + 1u, inside);
                st = scan_range(q, st, start_in[row + lo.x], start_in[row + e1]);
                st = scan_range(q, st, start_in[row + s2], start_in[row + hi.x + 1u]);
            }
        }
        plo = lo;
        phi = hi;
        let full = all(lo == vec3<u32>(0u)) && all(hi == last);
        if (st.best <= r * r || full || st.left == 0u) {
            break;
        }
        // A point at distance sqrt(best) exists, so the block of that radius is final.
        r = select(max(2.0 * r, gp.grow.x), sqrt(st.best) * 1.000001, st.best < BIG);
    }
    // Points outside the grid box: at least as far as the box's surface from q.
    let ob = start_in[base + gp.dims.w];
    let oe = start_in[base + gp.dims.w + 1u];
    if (oe > ob) {
        let g1 = gp.g0.xyz + gp.nbf.xyz / gp.inv_w.xyz;
        let inner = min(q - gp.g0.xyz, g1 - q) - 2.0 * slop - 1.0e-3 / gp.inv_w.xyz;
        let d_out = max(min(min(inner.x, inner.y), inner.z), 0.0);
        if (st.best > d_out * d_out) {
            st = scan_range(q, st, ob, oe);
        }
    }
    // Over budget: -1 asks the host for the tree search (the distance may be incomplete).
    // (Spending the budget exactly also counts: the fallback is exact either way.)
    dist[sidx[j]] = select(st.best, -1.0, st.left == 0u);
}

// A query's search state: the best squared distance so far and the loop iterations it
// may still spend (set from the budget per query). Software adapters end a shader's
// loops after a fixed number of iterations shared by all loops of an invocation's SIMD
// group (llvmpipe: LP_MAX_TGSI_LOOP_ITERATIONS = 65535), silently, so an exhausted
// search would look complete; the host sizes the budget so that the group's total stays
// under that cap (lanes x budget) and answers the queries that run out of it itself.
struct Scan {
    best: f32,
    left: u32,
}

// Scans sorted[s..e), as far as the budget allows (a query that runs out of it is
// handed to the host's fallback anyway, so the rest need not be scanned).
fn scan_range(q: vec3<f32>, st: Scan, s: u32, e: u32) -> Scan {
    let n = min(e - s, st.left);
    var b = st.best;
    for (var i = s; i < s + n; i++) {
        let d = q - sorted[i].xyz;
        b = min(b, dot(d, d));
    }
    return Scan(b, st.left - n);
}

