//! The reference YAML is validated as a whole (issue 14, finding 5): every value that
//! used to corrupt output silently or be ignored is refused with an error naming the
//! key and the value. Each case here was accepted before that change.

mod common;

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use atppnet::config::{ReferenceConfig, SensorConfig};

/// The KITTI config of the golden checkpoints, with `DATA_CONFIG` / `MODEL` lines
/// replaced by `edit` (key, new YAML value).
fn kitti_yaml(edit: &[(&str, &str)]) -> String {
    let mut lines = vec![
        ("DATA_CONFIG", ""),
        ("  HEIGHT", "64"),
        ("  WIDTH", "2048"),
        ("  FOV_UP", "3.0"),
        ("  FOV_DOWN", "-25.0"),
        ("  MIN_RANGE", "1.0"),
        ("  MAX_RANGE", "85.0"),
        ("MODEL", ""),
        ("  N_PAST_STEPS", "5"),
        ("  N_FUTURE_STEPS", "5"),
        ("  MASK_THRESHOLD", "0.5"),
        ("  CHANNELS", "[16, 32, 64, 128]"),
    ];
    for (k, v) in edit {
        let line = lines
            .iter_mut()
            .find(|(name, _)| name.trim() == *k)
            .unwrap_or_else(|| panic!("no key {k}"));
        line.1 = v;
    }
    lines.iter().map(|(k, v)| format!("{k}: {v}\n")).collect()
}

/// Parsing `yaml` fails with a message containing every needle.
fn refused(yaml: &str, needles: &[&str]) {
    let e = match ReferenceConfig::from_yaml(yaml) {
        Ok(c) => panic!("accepted {yaml:?} as {c:?}"),
        Err(e) => e.to_string(),
    };
    for n in needles {
        assert!(e.contains(n), "error `{e}` does not name `{n}`");
    }
    // The sensor-only entry point (what checkpoint loading calls) refuses it too.
    assert!(SensorConfig::from_yaml(yaml).is_err());
}

#[test]
fn the_unedited_config_is_accepted() {
    let c = ReferenceConfig::from_yaml(&kitti_yaml(&[])).unwrap();
    assert_eq!(c.sensor, SensorConfig::kitti());
    assert_eq!((c.n_past, c.n_future), (Some(5), Some(5)));
    assert_eq!(c.channels, Some(vec![16, 32, 64, 128]));
}

#[test]
fn infinite_max_range_is_refused() {
    refused(&kitti_yaml(&[("MAX_RANGE", ".inf")]), &["MAX_RANGE", "inf"]);
}

#[test]
fn max_range_beyond_f32_is_refused() {
    // 1e300 is finite in the YAML's f64 but inf in the engine's f32.
    refused(
        &kitti_yaml(&[("MAX_RANGE", "1e300")]),
        &["MAX_RANGE", "1e300"],
    );
}

#[test]
fn negative_min_range_is_refused() {
    refused(&kitti_yaml(&[("MIN_RANGE", "-2.0")]), &["MIN_RANGE", "-2"]);
}

#[test]
fn min_range_not_below_max_range_is_refused() {
    refused(
        &kitti_yaml(&[("MIN_RANGE", "90.0")]),
        &["MAX_RANGE", "85", "MIN_RANGE = 90"],
    );
}

#[test]
fn fov_up_not_above_fov_down_is_refused() {
    // Swapped: |up| + |down| is still 28 degrees, which the old check accepted.
    refused(
        &kitti_yaml(&[("FOV_UP", "-25.0"), ("FOV_DOWN", "3.0")]),
        &["FOV_UP", "-25", "FOV_DOWN = 3"],
    );
}

#[test]
fn negative_step_count_is_refused() {
    refused(
        &kitti_yaml(&[("N_FUTURE_STEPS", "-1")]),
        &["MODEL.N_FUTURE_STEPS", "-1", "positive integer"],
    );
}

#[test]
fn step_count_as_a_word_is_refused() {
    refused(
        &kitti_yaml(&[("N_FUTURE_STEPS", "five")]),
        &["MODEL.N_FUTURE_STEPS", "five"],
    );
}

#[test]
fn fractional_step_count_is_refused() {
    refused(
        &kitti_yaml(&[("N_PAST_STEPS", "2.5")]),
        &["MODEL.N_PAST_STEPS", "2.5"],
    );
}

#[test]
fn a_scalar_top_level_is_refused() {
    refused("hello", &["top level", "hello"]);
}

#[test]
fn a_scalar_data_config_is_refused() {
    refused("DATA_CONFIG: 5\n", &["DATA_CONFIG", "5", "mapping"]);
}

#[test]
fn a_non_numeric_channel_list_is_refused() {
    refused(
        &kitti_yaml(&[("CHANNELS", "[16, big, 64]")]),
        &["MODEL.CHANNELS"],
    );
}

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_atppnet"))
}

/// The m3 golden checkpoint, its `config` metadata replaced by `yaml` if given.
fn checkpoint_with_config(name: &str, yaml: Option<&str>) -> PathBuf {
    let d = std::env::temp_dir().join(format!("atppnet-cfg-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    let bytes =
        common::expand_weights(&common::root().join("tests/golden/net/m3.weights.safetensors"));
    let p = d.join(name);
    let Some(yaml) = yaml else {
        std::fs::write(&p, &bytes).unwrap();
        return p;
    };
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let views: Vec<(String, safetensors::tensor::TensorView<'_>)> =
        st.iter().map(|(n, v)| (n.to_string(), v)).collect();
    let meta = HashMap::from([("config".to_string(), yaml.to_string())]);
    std::fs::write(&p, safetensors::serialize(views, Some(meta)).unwrap()).unwrap();
    p
}

fn info(weights: &Path, extra: &[&str]) -> (bool, String) {
    let o = bin()
        .arg("info")
        .arg("--weights")
        .arg(weights)
        .args(extra)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(!err.contains("panicked"), "{err}");
    (o.status.success(), err)
}

#[test]
fn max_range_inf_flag_is_refused() {
    let w = checkpoint_with_config("flag.safetensors", None);
    let (ok, err) = info(&w, &[]);
    assert!(ok, "the unedited checkpoint must load: {err}");
    let (ok, err) = info(&w, &["--max-range", "inf"]);
    assert!(
        !ok && err.contains("MAX_RANGE") && err.contains("inf"),
        "{err}"
    );
}

#[test]
fn a_checkpoint_whose_config_is_not_a_mapping_is_refused() {
    let w = checkpoint_with_config("hello.safetensors", Some("hello"));
    let (ok, err) = info(&w, &[]);
    assert!(!ok, "loaded with KITTI defaults instead");
    assert!(
        err.contains("hello.safetensors") && err.contains("top level"),
        "{err}"
    );
}
