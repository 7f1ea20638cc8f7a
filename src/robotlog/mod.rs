//! Robot logs in and out: `sensor_msgs/PointCloud2` scans read from an MCAP file or a
//! rosbag2 folder (`metadata.yaml` + `.mcap` storage), and predicted clouds written as
//! an MCAP file a ROS 2 tool, Foxglove or rerun opens.
//!
//! Reading ([`RobotLog::open`]) walks the log once to index the clouds of one topic
//! (their stamp, frame and where their bytes are); [`RobotLog::read`] then decodes one
//! scan on demand, decompressing its chunk once for all the scans it holds. One
//! PointCloud2 topic is taken by itself; with several, [`RobotLog::open`] names them and
//! a topic must be chosen. Stamps are the message header's `stamp` (the record's log
//! time when the stamp is zero); scans are in stamp order and split into scenes where
//! the gap to the previous one is more than 3 median periods (as nuScenes sweeps,
//! [`crate::formats::scene_breaks_from_gaps`]). A log cut off mid-recording is read up
//! to its last complete record, with a warning naming the last good stamp.
//!
//! Refused with the command that converts them: ROS 2 SQLite bags (`.db3`) and ROS 1
//! `.bag` files ([`convert_hint`]).
//!
//! Writing: [`LogWriter`].

mod pointcloud2;
mod predict;
mod read;
mod write;

use std::path::{Path, PathBuf};
use std::sync::Mutex;

pub use pointcloud2::{CloudError, Datatype, Encoding, PointCloud2, PointField};
pub use predict::{predict_log, scan_input, window_count, LogSummary};
pub use read::{ChannelRec, Loc, MessageRec, SchemaRec, Visit, WalkEnd, MAX_RECORD_BYTES};
pub use write::{
    encode_xyz_cdr, encode_xyzi_cdr, write_simulated_log, write_simulation, LogWriter,
    POINTCLOUD2_DEFINITION, PREDICTION_TOPIC_PREFIX, SIM_EPOCH_NS, SIM_FRAME, SIM_TOPIC,
};

use crate::data::Scan;
use crate::error::{Error, Result};

/// Schema names of a PointCloud2 (ROS 2, ROS 1).
const POINTCLOUD2_NAMES: [&str; 2] = ["sensor_msgs/msg/PointCloud2", "sensor_msgs/PointCloud2"];

/// A channel of a log, as [`RobotLog::topics`] lists them.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TopicInfo {
    /// Topic name.
    pub topic: String,
    /// Schema name (`sensor_msgs/msg/PointCloud2`, `tf2_msgs/msg/TFMessage`, ...).
    pub schema: String,
    /// Message encoding (`cdr`, `ros1`, ...).
    pub encoding: String,
    /// Messages on it.
    pub messages: usize,
}

impl TopicInfo {
    /// Whether the topic carries PointCloud2 messages.
    pub fn is_pointcloud2(&self) -> bool {
        POINTCLOUD2_NAMES.contains(&self.schema.as_str())
    }
}

/// One indexed scan.
#[derive(Clone, Debug)]
struct Entry {
    stamp_ns: u64,
    log_time: u64,
    frame: u32,
    loc: Loc,
}

/// A robot log opened for one PointCloud2 topic (see the module docs).
pub struct RobotLog {
    path: PathBuf,
    files: Vec<PathBuf>,
    topic: String,
    encoding: Encoding,
    topics: Vec<TopicInfo>,
    entries: Vec<Entry>,
    frames: Vec<String>,
    scenes: Vec<usize>,
    period_ns: Option<u64>,
    warnings: Vec<String>,
    reader: Mutex<read::MessageReader>,
}

impl std::fmt::Debug for RobotLog {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RobotLog")
            .field("path", &self.path)
            .field("topic", &self.topic)
            .field("scans", &self.entries.len())
            .finish_non_exhaustive()
    }
}

/// Whether an output path names an MCAP file (`.mcap`, any case): the one rule by which
/// `--out` of `predict` and `simulate` picks a log over a folder.
pub fn is_mcap_path(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("mcap"))
}

