//! The command line's edges as a new user meets them (issue 13, item 4): clap's own
//! messages and exit codes, a bad `WGPU_BACKEND`, output paths checked before any GPU
//! work, value enums that list their values, `--adapter` only where a GPU is opened,
//! preprocess defaults, `info`'s dispatch count, `RUST_LOG` and `-q`.
//!
//! Checks that must happen "before the GPU" run with `WGPU_BACKEND=foo`: had the
//! command opened an adapter first, the error would be about the backend instead.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("atppnet-edges-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run(args: &[&str], env: &[(&str, &str)], cwd: Option<&Path>) -> (i32, String, String) {
    let mut c = Command::new(env!("CARGO_BIN_EXE_atppnet"));
    c.args(args).env_remove("RUST_LOG");
    for (k, v) in env {
        c.env(k, v);
    }
    if let Some(d) = cwd {
        c.current_dir(d);
    }
    let o: Output = c.output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(!err.contains("panicked"), "panic: {err}");
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    (o.status.code().unwrap_or(-1), out, err)
}

fn atppnet(args: &[&str]) -> (i32, String, String) {
    run(args, &[], None)
}

/// The m3 golden checkpoint (small, valid) written to `dir`.
fn weights(dir: &Path) -> String {
    let src = common::root().join("tests/golden/net/m3.weights.safetensors");
    let w = dir.join("w.safetensors");
    std::fs::write(&w, common::expand_weights(&src)).unwrap();
    w.display().to_string()
}

fn assert_mentions(err: &str, needles: &[&str]) {
    for n in needles {
        assert!(err.contains(n), "`{err}` does not mention `{n}`");
    }
}

#[test]
fn parse_errors_are_clap_messages_with_exit_code_2() {
    let (code, _, err) = atppnet(&["predict", "--foo"]);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.starts_with("error: unexpected argument '--foo' found"),
        "{err}"
    );
    assert!(
        !err.contains("input:"),
        "wrapped in the engine's error: {err}"
    );
    assert_mentions(&err, &["Usage:"]);
}

#[test]
fn help_and_version_exit_0() {
    for args in [&["--help"][..], &["predict", "--help"], &["help", "eval"]] {
        let (code, out, err) = atppnet(args);
        assert_eq!(code, 0, "{args:?}: {err}");
        assert!(out.contains("Usage:"), "{args:?}: {out}");
    }
    let (code, out, _) = atppnet(&["--version"]);
    assert_eq!(code, 0);
    assert_eq!(out.trim(), format!("atppnet {}", env!("CARGO_PKG_VERSION")));
}

#[test]
fn a_bad_wgpu_backend_is_named_with_the_valid_ones() {
    let (code, _, err) = run(
        &["bench", "--chamfer", "--points", "100"],
        &[("WGPU_BACKEND", "foo")],
        None,
    );
    assert_eq!(code, 1);
    assert_mentions(
        &err,
        &["WGPU_BACKEND", "`foo`", "vulkan", "gl", "metal", "dx12"],
    );
}

#[test]
fn predict_output_is_checked_before_the_gpu() {
    let d = tmpdir("predict-out");
    let w = weights(&d);
    let inp = d.join("in.safetensors").display().to_string();
    let cases = [
        (d.join("no/such/folder/out.safetensors"), "does not exist"),
        (d.clone(), "is a directory"),
    ];
    for (out, why) in cases {
        let out = out.display().to_string();
        let args = [
            "predict",
            "--weights",
            &w,
            "--input",
            &inp,
            "--output",
            &out,
        ];
        let (code, _, err) = run(&args, &[("WGPU_BACKEND", "foo")], None);
        assert_eq!(code, 1);
        assert_mentions(&err, &["--output", &out, why]);
        assert!(!err.contains("WGPU_BACKEND"), "{err}");
    }
}

