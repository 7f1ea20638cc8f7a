//! Predicting from a robot log (issue 18): a simulated drive written as an MCAP log gives
//! bit for bit the clouds `predict --scans DIR` gives on the same scans, stamped at the
//! source stamp plus k median periods in the source's frame; a cut-off log is predicted
//! up to its cut with the warning; bad logs leave nothing at `--out`.
#![cfg(feature = "logs")]

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use atppnet::formats::{open_scans, ScanOptions};
use atppnet::robotlog::{encode_xyz_cdr, predict_log, RobotLog, PREDICTION_TOPIC_PREFIX};
use atppnet::sim::{SimConfig, Simulator};
use atppnet::stream::{predict_folder, CloudFormat};
use atppnet::{Model, StreamPredictor};

const T0: u64 = 1_700_000_000_000_000_000;
const PERIOD: u64 = 100_000_000;

fn tmp(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn weights() -> PathBuf {
    common::root().join("weights/atppnet_sim_16x512.safetensors")
}

/// The drive as KITTI `.bin` files and as an MCAP log of x, y, z clouds (the log has no
/// intensity; the network reads range and x, y, z only).
fn write_drive(dir: &Path, frames: usize) -> (PathBuf, PathBuf) {
    // A KITTI-like sensor at a quarter of the columns: the test builds the simulator in
    // debug, and the 16x512 demo model subsamples 2048 columns anyway.
    let mut sensor = atppnet::sim::SensorModel::kitti();
    sensor.columns = 512;
    let sim = Simulator::new(SimConfig {
        seed: 4,
        frames,
        sensor,
        ..SimConfig::default()
    })
    .unwrap();
    let bins = dir.join("velodyne");
    std::fs::create_dir_all(&bins).unwrap();
    let log = dir.join("drive.mcap");
    let file = std::io::BufWriter::new(std::fs::File::create(&log).unwrap());
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .chunk_size(Some(1)) // one scan per chunk: the cut below drops only the last
        .create(file)
        .unwrap();
    let schema = w
        .add_schema(
            "sensor_msgs/msg/PointCloud2",
            "ros2msg",
            atppnet::robotlog::POINTCLOUD2_DEFINITION.as_bytes(),
        )
        .unwrap();
    let ch = w
        .add_channel(schema, "/velodyne_points", "cdr", &BTreeMap::new())
        .unwrap();
    for f in 0..frames {
        let pts = sim.scan(f).unwrap();
        let xyz: Vec<[f32; 3]> = pts.iter().map(|p| [p[0], p[1], p[2]]).collect();
        assert!(xyz
            .iter()
            .all(|p| p.iter().all(|v| v.is_finite()) && p != &[0.0; 3]));
        atppnet::cloud::write_kitti_bin(&bins.join(format!("{f:06}.bin")), &xyz, None).unwrap();
        let stamp = T0 + f as u64 * PERIOD;
        let header = mcap::records::MessageHeader {
            channel_id: ch,
            sequence: f as u32,
            log_time: stamp + 3_000_000,
            publish_time: stamp,
        };
        w.write_to_known_channel(&header, &encode_xyz_cdr(stamp, "velodyne", &xyz))
            .unwrap();
    }
    w.finish().unwrap();
    (bins, log)
}

fn read_bin(p: &Path) -> Vec<[f32; 3]> {
    std::fs::read(p)
        .unwrap()
        .chunks_exact(16)
        .map(|c| {
            let f = |i: usize| f32::from_le_bytes(c[4 * i..4 * i + 4].try_into().unwrap());
            [f(0), f(1), f(2)]
        })
        .collect()
}

#[test]
fn a_log_predicts_the_same_clouds_as_its_scan_folder() {
    let dir = tmp("robotlog_predict");
    let (bins, log_path) = write_drive(&dir, 6);
    let model = Model::load(&weights()).unwrap();
    let ctx = common::ctx();
    let mut stream = StreamPredictor::new(ctx, &model, model.sensor()).unwrap();
    let folder = open_scans(&bins, &ScanOptions::default()).unwrap();
    let out_dir = dir.join("pred_bins");
    let fs = predict_folder(&mut stream, &folder, &out_dir, CloudFormat::Bin, |_| {}).unwrap();
    let log = RobotLog::open(&log_path, None).unwrap();
    let out = dir.join("pred.mcap");
    let copy = log.default_copy_topics();
    let ls = predict_log(&mut stream, &log, &out, &copy, |_| {}).unwrap();
    assert_eq!((fs.totals.windows, ls.totals.windows), (2, 2));
    assert_eq!(ls.copied_messages, 6);
    let n = model.n_future();
    for k in 1..=n {
        let back = RobotLog::open(&out, Some(&format!("{PREDICTION_TOPIC_PREFIX}{k}"))).unwrap();
        assert_eq!(back.len(), 2, "step {k}");
        for (j, frame) in [4usize, 5].into_iter().enumerate() {
            assert_eq!(
                back.stamp_ns(j),
                T0 + frame as u64 * PERIOD + k as u64 * PERIOD,
                "step {k}"
            );
            assert_eq!(back.frame_id(j), "velodyne");
            let got: Vec<[f32; 3]> = back
                .read(j)
                .unwrap()
                .points
                .iter()
                .map(|p| [p[0], p[1], p[2]])
                .collect();
            let want = read_bin(&out_dir.join(format!("{frame:06}/{:06}.bin", frame + k)));
            // Bit for bit: the same points through the same projection and network.
            assert_eq!(got, want, "step {k} from scan {frame}");
        }
    }
    // The copied input is on the same time line, byte for byte.
    let copied = RobotLog::open(&out, Some("/velodyne_points")).unwrap();
    assert_eq!(copied.len(), 6);
    assert_eq!(copied.log_time_ns(0), T0 + 3_000_000);

    // A cut-off log predicts up to its cut, with the warning.
    let cut = dir.join("cut.mcap");
    let bytes = std::fs::read(&log_path).unwrap();
    std::fs::write(&cut, &bytes[..bytes.len() * 96 / 100]).unwrap();
    let short = RobotLog::open(&cut, None).unwrap();
    assert!(short.len() >= 5 && short.len() < 6, "{}", short.len());
    assert!(
        short.warnings()[0].contains("cut off"),
        "{:?}",
        short.warnings()
    );
    let s = predict_log(&mut stream, &short, &dir.join("cut_pred.mcap"), &[], |_| {}).unwrap();
    assert_eq!((s.totals.windows, s.warnings.len()), (1, 1));

    // A failed write leaves nothing at the output path.
    let none = dir.join("none.mcap");
    assert!(predict_log(&mut stream, &log, &none, &["/nope".into()], |_| {}).is_err());
    assert!(!none.exists());
}

#[test]
fn bad_logs_leave_nothing_at_out() {
    let dir = tmp("robotlog_cli");
    let fx = common::root().join("tests/fixtures/logs");
    // Each run loads the demo weights (a debug build): three cases here, the others are
    // library errors tested in tests/robotlog.rs.
    for (log, topic) in [
        ("corrupt_chunk.mcap", None),
        ("field_beyond_step.mcap", None),
        ("plain.mcap", Some("/nope")),
    ] {
        let out = dir.join("pred.mcap");
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_atppnet"));
        cmd.args(["predict", "--scans"])
            .arg(fx.join(log))
            .arg("--out")
            .arg(&out);
        if let Some(t) = topic {
            cmd.args(["--topic", t]);
        }
        let o = cmd
            .env("XDG_RUNTIME_DIR", std::env::temp_dir())
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{log}: {err}");
        assert!(err.contains(log), "{log}: the error names the log: {err}");
        assert!(!out.exists(), "{log}: nothing at --out");
        let left: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
        assert!(left.is_empty(), "{log}: no temporary file left");
    }
}

/// `simulate --out drive.mcap` (`write_simulated_log`): each scan is the simulator's own,
/// intensity included, on /velodyne_points at 10 Hz from the fixed epoch; an existing
/// file is refused unless overwritten.
#[test]
fn a_simulated_log_holds_the_simulators_scans() {
    let dir = tmp("robotlog_simlog");
    let mut sensor = atppnet::sim::SensorModel::kitti();
    sensor.columns = 256;
    let cfg = SimConfig {
        seed: 12,
        frames: 3,
        sensor,
        ..SimConfig::default()
    };
    let path = dir.join("drive.mcap");
    let points = atppnet::robotlog::write_simulated_log(&path, &cfg, false, |_, _| {}).unwrap();
    let sim = Simulator::new(cfg.clone()).unwrap();
    let log = RobotLog::open(&path, None).unwrap();
    assert_eq!(log.topic(), atppnet::robotlog::SIM_TOPIC);
    assert_eq!(log.len(), 3);
    for (k, &n) in points.iter().enumerate() {
        let want = sim.scan(k).unwrap();
        assert_eq!(n, want.len());
        assert_eq!(
            log.stamp_ns(k),
            atppnet::robotlog::SIM_EPOCH_NS + k as u64 * PERIOD
        );
        assert_eq!(log.frame_id(k), "velodyne");
        // Bit for bit: f32 fields written and read back unchanged (no point is zero or
        // non-finite, which the reader would drop).
        assert_eq!(log.read(k).unwrap().points, want, "scan {k}");
    }
    let again = atppnet::robotlog::write_simulated_log(&path, &cfg, false, |_, _| {});
    let msg = again.unwrap_err().to_string();
    assert!(
        msg.contains("drive.mcap") && msg.contains("--force"),
        "{msg}"
    );
    atppnet::robotlog::write_simulated_log(&path, &cfg, true, |_, _| {}).unwrap();
}
