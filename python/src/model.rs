//! `Model` (a loaded checkpoint) and `Session` (a model planned for one input shape).

use std::path::PathBuf;
use std::sync::Mutex;

use numpy::PyArrayDyn;
use pyo3::exceptions::PyRuntimeError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use atppnet::plan::tuning::{TuningChoice, Winograd};
use atppnet::{ModelOptions, Precision, SessionOptions};

use crate::context::{self, Request};
use crate::convert::{array, err, sensor_dict, yaml_to_py, Floats};

/// A loaded ATPPNet checkpoint (safetensors with the reference's state-dict names).
///
/// `Model.load(path, sensor=None)`; `sensor` (a preset name or a dict of DATA_CONFIG
/// keys) replaces the checkpoint's sensor configuration, as the CLI's --sensor flags do.
/// `.arch` is the architecture `atppnet info` prints (read off the tensor shapes),
/// `.config` the checkpoint's YAML config as a dict (None when it has none),
/// `.sensor` the sensor configuration in use.
#[pyclass(module = "atppnet_wgpu", name = "Model", frozen)]
pub struct PyModel {
    pub model: atppnet::Model,
    path: PathBuf,
}

#[pymethods]
impl PyModel {
    #[staticmethod]
    #[pyo3(signature = (path, sensor=None, winograd=false))]
    fn load(
        py: Python<'_>,
        path: PathBuf,
        sensor: Option<&Bound<'_, PyAny>>,
        winograd: bool,
    ) -> PyResult<Self> {
        let over = sensor
            .filter(|s| !s.is_none())
            .map(|s| crate::convert::sensor(Some(s), &atppnet::SensorConfig::kitti()))
            .transpose()?;
        let opts = ModelOptions {
            sensor: over,
            winograd,
        };
        let p = path.clone();
        let model = py
            .detach(move || atppnet::Model::load_with(&p, &opts))
            .map_err(err)?;
        Ok(Self { model, path })
    }

    /// The architecture: channels, levels (channels per level), channels_3d, n_past,
    /// n_future, in_channels, lstm_layers, parameters, sensor.
    #[getter]
    fn arch<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let a = self.model.arch();
        let d = PyDict::new(py);
        d.set_item("channels", a.channels.clone())?;
        d.set_item("levels", a.level_channel_list())?;
        d.set_item("channels_3d", a.channels_3d())?;
        d.set_item("n_past", a.n_past)?;
        d.set_item("n_future", a.n_future)?;
        d.set_item("in_channels", a.in_channels)?;
        d.set_item("lstm_layers", a.lstm_layers)?;
        d.set_item("parameters", self.model.parameter_count())?;
        d.set_item("sensor", sensor_dict(py, self.model.sensor())?)?;
        Ok(d)
    }

    /// The checkpoint's YAML config (metadata `config`) as a dict, or None.
    #[getter]
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        match self.model.config_yaml() {
            None => Ok(py.None().into_bound(py)),
            Some(y) => yaml_to_py(py, &atppnet::config::parse_yaml(y).map_err(err)?),
        }
    }

    /// The sensor configuration in use, with the reference's key names.
    #[getter]
    fn sensor<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        sensor_dict(py, self.model.sensor())
    }

    /// M, the past frames the model reads.
    #[getter]
    fn n_past(&self) -> usize {
        self.model.n_past()
    }

    /// N, the future frames it predicts.
    #[getter]
    fn n_future(&self) -> usize {
        self.model.n_future()
    }

    /// The file it was loaded from.
    #[getter]
    fn path(&self) -> PathBuf {
        self.path.clone()
    }

    fn __repr__(&self) -> String {
        let s = self.model.sensor();
        format!(
            "Model({:?}, M={}, N={}, channels={:?}, {}x{})",
            self.path.display().to_string(),
            self.model.n_past(),
            self.model.n_future(),
            self.model.arch().channels,
            s.height,
            s.width
        )
    }
}

/// Kernel choices (`--tuning`, `--winograd`) and precision from the CLI's strings,
/// resolved on `ctx`.
pub fn kernel_options(
    ctx: &atppnet::Context,
    tuning: &str,
    winograd: &str,
    precision: &str,
) -> PyResult<(atppnet::Tuning, Precision)> {
    let t = atppnet::Tuning {
        winograd: Winograd::parse(winograd).map_err(err)?,
        ..TuningChoice::parse(tuning).map_err(err)?.resolve(ctx)
    };
    let p = Precision::parse(precision).map_err(err)?;
    Ok((t, p))
}