#[test]
fn output_folders_are_checked_before_the_work() {
    let d = tmpdir("dirs");
    let file = d.join("a-file");
    std::fs::write(&file, b"x").unwrap();
    let under = file.join("sub").display().to_string();
    let file = file.display().to_string();
    let w = weights(&d);
    let seq = d.display().to_string();
    let cases: [(&[&str], &str); 4] = [
        (&["demo", "--out", &file], "--out"),
        (&["demo", "--out", &under], "--out"),
        (
            &["eval", "--sequence", &seq, "--weights", &w, "--save", &file],
            "--save",
        ),
        (&["preprocess", "--scans", &seq, "--out", &under], "--out"),
    ];
    for (args, flag) in cases {
        let (code, _, err) = run(args, &[("WGPU_BACKEND", "foo")], None);
        assert_eq!(code, 1, "{args:?}: {err}");
        assert_mentions(&err, &[flag, "not a directory"]);
        assert!(!err.contains("WGPU_BACKEND"), "{args:?}: {err}");
    }
}

#[test]
fn demo_windows_0_is_refused_by_the_parser() {
    let (code, _, err) = run(
        &["demo", "--windows", "0"],
        &[("WGPU_BACKEND", "foo")],
        None,
    );
    assert_eq!(code, 2, "{err}");
    assert_mentions(&err, &["--windows", "at least 1"]);
}

