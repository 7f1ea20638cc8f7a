//! Reading and decoding one 64x2048 scan (131072 points) from a zstd MCAP log:
//! `cargo bench --bench robotlog`. The log holds simulated city scans (the built-in
//! simulator's HDL-64 geometry, no-return pixels as zero points) as organized
//! PointCloud2s in two layouts: KITTI-like (x, y, z, intensity f32, point_step 16) and
//! Ouster-like (point_step 48, u16 intensity at offset 16). Each read is of a scan in
//! another chunk than the last, so every iteration seeks, decompresses and decodes.

use std::collections::BTreeMap;
use std::hint::black_box;
use std::path::Path;

use atppnet::robotlog::{RobotLog, POINTCLOUD2_DEFINITION};
use atppnet::sim::{SimConfig, Simulator};
use criterion::{criterion_group, criterion_main, Criterion};

const SCANS: usize = 4;
const H: u32 = 64;
const W: u32 = 2048;

/// CDR little-endian PointCloud2 of `points` (x, y, z, intensity), `H x W` organized,
/// in a layout of `step` bytes with intensity as f32 at 12 (step 16) or u16 at 16.
fn cloud(stamp: u64, points: &[[f32; 4]], step: u32) -> Vec<u8> {
    let mut b = vec![0u8, 1, 0, 0];
    let put = |b: &mut Vec<u8>, v: u32| {
        while (b.len() - 4) % 4 != 0 {
            b.push(0);
        }
        b.extend_from_slice(&v.to_le_bytes());
    };
    let string = |b: &mut Vec<u8>, s: &str| {
        put(b, s.len() as u32 + 1);
        b.extend_from_slice(s.as_bytes());
        b.push(0);
    };
    put(&mut b, (stamp / 1_000_000_000) as u32);
    put(&mut b, (stamp % 1_000_000_000) as u32);
    string(&mut b, "velodyne");
    put(&mut b, H);
    put(&mut b, W);
    let (ioff, idt) = if step == 16 { (12, 7u8) } else { (16, 4) };
    put(&mut b, 4);
    for (name, off, dt) in [
        ("x", 0, 7u8),
        ("y", 4, 7),
        ("z", 8, 7),
        ("intensity", ioff, idt),
    ] {
        string(&mut b, name);
        put(&mut b, off);
        b.push(dt);
        put(&mut b, 1);
    }
    b.push(0);
    put(&mut b, step);
    put(&mut b, step * W);
    put(&mut b, step * W * H);
    for i in 0..(H * W) as usize {
        let p = points.get(i).copied().unwrap_or([0.0; 4]);
        let mut pt = vec![0u8; step as usize];
        for k in 0..3 {
            pt[4 * k..4 * k + 4].copy_from_slice(&p[k].to_le_bytes());
        }
        if step == 16 {
            pt[12..16].copy_from_slice(&p[3].to_le_bytes());
        } else {
            pt[16..18].copy_from_slice(&((p[3] * 65535.0) as u16).to_le_bytes());
        }
        b.extend_from_slice(&pt);
    }
    b.push(1);
    b
}

fn write_log(path: &Path, step: u32) {
    let sim = Simulator::new(SimConfig {
        seed: 3,
        frames: SCANS,
        ..SimConfig::default()
    })
    .expect("valid configuration");
    let file = std::io::BufWriter::new(std::fs::File::create(path).expect("bench log"));
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .profile("ros2")
        .create(file)
        .expect("mcap writer");
    let schema = w
        .add_schema(
            "sensor_msgs/msg/PointCloud2",
            "ros2msg",
            POINTCLOUD2_DEFINITION.as_bytes(),
        )
        .expect("schema");
    let ch = w
        .add_channel(schema, "/velodyne_points", "cdr", &BTreeMap::new())
        .expect("channel");
    for f in 0..SCANS {
        let stamp = 1_700_000_000_000_000_000 + f as u64 * 100_000_000;
        let pts = sim.scan(f).expect("frame");
        let header = mcap::records::MessageHeader {
            channel_id: ch,
            sequence: f as u32,
            log_time: stamp,
            publish_time: stamp,
        };
        w.write_to_known_channel(&header, &cloud(stamp, &pts, step))
            .expect("message");
    }
    w.finish().expect("finish");
}

fn read(c: &mut Criterion) {
    let dir = std::env::temp_dir().join(format!("atppnet-bench-robotlog-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    for (name, step) in [
        ("kitti-like, point_step 16", 16),
        ("ouster-like, point_step 48", 48),
    ] {
        let path = dir.join(format!("log{step}.mcap"));
        write_log(&path, step);
        let log = RobotLog::open(&path, None).expect("bench log opens");
        let bytes = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
        let n = log.read(0).expect("scan").len();
        eprintln!(
            "{name}: {SCANS} scans, {bytes} bytes zstd, {n} points in scan 0 of {}",
            H * W
        );
        let mut i = 0;
        c.bench_function(
            &format!("read+decode 64x2048 scan, zstd MCAP, {name}"),
            |b| {
                b.iter(|| {
                    i = (i + 1) % SCANS;
                    black_box(log.read(i).expect("scan"))
                })
            },
        );
        c.bench_function(&format!("open (index) {SCANS}-scan log, {name}"), |b| {
            b.iter(|| black_box(RobotLog::open(&path, None).expect("opens")))
        });
    }
    let _ = std::fs::remove_dir_all(&dir);
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30);
    targets = read
}
criterion_main!(benches);
