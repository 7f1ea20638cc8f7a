//! Writing an MCAP log of predicted clouds (with the `mcap` crate's writer: chunking,
//! zstd, message and chunk indexes, the summary a seeking reader needs).
//!
//! Each predicted cloud is a `sensor_msgs/msg/PointCloud2` (x, y, z FLOAT32, `height =
//! 1`, `point_step = 12`, packed rows) on `/atppnet/prediction/step<k>`, always in
//! ROS 2's CDR (little-endian), under the schema and channel metadata rosbag2 writes
//! (`ros2msg` with the full concatenated definition, `offered_qos_profiles`), profile
//! `ros2`. Input messages can be copied in unchanged ([`LogWriter::copy_from`]) so a
//! viewer shows truth and prediction on one time line. The file is written atomically:
//! until [`LogWriter::finish`] returns, nothing is at the output path.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use mcap::records::MessageHeader;

use super::RobotLog;
use crate::data::AtomicFile;
use crate::error::{Error, Result};

/// Topics of the predicted clouds: this prefix, then the step `k` (1-based).
pub const PREDICTION_TOPIC_PREFIX: &str = "/atppnet/prediction/step";

/// `sensor_msgs/msg/PointCloud2` as rosbag2 stores it (`ros2msg`): the message, then each
/// type it uses after a line of 80 `=` and a `MSG:` line.
pub const POINTCLOUD2_DEFINITION: &str = "\
std_msgs/Header header
uint32 height
uint32 width
sensor_msgs/PointField[] fields
bool is_bigendian
uint32 point_step
uint32 row_step
uint8[] data
bool is_dense
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
================================================================================
MSG: sensor_msgs/PointField
uint8 INT8=1
uint8 UINT8=2
uint8 INT16=3
uint8 UINT16=4
uint8 INT32=5
uint8 UINT32=6
uint8 FLOAT32=7
uint8 FLOAT64=8
string name
uint32 offset
uint8 datatype
uint32 count
";

/// The QoS profile `ros2 bag record` stores for a topic (Humble's integer form, which
/// every later rosbag2 still reads): reliable, volatile, default durations.
const OFFERED_QOS: &str = "\
- history: 3
  depth: 0
  reliability: 1
  durability: 2
  deadline:
    sec: 9223372036
    nsec: 854775807
  lifespan:
    sec: 9223372036
    nsec: 854775807
  liveliness: 1
  liveliness_lease_duration:
    sec: 9223372036
    nsec: 854775807
  avoid_ros_namespace_conventions: false
";

type McapWriter = mcap::Writer<BufWriter<File>>;

/// An MCAP log being written (see the module docs).
pub struct LogWriter {
    path: PathBuf,
    file: Option<(AtomicFile, McapWriter)>,
    schema: u16,
    /// PointCloud2 channels this writer made, by topic.
    channels: BTreeMap<String, u16>,
    copied: HashMap<(String, String, Vec<u8>), u16>,
    sequence: u32,
    messages: u64,
}

fn mcap_err(path: &Path, e: mcap::McapError) -> Error {
    Error::format(path, format!("writing MCAP: {e}"))
}

impl LogWriter {
    /// Starts a log at `path` (a temporary file beside it until [`LogWriter::finish`]).
    pub fn create(path: &Path) -> Result<Self> {
        let (atomic, file) = AtomicFile::create(path)?;
        let opts = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile("ros2")
            .library(concat!("atppnet-", env!("CARGO_PKG_VERSION")));
        let mut w = opts
            .create(BufWriter::new(file))
            .map_err(|e| mcap_err(path, e))?;
        let schema = w
            .add_schema(
                "sensor_msgs/msg/PointCloud2",
                "ros2msg",
                POINTCLOUD2_DEFINITION.as_bytes(),
            )
            .map_err(|e| mcap_err(path, e))?;
        Ok(Self {
            path: path.to_path_buf(),
            file: Some((atomic, w)),
            schema,
            channels: BTreeMap::new(),
            copied: HashMap::new(),
            sequence: 0,
            messages: 0,
        })
    }

