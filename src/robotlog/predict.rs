//! A log streamed through the predictor into an MCAP log of predicted clouds:
//! `predict --scans drive.mcap --out pred.mcap`.

use std::path::{Path, PathBuf};

use super::{LogWriter, RobotLog};
use crate::error::{Error, Result};
use crate::stream::{summarize_costs, PredictTotals, ScanInput, StreamPredictor};

/// What [`predict_log`] did.
#[derive(Clone, Debug, serde::Serialize)]
pub struct LogSummary {
    /// The PointCloud2 topic read.
    pub topic: String,
    /// What was read and predicted (scenes split at gaps of more than 3 median periods).
    #[serde(flatten)]
    pub totals: PredictTotals,
    /// The median scan period the stamps step by, ns.
    pub period_ns: u64,
    /// Input messages copied unchanged.
    pub copied_messages: u64,
    /// The topics copied.
    pub copied_topics: Vec<String>,
    /// The MCAP file written.
    pub out: PathBuf,
    /// Warnings from reading the log (a cut-off recording).
    pub warnings: Vec<String>,
}

/// The scan's `(x, y, z, intensity)` points flattened for [`ScanInput::Kitti`]: ROS
/// sensor frames (REP 103: x forward, y left, z up) are KITTI's velodyne axes, and the
/// projection is KITTI's (float32).
pub fn scan_input(points: &[[f32; 4]]) -> Vec<f32> {
    points.iter().flatten().copied().collect()
}

/// Streams every scan of `log` through `stream` (reset at each scene start) and writes
/// an MCAP log at `out`: the messages of `copy` from `log` unchanged, then per window
/// its N predicted clouds on `/atppnet/prediction/step<k>`, stamped at the newest scan's
/// stamp plus k median periods, in its `frame_id`. Nothing is at `out` unless the whole
/// log was written. `progress` is called after each window with the number done.
pub fn predict_log(
    stream: &mut StreamPredictor,
    log: &RobotLog,
    out: &Path,
    copy: &[String],
    mut progress: impl FnMut(usize),
) -> Result<LogSummary> {
    let period = log.period_ns().ok_or_else(|| {
        Error::Input(format!(
            "{}: topic {} has {} scan(s), too few to tell the sensor period",
            log.path().display(),
            log.topic(),
            log.len()
        ))
    })?;
    let mut w = LogWriter::create(out)?;
    let copied_messages = w.copy_from(log, copy)?;
    let (mut costs, mut clouds, mut points) = (Vec::new(), 0, 0);
    stream.reset();
    for i in 0..log.len() {
        if i > 0 && log.scenes()[i] != log.scenes()[i - 1] {
            stream.reset();
        }
        let raw = scan_input(&log.read(i)?.points);
        let stamp = log.stamp_ns(i);
        let Some(pred) = stream.push(ScanInput::Kitti(&raw), stamp)? else {
            continue;
        };
        for step in &pred.steps {
            let t = stamp + step.ahead as u64 * period;
            w.write_prediction(t, log.frame_id(i), step.ahead, &step.points)?;
            clouds += 1;
            points += step.points.len();
        }
        costs.push(pred.cost);
        progress(costs.len());
    }
    w.finish()?;
    Ok(LogSummary {
        topic: log.topic().to_string(),
        totals: PredictTotals {
            scans: log.len(),
            scenes: log.scenes().last().map_or(0, |s| s + 1),
            windows: costs.len(),
            clouds,
            points,
            cost: summarize_costs(&costs),
        },
        period_ns: period,
        copied_messages,
        copied_topics: copy.to_vec(),
        out: out.to_path_buf(),
        warnings: log.warnings().to_vec(),
    })
}

/// Windows of `m` consecutive scans inside one scene: how many predictions a log gives.
pub fn window_count(log: &RobotLog, m: usize) -> usize {
    let s = log.scenes();
    let mut start = 0;
    let mut n = 0;
    for i in 0..s.len() {
        if s[i] != s[start] {
            start = i;
        }
        if m > 0 && i + 1 >= start + m {
            n += 1;
        }
    }
    n
}
