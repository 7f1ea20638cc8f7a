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
struct Chains {
    m: vec4<st>,
    c: vec4<st>,
    a0: vec4<st>,
    a1: vec4<st>,
    a2: vec4<st>,
    a3: vec4<st>,
    a4: vec4<st>,
    a5: vec4<st>,
    a6: vec4<st>,
    a7: vec4<st>,
}

// Invocation i's multiplier, offset and eight starting values (both entries start the
// same; tests/smoke_gpu.rs writes this out again on the CPU).
fn start(i: u32) -> Chains {
    let u = f32(i & 1023u) * (1.0 / 1024.0);
    let m = vec4<st>(vec4<f32>(0.999, 0.998, 0.997, 0.996) - u * 1e-3);
    let c = vec4<st>(1.0) - m;
    let a = vec4<st>(vec4<f32>(u, u * 0.5, u * 0.25, u * 0.125));
    return Chains(m, c, a, a + c, a - c, a * m, a + m, a * c, m, c);
}

// The one store that keeps every chain live: the sum of its 32 lanes.
fn finish(i: u32, x: Chains) {
    let t = (x.a0 + x.a1) + (x.a2 + x.a3) + (x.a4 + x.a5) + (x.a6 + x.a7);
    sink[i] = t.x + t.y + t.z + t.w;
}

@compute @workgroup_size(64)
fn mad_fma(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let i = flat(wid, lid);
    var x = start(i);
    for (var k = 0u; k < roof.iters; k++) {
        x.a0 = fma(x.a0, x.m, x.c);
        x.a1 = fma(x.a1, x.m, x.c);
        x.a2 = fma(x.a2, x.m, x.c);
        x.a3 = fma(x.a3, x.m, x.c);
        x.a4 = fma(x.a4, x.m, x.c);
        x.a5 = fma(x.a5, x.m, x.c);
        x.a6 = fma(x.a6, x.m, x.c);
        x.a7 = fma(x.a7, x.m, x.c);
    }
    finish(i, x);
}

@compute @workgroup_size(64)
fn mad_mul_add(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let i = flat(wid, lid);
    var x = start(i);
    for (var k = 0u; k < roof.iters; k++) {
        x.a0 = x.a0 * x.m + x.c;
        x.a1 = x.a1 * x.m + x.c;
        x.a2 = x.a2 * x.m + x.c;
        x.a3 = x.a3 * x.m + x.c;
        x.a4 = x.a4 * x.m + x.c;
        x.a5 = x.a5 * x.m + x.c;
        x.a6 = x.a6 * x.m + x.c;
        x.a7 = x.a7 * x.m + x.c;
    }
    finish(i, x);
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