    fn writer(&mut self) -> Result<&mut McapWriter> {
        match self.file.as_mut() {
            Some((_, w)) => Ok(w),
            None => Err(Error::format(&self.path, "the log was already finished")),
        }
    }

    /// Writes one predicted cloud: step `step` (1-based) stamped `stamp_ns` (header,
    /// log and publish time) in `frame_id`.
    pub fn write_prediction(
        &mut self,
        stamp_ns: u64,
        frame_id: &str,
        step: usize,
        points: &[[f32; 3]],
    ) -> Result<()> {
        if step == 0 {
            return Err(Error::Input("prediction steps count from 1".into()));
        }
        let channel = self.cloud_channel(&format!("{PREDICTION_TOPIC_PREFIX}{step}"))?;
        let data = encode_xyz_cdr(stamp_ns, frame_id, points);
        self.put(channel, stamp_ns, stamp_ns, &data)
    }

    /// Writes one raw scan `(x, y, z, intensity)` on `topic` as a LiDAR driver publishes
    /// it (FLOAT32 fields, `point_step = 16`), stamped `stamp_ns` in `frame_id`.
    pub fn write_scan(
        &mut self,
        topic: &str,
        stamp_ns: u64,
        frame_id: &str,
        points: &[[f32; 4]],
    ) -> Result<()> {
        let channel = self.cloud_channel(topic)?;
        let data = encode_xyzi_cdr(stamp_ns, frame_id, points);
        self.put(channel, stamp_ns, stamp_ns, &data)
    }

    /// The PointCloud2 channel of `topic` (made on first use, with rosbag2's metadata).
    fn cloud_channel(&mut self, topic: &str) -> Result<u16> {
        if let Some(&c) = self.channels.get(topic) {
            return Ok(c);
        }
        let path = self.path.clone();
        let schema = self.schema;
        let meta = BTreeMap::from([("offered_qos_profiles".to_string(), OFFERED_QOS.to_string())]);
        let c = self
            .writer()?
            .add_channel(schema, topic, "cdr", &meta)
            .map_err(|e| mcap_err(&path, e))?;
        self.channels.insert(topic.to_string(), c);
        Ok(c)
    }

