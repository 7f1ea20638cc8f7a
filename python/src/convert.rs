//! Python <-> engine conversions: errors, float arrays, sensor configurations, YAML.

use numpy::ndarray::{ArrayD, IxDyn};
use numpy::{IntoPyArray, PyArrayDyn, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::{
    PyFileNotFoundError, PyOSError, PyPermissionError, PyRuntimeError, PyValueError,
};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use atppnet::{Error, SensorConfig};

/// The engine's error as a Python exception, with the engine's message: bad input
/// (shapes, tensors, configs, values, file formats) is a `ValueError`, a file the OS
/// cannot read an `OSError` (`FileNotFoundError`, `PermissionError`), everything the
/// GPU or the adapter refuses a `RuntimeError`.
pub fn err(e: Error) -> PyErr {
    let msg = e.to_string();
    match &e {
        Error::Io { source, .. } => match source.kind() {
            std::io::ErrorKind::NotFound => PyFileNotFoundError::new_err(msg),
            std::io::ErrorKind::PermissionDenied => PyPermissionError::new_err(msg),
            _ => PyOSError::new_err(msg),
        },
        Error::Format { .. }
        | Error::Tensor { .. }
        | Error::Shape(_)
        | Error::Config(_)
        | Error::Input(_) => PyValueError::new_err(msg),
        _ => PyRuntimeError::new_err(msg),
    }
}

/// A `ValueError` with `msg`.
pub fn value_error(msg: impl Into<String>) -> PyErr {
    PyValueError::new_err(msg.into())
}

/// An array argument as C-ordered float32 values and its shape. Anything numpy can
/// turn into an array is accepted; float16 / float64 and non-contiguous arrays are
/// converted, any other dtype is a `ValueError` naming the argument.
pub struct Floats {
    pub shape: Vec<usize>,
    pub data: Vec<f32>,
}

impl Floats {
    pub fn extract(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Self> {
        let np = obj.py().import("numpy")?;
        let arr = np.call_method1("asarray", (obj,))?;
        let dtype = arr.getattr("dtype")?;
        let kind: String = dtype.getattr("kind")?.extract()?;
        if kind != "f" {
            let dname: String = dtype.str()?.extract()?;
            return Err(value_error(format!(
                "{name}: dtype {dname}, expected a float array (float32; float16 and float64 are converted)"
            )));
        }
        let arr = np.call_method1("ascontiguousarray", (arr, "float32"))?;
        let view: PyReadonlyArrayDyn<'_, f32> = arr.extract()?;
        let shape = view.shape().to_vec();
        let data = view
            .as_slice()
            .map_err(|e| value_error(format!("{name}: {e}")))?
            .to_vec();
        Ok(Self { shape, data })
    }

    /// Like [`Floats::extract`], requiring `rank` dimensions (`what` names them).
    pub fn with_rank(
        obj: &Bound<'_, PyAny>,
        name: &str,
        rank: usize,
        what: &str,
    ) -> PyResult<Self> {
        let f = Self::extract(obj, name)?;
        if f.shape.len() != rank {
            return Err(value_error(format!(
                "{name}: shape {:?}, expected {what}",
                f.shape
            )));
        }
        Ok(f)
    }

    /// `[n, 3]` points.
    pub fn points(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<[f32; 3]>> {
        let f = Self::with_rank(obj, name, 2, "[n, 3] points")?;
        if f.shape[1] != 3 {
            return Err(value_error(format!(
                "{name}: shape {:?}, expected [n, 3] points",
                f.shape
            )));
        }
        Ok(f.data.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect())
    }
}

/// A float32 numpy array of `shape` holding `data`.
pub fn array<'py>(
    py: Python<'py>,
    shape: &[usize],
    data: Vec<f32>,
) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
    let a = ArrayD::from_shape_vec(IxDyn(shape), data)
        .map_err(|e| PyRuntimeError::new_err(format!("result shape {shape:?}: {e}")))?;
    Ok(a.into_pyarray(py))
}

/// `[k, 3]` float32 points.
pub fn points_array<'py>(
    py: Python<'py>,
    pts: &[[f32; 3]],
) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
    array(py, &[pts.len(), 3], pts.iter().flatten().copied().collect())
}

