//! Per-kernel throughput on the current adapter, printed as numbers (median of runs):
//! the Conv-LSTM cell at the three KITTI level sizes, the 3x3 circular conv and the
//! transposed conv, and a whole forward at 16x128. `cargo bench --bench kernels [--
//! --quick] [-- NAME...]`: a benchmark (`forward`, `lstm`, `conv`, `convt`) and/or a
//! kernel form (`sg4`: the subgroup row kernels CPU adapters with subgroups run;
//! `tiled4`: 4 pixels per invocation without subgroups; `tiled`: 1, what GPUs run;
//! `plain`: weights from storage), both given meaning both (`lstm sg4`).

use std::time::Instant;

use atppnet::model::params::{pack_conv_tiled, pack_lstm, transpose_io, ConvW, LstmW};
use atppnet::plan::graph::{Graph, Tuning};
use atppnet::plan::network::whole;
use atppnet::plan::ops::{self, Act, ConvGeom, LstmIo, Src};
use atppnet::plan::Plan;
use atppnet::Context;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

/// Process CPU seconds (all threads): on a software adapter this is the work done,
/// less sensitive than wall time to other load on the machine.
fn cpu_seconds() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let f: Vec<&str> = s
        .rsplit(')')
        .next()
        .unwrap_or("")
        .split_whitespace()
        .collect();
    let t = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (t(11) + t(12)) / 100.0
}

fn time(plan: &Plan, inputs: &[&[f32]], iters: usize) -> f64 {
    let c0 = cpu_seconds();
    let w0 = Instant::now();
    let r = time_wall(plan, inputs, iters);
    let cpu = cpu_seconds() - c0;
    let wall = w0.elapsed().as_secs_f64();
    eprintln!(
        "    (cpu {:.2}s over wall {:.2}s for {} runs)",
        cpu,
        wall,
        iters + 1
    );
    r
}

fn time_wall(plan: &Plan, inputs: &[&[f32]], iters: usize) -> f64 {
    plan.run(inputs).unwrap();
    median(
        (0..iters)
            .map(|_| {
                let t = Instant::now();
                plan.run(inputs).unwrap();
                t.elapsed().as_secs_f64()
            })
            .collect(),
    )
}

/// Kernel variants: `Plain` weights from storage; `Tiled(px)` uniform windows with `px`
/// pixels per invocation; `Sg` the 4-pixel kernels with subgroup-shared weight loads
/// (what CPU adapters with subgroups run).
#[derive(Clone, Copy)]
enum Kind {
    Plain,
    Tiled(u32),
    Sg,
}

impl Kind {
    fn name(self) -> String {
        match self {
            Kind::Plain => "plain".into(),
            Kind::Sg => "sg4".into(),
            Kind::Tiled(1) => "tiled".into(),
            Kind::Tiled(px) => format!("tiled{px}"),
        }
    }

    fn tuning(self) -> Tuning {
        let px = match self {
            Kind::Tiled(px) => px,
            Kind::Plain => 1,
            Kind::Sg => 4,
        };
        Tuning {
            lstm_pixels: px,
            conv_pixels: px,
            subgroups: matches!(self, Kind::Sg),
            gemm: false,
            winograd: atppnet::plan::tuning::Winograd::Off,
        }
    }
}

fn lstm(ctx: &Context, c: usize, cin: usize, h: usize, w: usize, reps: usize, kind: Kind) {
    let hw = h * w;
    let plain = matches!(kind, Kind::Plain);
    let mut g = Graph {
        tuning: kind.tuning(),
        ..Graph::default()
    };
    let x = g.pinned(cin * hw, "x");
    let hs = g.pinned(c * hw, "h");
    let cs = g.tensor(c * hw, "c");
    let out = g.pinned(c * hw, "out");
    let n_w = 4 * c * (cin + c) * 9;
    let raw: Vec<f32> = (0..n_w + 4 * c)
        .map(|i| ((i * 7919) % 1000) as f32 * 1e-4 - 0.05)
        .collect();
    let mut wts = Vec::new();
    let mut cw = pack_lstm(&mut wts, &raw[..n_w], &raw[n_w..], c, cin + c);
    if plain {
        wts.clear();
        cw = LstmW {
            conv: ConvW {
                off: 0,
                bias: Some(n_w as u32),
                cout: 4 * c,
                cin: cin + c,
                kt: 1,
                kh: 3,
                kw: 3,
                tiled: None,
            },
            tiled: None,
            wino: None,
        };
        wts.extend_from_slice(&raw);
    }
    for _ in 0..reps {
        let io = LstmIo {
            a: whole(x, cin * hw),
            a_ch: cin,
            b: None,
            h: Some(whole(hs, c * hw)),
            c: whole(cs, c * hw),
            has_c: true,
            out: whole(out, c * hw),
            out2: None,
        };
        ops::lstm(&mut g, io, &cw, 1, c, h, w);
    }
    let flops = g.flops() as f64;
    let plan = Plan::new(ctx, &g, &wts, &[x, hs], &[out]).unwrap();
    let xv = vec![0.5f32; cin * hw];
    let hv = vec![0.25f32; c * hw];
    let t = time(&plan, &[&xv, &hv], 3);
    println!(
        "lstm {:<6} C={c:<4} Cx={cin:<4} {h}x{w}: {:8.2} ms/cell  {:6.2} GFLOP/s",
        kind.name(),
        t * 1e3 / reps as f64,
        flops / t / 1e9
    );
}