/// The command that turns an unsupported bag at `path` into an MCAP log this module
/// reads, if `path` is one (a ROS 1 `.bag`, a ROS 2 SQLite `.db3` bag or its folder).
pub fn convert_hint(path: &Path) -> Option<String> {
    let mut magic = [0u8; 16];
    let head = std::fs::File::open(path)
        .and_then(|mut f| std::io::Read::read(&mut f, &mut magic))
        .map(|n| &magic[..n])
        .unwrap_or(&[]);
    let name = path.to_string_lossy().trim_end_matches('/').to_string();
    let stem = name
        .strip_suffix(".bag")
        .or_else(|| name.strip_suffix(".db3"));
    let dst = format!("{}_mcap", stem.unwrap_or(&name));
    if head.starts_with(b"#ROSBAG") || name.ends_with(".bag") {
        return Some(format!(
            "is a ROS 1 bag; convert it to MCAP first (pip install rosbags): \
             `rosbags-convert --src {name} --dst {dst} --dst-storage mcap`, then pass {dst}"
        ));
    }
    let sqlite = head.starts_with(b"SQLite format 3") || name.ends_with(".db3");
    if sqlite {
        let bag = path
            .parent()
            .map_or(name.clone(), |p| p.display().to_string());
        return Some(format!(
            "is a ROS 2 SQLite bag; convert its folder to MCAP first: \
             `rosbags-convert --src {bag} --dst {bag}_mcap --dst-storage mcap` \
             (pip install rosbags), or with ROS 2: `ros2 bag convert -i {bag} -o out.yaml` \
             with `storage_id: mcap` in out.yaml"
        ));
    }
    None
}

/// The MCAP files of the log at `path`: the file itself, or a rosbag2 folder's storage.
fn log_files(path: &Path) -> Result<Vec<PathBuf>> {
    let dir = if path.is_dir() {
        path.to_path_buf()
    } else if path.file_name().is_some_and(|n| n == "metadata.yaml") {
        path.parent().unwrap_or(Path::new(".")).to_path_buf()
    } else {
        if let Some(hint) = convert_hint(path) {
            return Err(Error::format(path, hint));
        }
        return Ok(vec![path.to_path_buf()]);
    };
    let meta = dir.join("metadata.yaml");
    let text = crate::data::read_capped(&meta, 1 << 24, "a rosbag2 metadata.yaml")?;
    let y: serde_norway::Value = serde_norway::from_slice(&text)
        .map_err(|e| Error::format(&meta, format!("is not YAML: {e}")))?;
    let info = &y["rosbag2_bagfile_information"];
    let storage = info["storage_identifier"].as_str().unwrap_or("");
    if storage == "sqlite3" {
        let hint = convert_hint(&dir.join("x.db3")).unwrap_or_default();
        return Err(Error::format(
            &dir,
            hint.replace(&format!("{}/x.db3", dir.display()), ""),
        ));
    }
    if storage != "mcap" {
        return Err(Error::format(
            &meta,
            format!("storage_identifier is `{storage}`; this reader takes rosbag2 bags with mcap storage"),
        ));
    }
    let files: Vec<PathBuf> = info["relative_file_paths"]
        .as_sequence()
        .map(|s| {
            s.iter()
                .filter_map(|v| v.as_str())
                .map(|f| dir.join(f))
                .collect()
        })
        .unwrap_or_default();
    if files.is_empty() {
        return Err(Error::format(&meta, "lists no relative_file_paths"));
    }
    Ok(files)
}

