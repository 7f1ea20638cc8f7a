// All-pairs nearest squared distance: the test oracle for the grid search (O(n m), so
// only for small clouds). Target points are staged through workgroup memory in tiles.
// One dispatch covers targets t0 .. t0 + CHUNK (the host loops over chunks, keeping
// each invocation far under software adapters' cap on loop iterations) and folds them
// into the minimum the previous chunks left in `dist`.

struct BruteParams {
    nq: u32,
    nt: u32,
    groups_x: u32,
    t0: u32,
}

@group(0) @binding(0) var<uniform> bp: BruteParams;
@group(0) @binding(1) var<storage, read> queries: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> targets: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> dist: array<f32>;

var<workgroup> tile: array<vec4<f32>, 256>;

// Targets per dispatch (`BRUTE_CHUNK` on the host): 64 tiles, ~16.5k loop iterations.
const CHUNK: u32 = 16384u;

@compute @workgroup_size(256)
fn brute_nearest(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let i = (wid.x + wid.y * bp.groups_x) * 256u + lid;
    let q = queries[min(i, bp.nq - 1u)].xyz;
    var best = 3.0e38;
    if (bp.t0 > 0u && i < bp.nq) {
        best = dist[i];
    }
    let t1 = min(bp.nt, bp.t0 + CHUNK);
    for (var base = bp.t0; base < t1; base += 256u) {
        let j = base + lid;
        if (j < t1) {
            tile[lid] = targets[j];
        }
        workgroupBarrier();
        let cnt = min(256u, t1 - base);
        for (var k = 0u; k < cnt; k++) {
            let d = q - tile[k].xyz;
            best = min(best, d.x * d.x + d.y * d.y + d.z * d.z);
        }
        workgroupBarrier();
    }
    if (i < bp.nq) {
        dist[i] = best;
    }
}
