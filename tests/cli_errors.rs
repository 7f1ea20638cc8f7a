//! `atppnet predict` / `info` on malformed weights and inputs: every case exits non-zero
//! with a message naming the problem, never panics, and leaves no output file.

mod common;

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use atppnet::tensors::{write_f32, TensorFile};

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("atppnet-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn predict(w: &Path, inp: &Path, out: &Path) -> (bool, String) {
    predict_with(&[], w, inp, out)
}

/// `atppnet predict` with `flags` before the files.
fn predict_with(flags: &[&str], w: &Path, inp: &Path, out: &Path) -> (bool, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_atppnet"))
        .arg("predict")
        .args(flags)
        .arg("--weights")
        .arg(w)
        .arg("--input")
        .arg(inp)
        .arg("--output")
        .arg(out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(!err.contains("panicked"), "panic: {err}");
    (o.status.success(), err)
}

fn expect_failure(w: &Path, inp: &Path, needle: &str) {
    let out = inp.with_file_name("out.safetensors");
    let (ok, err) = predict(w, inp, &out);
    assert!(!ok, "expected failure mentioning `{needle}`");
    assert!(
        err.contains(needle),
        "message `{err}` does not mention `{needle}`"
    );
    assert!(!out.exists(), "output left behind");
}

/// Rewrites a safetensors file through `f` over its (name, shape, data) list.
fn rewrite(src: &Path, dst: &Path, f: impl Fn(&mut Vec<(String, Vec<usize>, Vec<f32>)>)) {
    let tf = TensorFile::read(src).unwrap();
    let mut v: Vec<(String, Vec<usize>, Vec<f32>)> = tf
        .names()
        .iter()
        .filter(|n| tf.f32(n).is_ok())
        .map(|n| {
            let t = tf.f32(n).unwrap();
            (n.to_string(), t.shape, t.data)
        })
        .collect();
    f(&mut v);
    let views: Vec<(&str, &[usize], &[f32])> = v
        .iter()
        .map(|(n, s, d)| (n.as_str(), s.as_slice(), d.as_slice()))
        .collect();
    write_f32(dst, &views, tf.metadata_map()).unwrap();
}

#[test]
fn valid_predict_writes_outputs() {
    let d = tmpdir("ok");
    let (w, inp) = common::m3_cli_fixtures(&d);
    let out = d.join("out.safetensors");
    let (ok, err) = predict(&w, &inp, &out);
    assert!(ok, "{err}");
    let o = TensorFile::read(&out).unwrap();
    assert_eq!(o.shape("rv").unwrap().len(), 4);
    assert!(o.metadata("config").is_some());
}

#[test]
fn bad_weights_files() {
    let d = tmpdir("weights");
    let (w, inp) = common::m3_cli_fixtures(&d);
    let bytes = std::fs::read(&w).unwrap();
    let trunc = d.join("trunc.safetensors");
    std::fs::write(&trunc, &bytes[..bytes.len() / 2]).unwrap();
    expect_failure(&trunc, &inp, "trunc.safetensors");
    let garbage = d.join("garbage.safetensors");
    std::fs::write(&garbage, b"this is not a checkpoint at all").unwrap();
    expect_failure(&garbage, &inp, "garbage.safetensors");
    let absurd = d.join("absurd.safetensors");
    let mut a = u64::MAX.to_le_bytes().to_vec();
    a.extend_from_slice(b"{}");
    std::fs::write(&absurd, a).unwrap();
    expect_failure(&absurd, &inp, "absurd.safetensors");
    expect_failure(&d.join("missing.safetensors"), &inp, "missing.safetensors");
    let missing = d.join("missing_tensor.safetensors");
    rewrite(&w, &missing, |v| {
        v.retain(|(n, _, _)| n != "attention.1.W_g.weight")
    });
    expect_failure(&missing, &inp, "attention.1.W_g.weight");
    let renamed = d.join("renamed.safetensors");
    rewrite(&w, &renamed, |v| {
        for t in v.iter_mut() {
            if t.0 == "conv_skip.conv.weight" {
                t.0 = "conv_skip.conv.weights".into();
            }
        }
    });
    expect_failure(&renamed, &inp, "conv_skip.conv.weight");
    let misshapen = d.join("misshapen.safetensors");
    rewrite(&w, &misshapen, |v| {
        for t in v.iter_mut() {
            if t.0 == "decoder.0.cell_list.1.conv.bias" {
                t.1 = vec![t.2.len() - 1];
                t.2.pop();
            }
        }
    });
    expect_failure(&misshapen, &inp, "decoder.0.cell_list.1.conv.bias");
}

#[test]
fn bad_inputs() {
    let d = tmpdir("inputs");
    let (w, inp) = common::m3_cli_fixtures(&d);
    let past = TensorFile::read(&inp).unwrap().f32("past").unwrap();
    let s = past.shape.clone();
    let write = |name: &str, shape: &[usize], data: &[f32]| {
        let p = d.join(name);
        write_f32(&p, &[("past", shape, data)], &HashMap::new()).unwrap();
        p
    };
    let mut nan = past.data.clone();
    nan[17] = f32::NAN;
    expect_failure(&w, &write("nan.safetensors", &s, &nan), "NaN");
    // W not divisible by 4^3.
    let w_bad = s[4] - 4;
    let n: usize = s[..4].iter().product::<usize>() * w_bad;
    expect_failure(
        &w,
        &write(
            "width.safetensors",
            &[s[0], s[1], s[2], s[3], w_bad],
            &vec![1.0; n],
        ),
        "multiple of",
    );
    // M different from the model's.
    let n: usize = s[0] * (s[1] + 1) * s[2] * s[3] * s[4];
    expect_failure(
        &w,
        &write(
            "m.safetensors",
            &[s[0], s[1] + 1, s[2], s[3], s[4]],
            &vec![1.0; n],
        ),
        "past frames",
    );
    // Wrong rank and wrong tensor name.
    expect_failure(
        &w,
        &write("rank.safetensors", &[past.data.len()], &past.data),
        "[B, M, C, H, W]",
    );
    let other = d.join("other.safetensors");
    write_f32(&other, &[("pasts", &s, &past.data)], &HashMap::new()).unwrap();
    expect_failure(&w, &other, "past");
}

#[test]
fn unmatched_adapter_name_is_an_error_not_a_panic() {
    let d = tmpdir("adapter");
    let (w, inp) = common::m3_cli_fixtures(&d);
    let out = d.join("out.safetensors");
    let o = Command::new(env!("CARGO_BIN_EXE_atppnet"))
        .env("WGPU_ADAPTER_NAME", "no-such-adapter-xyz")
        .args(["predict", "--weights"])
        .arg(&w)
        .arg("--input")
        .arg(&inp)
        .arg("--output")
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(!err.contains("panicked"), "{err}");
    assert!(err.contains("no-such-adapter-xyz"), "{err}");
    assert!(!out.exists());
}

/// `--winograd f4` names a transform no form has: an error that says so (not the direct
/// forms in silence), no output; `f2` runs (its values: tests/golden_net.rs).
#[test]
fn winograd_f4_is_refused_and_f2_runs() {
    let d = tmpdir("winograd");
    let (w, inp) = common::m3_cli_fixtures(&d);
    let out = d.join("out.safetensors");
    let (ok, err) = predict_with(&["--winograd", "f4"], &w, &inp, &out);
    assert!(!ok);
    assert!(
        err.contains("winograd f4") && err.contains("no kernel form yet"),
        "{err}"
    );
    assert!(!out.exists());
    let (ok, err) = predict_with(&["--winograd", "f2"], &w, &inp, &out);
    assert!(ok, "{err}");
    assert!(out.exists());
}