impl RobotLog {
    /// Opens the log at `path` (an `.mcap` file, or a rosbag2 folder or its
    /// `metadata.yaml`) for its PointCloud2 topic `topic`, or its only one when `None`.
    ///
    /// Errors name the file: not a log this reads (with the conversion command for
    /// `.db3` and `.bag`), no or several PointCloud2 topics (listed), a topic that does
    /// not exist (the PointCloud2 topics listed), an unknown message encoding, a corrupt
    /// chunk, a cloud whose header does not parse.
    pub fn open(path: &Path, topic: Option<&str>) -> Result<Self> {
        let files = log_files(path)?;
        let mut idx = Index::default();
        let mut warnings = Vec::new();
        for (i, f) in files.iter().enumerate() {
            let end = read::walk(f, i as u32, &mut |v| idx.visit(v))?;
            if let Some(at) = end.cut_at {
                idx.cut = Some((f.clone(), at));
            } else if !end.complete {
                idx.cut = Some((f.clone(), u64::MAX));
            }
            if idx.cut.is_some() {
                break; // a cut file ends the log
            }
        }
        let topics = idx.topics();
        let clouds: Vec<&TopicInfo> = topics.iter().filter(|t| t.is_pointcloud2()).collect();
        let list = || {
            clouds
                .iter()
                .map(|t| format!("{} ({} messages, {})", t.topic, t.messages, t.encoding))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let chosen = match topic {
            Some(t) => clouds.iter().find(|c| c.topic == t).ok_or_else(|| {
                let have = if clouds.is_empty() {
                    "none".to_string()
                } else {
                    list()
                };
                Error::format(
                    path,
                    format!("has no PointCloud2 topic `{t}`; its PointCloud2 topics: {have}"),
                )
            })?,
            None => match clouds.as_slice() {
                [one] => one,
                [] => {
                    let all: Vec<&str> = topics.iter().map(|t| t.topic.as_str()).collect();
                    return Err(Error::format(
                        path,
                        format!(
                            "holds no sensor_msgs/PointCloud2 topic (topics: {})",
                            all.join(", ")
                        ),
                    ));
                }
                _ => {
                    return Err(Error::format(
                        path,
                        format!(
                            "has {} PointCloud2 topics: {}; choose one with --topic",
                            clouds.len(),
                            list()
                        ),
                    ))
                }
            },
        };
        let encoding = match chosen.encoding.as_str() {
            "cdr" => Encoding::Cdr,
            "ros1" => Encoding::Ros1,
            e => {
                return Err(Error::format(
                    path,
                    format!(
                        "topic {}: message encoding `{e}` is neither cdr (ROS 2) nor ros1",
                        chosen.topic
                    ),
                ))
            }
        };
        let topic = chosen.topic.clone();
        let entries = idx.entries_of(&topic, &files)?;
        let frames = std::mem::take(&mut idx.frames);
        if let Some((file, at)) = &idx.cut {
            let last = entries
                .last()
                .map_or("none".to_string(), |e| format_stamp(e.stamp_ns));
            let at = if *at == u64::MAX {
                "after its last record".to_string()
            } else {
                format!("at byte {at}")
            };
            warnings.push(format!(
                "{} is cut off {at} (no summary: a recording that stopped); using the {} complete scans \
                 of {topic}, the last good stamp is {last}",
                file.display(),
                entries.len()
            ));
        }
        let stamps: Vec<u64> = entries.iter().map(|e| e.stamp_ns).collect();
        let period_ns = median_period(&stamps);
        let scenes =
            crate::formats::scene_breaks_from_gaps(&stamps, period_ns.unwrap_or(u64::MAX / 4));
        Ok(Self {
            path: path.to_path_buf(),
            files,
            topic,
            encoding,
            topics,
            entries,
            frames,
            scenes,
            period_ns,
            warnings,
            reader: Mutex::new(read::MessageReader::new()),
        })
    }

    /// The path given to [`RobotLog::open`].
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The MCAP files read (one, or a rosbag2 folder's storage files).
    pub fn files(&self) -> &[PathBuf] {
        &self.files
    }

    /// The PointCloud2 topic read.
    pub fn topic(&self) -> &str {
        &self.topic
    }

    /// The topic's serialization.
    pub fn encoding(&self) -> Encoding {
        self.encoding
    }

    /// Every topic of the log, in the order the log defines them.
    pub fn topics(&self) -> &[TopicInfo] {
        &self.topics
    }

    /// Number of scans on the topic.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether the topic has no scans.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    fn entry(&self, i: usize) -> Result<&Entry> {
        self.entries.get(i).ok_or_else(|| {
            Error::Input(format!(
                "scan {i} is past the end of {} ({} scans)",
                self.path.display(),
                self.len()
            ))
        })
    }

    /// Scan `i`'s stamp, ns (header stamp, or log time where the stamp is zero).
    /// Panics past the end, like slice indexing.
    pub fn stamp_ns(&self, i: usize) -> u64 {
        self.entries[i].stamp_ns
    }

    /// Scan `i`'s record log time, ns. Panics past the end.
    pub fn log_time_ns(&self, i: usize) -> u64 {
        self.entries[i].log_time
    }

    /// Scan `i`'s `header.frame_id`. Panics past the end.
    pub fn frame_id(&self, i: usize) -> &str {
        &self.frames[self.entries[i].frame as usize]
    }

    /// The median time between consecutive scans, ns (`None` with fewer than two).
    pub fn period_ns(&self) -> Option<u64> {
        self.period_ns
    }

    /// Scene number of each scan (non-decreasing, from 0): a gap of more than 3 median
    /// periods starts a new one.
    pub fn scenes(&self) -> &[usize] {
        &self.scenes
    }

    /// What was noticed while opening (a cut-off log), for the caller to show.
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// The serialized message of scan `i`, as `f` sees it (no copy out of the cache).
    pub fn with_message<T>(&self, i: usize, f: impl FnOnce(&[u8]) -> Result<T>) -> Result<T> {
        let e = self.entry(i)?;
        let mut r = self
            .reader
            .lock()
            .map_err(|_| Error::Input("log reader poisoned".into()))?;
        let bytes = r.read(&self.files[e.loc.file as usize], e.loc)?;
        f(bytes)
    }

    /// Decodes scan `i`: `(x, y, z, intensity)` f32 in the sensor's axes (intensity 0
    /// when the cloud has none), non-finite and all-zero points dropped.
    pub fn read(&self, i: usize) -> Result<Scan> {
        let what = |m: CloudError| {
            Error::format(
                &self.path,
                format!(
                    "topic {} scan {i} (stamp {}): {m}",
                    self.topic,
                    format_stamp(self.entries[i].stamp_ns)
                ),
            )
        };
        self.with_message(i, |b| {
            let cloud = PointCloud2::parse(b, self.encoding).map_err(what)?;
            Ok(Scan {
                points: cloud.points().map_err(what)?,
            })
        })
    }

    /// Walks the log again and hands every message of `topics` to `f` unchanged (with
    /// its channel, schema and record times), in file order: what
    /// [`LogWriter::copy_from`] copies.
    pub fn for_each_message(
        &self,
        topics: &[String],
        f: &mut dyn FnMut(&MessageRec<'_>) -> Result<()>,
    ) -> Result<()> {
        for (i, file) in self.files.iter().enumerate() {
            let end = read::walk(file, i as u32, &mut |v| match v {
                Visit::Message(m) if topics.contains(&m.channel.topic) => f(&m),
                _ => Ok(()),
            })?;
            if end.cut_at.is_some() || !end.complete {
                break;
            }
        }
        Ok(())
    }

    /// The topics `predict --out X.mcap` copies by default: the scans' topic, and `/tf`
    /// and `/tf_static` where the log has them.
    pub fn default_copy_topics(&self) -> Vec<String> {
        let mut out = vec![self.topic.clone()];
        for t in ["/tf", "/tf_static"] {
            if self.topics.iter().any(|i| i.topic == t) {
                out.push(t.to_string());
            }
        }
        out
    }
}

/// `sec.nanosec` of a stamp in ns.
pub fn format_stamp(ns: u64) -> String {
    format!("{}.{:09}", ns / 1_000_000_000, ns % 1_000_000_000)
}

/// The median of the positive gaps between consecutive stamps.
fn median_period(stamps: &[u64]) -> Option<u64> {
    let mut d: Vec<u64> = stamps
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|&d| d > 0)
        .collect();
    if d.is_empty() {
        return None;
    }
    d.sort_unstable();
    Some(d[d.len() / 2])
}

/// A PointCloud2 message as the first walk saw it.
struct CloudRec {
    log_time: u64,
    loc: Loc,
    /// `(stamp, frame index)`, or why its header does not parse.
    header: std::result::Result<(Option<u64>, u32), String>,
}

/// The first walk's findings: channels, and every PointCloud2 message's place and
/// header (parsed while its bytes are at hand, so opening reads the log once).
#[derive(Default)]
struct Index {
    /// (file, channel id) -> topic number.
    channels: std::collections::HashMap<(u32, u16), usize>,
    topics: Vec<TopicInfo>,
    /// Per topic: its PointCloud2 messages (empty for other topics).
    clouds: Vec<Vec<CloudRec>>,
    frames: Vec<String>,
    cut: Option<(PathBuf, u64)>,
}

impl Index {
    fn visit(&mut self, v: Visit<'_>) -> Result<()> {
        match v {
            Visit::Channel { file, channel: c } => {
                let t = match self.topics.iter().position(|t| t.topic == c.topic) {
                    Some(t) => t,
                    None => {
                        self.topics.push(TopicInfo {
                            topic: c.topic.clone(),
                            schema: c.schema.name.clone(),
                            encoding: c.message_encoding.clone(),
                            messages: 0,
                        });
                        self.clouds.push(Vec::new());
                        self.topics.len() - 1
                    }
                };
                self.channels.insert((file, c.id), t);
            }
            Visit::Message(m) => {
                let Some(&t) = self.channels.get(&(m.loc.file, m.channel.id)) else {
                    return Ok(());
                };
                self.topics[t].messages += 1;
                if !self.topics[t].is_pointcloud2() {
                    return Ok(());
                }
                let enc = match m.channel.message_encoding.as_str() {
                    "cdr" => Some(Encoding::Cdr),
                    "ros1" => Some(Encoding::Ros1),
                    _ => None, // refused when the topic is chosen
                };
                // The whole layout is checked here (a few reads; the points are not
                // decoded), so a log with a bad cloud is refused when it is opened.
                let parsed =
                    enc.map(|e| PointCloud2::parse(m.data, e).and_then(|c| c.check().map(|()| c)));
                let header = match parsed {
                    Some(Ok(c)) => Ok((c.stamp_ns, self.frame(c.frame_id))),
                    Some(Err(e)) => Err(e.to_string()),
                    None => Ok((None, 0)),
                };
                self.clouds[t].push(CloudRec {
                    log_time: m.log_time,
                    loc: m.loc,
                    header,
                });
            }
        }
        Ok(())
    }