/// A model planned for `batch` samples of `height x width` range images on the GPU.
///
/// `Session(model, batch, height, width, *, tuning="auto", precision="f32",
/// adapter=None, channels=None, max_chunk=None, winograd="auto")`: buffers and pipelines are made once
/// here; every `predict` replays them. tuning and precision take the CLI's strings
/// (`--tuning auto|gpu|cpu|cpu-nosg`, `--precision f32|f16`, `--winograd
/// auto|off|f2|f4`: f2 needs the model loaded with `winograd=True`); adapter is a substring of
/// the adapter name (it must match the process's context if one is open); channels is
/// C of the input (default: the model's in_channels; the reference loader's 4 = range,
/// x, y, z work too, the network reads channel 0).
///
/// `predict(past) -> (rv, mask_logits)`: past is float `[b, M, C, H, W]` with
/// 1 <= b <= batch (fewer samples are padded with empty frames and their outputs
/// dropped, as the CLI's last batch); channel 0 is the range in metres, -1 an empty
/// pixel. Both results are float32 `[b, N, H, W]`; a pixel is a point where
/// `mask_logits >= 0`. The GIL is released while the GPU works, so sessions on several
/// threads overlap. `close()` frees the GPU memory (also `with Session(...) as s:`).
#[pyclass(module = "atppnet_wgpu", name = "Session", frozen)]
pub struct PySession {
    inner: Mutex<Option<atppnet::Session>>,
    shape: [usize; 5],
    n_future: usize,
    adapter: String,
}

/// `(rv, mask_logits)` arrays.
type Outputs<'py> = (Bound<'py, PyArrayDyn<f32>>, Bound<'py, PyArrayDyn<f32>>);

fn closed() -> PyErr {
    PyRuntimeError::new_err("session is closed")
}

#[pymethods]
impl PySession {
    #[new]
    #[pyo3(signature = (model, batch, height, width, *, tuning="auto", precision="f32", adapter=None, channels=None, max_chunk=None, winograd="auto"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        model: &PyModel,
        batch: usize,
        height: usize,
        width: usize,
        tuning: &str,
        precision: &str,
        adapter: Option<String>,
        channels: Option<usize>,
        max_chunk: Option<usize>,
        winograd: &str,
    ) -> PyResult<Self> {
        let ctx = context::get(py, &Request::adapter(adapter))?;
        let (tuning, precision) = kernel_options(&ctx, tuning, winograd, precision)?;
        let opts = SessionOptions {
            channels,
            max_chunk,
            tuning: Some(tuning),
            precision,
        };
        let m = model.model.clone();
        let sess = py
            .detach(|| atppnet::Session::with_options(&ctx, &m, batch, height, width, &opts))
            .map_err(err)?;
        Ok(Self {
            shape: sess.input_shape(),
            n_future: m.n_future(),
            adapter: ctx.info().name.clone(),
            inner: Mutex::new(Some(sess)),
        })
    }

    fn predict<'py>(&self, py: Python<'py>, past: &Bound<'py, PyAny>) -> PyResult<Outputs<'py>> {
        let f = Floats::with_rank(past, "past", 5, "[B, M, C, H, W]")?;
        if f.shape[1..] != self.shape[1..] || f.shape[0] == 0 || f.shape[0] > self.shape[0] {
            return Err(crate::convert::value_error(format!(
                "past: shape {:?}, this session takes [1..={}, {}, {}, {}, {}]",
                f.shape, self.shape[0], self.shape[1], self.shape[2], self.shape[3], self.shape[4]
            )));
        }
        let pred = py.detach(|| {
            let mut g = self.inner.lock().unwrap_or_else(|p| p.into_inner());
            let s = g.as_mut().ok_or_else(closed)?;
            s.predict_samples(&f.data).map_err(err)
        })?;
        let shape = pred.shape();
        Ok((
            array(py, &shape, pred.rv)?,
            array(py, &shape, pred.mask_logits)?,
        ))
    }

    /// Frees the session's GPU memory; predict raises RuntimeError afterwards.
    fn close(&self) {
        let s = self.inner.lock().unwrap_or_else(|p| p.into_inner()).take();
        drop(s);
    }

    fn __enter__(slf: Py<Self>) -> Py<Self> {
        slf
    }

    #[pyo3(signature = (*_args))]
    fn __exit__(&self, _args: &Bound<'_, pyo3::types::PyTuple>) -> bool {
        self.close();
        false
    }

    /// Whether close() was called.
    #[getter]
    fn closed(&self) -> bool {
        self.inner
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .is_none()
    }

    /// `[B, M, C, H, W]` it was planned for.
    #[getter]
    fn input_shape(&self) -> Vec<usize> {
        self.shape.to_vec()
    }

    /// `[B, N, H, W]` of a full batch's results.
    #[getter]
    fn output_shape(&self) -> Vec<usize> {
        vec![self.shape[0], self.n_future, self.shape[3], self.shape[4]]
    }

    /// The adapter it runs on.
    #[getter]
    fn adapter(&self) -> String {
        self.adapter.clone()
    }

    /// GPU memory the plan holds, in bytes.
    #[getter]
    fn gpu_bytes(&self) -> PyResult<u64> {
        let g = self.inner.lock().unwrap_or_else(|p| p.into_inner());
        Ok(g.as_ref().ok_or_else(closed)?.gpu_bytes())
    }

    /// Dispatches per forward (all chunks).
    #[getter]
    fn dispatches(&self) -> PyResult<usize> {
        let g = self.inner.lock().unwrap_or_else(|p| p.into_inner());
        Ok(g.as_ref().ok_or_else(closed)?.dispatch_count())
    }

    fn __repr__(&self) -> String {
        format!(
            "Session(input {:?} -> output {:?} on {:?}{})",
            self.shape,
            self.output_shape(),
            self.adapter,
            if self.closed() { ", closed" } else { "" }
        )
    }
}
