//! include precision.wgsl
// The adapter's roofline (`gpu::roofline`, `atppnet bench --roofline`): the multiply-add
// rate it can reach at the activation type `st` (f32, or f16 at Precision::F16), once with
// WGSL `fma()` and once as a separate multiply and add (which the driver may or may not
// contract into one instruction: the point of measuring both), the rate of a loop that
// writes its accumulators once per multiply-add, the cost of storage loads and of
// texel fetches, and the
// storage-buffer bandwidth of a plain copy. Not a kernel of the network: no KernelForm
// row.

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
// 256 x 256 rgba32float (1 MiB, cache resident, like the load kernels' window of src).
@group(0) @binding(4) var tex: texture_2d<f32>;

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

// Four multiply-adds per chain between writes of the loop-carried values: on lavapipe
// every write of a value carried around a loop is a masked blend and, past the 16 AVX
// registers, a spill, so one multiply-add per write (`mad_single`) measures that
// overhead as much as the arithmetic (34.5 against 89 GFLOP/s on this project's
// machine). These two are the rate a kernel can reach; `mad_single` what a loop that
// updates its accumulators once per multiply-add gets.
// Four multiply-adds on one chain: WGSL `fma()` when `fused`, else `a*b+c` (a constant
// at each call site).
fn step4(a: vec4<st>, m: vec4<st>, c: vec4<st>, fused: bool) -> vec4<st> {
    if (fused) {
        return fma(fma(fma(fma(a, m, c), m, c), m, c), m, c);
    }
    return (((a * m + c) * m + c) * m + c) * m + c;
}

// Invocation i's eight chains after ITERS multiply-adds each, four per write.
fn mad4(i: u32, fused: bool) -> Chains {
    var x = start(i);
    for (var k = 0u; k < roof.iters / 4u; k++) {
        x.a0 = step4(x.a0, x.m, x.c, fused);
        x.a1 = step4(x.a1, x.m, x.c, fused);
        x.a2 = step4(x.a2, x.m, x.c, fused);
        x.a3 = step4(x.a3, x.m, x.c, fused);
        x.a4 = step4(x.a4, x.m, x.c, fused);
        x.a5 = step4(x.a5, x.m, x.c, fused);
        x.a6 = step4(x.a6, x.m, x.c, fused);
        x.a7 = step4(x.a7, x.m, x.c, fused);
    }
    return x;
}

@compute @workgroup_size(64)
fn mad_fma(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let i = flat(wid, lid);
    finish(i, mad4(i, true));
}

@compute @workgroup_size(64)
fn mad_mul_add(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let i = flat(wid, lid);
    finish(i, mad4(i, false));
}

@compute @workgroup_size(64)
fn mad_single(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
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

// Storage loads, `roof.iters` per invocation from a 1 MiB window of `src` (cache
// resident), summed so none is dead: a scalar and a vec4 per load at an address that
// differs per invocation, and a vec4 at one the whole workgroup shares (uniform). On
// lavapipe every one is a loop over the 8 lanes with a bounds check each (Mesa 22.3's
// emit_load_mem has no uniform-address path), which is what bounds the CPU forms.
fn load_addr(base: u32, k: u32) -> u32 {
    return (base * 977u + k * 64u) & 65535u;
}

@compute @workgroup_size(64)
fn load_scalar(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let i = flat(wid, lid);
    var a = 0.0;
    for (var k = 0u; k < roof.iters; k++) {
        a += src[load_addr(i, k)].x;
    }
    sink[i] = st(a);
}

@compute @workgroup_size(64)
fn load_vec4(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let i = flat(wid, lid);
    var a = vec4<f32>(0.0);
    for (var k = 0u; k < roof.iters; k++) {
        a += src[load_addr(i, k)];
    }
    sink[i] = st(a.x + a.y + a.z + a.w);
}

@compute @workgroup_size(64)
fn load_uniform(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let i = flat(wid, lid);
    var a = vec4<f32>(0.0);
    for (var k = 0u; k < roof.iters; k++) {
        a += src[load_addr(wid.x, k)];
    }
    sink[i] = st(a.x + a.y + a.z + a.w);
}

// rgba32float texel fetches (textureLoad), at an address that differs per invocation:
// on lavapipe a vectorised address computation and one gather per texel, not a loop
// over the lanes (why the Conv-LSTM's input is a texture: shaders/lstm_pack.wgsl).
@compute @workgroup_size(64)
fn load_texel(@builtin(workgroup_id) wid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let i = flat(wid, lid);
    var a = vec4<f32>(0.0);
    for (var k = 0u; k < roof.iters; k++) {
        let o = load_addr(i, k);
        a += textureLoad(tex, vec2<u32>(o & 255u, o >> 8u), 0);
    }
    sink[i] = st(a.x + a.y + a.z + a.w);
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