    fn frame(&mut self, frame_id: String) -> u32 {
        match self.frames.iter().position(|f| *f == frame_id) {
            Some(i) => i as u32,
            None => {
                self.frames.push(frame_id);
                self.frames.len() as u32 - 1
            }
        }
    }

    fn topics(&self) -> Vec<TopicInfo> {
        self.topics.clone()
    }

    /// The scans of `topic` in stamp order (a header that did not parse is an error
    /// naming the message).
    fn entries_of(&self, topic: &str, files: &[PathBuf]) -> Result<Vec<Entry>> {
        let t = self.topics.iter().position(|i| i.topic == topic);
        let mut entries = Vec::new();
        for c in t
            .and_then(|t| self.clouds.get(t))
            .map_or(&[][..], |v| v.as_slice())
        {
            let (stamp, frame) = c.header.clone().map_err(|e| {
                Error::format(
                    &files[c.loc.file as usize],
                    format!(
                        "topic {topic}, message at log time {}: {e}",
                        format_stamp(c.log_time)
                    ),
                )
            })?;
            entries.push(Entry {
                stamp_ns: stamp.unwrap_or(c.log_time),
                log_time: c.log_time,
                frame,
                loc: c.loc,
            });
        }
        entries.sort_by_key(|e| (e.stamp_ns, e.log_time));
        Ok(entries)
    }
}