fn conv(ctx: &Context, cin: usize, cout: usize, frames: usize, h: usize, w: usize, kind: Kind) {
    let shape = (cin, cout, frames, h, w);
    by_difference("conv3x3", kind, shape, |reps| {
        conv_reps(ctx, shape, kind, reps)
    });
}

/// Prints the time of one op as the difference between a plan with it 6 times and one
/// with it once, over 5 (`reps(n)`: median seconds of the plan with `n`, FLOPs of one).
fn by_difference(
    name: &str,
    kind: Kind,
    (cin, cout, frames, h, w): (usize, usize, usize, usize, usize),
    reps: impl Fn(usize) -> (f64, f64),
) {
    let (t1, flops) = reps(1);
    let (t6, _) = reps(6);
    let t = (t6 - t1) / 5.0;
    println!(
        "{name} {:<6} {cin:>3}->{cout:<3} x{frames} {h}x{w}: {:8.2} ms  {:6.2} GFLOP/s",
        kind.name(),
        t * 1e3,
        flops / t / 1e9
    );
}

/// The plan of [`conv`] with the op `reps` times: (median seconds, FLOPs of one op).
/// Timed as a difference like [`convt`]: at 64x2048 the upload and readback are a
/// third of one op's time.
fn conv_reps(
    ctx: &Context,
    (cin, cout, frames, h, w): (usize, usize, usize, usize, usize),
    kind: Kind,
    reps: usize,
) -> (f64, f64) {
    let hw = h * w;
    let tiled = !matches!(kind, Kind::Plain);
    let mut g = Graph {
        tuning: kind.tuning(),
        ..Graph::default()
    };
    let x = g.pinned(frames * cin * hw, "x");
    let y = g.pinned(frames * cout * hw, "y");
    let n_w = cout * cin * 9;
    let mut wts: Vec<f32> = (0..n_w + cout)
        .map(|i| ((i * 7919) % 1000) as f32 * 1e-4 - 0.05)
        .collect();
    let mut cw = ConvW {
        off: 0,
        bias: Some(n_w as u32),
        cout,
        cin,
        kt: 1,
        kh: 3,
        kw: 3,
        tiled: None,
    };
    if tiled {
        let (w, b) = (wts[..n_w].to_vec(), wts[n_w..].to_vec());
        pack_conv_tiled(&mut wts, &w, Some(&b), &mut cw);
    }
    for _ in 0..reps {
        ops::conv(
            &mut g,
            Src {
                s: whole(x, cin * hw),
                ch: cin,
                relu6: false,
            },
            None,
            whole(y, cout * hw),
            &cw,
            ConvGeom::same2d(frames, h, w, 1, true),
            Act::Leaky,
        );
    }
    let flops = g.flops() as f64 / reps as f64;
    let plan = Plan::new(ctx, &g, &wts, &[x], &[y]).unwrap();
    let xv = vec![0.5f32; frames * cin * hw];
    (time(&plan, &[&xv], 3), flops)
}

/// The 2D transposed conv (kernel = stride = (2, 4)) of the last up block: `cin` ->
/// `cout` channels from `h x w` to `2h x 4w`. Timed as the difference between a plan
/// with the op 6 times and one with it once, over 5: the upload of the input and the
/// readback of the 8x larger output would otherwise be most of the time measured.
fn convt(ctx: &Context, cin: usize, cout: usize, frames: usize, h: usize, w: usize, kind: Kind) {
    let shape = (cin, cout, frames, h, w);
    by_difference("convt2x4", kind, shape, |reps| {
        convt_reps(ctx, shape, kind, reps)
    });
}

