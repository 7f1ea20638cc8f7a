//! Issue 14, "trustworthy under faults": one case per finding (the Chamfer cases are in
//! tests/metrics_chamfer_degenerate.rs). Each failed before its fix; all are fast.

mod common;

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use atppnet::data::{atomic_write, read_scan, ScanFormat, Sequence};
use atppnet::tensors::{serialize_f32, TensorFile};
use atppnet::{Error, Model, Session};

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("atppnet-rel-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

fn cli(args: &[&str]) -> (bool, String, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_atppnet"))
        .args(args)
        .output()
        .unwrap();
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

// Findings 3 and 4: writes through special files, predictable temp files.

#[test]
fn a_symlinked_output_replaces_its_target_and_keeps_the_link() {
    let d = tmpdir("symlink");
    let target = d.join("real.bin");
    std::fs::write(&target, b"old").unwrap();
    let link = d.join("link.bin");
    std::os::unix::fs::symlink("real.bin", &link).unwrap();
    atomic_write(&link, b"new").unwrap();
    assert!(std::fs::symlink_metadata(&link)
        .unwrap()
        .file_type()
        .is_symlink());
    assert_eq!(std::fs::read(&target).unwrap(), b"new");
    assert_eq!(names(&d), ["link.bin", "real.bin"], "no temp file left");
}

#[test]
fn special_files_and_directories_are_refused_untouched() {
    let d = tmpdir("special");
    let fifo = d.join("pipe");
    assert!(Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap()
        .success());
    let e = atomic_write(&fifo, b"x").unwrap_err();
    assert!(
        e.to_string().contains("a FIFO") && e.to_string().contains("pipe"),
        "{e}"
    );
    assert!(std::fs::symlink_metadata(&fifo)
        .unwrap()
        .file_type()
        .is_fifo_like());
    let sub = d.join("sub");
    std::fs::create_dir(&sub).unwrap();
    let e = atomic_write(&sub, b"x").unwrap_err();
    assert!(e.to_string().contains("a directory"), "{e}");
    assert!(sub.is_dir());
    // A symlink to a FIFO is followed, then refused.
    std::os::unix::fs::symlink("pipe", d.join("to_pipe")).unwrap();
    assert!(atomic_write(&d.join("to_pipe"), b"x").is_err());
    assert_eq!(names(&d), ["pipe", "sub", "to_pipe"]);
}

trait FifoLike {
    fn is_fifo_like(&self) -> bool;
}
impl FifoLike for std::fs::FileType {
    fn is_fifo_like(&self) -> bool {
        use std::os::unix::fs::FileTypeExt;
        self.is_fifo()
    }
}

#[test]
fn planted_links_at_old_style_temp_names_are_not_followed() {
    // The old writer opened `.NAME.tmp<PID>` without O_EXCL: links planted for the next
    // PIDs redirected the write. Plant them for this process and its neighbours.
    let d = tmpdir("planted");
    let victim = d.join("victim");
    std::fs::write(&victim, b"precious").unwrap();
    let pid = std::process::id();
    for p in pid.saturating_sub(2)..pid + 3 {
        std::os::unix::fs::symlink(&victim, d.join(format!(".out.bin.tmp{p}"))).unwrap();
    }
    atomic_write(&d.join("out.bin"), b"data").unwrap();
    assert_eq!(std::fs::read(&victim).unwrap(), b"precious");
    assert_eq!(std::fs::read(d.join("out.bin")).unwrap(), b"data");
}

#[test]
fn stale_temp_files_of_dead_runs_are_removed_by_the_next_write() {
    let d = tmpdir("stale");
    // PID 4294967 exceeds Linux's pid_max (4194304): that writer is certainly gone.
    let stale = d.join(".out.npy.atppnet-tmp-4294967-0123456789abcdef");
    std::fs::write(&stale, b"half").unwrap();
    let live = d.join(format!(
        ".x.atppnet-tmp-{}-0123456789abcdef",
        std::process::id()
    ));
    std::fs::write(&live, b"mine").unwrap();
    let other = d.join(".keep.tmp4294967");
    std::fs::write(&other, b"not ours").unwrap();
    atomic_write(&d.join("out.npy"), b"whole").unwrap();
    assert!(!stale.exists(), "stale temp file left");
    assert!(
        live.exists() && other.exists(),
        "only dead runs' own temp files go"
    );
}

#[test]
fn preprocess_builds_its_folders_aside_and_leaves_no_partial_output() {
    let d = tmpdir("preprocess");
    let scans = d.join("scans");
    std::fs::create_dir(&scans).unwrap();
    let fixture = common::root().join("tests/fixtures/scan_kitti.bin");
    std::fs::copy(&fixture, scans.join("000000.bin")).unwrap();
    std::fs::copy(&fixture, scans.join("000001.bin")).unwrap();
    // A scan that cannot be read (a whole number of points is 16 bytes): the run fails
    // after the first images are written, and nothing may appear under out/.
    std::fs::write(scans.join("000002.bin"), [0u8; 7]).unwrap();
    let out = d.join("out");
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let args = [
        "preprocess",
        "--sensor",
        "kitti",
        "--height",
        "16",
        "--width",
        "64",
    ];
    let (ok, _, err) = cli(&[&args[..], &["--scans", &s(&scans), "--out", &s(&out)]].concat());
    assert!(!ok && err.contains("000002.bin"), "{err}");
    assert!(!out.exists(), "a failed run left {:?}", names(&d));
    assert_eq!(names(&d), ["scans"], "temporary folder left behind");
    std::fs::remove_file(scans.join("000002.bin")).unwrap();
    let (ok, _, err) = cli(&[&args[..], &["--scans", &s(&scans), "--out", &s(&out)]].concat());
    assert!(ok, "{err}");
    assert_eq!(names(&out), ["intensity", "range", "xyz"]);
    assert_eq!(names(&out.join("range")), ["000000.npy", "000001.npy"]);
    assert_eq!(names(&d), ["out", "scans"]);
}

// Finding 6: bounded memory.

#[test]
fn endless_inputs_fail_fast() {
    let t = Instant::now();
    let e = TensorFile::read(Path::new("/dev/zero")).unwrap_err();
    assert!(e.to_string().contains("/dev/zero"), "{e}");
    let e = read_scan(Path::new("/dev/zero"), ScanFormat::Kitti).unwrap_err();
    assert!(e.to_string().contains("limit"), "{e}");
    assert!(t.elapsed() < Duration::from_secs(5), "{:?}", t.elapsed());
}

#[test]
fn headers_that_claim_more_than_the_file_are_refused() {
    let d = tmpdir("header");
    let mut bytes = serialize_f32(&[("past", &[2, 3], &[1.0; 6])], &HashMap::new()).unwrap();
    let p = d.join("t.safetensors");
    // Huge header length.
    let mut huge = bytes.clone();
    huge[..8].copy_from_slice(&u64::MAX.to_le_bytes());
    std::fs::write(&p, &huge).unwrap();
    let e = TensorFile::read(&p).unwrap_err();
    assert!(e.to_string().contains("header length"), "{e}");
    // Truncated data.
    bytes.truncate(bytes.len() - 4);
    std::fs::write(&p, &bytes).unwrap();
    let e = TensorFile::read(&p).unwrap_err();
    assert!(e.to_string().contains("t.safetensors"), "{e}");
}

#[test]
fn a_batch_beyond_host_memory_is_a_limit_error_before_allocation() {
    let d = tmpdir("batch");
    let (w, inp) = common::m3_cli_fixtures(&d);
    let model = Model::load(&w).unwrap();
    let s = TensorFile::read(&inp).unwrap().f32("past").unwrap().shape;
    let t = Instant::now();
    let e = Session::with_channels(common::ctx(), &model, 1 << 40, s[2], s[3], s[4])
        .err()
        .unwrap();
    assert!(matches!(e, Error::Limit { .. }), "{e}");
    assert!(e.to_string().contains("host memory"), "{e}");
    assert!(t.elapsed() < Duration::from_secs(10));
}

// Finding 7: inputs and outputs finite, empty scans.

#[test]
fn past_values_outside_the_physical_range_are_refused() {
    let d = tmpdir("range");
    let (w, inp) = common::m3_cli_fixtures(&d);
    let model = Model::load(&w).unwrap();
    let past = TensorFile::read(&inp).unwrap().f32("past").unwrap();
    let s = &past.shape;
    let mut sess = Session::with_channels(common::ctx(), &model, s[0], s[2], s[3], s[4]).unwrap();
    for bad in [3e38f32, -2.0, 1e6] {
        let mut data = past.data.clone();
        data[17] = bad;
        let e = sess.predict(&data).unwrap_err();
        let m = e.to_string();
        assert!(m.contains("past") && m.contains("index 17"), "{bad}: {m}");
    }
    assert!(sess.predict(&past.data).is_ok());
}

fn kitti_sequence(d: &Path, frames: usize, empty: &[usize]) -> PathBuf {
    let root = d.join("seq");
    let v = root.join("velodyne");
    std::fs::create_dir_all(&v).unwrap();
    let fixture = common::root().join("tests/fixtures/scan_kitti.bin");
    for i in 0..frames {
        let p = v.join(format!("{i:06}.bin"));
        if empty.contains(&i) {
            std::fs::write(&p, b"").unwrap();
        } else {
            std::fs::copy(&fixture, &p).unwrap();
        }
    }
    root
}

#[test]
fn an_empty_scan_in_a_sequence_is_an_error_naming_it() {
    let d = tmpdir("emptyscan");
    let root = kitti_sequence(&d, 3, &[1]);
    let seq = Sequence::open(&root).unwrap();
    let cfg = atppnet::SensorConfig::default();
    let e = seq.frame(1, &cfg).unwrap_err();
    assert!(
        e.to_string().contains("000001.bin") && e.to_string().contains("empty"),
        "{e}"
    );
    assert!(seq.frame(0, &cfg).is_ok());
}

#[test]
fn eval_skip_invalid_lists_the_skipped_windows() {
    let d = tmpdir("skip");
    let root = kitti_sequence(&d, 5, &[4]);
    let r = root.to_str().unwrap();
    let base = [
        "eval",
        "--sequence",
        r,
        "--baseline",
        "last-frame",
        "--steps",
        "1",
        "--height",
        "16",
        "--width",
        "64",
    ];
    let (ok, _, err) = cli(&base);
    assert!(
        !ok && err.contains("000004.bin") && err.contains("--skip-invalid"),
        "{err}"
    );
    let (ok, out, err) = cli(&[&base[..], &["--skip-invalid", "--json"]].concat());
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["samples"], 3, "{out}");
    let skipped = v["skipped"].as_array().unwrap();
    assert_eq!(skipped.len(), 1, "{out}");
    assert_eq!(skipped[0]["sample"], 3);
    assert!(skipped[0]["reason"]
        .as_str()
        .unwrap()
        .contains("000004.bin"));
    assert!(v["mean_chamfer_distance"].as_f64().unwrap().is_finite());
}

// Finding 8: deterministic bytes.

#[test]
fn safetensors_metadata_is_written_in_sorted_order() {
    let keys: Vec<String> = (0..40).map(|i| format!("key{i:02}")).collect();
    let mut m1 = HashMap::new();
    let mut m2 = HashMap::new();
    for k in &keys {
        m1.insert(k.clone(), format!("v{k}"));
    }
    for k in keys.iter().rev() {
        m2.insert(k.clone(), format!("v{k}"));
    }
    let t: [(&str, &[usize], &[f32]); 2] =
        [("rv", &[2, 2], &[1.0, 2.0, 3.0, 4.0]), ("a", &[1], &[5.0])];
    let b1 = serialize_f32(&t, &m1).unwrap();
    let b2 = serialize_f32(&t, &m2).unwrap();
    assert_eq!(b1, b2);
    let head = String::from_utf8_lossy(&b1[8..]).into_owned();
    let pos: Vec<usize> = keys
        .iter()
        .map(|k| head.find(&format!("\"{k}\"")).unwrap())
        .collect();
    assert!(
        pos.windows(2).all(|w| w[0] < w[1]),
        "metadata keys not sorted"
    );
    let f = TensorFile::from_bytes(&b1, Path::new("mem")).unwrap();
    assert_eq!(f.f32("rv").unwrap().data, [1.0, 2.0, 3.0, 4.0]);
    assert_eq!(f.f32("a").unwrap().data, [5.0]);
    assert_eq!(f.metadata("key07"), Some("vkey07"));
}

// Finding 9: messages.

#[test]
fn an_integer_tensor_is_named_with_its_dtype_and_f64_is_listed() {
    let data: Vec<u8> = 7i64.to_le_bytes().repeat(4);
    let view =
        safetensors::tensor::TensorView::new(safetensors::Dtype::I64, vec![4], &data).unwrap();
    let bytes = safetensors::serialize([("past", view)], None).unwrap();
    let f = TensorFile::from_bytes(&bytes, Path::new("x.safetensors")).unwrap();
    let m = f.f32("past").unwrap_err().to_string();
    assert!(m.contains("I64") && m.contains("F64"), "{m}");
}

#[test]
fn eval_limit_zero_says_so() {
    let (ok, _, err) = cli(&[
        "eval",
        "--sequence",
        "/nonexistent",
        "--baseline",
        "last-frame",
        "--limit",
        "0",
    ]);
    assert!(!ok && err.contains("--limit"), "{err}");
    assert!(!err.contains("too few"), "{err}");
}

#[test]
fn predict_refuses_height_and_width_that_disagree_with_the_input() {
    let d = tmpdir("hw");
    let (w, inp) = common::m3_cli_fixtures(&d);
    let out = d.join("out.safetensors");
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let (ok, _, err) = cli(&[
        "predict",
        "--weights",
        &s(&w),
        "--input",
        &s(&inp),
        "--output",
        &s(&out),
        "--height",
        "999",
    ]);
    assert!(!ok && err.contains("--height 999"), "{err}");
    assert!(!out.exists());
}