    fn put(
        &mut self,
        channel_id: u16,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> Result<()> {
        let path = self.path.clone();
        let sequence = self.sequence;
        self.sequence = self.sequence.wrapping_add(1);
        self.messages += 1;
        let header = MessageHeader {
            channel_id,
            sequence,
            log_time,
            publish_time,
        };
        self.writer()?
            .write_to_known_channel(&header, data)
            .map_err(|e| mcap_err(&path, e))
    }

    /// Copies every message of `topics` from `log` unchanged (schema, channel and its
    /// metadata, record times, bytes); returns how many. A topic the log does not have
    /// is an error naming the log's topics.
    pub fn copy_from(&mut self, log: &RobotLog, topics: &[String]) -> Result<u64> {
        for t in topics {
            if !log.topics().iter().any(|i| i.topic == *t) {
                let have: Vec<&str> = log.topics().iter().map(|i| i.topic.as_str()).collect();
                return Err(Error::format(
                    log.path(),
                    format!(
                        "has no topic `{t}` to copy; its topics: {}",
                        have.join(", ")
                    ),
                ));
            }
        }
        let mut n = 0;
        log.for_each_message(topics, &mut |m| {
            let c = &m.channel;
            let key = (
                c.topic.clone(),
                c.message_encoding.clone(),
                c.schema.data.clone(),
            );
            let id = match self.copied.get(&key) {
                Some(&id) => id,
                None => {
                    let path = self.path.clone();
                    let w = self.writer()?;
                    let schema = match c.schema.name.is_empty() {
                        true => 0,
                        false => w
                            .add_schema(&c.schema.name, &c.schema.encoding, &c.schema.data)
                            .map_err(|e| mcap_err(&path, e))?,
                    };
                    let id = w
                        .add_channel(schema, &c.topic, &c.message_encoding, &c.metadata)
                        .map_err(|e| mcap_err(&path, e))?;
                    self.copied.insert(key, id);
                    id
                }
            };
            n += 1;
            self.put(id, m.log_time, m.publish_time, m.data)
        })?;
        Ok(n)
    }

    /// Messages written so far (predictions and copies).
    pub fn messages(&self) -> u64 {
        self.messages
    }

    /// Writes the summary and footer and moves the file to its path.
    pub fn finish(mut self) -> Result<()> {
        let Some((atomic, mut w)) = self.file.take() else {
            return Ok(());
        };
        w.finish().map_err(|e| mcap_err(&self.path, e))?;
        let file = w
            .into_inner()
            .into_inner()
            .map_err(|e| Error::io(&self.path, e.into_error()))?;
        atomic.commit(file)
    }
}

/// Topic and frame of the scans in a simulated log (a Velodyne driver's defaults).
pub const SIM_TOPIC: &str = "/velodyne_points";
/// See [`SIM_TOPIC`].
pub const SIM_FRAME: &str = "velodyne";
/// Stamp of a simulated log's first scan (2023-11-14T22:13:20Z): a fixed wall-clock
/// time, not zero (a zero header stamp means "use the log time" to readers), so the
/// same seed gives the same bytes.
pub const SIM_EPOCH_NS: u64 = 1_700_000_000_000_000_000;

/// Simulates `cfg` into `out` as `atppnet simulate --out` does: an `out` ending in
/// `.mcap` ([`super::is_mcap_path`]) is a log ([`write_simulated_log`]), anything else a
/// KITTI sequence folder ([`crate::sim::write_sequence_with`]). `overwrite` replaces an
/// existing output. Returns the points per scan. The one place that rule lives (the CLI
/// and the Python package call it).
pub fn write_simulation(
    out: &Path,
    cfg: &crate::sim::SimConfig,
    overwrite: bool,
    progress: impl FnMut(usize, usize),
) -> Result<Vec<usize>> {
    if super::is_mcap_path(out) {
        write_simulated_log(out, cfg, overwrite, progress)
    } else {
        let opts = crate::sim::WriteOptions { overwrite };
        crate::sim::write_sequence_with(out, cfg, &opts, progress).map(|i| i.points)
    }
}

/// Simulates `cfg` and writes it as a ROS 2 MCAP log at `path` (`atppnet simulate --out
/// drive.mcap`): each scan a PointCloud2 `(x, y, z, intensity)` on [`SIM_TOPIC`] in
/// [`SIM_FRAME`], stamped [`SIM_EPOCH_NS`] plus `k / rate_hz`. An existing file is an
/// error unless `overwrite`; the file appears only when complete. Returns the points
/// per scan. (The poses are the folder layout's `poses.txt`; the log holds clouds only.)
pub fn write_simulated_log(
    path: &Path,
    cfg: &crate::sim::SimConfig,
    overwrite: bool,
    mut progress: impl FnMut(usize, usize),
) -> Result<Vec<usize>> {
    if !overwrite && path.exists() {
        return Err(Error::io(
            path,
            std::io::Error::new(
                std::io::ErrorKind::AlreadyExists,
                "exists (pass overwrite / --force to replace it)",
            ),
        ));
    }
    let sim = crate::sim::Simulator::new(cfg.clone())?;
    let period_ns = 1e9 / sim.config().sensor.rate_hz;
    let mut w = LogWriter::create(path)?;
    let n = sim.frames();
    let mut points = Vec::with_capacity(n);
    for k in 0..n {
        let scan = sim.scan(k)?;
        let stamp = SIM_EPOCH_NS + (k as f64 * period_ns).round() as u64;
        w.write_scan(SIM_TOPIC, stamp, SIM_FRAME, &scan)?;
        points.push(scan.len());
        progress(k + 1, n);
    }
    w.finish()?;
    Ok(points)
}

/// The CDR (little-endian) serialization of an unorganized `x, y, z` FLOAT32 cloud:
/// `height = 1`, `point_step = 12`, packed rows, `is_dense = true`.
pub fn encode_xyz_cdr(stamp_ns: u64, frame_id: &str, points: &[[f32; 3]]) -> Vec<u8> {
    encode_f32_cdr(stamp_ns, frame_id, &["x", "y", "z"], points.as_flattened())
}

/// [`encode_xyz_cdr`] with an `intensity` FLOAT32 field after `z` (`point_step = 16`):
/// a raw scan as a LiDAR driver publishes it (`atppnet simulate --out drive.mcap`).
pub fn encode_xyzi_cdr(stamp_ns: u64, frame_id: &str, points: &[[f32; 4]]) -> Vec<u8> {
    encode_f32_cdr(
        stamp_ns,
        frame_id,
        &["x", "y", "z", "intensity"],
        points.as_flattened(),
    )
}

/// An unorganized cloud of FLOAT32 `fields` (packed, in this order), `values` holding
/// `fields.len()` values per point.
fn encode_f32_cdr(stamp_ns: u64, frame_id: &str, fields: &[&str], values: &[f32]) -> Vec<u8> {
    let step = 4 * fields.len();
    let n = values.len() / fields.len().max(1);
    let mut b = Vec::with_capacity(128 + 4 * values.len());
    b.extend_from_slice(&[0, 1, 0, 0]);
    let align = |b: &mut Vec<u8>, n: usize| {
        while (b.len() - 4) % n != 0 {
            b.push(0);
        }
    };
    let u32le = |b: &mut Vec<u8>, v: u32| {
        align(b, 4);
        b.extend_from_slice(&v.to_le_bytes());
    };
    let string = |b: &mut Vec<u8>, s: &str| {
        u32le(b, s.len() as u32 + 1);
        b.extend_from_slice(s.as_bytes());
        b.push(0);
    };
    let sec = (stamp_ns / 1_000_000_000).min(i32::MAX as u64) as u32;
    u32le(&mut b, sec);
    u32le(&mut b, (stamp_ns % 1_000_000_000) as u32);
    string(&mut b, frame_id);
    u32le(&mut b, 1);
    u32le(&mut b, n as u32);
    u32le(&mut b, fields.len() as u32);
    for (i, name) in fields.iter().enumerate() {
        string(&mut b, name);
        u32le(&mut b, 4 * i as u32);
        b.push(7);
        u32le(&mut b, 1);
    }
    b.push(0); // is_bigendian
    u32le(&mut b, step as u32);
    u32le(&mut b, (step * n) as u32);
    u32le(&mut b, (step * n) as u32);
    for v in &values[..n * fields.len()] {
        b.extend_from_slice(&v.to_le_bytes());
    }
    b.push(1); // is_dense
    b
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robotlog::{Encoding, PointCloud2};

    #[test]
    fn encoded_xyz_parses_back() {
        let pts = [[1.0, 2.0, 3.0], [0.0, 0.0, 0.0], [-4.5, 5.0, f32::MAX]];
        let b = encode_xyz_cdr(12_000_000_345, "velodyne", &pts);
        let c = PointCloud2::parse(&b, Encoding::Cdr).unwrap();
        assert_eq!(c.stamp_ns, Some(12_000_000_345));
        assert_eq!(c.frame_id, "velodyne");
        assert_eq!(
            (c.height, c.width, c.point_step, c.row_step),
            (1, 3, 12, 36)
        );
        // The zero point is dropped on reading.
        let got = c.points().unwrap();
        assert_eq!(got, vec![[1.0, 2.0, 3.0, 0.0], [-4.5, 5.0, f32::MAX, 0.0]]);
        // Every shorter prefix is a named error, not a panic.
        for n in 0..b.len() - 1 {
            let _ = PointCloud2::parse(&b[..n], Encoding::Cdr).and_then(|c| c.points());
        }
    }

    #[test]
    fn encoded_xyzi_keeps_intensity() {
        let pts = [[1.0, 2.0, 3.0, 0.25], [-4.5, 5.0, 6.0, 1.0]];
        let b = encode_xyzi_cdr(7, "velodyne", &pts);
        let c = PointCloud2::parse(&b, Encoding::Cdr).unwrap();
        assert_eq!((c.point_step, c.row_step, c.width), (16, 32, 2));
        assert_eq!(c.points().unwrap(), pts.to_vec());
    }
}
