// The transposed convolutions' parameters (plan::ops::convt's ConvTransposeP, field for
// field) and the bindings convt.wgsl and convt_sg.wgsl share; each adds its weights
// (convt.wgsl: the storage copy at 2 and a uniform window at 4, convt_sg.wgsl: the
// window at 4). `w_off` / `bias_off` are read by the plain kernel (PyTorch layout),
// `co0` (the block's first output channel) by the windowed ones.

struct ConvTranspose {
    frames: u32, cin: u32, cout: u32, tin: u32,
    hin: u32, win: u32, tout: u32, kt: u32,
    in_off: u32, in_fs: u32, o_off: u32, o_fs: u32,
    w_off: u32, bias_off: u32, act: u32, co0: u32,
}

@group(0) @binding(0) var<storage, read_write> src: array<f32>;
@group(0) @binding(1) var<storage, read_write> dst: array<f32>;
@group(0) @binding(3) var<uniform> p: ConvTranspose;

// Input time tap kz of 4 (output time, input pixel) pairs (output times ot, pixels sp):
// in(t - kz) exists where m is 1 (time taps overlap at stride 1; a missing frame adds
// 0), at frame-local offsets ib (clamped, so every load stays inside).
struct TimeTap {
    m: vec4<f32>,
    ib: vec4<u32>,
}

fn time_tap(ot: vec4<i32>, kz: u32, sp: vec4<u32>) -> TimeTap {
    let it = ot - vec4<i32>(i32(kz));
    let ok = it >= vec4<i32>(0) & it < vec4<i32>(i32(p.tin));
    let m = select(vec4<f32>(0.0), vec4<f32>(1.0), ok);
    let ib = vec4<u32>(clamp(it, vec4<i32>(0), vec4<i32>(i32(p.tin) - 1))) * (p.hin * p.win) + sp;
    return TimeTap(m, ib);
}

// The 4 pairs' input values of the plane at `o` (a channel of the frame) for time tap tt.
fn tap_values(o: u32, tt: TimeTap) -> vec4<f32> {
    return vec4<f32>(src[o + tt.ib.x], src[o + tt.ib.y], src[o + tt.ib.z], src[o + tt.ib.w]) * tt.m;
}