/// The plan of [`convt`] with the op `reps` times: (median seconds, FLOPs of one op).
fn convt_reps(
    ctx: &Context,
    (cin, cout, frames, h, w): (usize, usize, usize, usize, usize),
    kind: Kind,
    reps: usize,
) -> (f64, f64) {
    let mut g = Graph {
        tuning: kind.tuning(),
        ..Graph::default()
    };
    let x = g.pinned(frames * cin * h * w, "x");
    let y = g.pinned(frames * cout * h * w * 8, "y");
    let n_w = cin * cout * 8;
    let mut wts: Vec<f32> = (0..n_w + cout)
        .map(|i| ((i * 7919) % 1000) as f32 * 1e-4 - 0.05)
        .collect();
    let mut cw = ConvW {
        off: 0,
        bias: Some(n_w as u32),
        cout,
        cin,
        kt: 1,
        kh: 2,
        kw: 4,
        tiled: None,
    };
    if !matches!(kind, Kind::Plain) {
        let (wt, b) = (transpose_io(&wts[..n_w], &cw), wts[n_w..].to_vec());
        pack_conv_tiled(&mut wts, &wt, Some(&b), &mut cw);
    }
    for _ in 0..reps {
        ops::convt(
            &mut g,
            whole(x, cin * h * w),
            whole(y, cout * h * w * 8),
            &cw,
            frames,
            (1, h, w),
            Act::Leaky,
        );
    }
    let flops = g.flops() as f64 / reps as f64;
    let plan = Plan::new(ctx, &g, &wts, &[x], &[y]).unwrap();
    let xv = vec![0.5f32; frames * cin * h * w];
    (time(&plan, &[&xv], 3), flops)
}

/// A whole KITTI-architecture forward (random weights) at `h x w`, batch 1.
fn forward(ctx: &Context, h: usize, w: usize) {
    use atppnet::model::synth::{random_checkpoint, ArchSpec};
    use atppnet::tensors::TensorFile;
    let mut sensor = atppnet::SensorConfig::kitti();
    sensor.height = h;
    sensor.width = w;
    let bytes = random_checkpoint(&ArchSpec::kitti(), &sensor, 3).unwrap();
    let f = TensorFile::from_bytes(&bytes, "random".as_ref()).unwrap();
    let model = atppnet::Model::from_file(&f, &atppnet::ModelOptions::default()).unwrap();
    let mut sess = atppnet::Session::new(ctx, &model, 1, h, w).unwrap();
    let past = vec![12.0f32; 5 * h * w];
    sess.predict(&past).unwrap();
    let t: Vec<f64> = (0..3)
        .map(|_| {
            let t = Instant::now();
            sess.predict(&past).unwrap();
            t.elapsed().as_secs_f64()
        })
        .collect();
    let med = median(t);
    println!(
        "forward kitti {h}x{w} b1: {:8.1} ms  {:6.2} GFLOP/s  {} dispatches",
        med * 1e3,
        sess.flops() as f64 / med / 1e9,
        sess.dispatch_count()
    );
}

fn main() {
    let ctx = Context::new().expect("adapter");
    println!("adapter: {} ({:?})", ctx.info().name, ctx.info().backend);
    let args: Vec<String> = std::env::args().skip(1).collect();
    let quick = args.iter().any(|a| a == "--quick");
    // Other non-flag arguments pick benchmarks by name: `forward`, `lstm`, `conv`, or
    // `tiled` / `plain` (cargo passes `--bench`, which is skipped like every flag).
    let picks: Vec<&str> = args
        .iter()
        .filter(|a| !a.starts_with("--"))
        .map(|a| a.as_str())
        .collect();
    // Names and kinds combine: `lstm sg4` runs the sg4 LSTM only.
    let names = ["forward", "lstm", "conv", "convt"];
    let (np, kp): (Vec<&str>, Vec<&str>) = picks.iter().partition(|p| names.contains(p));
    let want = |name: &str, kind: &str| {
        (np.is_empty() || np.contains(&name))
            && (kp.is_empty() || kind.is_empty() || kp.contains(&kind))
    };
    let (h0, w0) = if quick { (16, 128) } else { (32, 512) };
    if want("forward", "") {
        forward(&ctx, 16, 128);
    }
    // The subgroup forms exist for the LSTM and the 3x3 / 1x1 convs.
    let mut forms = vec![Kind::Tiled(4), Kind::Tiled(1), Kind::Plain];
    if ctx.features().contains(wgpu::Features::SUBGROUP) {
        forms.insert(0, Kind::Sg);
    }
    for kind in forms.iter().copied() {
        if want("lstm", &kind.name()) {
            lstm(&ctx, 32, 32, h0, w0, 4, kind);
            lstm(&ctx, 64, 64, h0 / 2, w0 / 4, 4, kind);
            lstm(&ctx, 128, 128, h0 / 4, w0 / 16, 4, kind);
        }
    }
    for kind in forms.iter().copied() {
        if matches!(kind, Kind::Tiled(1)) {
            continue;
        }
        if want("convt", &kind.name()) {
            convt(&ctx, 32, 16, 5, h0, w0, kind);
            convt(&ctx, 64, 32, 5, h0 / 2, w0 / 4, kind);
        }
    }
    for kind in forms.iter().copied() {
        if want("conv", &kind.name()) {
            // The decoder's largest: up block 1's convs at 32x512, block 0's at 64x2048.
            conv(&ctx, 64, 32, 5, h0, w0, kind);
            conv(&ctx, 32, 16, 5, h0 * 2, w0 * 4, kind);
        }
    }
}
