//! include precision.wgsl
// The adapter's roofline (`gpu::roofline`, `atppnet bench --roofline`): the multiply-add
// rate it can reach at the activation type `st` (f32, or f16 at Precision::F16), once with
// WGSL `fma()` and once as a separate multiply and add (which the driver may or may not
// contract into one instruction: the point of measuring both), and the storage-buffer
// bandwidth of a plain copy. Not a kernel of the network: no KernelForm row.

struct Roof {
    // Elements (vec4) of `src` / `dst` for `copy`.
    n: u32,
    // Loop iterations per invocation of the multiply-add kernels.
    iters: u32,
    // Workgroups along x (the grid's row length), for the flat invocation index.
    groups_x: u32,
    _pad: u32,
}

@group(0) @binding(0) var<uniform> roof: Roof;
@group(0) @binding(1) var<storage, read_write> sink: array<st>;
@group(0) @binding(2) var<storage, read> src: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> dst: array<vec4<f32>>;

// Invocations per workgroup of every entry point here.
const WG: u32 = 64u;

fn flat(wid: vec3<u32>, lid: u32) -> u32 {
    return (wid.x + wid.y * roof.groups_x) * WG + lid;
}

// Eight independent chains of vec4 multiply-adds per invocation (32 lanes of work, so
// an 8-wide SIMD lane or a GPU ALU pipeline is never waiting on its own last result):
// 64 floating-point operations per iteration. a <- a * m + c with m < 1 converges to
// c / (1 - m) = 1, so f16 neither overflows nor goes denormal; m and c depend on the
// invocation so nothing folds to a constant. One store per invocation keeps it live.
fn seeds(i: u32) -> array<vec4<st>, 3> {
    let u = f32(i & 1023u) * (1.0 / 1024.0);
    let m = vec4<st>(vec4<f32>(0.999, 0.998, 0.997, 0.996) - u * 1e-3);
    let c = vec4<st>(1.0) - m;
    let a = vec4<st>(vec4<f32>(u, u * 0.5, u * 0.25, u * 0.125));
    return array<vec4<st>, 3>(m, c, a);
}

@compute @workgroup_size(64)
fn mad_fma(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let i = flat(wid, lid);
    let s = seeds(i);
    let m = s[0];
    let c = s[1];
    var a0 = s[2];
    var a1 = s[2] + c;
    var a2 = s[2] - c;
    var a3 = s[2] * m;
    var a4 = s[2] + m;
    var a5 = s[2] * c;
    var a6 = m;
    var a7 = c;
    for (var k = 0u; k < roof.iters; k++) {
        a0 = fma(a0, m, c);
        a1 = fma(a1, m, c);
        a2 = fma(a2, m, c);
        a3 = fma(a3, m, c);
        a4 = fma(a4, m, c);
        a5 = fma(a5, m, c);
        a6 = fma(a6, m, c);
        a7 = fma(a7, m, c);
    }
    let t = (a0 + a1) + (a2 + a3) + (a4 + a5) + (a6 + a7);
    sink[i] = t.x + t.y + t.z + t.w;
}

@compute @workgroup_size(64)
fn mad_mul_add(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let i = flat(wid, lid);
    let s = seeds(i);
    let m = s[0];
    let c = s[1];
    var a0 = s[2];
    var a1 = s[2] + c;
    var a2 = s[2] - c;
    var a3 = s[2] * m;
    var a4 = s[2] + m;
    var a5 = s[2] * c;
    var a6 = m;
    var a7 = c;
    for (var k = 0u; k < roof.iters; k++) {
        a0 = a0 * m + c;
        a1 = a1 * m + c;
        a2 = a2 * m + c;
        a3 = a3 * m + c;
        a4 = a4 * m + c;
        a5 = a5 * m + c;
        a6 = a6 * m + c;
        a7 = a7 * m + c;
    }
    let t = (a0 + a1) + (a2 + a3) + (a4 + a5) + (a6 + a7);
    sink[i] = t.x + t.y + t.z + t.w;
}

// dst = src over `n` vec4s, grid-stride: bytes moved = 32 per element (16 read, 16
// written).
@compute @workgroup_size(64)
fn stream_copy(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32,
        @builtin(num_workgroups) ng: vec3<u32>) {
    let stride = ng.x * ng.y * WG;
    for (var j = flat(wid, lid); j < roof.n; j += stride) {
        dst[j] = src[j];
    }
}