/// A sensor configuration from a preset name (`"kitti"`, `"nuscenes"`), a dict of the
/// reference's `DATA_CONFIG` keys (`HEIGHT`, `WIDTH`, `FOV_UP`, `FOV_DOWN`, `MIN_RANGE`,
/// `MAX_RANGE`; `MASK_THRESHOLD` too, which the reference keeps under `MODEL`) or a
/// whole reference config (a dict with `DATA_CONFIG`, e.g. `Model.config`). Absent keys
/// keep the KITTI defaults; the engine validates the rest and names a bad key.
pub fn sensor(obj: Option<&Bound<'_, PyAny>>, default: &SensorConfig) -> PyResult<SensorConfig> {
    let Some(obj) = obj.filter(|o| !o.is_none()) else {
        return Ok(default.clone());
    };
    if let Ok(name) = obj.extract::<String>() {
        return SensorConfig::preset(&name).map_err(err);
    }
    let dict = obj.cast::<PyDict>().map_err(|_| {
        value_error("sensor: expected a preset name (\"kitti\", \"nuscenes\") or a dict of DATA_CONFIG keys")
    })?;
    let doc = PyDict::new(obj.py());
    if dict.contains("DATA_CONFIG")? {
        doc.update(dict.as_mapping())?;
    } else {
        let data = dict.copy()?;
        if let Some(t) = data.get_item("MASK_THRESHOLD")? {
            data.del_item("MASK_THRESHOLD")?;
            let model = PyDict::new(obj.py());
            model.set_item("MASK_THRESHOLD", t)?;
            doc.set_item("MODEL", model)?;
        }
        doc.set_item("DATA_CONFIG", data)?;
    }
    // JSON is YAML: the engine's own reader parses and validates it.
    let json = obj.py().import("json")?;
    let text: String = json.call_method1("dumps", (doc,))?.extract()?;
    let cfg = SensorConfig::from_yaml(&text).map_err(err)?;
    cfg.validate().map_err(err)?;
    Ok(cfg)
}

/// A sensor configuration as a dict of the reference's key names.
pub fn sensor_dict<'py>(py: Python<'py>, s: &SensorConfig) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("HEIGHT", s.height)?;
    d.set_item("WIDTH", s.width)?;
    d.set_item("FOV_UP", s.fov_up)?;
    d.set_item("FOV_DOWN", s.fov_down)?;
    d.set_item("MIN_RANGE", s.min_range)?;
    d.set_item("MAX_RANGE", s.max_range)?;
    d.set_item("MASK_THRESHOLD", s.mask_threshold)?;
    Ok(d)
}

/// A serialisable engine value (a summary, a measurement) as plain Python objects, with
/// the same keys as the CLI's `--json` (it is the same serialisation).
pub fn json_to_py<'py, T: serde::Serialize>(
    py: Python<'py>,
    v: &T,
    what: &str,
) -> PyResult<Bound<'py, PyAny>> {
    let text = serde_json::to_string(v)
        .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(format!("{what}: {e}")))?;
    py.import("json")?.call_method1("loads", (text,))
}

/// A YAML value as plain Python objects (dicts, lists, str, int, float, bool, None).
pub fn yaml_to_py<'py>(py: Python<'py>, v: &serde_norway::Value) -> PyResult<Bound<'py, PyAny>> {
    use serde_norway::Value as V;
    Ok(match v {
        V::Null => py.None().into_bound(py),
        V::Bool(b) => b.into_pyobject(py)?.to_owned().into_any(),
        V::Number(n) => match (n.as_i64(), n.as_u64(), n.as_f64()) {
            (Some(i), _, _) => i.into_pyobject(py)?.into_any(),
            (_, Some(u), _) => u.into_pyobject(py)?.into_any(),
            (_, _, f) => f.unwrap_or(f64::NAN).into_pyobject(py)?.into_any(),
        },
        V::String(s) => s.into_pyobject(py)?.into_any(),
        V::Sequence(items) => {
            let l = PyList::empty(py);
            for item in items {
                l.append(yaml_to_py(py, item)?)?;
            }
            l.into_any()
        }
        V::Mapping(m) => {
            let d = PyDict::new(py);
            for (k, val) in m {
                d.set_item(yaml_to_py(py, k)?, yaml_to_py(py, val)?)?;
            }
            d.into_any()
        }
        V::Tagged(t) => yaml_to_py(py, &t.value)?,
    })
}
