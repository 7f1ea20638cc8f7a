// Morton-order sort of a point cloud, the first half of building the Chamfer search tree.
//
// Keys are 30-bit Morton codes of cubic cells (10 bits per axis) of a box the host picks
// from robust percentiles; points outside it are clamped to the border cells. The box
// only decides how well the sort groups nearby points, never correctness: the tree's
// bounds are computed from the real coordinates afterwards.
//
// The sort is an LSD radix sort with 4-bit digits (8 passes). Each pass runs
// radix_hist (per-tile digit counts), radix_scan (one exclusive scan over all
// digit-major counts, giving every (digit, tile) its output offset) and radix_scatter.
// Stability, which LSD radix sort needs, comes from ranking each key among the equal
// digits *before it in its tile* with per-digit bit masks and popcounts: no per-thread
// serial loops and only 512 bytes of workgroup memory.

struct Params {
    n: u32,
    shift: u32,
    num_tiles: u32,
    groups_x: u32,
    lo: vec4<f32>,
    scale: vec4<f32>,
}

@group(0) @binding(0) var<uniform> prm: Params;
@group(0) @binding(1) var<storage, read> pts: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read_write> keys_out: array<u32>;
@group(0) @binding(3) var<storage, read_write> vals_out: array<u32>;
@group(0) @binding(4) var<storage, read> keys_in: array<u32>;
@group(0) @binding(5) var<storage, read> vals_in: array<u32>;
@group(0) @binding(6) var<storage, read_write> hist: array<u32>;
@group(0) @binding(7) var<storage, read_write> pts_out: array<vec4<f32>>;

const TILE: u32 = 256u;

// 16 digits x 8 words of 32 bits: bit t of digit d's mask says key t of the tile has digit d.
var<workgroup> masks: array<atomic<u32>, 128>;
var<workgroup> sums: array<u32, 256>;

//! include morton.wgsl

@compute @workgroup_size(256)
fn morton(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let i = (wid.x + wid.y * prm.groups_x) * TILE + lid;
    if (i < prm.n) {
        let c = clamp(floor((pts[i].xyz - prm.lo.xyz) * prm.scale.xyz), vec3<f32>(0.0), vec3<f32>(1023.0));
        let q = vec3<u32>(c);
        keys_out[i] = spread10(q.x) | (spread10(q.y) << 1u) | (spread10(q.z) << 2u);
        vals_out[i] = i;
    }
}

fn build_masks(tile: u32, lid: u32) -> u32 {
    if (lid < 128u) {
        atomicStore(&masks[lid], 0u);
    }
    workgroupBarrier();
    let i = tile * TILE + lid;
    var d = 16u;
    if (i < prm.n) {
        d = (keys_in[i] >> prm.shift) & 15u;
        atomicOr(&masks[d * 8u + (lid >> 5u)], 1u << (lid & 31u));
    }
    workgroupBarrier();
    return d;
}

@compute @workgroup_size(256)
fn radix_hist(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let tile = wid.x + wid.y * prm.groups_x;
    _ = build_masks(tile, lid);
    if (lid < 16u && tile < prm.num_tiles) {
        var c = 0u;
        for (var k = 0u; k < 8u; k++) {
            c += countOneBits(atomicLoad(&masks[lid * 8u + k]));
        }
        hist[lid * prm.num_tiles + tile] = c;
    }
}

// One workgroup: exclusive scan of the 16 * num_tiles digit-major counts in place.
@compute @workgroup_size(256)
fn radix_scan(@builtin(local_invocation_index) lid: u32) {
    let total = 16u * prm.num_tiles;
    let chunk = (total + 255u) / 256u;
    let begin = min(lid * chunk, total);
    let end = min(begin + chunk, total);
    var s = 0u;
    for (var i = begin; i < end; i++) {
        s += hist[i];
    }
    sums[lid] = s;
    workgroupBarrier();
    for (var off = 1u; off < 256u; off = off << 1u) {
        var v = sums[lid];
        if (lid >= off) {
            v += sums[lid - off];
        }
        workgroupBarrier();
        sums[lid] = v;
        workgroupBarrier();
    }
    var run = sums[lid] - s;
    for (var i = begin; i < end; i++) {
        let h = hist[i];
        hist[i] = run;
        run += h;
    }
}

@compute @workgroup_size(256)
fn radix_scatter(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let tile = wid.x + wid.y * prm.groups_x;
    let d = build_masks(tile, lid);
    let i = tile * TILE + lid;
    if (i < prm.n) {
        let word = lid >> 5u;
        var rank = countOneBits(atomicLoad(&masks[d * 8u + word]) & ((1u << (lid & 31u)) - 1u));
        for (var k = 0u; k < word; k++) {
            rank += countOneBits(atomicLoad(&masks[d * 8u + k]));
        }
        let pos = hist[d * prm.num_tiles + tile] + rank;
        keys_out[pos] = keys_in[i];
        vals_out[pos] = vals_in[i];
    }
}

// pts_out[i] = pts[order[i]]: the cloud in Morton order.
@compute @workgroup_size(256)
fn gather(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let i = (wid.x + wid.y * prm.groups_x) * TILE + lid;
    if (i < prm.n) {
        pts_out[i] = pts[vals_in[i]];
    }
}
