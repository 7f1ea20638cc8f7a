// Exact nearest-neighbour search for the Chamfer distance, the second half: a complete
// binary tree of axis-aligned boxes over buckets of LEAF consecutive points of the
// Morton-sorted target cloud (heap layout: node 1 is the root, node k has children 2k
// and 2k+1, leaves are nodes P .. 2P-1 for P = next power of two of the bucket count;
// leaves past the last bucket are empty boxes), then a nearest-first depth-first search
// per query that prunes every box farther than the best distance found so far.
//
// Exactness: a box bound is never larger than the distance to any point inside it
// (same f32 subtractions, monotone rounding), so no point that could be nearer is
// ever skipped, whatever the sort quality, outliers or duplicates. The search keeps
// no stack: one bit per tree level records "the other child is still to visit", and
// backtracking walks up the heap indices.

override LEAF: u32 = 32u;

struct TreeParams {
    n: u32,           // target points
    leaves: u32,      // P (power of two)
    level_start: u32, // internal_bounds: first node of the level being built
    groups_x: u32,
    nq: u32,          // query points
    window: u32,      // nearest: sorted neighbours scanned around the query's Morton position
    _p1: u32,
    _p2: u32,
    lo: vec4<f32>,    // the target's Morton quantisation box (see chamfer_sort.wgsl)
    scale: vec4<f32>,
}

@group(0) @binding(0) var<uniform> tp: TreeParams;
@group(0) @binding(1) var<storage, read> tpts: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read_write> nodes: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> queries: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> dist: array<f32>;
@group(0) @binding(5) var<storage, read> qidx: array<u32>;
@group(0) @binding(6) var<storage, read> tkeys: array<u32>;

const BIG: f32 = 3.0e38;

fn linear_id(wid: vec3<u32>, lid: u32, wg: u32) -> u32 {
    return (wid.x + wid.y * tp.groups_x) * wg + lid;
}

@compute @workgroup_size(64)
fn leaf_bounds(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let j = linear_id(wid, lid, 64u);
    if (j < tp.leaves) {
        var lo = vec3<f32>(BIG);
        var hi = vec3<f32>(-BIG);
        let start = j * LEAF;
        let end = min(start + LEAF, tp.n);
        for (var i = start; i < end; i++) {
            let p = tpts[i].xyz;
            lo = min(lo, p);
            hi = max(hi, p);
        }
        let node = tp.leaves + j;
        nodes[2u * node] = vec4<f32>(lo, 0.0);
        nodes[2u * node + 1u] = vec4<f32>(hi, 0.0);
    }
}

@compute @workgroup_size(64)
fn internal_bounds(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let i = linear_id(wid, lid, 64u);
    if (i < tp.level_start) {
        let node = tp.level_start + i;
        let l = 4u * node;
        nodes[2u * node] = min(nodes[l], nodes[l + 2u]);
        nodes[2u * node + 1u] = max(nodes[l + 1u], nodes[l + 3u]);
    }
}

fn box_d2(q: vec3<f32>, node: u32) -> f32 {
    let lo = nodes[2u * node].xyz;
    let hi = nodes[2u * node + 1u].xyz;
    if (lo.x > hi.x) {
        return BIG; // empty leaf
    }
    let d = max(max(lo - q, q - hi), vec3<f32>(0.0));
    return d.x * d.x + d.y * d.y + d.z * d.z;
}

//! include morton.wgsl

fn sq_dist_to(q: vec3<f32>, i: u32) -> f32 {
    let d = q - tpts[i].xyz;
    return d.x * d.x + d.y * d.y + d.z * d.z;
}

@compute @workgroup_size(64)
fn nearest(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let qi = linear_id(wid, lid, 64u);
    if (qi >= tp.nq) {
        return;
    }
    let q = queries[qi].xyz;
    let p2 = tp.leaves;

    // A good first bound makes the search prune from the start: the target points next
    // to the query's own position on the target's Morton curve (binary search in the
    // sorted keys). Without it the first leaves reached are often far from the answer,
    // because sibling boxes overlap and "nearest box first" cannot tell them apart.
    let c = vec3<u32>(clamp(floor((q - tp.lo.xyz) * tp.scale.xyz), vec3<f32>(0.0), vec3<f32>(1023.0)));
    let key = spread10(c.x) | (spread10(c.y) << 1u) | (spread10(c.z) << 2u);
    var lo = 0u;
    var hi = tp.n;
    while (lo < hi) {
        let mid = (lo + hi) >> 1u;
        if (tkeys[mid] < key) {
            lo = mid + 1u;
        } else {
            hi = mid;
        }
    }
    var best = BIG;
    let w0 = select(0u, lo - tp.window, lo > tp.window);
    let w1 = min(lo + tp.window, tp.n);
    for (var i = w0; i < w1; i++) {
        best = min(best, sq_dist_to(q, i));
    }

    // Nearest-first depth-first search. The inner loop walks the tree until this
    // invocation stands on a leaf (or is done); the leaf is scanned after it, so the
    // SIMD lanes of a software adapter scan their leaves together instead of each lane
    // dragging the others through its own leaf loop ("while-while" traversal).
    var node = 1u;
    var depth = 0u;
    var pending = 0u;
    var descend = true;
    // An exact duplicate cannot be beaten: skip the search.
    var done = best == 0.0;
    loop {
        loop {
            if (done) {
                break;
            }
            if (descend) {
                if (node >= p2) {
                    break;
                }
                let l = 2u * node;
                let dl = box_d2(q, l);
                let dr = box_d2(q, l + 1u);
                let near = select(l, l + 1u, dr < dl);
                if (min(dl, dr) < best) {
                    depth += 1u;
                    if (max(dl, dr) < best) {
                        pending |= 1u << depth;
                    }
                    node = near;
                    continue;
                }
                descend = false;
            }
            if (depth == 0u) {
                done = true;
                break;
            }
            let bit = 1u << depth;
            if ((pending & bit) != 0u) {
                pending &= ~bit;
                node ^= 1u;
                descend = box_d2(q, node) < best;
                continue;
            }
            node >>= 1u;
            depth -= 1u;
        }
        if (done) {
            break;
        }
        let start = (node - p2) * LEAF;
        let end = min(start + LEAF, tp.n);
        for (var i = start; i < end; i++) {
            best = min(best, sq_dist_to(q, i));
        }
        descend = false;
    }
    dist[qidx[qi]] = best;
}
