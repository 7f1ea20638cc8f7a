//! Robot logs (issue 18): the fixtures of `tools/make_log_fixtures.py` (written by
//! rosbags, mcap and mcap-ros2-support, never by this engine) decode to exactly the
//! points the generator wrote; bad logs are named errors; a fuzz pass over the
//! fixtures' bytes never panics; the writer's logs read back.
#![cfg(feature = "logs")]

use std::path::{Path, PathBuf};

use atppnet::robotlog::{LogWriter, RobotLog, PREDICTION_TOPIC_PREFIX};

fn dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/logs")
}

fn expected() -> serde_json::Value {
    let text = std::fs::read_to_string(dir().join("expected.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

/// `<name>.expected.bin`: float32 little-endian `[n, 4]`.
fn expected_points(name: &str) -> Vec<[f32; 4]> {
    let b = std::fs::read(dir().join(format!("{name}.expected.bin"))).unwrap();
    b.chunks_exact(16)
        .map(|c| {
            let f = |i: usize| f32::from_le_bytes(c[4 * i..4 * i + 4].try_into().unwrap());
            [f(0), f(1), f(2), f(3)]
        })
        .collect()
}

fn err(path: &Path, topic: Option<&str>) -> String {
    RobotLog::open(path, topic).unwrap_err().to_string()
}

#[test]
fn every_fixture_decodes_to_the_generators_points() {
    let all = expected();
    let all = all.as_object().unwrap();
    assert_eq!(all.len(), 11, "fixtures listed in expected.json");
    for (name, e) in all {
        let path = dir().join(e["path"].as_str().unwrap());
        let topic = e["topic"].as_str().unwrap();
        let log = RobotLog::open(&path, Some(topic)).unwrap_or_else(|e| panic!("{name}: {e}"));
        let scans = e["scans"].as_array().unwrap();
        assert_eq!(log.len(), scans.len(), "{name}: scans");
        let want = expected_points(name);
        let mut at = 0;
        for (i, s) in scans.iter().enumerate() {
            assert_eq!(
                log.stamp_ns(i),
                s["stamp_ns"].as_u64().unwrap(),
                "{name} scan {i}: stamp"
            );
            assert_eq!(
                log.frame_id(i),
                s["frame_id"].as_str().unwrap(),
                "{name} scan {i}: frame"
            );
            let n = s["points"].as_u64().unwrap() as usize;
            let got = log.read(i).unwrap().points;
            // Exact: the decoder reads the same float32 / integer values the generator
            // stored (f64 coordinates rounded to f32 as numpy's astype does).
            let bits = |v: &[[f32; 4]]| v.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(
                bits(&got),
                bits(&want[at..at + n]),
                "{name} scan {i}: points"
            );
            at += n;
        }
        assert_eq!(at, want.len(), "{name}: all expected points used");
        if name != "truncated" {
            assert!(log.warnings().is_empty(), "{name}: {:?}", log.warnings());
        }
    }
}

#[test]
fn a_single_cloud_topic_is_taken_by_itself_with_stamps_periods_and_scenes() {
    let log = RobotLog::open(&dir().join("plain.mcap"), None).unwrap();
    assert_eq!(log.topic(), "/velodyne_points");
    assert_eq!(log.period_ns(), Some(100_000_000));
    // A 1 s gap after scan 4 (more than 3 periods) starts a second scene.
    assert_eq!(log.scenes(), &[0, 0, 0, 0, 0, 1, 1, 1]);
    // Header stamps are used, not log times (these are 5 ms later), except the last
    // scan's, whose stamp is zero: its log time is used.
    assert_eq!(log.log_time_ns(0) - log.stamp_ns(0), 5_000_000);
    assert_eq!(log.log_time_ns(7), log.stamp_ns(7));
    assert_eq!(
        log.default_copy_topics(),
        ["/velodyne_points", "/tf", "/tf_static"]
    );
    let rb = RobotLog::open(&dir().join("rosbag2"), None).unwrap();
    assert_eq!(rb.topic(), "/points");
    let via_yaml = RobotLog::open(&dir().join("rosbag2/metadata.yaml"), None).unwrap();
    assert_eq!(via_yaml.len(), rb.len());
    assert_eq!(rb.default_copy_topics(), ["/points"]);
}

#[test]
fn a_cut_off_log_is_read_up_to_its_last_complete_record_with_a_warning() {
    let log = RobotLog::open(&dir().join("truncated.mcap"), None).unwrap();
    assert_eq!(log.len(), 5);
    let w = log.warnings().join("\n");
    let last = atppnet::robotlog::format_stamp(log.stamp_ns(4));
    assert!(w.contains("cut off") && w.contains(&last), "{w}");
}

#[test]
fn topic_choice_errors_list_the_cloud_topics() {
    let two = dir().join("two_topics.mcap");
    let e = err(&two, None);
    assert!(
        e.contains("2 PointCloud2 topics")
            && e.contains("/lidar_front")
            && e.contains("/lidar_rear")
            && e.contains("--topic"),
        "{e}"
    );
    let e = err(&two, Some("/velodyne_points"));
    assert!(
        e.contains("no PointCloud2 topic `/velodyne_points`") && e.contains("/lidar_rear"),
        "{e}"
    );
    // /tf exists but is not a cloud topic.
    let e = err(&dir().join("plain.mcap"), Some("/tf"));
    assert!(
        e.contains("no PointCloud2 topic `/tf`") && e.contains("/velodyne_points"),
        "{e}"
    );
}

#[test]
fn bad_logs_are_named_errors() {
    let d = dir();
    let cases: [(&str, &[&str]); 8] = [
        ("corrupt_chunk.mcap", &["corrupt chunk at byte"]),
        (
            "unknown_encoding.mcap",
            &["message encoding `json`", "/points"],
        ),
        ("no_xyz.mcap", &["no `x` field"]),
        (
            "field_beyond_step.mcap",
            &["field `z` ends at byte 14, beyond point_step 12"],
        ),
        (
            "drive.bag",
            &["ROS 1 bag", "rosbags-convert --src", "--dst-storage mcap"],
        ),
        (
            "sqlite_bag",
            &["SQLite bag", "rosbags-convert --src", "ros2 bag convert"],
        ),
        (
            "sqlite_bag/sqlite_bag.db3",
            &["SQLite bag", "rosbags-convert --src"],
        ),
        ("expected.json", &["not an MCAP file"]),
    ];
    for (file, needles) in cases {
        let e = err(&d.join(file), None);
        for n in needles {
            assert!(e.contains(n), "{file}: `{n}` not in: {e}");
        }
        assert!(
            e.contains(file.split('/').next().unwrap()),
            "{file}: names the file: {e}"
        );
    }
}

/// Deterministic mutations of every fixture's bytes (flipped bytes, cut-offs, huge
/// lengths): opening and reading must give a result or an error, never a panic.
#[test]
fn fuzzed_fixtures_never_panic() {
    let files: Vec<PathBuf> = std::fs::read_dir(dir())
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .chain([dir().join("rosbag2/rosbag2.mcap")])
        .collect();
    let tmp = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("robotlog_fuzz");
    std::fs::create_dir_all(&tmp).unwrap();
    let out = tmp.join("case.mcap");
    let mut rng = atppnet::rng::SplitMix64::new(18);
    let (cases, mut opened, mut failed) = (2000, 0, 0);
    for case in 0..cases {
        let src = &files[case % files.len()];
        let mut b = std::fs::read(src).unwrap();
        match rng.below(4) {
            0 => {
                for _ in 0..1 + rng.below(8) {
                    let i = rng.below(b.len() as u64) as usize;
                    b[i] ^= 1 << rng.below(8);
                }
            }
            1 => b.truncate(rng.below(b.len() as u64) as usize),
            2 => {
                // A length-sized field overwritten with a huge or off-by-some value.
                let i = rng.below(b.len() as u64 - 8) as usize;
                let v =
                    [u64::MAX, u32::MAX as u64, 1 << 40, rng.below(1 << 16)][rng.below(4) as usize];
                b[i..i + 8].copy_from_slice(&v.to_le_bytes());
            }
            _ => {
                let i = rng.below(b.len() as u64) as usize;
                let n = rng.below(64) as usize;
                b.drain(i..(i + n).min(b.len()));
            }
        }
        std::fs::write(&out, &b).unwrap();
        let r = std::panic::catch_unwind(|| -> atppnet::Result<usize> {
            let log = RobotLog::open(&out, None)?;
            let mut n = 0;
            for i in 0..log.len() {
                n += log.read(i)?.len();
            }
            Ok(n)
        });
        match r {
            Ok(Ok(_)) => opened += 1,
            Ok(Err(_)) => failed += 1,
            Err(_) => panic!("case {case} (from {}) panicked", src.display()),
        }
    }
    eprintln!("fuzz: {cases} mutated logs, {opened} read, {failed} named errors, 0 panics");
    assert!(opened > 0 && failed > 0);
}

#[test]
fn written_logs_read_back_with_predictions_and_copied_topics() {
    let src = RobotLog::open(&dir().join("plain.mcap"), None).unwrap();
    let tmp = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("robotlog_write");
    std::fs::create_dir_all(&tmp).unwrap();
    let out = tmp.join("pred.mcap");
    let _ = std::fs::remove_file(&out);
    let mut w = LogWriter::create(&out).unwrap();
    let copied = w.copy_from(&src, &src.default_copy_topics()).unwrap();
    assert_eq!(copied, 8 + 8 + 1);
    let period = src.period_ns().unwrap();
    let pts: Vec<[f32; 3]> = (0..50)
        .map(|i| [i as f32, (i % 3) as f32, -2.5 * i as f32])
        .collect();
    for k in 1..=3 {
        w.write_prediction(
            src.stamp_ns(4) + k as u64 * period,
            src.frame_id(4),
            k,
            &pts,
        )
        .unwrap();
    }
    assert!(!out.exists(), "nothing at the path before finish");
    w.finish().unwrap();
    let back = RobotLog::open(&out, Some(&format!("{PREDICTION_TOPIC_PREFIX}2"))).unwrap();
    assert_eq!(back.len(), 1);
    assert_eq!(back.stamp_ns(0), src.stamp_ns(4) + 2 * period);
    assert_eq!(back.frame_id(0), "velodyne");
    let got: Vec<[f32; 3]> = back
        .read(0)
        .unwrap()
        .points
        .iter()
        .map(|p| [p[0], p[1], p[2]])
        .collect();
    assert_eq!(
        got,
        pts[1..],
        "the point at the origin is dropped on reading"
    );
    // The copied clouds are the input's messages, byte for byte.
    let copy = RobotLog::open(&out, Some("/velodyne_points")).unwrap();
    assert_eq!(copy.len(), src.len());
    for i in 0..src.len() {
        let a = src.with_message(i, |b| Ok(b.to_vec())).unwrap();
        let b = copy.with_message(i, |b| Ok(b.to_vec())).unwrap();
        assert_eq!(a, b, "scan {i}");
        assert_eq!(copy.log_time_ns(i), src.log_time_ns(i));
    }
    let e = LogWriter::create(&tmp.join("x.mcap"))
        .unwrap()
        .copy_from(&src, &["/nope".into()]);
    assert!(e.unwrap_err().to_string().contains("no topic `/nope`"));
    assert!(
        !tmp.join("x.mcap").exists(),
        "a failed writer leaves nothing"
    );
}