#[test]
fn value_enums_list_their_values() {
    let cases: [(&[&str], &[&str]); 5] = [
        (
            &["demo", "--scenario", "moon"],
            &["city", "highway", "open"],
        ),
        (
            &["info", "--weights", "w", "--sensor", "velodyne"],
            &["kitti", "nuscenes"],
        ),
        (
            &["preprocess", "--scans", "s", "--out", "o", "--sensor", "x"],
            &["kitti", "nuscenes"],
        ),
        (
            &["bench", "--tuning", "fast"],
            &["auto", "gpu", "cpu", "cpu-nosg"],
        ),
        (
            &["predict", "--winograd", "f3"],
            &["auto", "off", "f2", "f4"],
        ),
    ];
    for (args, values) in cases {
        let (code, _, err) = atppnet(args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert_mentions(&err, &["possible values"]);
        assert_mentions(&err, values);
    }
}

#[test]
fn adapter_is_a_flag_of_the_gpu_commands_only() {
    for args in [
        &["--adapter", "x", "demo"][..],
        &["simulate", "--out", "o", "--adapter", "x"],
        &["preprocess", "--scans", "s", "--out", "o", "--adapter", "x"],
    ] {
        let (code, _, err) = atppnet(args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert_mentions(&err, &["unexpected argument '--adapter'"]);
    }
    for cmd in ["demo", "predict", "eval", "bench", "info"] {
        let (code, out, _) = atppnet(&[cmd, "--help"]);
        assert_eq!(code, 0);
        assert!(out.contains("--adapter"), "{cmd} has no --adapter");
    }
}

#[test]
fn preprocess_defaults_to_kitti() {
    let d = tmpdir("pre");
    let scans = d.join("velodyne");
    std::fs::create_dir_all(&scans).unwrap();
    let s = scans.display().to_string();
    let out = d.join("out").display().to_string();
    let (code, _, err) = atppnet(&["preprocess", "--scans", &s, "--out", &out]);
    assert_eq!(code, 1);
    assert_mentions(&err, &["no KITTI .bin scans"]);
    // Two points in front of the car, in KITTI's x, y, z, intensity records.
    let pts: [f32; 8] = [10.0, 0.0, 0.0, 0.5, 0.0, 20.0, -1.0, 0.3];
    std::fs::write(scans.join("000000.bin"), bytemuck_bytes(&pts)).unwrap();
    let (code, _, err) = atppnet(&["preprocess", "--scans", &s, "--out", &out]);
    assert_eq!(code, 0, "{err}");
    assert_mentions(&err, &["64x2048"]);
    let range = atppnet::data::read_npy_f32(&d.join("out/range/000000.npy")).unwrap();
    assert_eq!(range.shape, vec![64, 2048]);
    // -q: no summary (and no progress bar).
    let (code, _, err) = atppnet(&["preprocess", "-q", "--scans", &s, "--out", &out]);
    assert_eq!((code, err.as_str()), (0, ""));
}

fn bytemuck_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn dispatches(stdout: &str) -> usize {
    let line = stdout
        .lines()
        .find(|l| l.starts_with("dispatches"))
        .unwrap_or_else(|| panic!("no dispatches line in {stdout}"));
    line.split_whitespace().nth(1).unwrap().parse().unwrap()
}

#[test]
fn info_counts_the_dispatches_of_the_tuning_the_run_uses() {
    let d = tmpdir("info");
    let w = weights(&d);
    let info = |t: &str| {
        let (code, out, err) = atppnet(&["info", "--weights", &w, "--tuning", t]);
        assert_eq!(code, 0, "{err}");
        dispatches(&out)
    };
    let (auto, gpu, nosg) = (info("auto"), info("gpu"), info("cpu-nosg"));
    assert_ne!(gpu, nosg, "the two tunings plan different kernels");
    // What a session on this adapter actually plans (bench reports it).
    let (code, out, err) = atppnet(&[
        "bench",
        "--weights",
        &w,
        "--height",
        "16",
        "--width",
        "128",
        "--iters",
        "1",
        "--warmup",
        "0",
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let js: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert_eq!(js["dispatches"].as_u64(), Some(auto as u64), "{out}");
}

#[test]
fn rust_log_shows_the_engines_log() {
    let d = tmpdir("log");
    let w = weights(&d);
    let args = ["info", "--weights", w.as_str()];
    let (_, _, quiet) = atppnet(&args);
    assert!(!quiet.contains("INFO"), "logs without RUST_LOG: {quiet}");
    let (code, _, err) = run(&args, &[("RUST_LOG", "info")], None);
    assert_eq!(code, 0, "{err}");
    assert_mentions(&err, &["INFO", "atppnet::gpu::context", "adapter"]);
}

#[test]
fn demo_finds_its_weights_from_any_directory() {
    // A made-up adapter name stops the demo right after it loaded the shipped weights.
    let d = tmpdir("anywhere");
    let (code, _, err) = run(
        &[
            "demo",
            "--windows",
            "1",
            "--no-save",
            "--adapter",
            "no-such-adapter-xyz",
        ],
        &[],
        Some(&d),
    );
    assert_eq!(code, 1);
    assert_mentions(&err, &["no-such-adapter-xyz"]);
    assert!(!err.contains("weights not found"), "{err}");
}

/// A VLP-16-like scan (16 rings at +15..-15 deg, 360 azimuths, 10 m) as KITTI records.
fn vlp16_scan() -> Vec<f32> {
    let mut v = Vec::new();
    for k in 0..16 {
        let e = (15.0f32 - 2.0 * k as f32).to_radians();
        for c in 0..360 {
            let az = (c as f32).to_radians();
            v.extend([
                10.0 * e.cos() * az.cos(),
                10.0 * e.cos() * az.sin(),
                10.0 * e.sin(),
                0.0,
            ]);
        }
    }
    v
}

#[test]
fn a_folder_whose_sensor_does_not_fit_is_warned_about_and_forced() {
    // The refusal itself (robot logs) and its thresholds: `formats::fit`'s unit tests.
    let d = tmpdir("fit");
    let scans = d.join("velodyne");
    std::fs::create_dir_all(&scans).unwrap();
    std::fs::write(scans.join("000000.bin"), bytemuck_bytes(&vlp16_scan())).unwrap();
    let s = scans.display().to_string();
    let out = d.join("out").display().to_string();
    let args = [
        "preprocess",
        "--scans",
        &s,
        "--out",
        &out,
        "--height",
        "64",
        "--width",
        "256",
    ];
    let (code, _, err) = atppnet(&args);
    assert_eq!(code, 0, "a folder is only warned about: {err}");
    assert_mentions(
        &err,
        &["warning", "+15.0", "+3.0", "16 beams", "--force-sensor"],
    );
    let (code, _, err) = atppnet(&[&args[..], &["--force-sensor"]].concat());
    assert_eq!(code, 0, "{err}");
    assert!(!err.contains("warning"), "{err}");
    let _ = std::fs::remove_dir_all(&d);
}
