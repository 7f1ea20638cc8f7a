//! Robot logs and the simulator: `RobotLog` (PointCloud2 scans of an MCAP file or a
//! rosbag2 folder), `predict_log` (a log through a `StreamPredictor` into an MCAP log of
//! predictions) and `simulate` (a simulated drive as a KITTI folder or an MCAP log).

use std::path::PathBuf;

use numpy::PyArrayDyn;
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use atppnet::robotlog;
use atppnet::sim::{Realism, Scenario, SimConfig};
use atppnet::SensorPreset;

use crate::convert::{array, err};
use crate::stream::PyStream;

/// The PointCloud2 scans of a robot log, as `atppnet predict --scans LOG` reads them.
///
/// `RobotLog(path, topic=None)`: an `.mcap` file or a rosbag2 folder (`metadata.yaml` +
/// `.mcap` storage); PointCloud2 in ROS 2 CDR or ROS 1 encoding. With one PointCloud2
/// topic it is taken; with several, topic names one (a ValueError lists them). A `.bag`
/// or `.db3` bag is a ValueError with the command that converts it. `len(log)` scans;
/// `log[i]` is scan i as float32 `[n, 4]` (x, y, z, intensity; non-finite and all-zero
/// points dropped), ready for `StreamPredictor.push`; `stamps` the header stamps in ns
/// (the log time where a stamp is zero), `frame_ids`, `period_ns` (the median period),
/// `scenes` (the scene of each scan: split at gaps of more than 3 periods), `topics`
/// (every channel: topic, schema, encoding, messages) and `warnings` (a cut-off log).
#[pyclass(module = "atppnet_wgpu", name = "RobotLog", frozen)]
pub struct PyRobotLog {
    pub(crate) log: robotlog::RobotLog,
}

#[pymethods]
impl PyRobotLog {
    #[new]
    #[pyo3(signature = (path, topic=None))]
    fn new(py: Python<'_>, path: PathBuf, topic: Option<String>) -> PyResult<Self> {
        let log = py
            .detach(|| robotlog::RobotLog::open(&path, topic.as_deref()))
            .map_err(err)?;
        Ok(Self { log })
    }

    fn __len__(&self) -> usize {
        self.log.len()
    }

    fn __getitem__<'py>(&self, py: Python<'py>, i: isize) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
        let n = self.log.len() as isize;
        let k = if i < 0 { i + n } else { i };
        if k < 0 || k >= n {
            return Err(pyo3::exceptions::PyIndexError::new_err(format!(
                "scan {i} of a log with {n} scans"
            )));
        }
        let scan = py.detach(|| self.log.read(k as usize)).map_err(err)?;
        let len = scan.points.len();
        array(py, &[len, 4], robotlog::scan_input(&scan.points))
    }

    /// The PointCloud2 topic read.
    #[getter]
    fn topic(&self) -> String {
        self.log.topic().to_string()
    }

    /// Header stamps (ns), one per scan.
    #[getter]
    fn stamps(&self) -> Vec<u64> {
        (0..self.log.len()).map(|i| self.log.stamp_ns(i)).collect()
    }

    /// The `frame_id` of each scan.
    #[getter]
    fn frame_ids(&self) -> Vec<String> {
        (0..self.log.len())
            .map(|i| self.log.frame_id(i).to_string())
            .collect()
    }

    /// The median scan period (ns), None with fewer than two scans.
    #[getter]
    fn period_ns(&self) -> Option<u64> {
        self.log.period_ns()
    }

    /// The scene of each scan (0, 1, ...: a new one after a gap).
    #[getter]
    fn scenes(&self) -> Vec<usize> {
        self.log.scenes().to_vec()
    }

    /// Every channel of the log: dicts of topic, schema, encoding, messages.
    #[getter]
    fn topics<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        self.log
            .topics()
            .iter()
            .map(|t| {
                let d = PyDict::new(py);
                d.set_item("topic", &t.topic)?;
                d.set_item("schema", &t.schema)?;
                d.set_item("encoding", &t.encoding)?;
                d.set_item("messages", t.messages)?;
                Ok(d)
            })
            .collect()
    }

    /// Warnings from reading (a recording cut off mid-write).
    #[getter]
    fn warnings(&self) -> Vec<String> {
        self.log.warnings().to_vec()
    }

    fn __repr__(&self) -> String {
        format!(
            "RobotLog({:?}, topic={:?}, scans={})",
            self.log.path().display().to_string(),
            self.log.topic(),
            self.log.len()
        )
    }
}

/// `predict_log(stream, log, out, copy_topics=None) -> dict`: every scan of `log` (a
/// `RobotLog`) through `stream` (reset at each scene) into the MCAP file `out`, as
/// `atppnet predict --scans LOG --out out.mcap` writes it: step k of each window on
/// `/atppnet/prediction/step<k>` stamped at the scan's stamp plus k periods, in its
/// frame, and the messages of `copy_topics` (default: the input topic, `/tf`,
/// `/tf_static`) copied unchanged. Nothing is at `out` unless the whole log was written.
/// Returns the summary `predict --json` prints (scans, windows, clouds, cost, ...).
#[pyfunction]
#[pyo3(signature = (stream, log, out, copy_topics=None))]
pub fn predict_log<'py>(
    py: Python<'py>,
    stream: &PyStream,
    log: &PyRobotLog,
    out: PathBuf,
    copy_topics: Option<Vec<String>>,
) -> PyResult<Bound<'py, PyAny>> {
    let copy = copy_topics.unwrap_or_else(|| log.log.default_copy_topics());
    let summary = py.detach(|| {
        let mut g = stream.lock();
        let (s, _) = g
            .as_mut()
            .ok_or_else(|| PyRuntimeError::new_err("stream is closed"))?;
        robotlog::predict_log(s, &log.log, &out, &copy, |_| {}).map_err(err)
    })?;
    crate::convert::json_to_py(py, &summary, "summary")
}

/// `simulate(out, seed=0, frames=150, scenario="city", sensor="kitti", realism="real",
/// overwrite=False) -> list[int]`: the built-in LiDAR simulator, as `atppnet simulate`
/// writes it: a KITTI sequence folder (velodyne/*.bin, poses.txt, times.txt, calib.txt,
/// sim.json), or, for an `out` ending in `.mcap`, a ROS 2 MCAP log (PointCloud2 on
/// /velodyne_points). Deterministic per seed. Returns the points of each scan.
#[pyfunction]
#[pyo3(signature = (out, seed=0, frames=150, scenario="city", sensor="kitti", realism="real", overwrite=false))]
#[allow(clippy::too_many_arguments)]
pub fn simulate(
    py: Python<'_>,
    out: PathBuf,
    seed: u64,
    frames: usize,
    scenario: &str,
    sensor: &str,
    realism: &str,
    overwrite: bool,
) -> PyResult<Vec<usize>> {
    let scenario: Scenario = scenario.parse().map_err(err)?;
    let realism: Realism = realism.parse().map_err(err)?;
    let preset = SensorPreset::from_name(sensor).map_err(err)?;
    let cfg = SimConfig {
        seed,
        frames,
        scenario,
        sensor: preset.sim_model(),
        threads: 0,
        realism,
    };
    py.detach(|| robotlog::write_simulation(&out, &cfg, overwrite, |_, _| {}))
        .map_err(err)
}
