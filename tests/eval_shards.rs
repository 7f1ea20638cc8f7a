//! `eval --data-root ROOT --sequences ...` over several sequences, `--shard K/N` and
//! `merge-stats`: three shards merged give exactly one run's statistics and file; the
//! samples of all sequences are pooled in the reference's order; `--config` gives the
//! same run as the flags. Tiny shapes (16 x 128, the f16 golden weights, or the copy-last
//! baseline where the model adds nothing): seconds, apart from compiling the network's
//! pipelines twice (one CLI run, one library context).

use std::path::{Path, PathBuf};
use std::process::Command;

use atppnet::eval::{
    evaluate_samples, select_samples, write_stats, EvalOptions, EvalSet, Predictor, Shard,
    ShardResults,
};
use atppnet::{Context, Model};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn weights() -> String {
    root()
        .join("tests/golden/net/f16.weights.safetensors")
        .to_string_lossy()
        .into_owned()
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("atppnet-shards-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn atppnet(args: &[&str], env: &[(&str, &str)]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_atppnet"))
        .args(args)
        .env_remove("PCF_DATA_PROCESSED")
        .envs(env.iter().copied())
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// KITTI `sequences/NN/velodyne/*.bin` of `n` scans, a drive along x (the fixture scan,
/// rotated and shifted per frame; `seed` varies the drive).
fn write_sequence(dir: &Path, n: usize, seed: f32) {
    let scan =
        atppnet::data::read_kitti_bin(&root().join("tests/fixtures/scan_kitti.bin")).unwrap();
    let vel = dir.join("velodyne");
    std::fs::create_dir_all(&vel).unwrap();
    for i in 0..n {
        let t = i as f32 + seed;
        let (s, c) = (0.04 * t).sin_cos();
        let pts: Vec<[f32; 3]> = scan
            .points
            .iter()
            .map(|p| [c * p[0] - s * p[1] - 0.4 * t, s * p[0] + c * p[1], p[2]])
            .collect();
        atppnet::cloud::write_kitti_bin(&vel.join(format!("{i:06}.bin")), &pts, None).unwrap();
    }
}

/// ROOT with sequences 08 (12 scans: 3 windows of 5 + 5) and 09 (11 scans: 2 windows).
fn dataset(name: &str) -> PathBuf {
    let d = tmp(name);
    write_sequence(&d.join("08"), 12, 0.0);
    write_sequence(&d.join("09"), 11, 7.0);
    d
}

fn only_file(dir: &Path) -> PathBuf {
    let files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(files.len(), 1, "{files:?}");
    files[0].clone()
}

fn eval_args<'a>(data: &'a str, w: &'a str, stats: &'a str) -> Vec<&'a str> {
    vec![
        "eval",
        "--data-root",
        data,
        "--sequences",
        "8",
        "9",
        "--weights",
        w,
        "--json",
        "--stats-dir",
        stats,
    ]
}

