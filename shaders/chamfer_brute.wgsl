// All-pairs nearest squared distance: the test oracle for the tree search (O(n m), so
// only for small clouds). Target points are staged through workgroup memory in tiles.

struct BruteParams {
    nq: u32,
    nt: u32,
    groups_x: u32,
    _p0: u32,
}

@group(0) @binding(0) var<uniform> bp: BruteParams;
@group(0) @binding(1) var<storage, read> queries: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> targets: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> dist: array<f32>;

var<workgroup> tile: array<vec4<f32>, 256>;

@compute @workgroup_size(256)
fn brute_nearest(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let i = (wid.x + wid.y * bp.groups_x) * 256u + lid;
    let q = queries[min(i, bp.nq - 1u)].xyz;
    var best = 3.0e38;
    for (var base = 0u; base < bp.nt; base += 256u) {
        let j = base + lid;
        if (j < bp.nt) {
            tile[lid] = targets[j];
        }
        workgroupBarrier();
        let cnt = min(256u, bp.nt - base);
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