#[test]
fn three_shards_merged_equal_one_run() {
    let d = dataset("merge");
    let (data, w) = (d.to_str().unwrap(), weights());
    let one = d.join("one");
    let (ok, one_json, err) = atppnet(&eval_args(data, &w, one.to_str().unwrap()), &[]);
    assert!(ok, "{err}");
    let j: serde_json::Value = serde_json::from_str(&one_json).unwrap();
    assert_eq!(j["samples"], 5, "3 windows of 08 + 2 of 09, pooled");
    let one_file = only_file(&one);
    let one_text = std::fs::read_to_string(&one_file).unwrap();
    assert!(
        one_text.starts_with("chamfer_distances:\n- - "),
        "{one_text}"
    );

    // Shards through the library on one context (a CLI run per shard would compile the
    // network's pipelines each time), with another batch size: the same samples.
    let shards = d.join("shards");
    let ctx = Context::new().unwrap();
    let set = EvalSet::open_root(&d, &[8, 9]).unwrap();
    let model = Model::load(Path::new(&w)).unwrap();
    let sensor = model.sensor().clone();
    let mut pred = Predictor::model(&ctx, model, 2);
    let mut files = Vec::new();
    for k in 0..3 {
        let shard = Shard { index: k, count: 3 };
        let opts = EvalOptions {
            shard: Some(shard),
            ..Default::default()
        };
        let (samples, total) = select_samples(&set, 5, 5, &opts).unwrap();
        let r =
            evaluate_samples(&ctx, &set, &samples, &mut pred, &sensor, &opts, &mut |_| {}).unwrap();
        let info = ShardResults {
            shard,
            total_samples: total,
            cd_samples: None,
            cd_seed: 0,
            samples: r.clone(),
        };
        let f = write_stats(&shards, &r, Some(&info)).unwrap();
        files.push(f.to_string_lossy().into_owned());
    }
    let merged = d.join("merged");
    let mut m = vec![
        "merge-stats",
        "--json",
        "--stats-dir",
        merged.to_str().unwrap(),
    ];
    m.extend(files.iter().map(|s| s.as_str()));
    let (ok, merged_json, err) = atppnet(&m, &[]);
    assert!(ok, "{err}");
    let k: serde_json::Value = serde_json::from_str(&merged_json).unwrap();
    assert_eq!(j, k, "merged JSON differs from one run's");
    let merged_text = std::fs::read_to_string(only_file(&merged)).unwrap();
    assert_eq!(
        one_text, merged_text,
        "merged stats file differs from one run's"
    );

    // A missing or repeated shard, or a file without per-sample results, is refused.
    let (ok, _, err) = atppnet(&["merge-stats", &files[0], &files[2]], &[]);
    assert!(!ok && err.contains("shard 1/3 is missing"), "{err}");
    let (ok, _, err) = atppnet(
        &["merge-stats", &files[0], &files[1], &files[2], &files[1]],
        &[],
    );
    assert!(!ok && err.contains("also in"), "{err}");
    let one_path = one_file.to_string_lossy().into_owned();
    let (ok, _, err) = atppnet(&["merge-stats", &one_path], &[]);
    assert!(
        !ok && err.contains(&one_path) && err.contains("--shard"),
        "{err}"
    );
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn sequences_pool_in_order_and_config_gives_the_same_run() {
    let d = dataset("pool");
    let (data, w) = (d.to_str().unwrap(), weights());
    let stats_of = |name: &str, args: &[&str], env: &[(&str, &str)]| -> serde_norway::Value {
        let dir = d.join(name);
        let mut a: Vec<&str> = args.to_vec();
        let ds = dir.to_str().unwrap().to_string();
        a.extend(["--baseline", "last-frame", "--stats-dir", &ds]);
        if !args.contains(&"--config") {
            // The config run takes them from DATA_CONFIG.
            a.extend(["--height", "16", "--width", "128"]);
        }
        let (ok, _, err) = atppnet(&a, env);
        assert!(ok, "{name}: {err}");
        serde_norway::from_str(&std::fs::read_to_string(only_file(&dir)).unwrap()).unwrap()
    };
    let both = stats_of(
        "both",
        &["eval", "--data-root", data, "--sequences", "8", "9"],
        &[],
    );
    let s8 = stats_of(
        "s8",
        &["eval", "--data-root", data, "--sequences", "8"],
        &[],
    );
    let s9 = stats_of(
        "s9",
        &["eval", "--sequence", d.join("09").to_str().unwrap()],
        &[],
    );
    let cds = |v: &serde_norway::Value| -> Vec<Vec<f64>> {
        serde_norway::from_value(v["chamfer_distances"].clone()).unwrap()
    };
    let (b, a8, a9) = (cds(&both), cds(&s8), cds(&s9));
    assert_eq!(b.len(), 5, "one row per step");
    for step in 0..5 {
        let joined: Vec<f64> = a8[step].iter().chain(&a9[step]).copied().collect();
        assert_eq!(b[step], joined, "step {step}: 08's samples, then 09's");
    }
    // The reference's YAML: split, steps and sensor from the file; the data root from
    // PCF_DATA_PROCESSED as the reference reads it.
    let cfg = d.join("parameters.yml");
    std::fs::write(
        &cfg,
        "DATA_CONFIG:\n  HEIGHT: 16\n  WIDTH: 128\n  SPLIT:\n    TRAIN: [0]\n    TEST:\n      - 8\n      - 9\nMODEL:\n  N_PAST_STEPS: 5\n  N_FUTURE_STEPS: 5\nTEST:\n  N_DOWNSAMPLED_POINTS_CD: -1\n",
    )
    .unwrap();
    let c = cfg.to_str().unwrap();
    let from_cfg = stats_of(
        "cfg",
        &["eval", "--config", c],
        &[("PCF_DATA_PROCESSED", data)],
    );
    assert_eq!(from_cfg, both);
    let bad = d.join("bad.yml");
    std::fs::write(&bad, "MODEL:\n  N_PAST_STEPS: 3\n").unwrap();
    let (ok, _, err) = atppnet(
        &[
            "eval",
            "--config",
            bad.to_str().unwrap(),
            "--data-root",
            data,
            "--sequences",
            "8",
            "--weights",
            &w,
        ],
        &[],
    );
    assert!(!ok && err.contains("N_PAST_STEPS"), "{err}");
    let (ok, _, err) = atppnet(&["eval", "--sequences", "8", "--weights", &w], &[]);
    assert!(!ok && err.contains("PCF_DATA_PROCESSED"), "{err}");
    let (ok, _, err) = atppnet(
        &[
            "eval",
            "--data-root",
            data,
            "--sequences",
            "7",
            "--weights",
            &w,
        ],
        &[],
    );
    assert!(!ok && err.contains("07"), "{err}");
    std::fs::remove_dir_all(&d).unwrap();
}

/// Copy-last (`--baseline`: no weights) with the sampled Chamfer variant and the pose
/// error (`--odometry`, which needs no weights either, only odometry), in one run and in
/// three shards: the merge gives the run's JSON and stats file exactly.
#[test]
fn cli_shards_of_the_baseline_merge_into_one_run() {
    let d = dataset("cli");
    let data = d.to_str().unwrap();
    let base = [
        "eval",
        "--data-root",
        data,
        "--sequences",
        "8",
        "9",
        "--baseline",
        "last-frame",
        "--height",
        "16",
        "--width",
        "128",
        "--json",
        "--odometry",
        "-q",
        "--cd-samples",
        "300",
        "--seed",
        "5",
    ];
    // The sampled Chamfer variant seeds each sample by its pooled index: shards draw
    // the same points as one run.
    let one_dir = d.join("one");
    let mut a = base.to_vec();
    a.extend(["--stats-dir", one_dir.to_str().unwrap()]);
    let (ok, one, err) = atppnet(&a, &[]);
    assert!(ok, "{err}");
    let shards = d.join("shards");
    let mut files = Vec::new();
    for k in 0..3 {
        let spec = format!("{k}/3");
        let mut a = base.to_vec();
        a.extend(["--shard", &spec, "--stats-dir", shards.to_str().unwrap()]);
        let (ok, part, err) = atppnet(&a, &[]);
        assert!(ok, "{err}");
        let p: serde_json::Value = serde_json::from_str(&part).unwrap();
        assert_eq!(
            p["samples"],
            [2, 2, 1][k],
            "shard {spec}: samples {k}, {k}+3, ..."
        );
        let name = std::fs::read_dir(&shards)
            .unwrap()
            .map(|e| e.unwrap().path())
            .find(|p| p.to_string_lossy().ends_with(&format!("_shard{k}of3.yml")))
            .unwrap();
        files.push(name.to_string_lossy().into_owned());
    }
    let merged_dir = d.join("merged");
    let mut m = vec![
        "merge-stats",
        "--json",
        "--stats-dir",
        merged_dir.to_str().unwrap(),
    ];
    m.extend(files.iter().map(|s| s.as_str()));
    let (ok, merged, err) = atppnet(&m, &[]);
    assert!(ok, "{err}");
    let (a, b): (serde_json::Value, serde_json::Value) = (
        serde_json::from_str(&one).unwrap(),
        serde_json::from_str(&merged).unwrap(),
    );
    assert_eq!(a, b);
    assert_eq!(a["cd_samples"], 300);
    let lp = a["pose_error"].as_array().unwrap();
    assert_eq!(lp.len(), 5);
    assert_eq!(a["pose_error_of"], "copy-last");
    assert_eq!(a["pose_error"], a["pose_error_copy_last"]);
    // The drive moves 0.4 m per frame: copy-last's error grows with the step.
    assert!(lp[4].as_f64().unwrap() > lp[0].as_f64().unwrap(), "{a}");
    let text = |p: PathBuf| std::fs::read_to_string(p).unwrap();
    let one_text = text(only_file(&one_dir));
    assert!(one_text.contains("pose_error_copy_last:"), "{one_text}");
    assert_eq!(one_text, text(only_file(&merged_dir)));
    // A shard drawn with another seed does not belong to the run.
    let d6 = d.join("seed6");
    let d6s = d6.to_string_lossy().into_owned();
    let mut other_seed = base.to_vec();
    *other_seed.last_mut().unwrap() = "6";
    other_seed.extend(["--shard", "0/3", "--stats-dir", &d6s]);
    let (ok, _, err) = atppnet(&other_seed, &[]);
    assert!(ok, "{err}");
    let f6 = std::fs::read_dir(&d6)
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let (ok, _, err) = atppnet(
        &["merge-stats", f6.to_str().unwrap(), &files[1], &files[2]],
        &[],
    );
    assert!(!ok && err.contains("Chamfer variant"), "{err}");
    let (ok, _, err) = atppnet(
        &[
            "eval",
            "--data-root",
            data,
            "--sequences",
            "8",
            "--baseline",
            "last-frame",
            "--shard",
            "3/3",
            "--stats-dir",
            "x",
        ],
        &[],
    );
    assert!(!ok && err.contains("3/3"), "{err}");
    std::fs::remove_dir_all(&d).unwrap();
}
