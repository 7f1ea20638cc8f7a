"""Bad input beyond test_api's: each function's wrong rank, dtype, shape and non-finite
values, a directory or a missing folder as a weights
path. Each raises a Python exception carrying the engine's message (which argument,
which shape or index); none crashes the interpreter."""

from __future__ import annotations

import numpy as np
import pytest

FLOAT_ONLY = r"expected a float array \(float32; float16 and float64 are converted\)"


def test_reproject_refuses(aw):
    rv = np.full((16, 128), 10.0, np.float32)
    with pytest.raises(ValueError, match=r"rv: shape \[16\], expected \[H, W\]"):
        aw.reproject(rv[:, 0])
    with pytest.raises(ValueError, match=r"mask_logits: shape \[16, 64\], rv is \[16, 128\]"):
        aw.reproject(rv, np.zeros((16, 64), np.float32))
    mask = np.zeros_like(rv)
    mask[3, 4] = np.nan
    with pytest.raises(ValueError, match="mask_logits: NaN at flat index 388"):
        aw.reproject(rv, mask)
    with pytest.raises(ValueError, match="rv: dtype int32, " + FLOAT_ONLY):
        aw.reproject(rv.astype(np.int32))


def test_project_refuses(aw):
    with pytest.raises(ValueError, match=r"points: shape \[2, 3, 4\], expected \[n, 4\] KITTI"):
        aw.project(np.zeros((2, 3, 4), np.float32))
    with pytest.raises(ValueError, match="points: dtype <U3, " + FLOAT_ONLY):
        aw.project("abc")


def test_chamfer_refuses(aw):
    b = np.zeros((3, 3), np.float32)
    with pytest.raises(ValueError, match=r"a: shape \[2, 3, 3\], expected \[n, 3\] points"):
        aw.chamfer_distance(np.zeros((2, 3, 3), np.float32), b)
    with pytest.raises(ValueError, match=r"cloud a: point 0 is \[inf, 0.0, 0.0\]"):
        aw.chamfer_distance(np.array([[np.inf, 0.0, 0.0]]), b)
    with pytest.raises(ValueError, match="b: dtype complex64, " + FLOAT_ONLY):
        aw.chamfer_distance(b, b.astype(np.complex64))
    with pytest.raises(ValueError, match="cloud b is empty"):
        aw.chamfer_distance_batch([b], [np.zeros((0, 3))])


def test_predict_refuses(aw, session):
    with pytest.raises(ValueError, match="past: dtype object, " + FLOAT_ONLY):
        session.predict(np.empty((1, 5, 4, 16, 128), object))
    with pytest.raises(ValueError, match="past contains inf at flat index 0"):
        session.predict(np.full((1, 5, 4, 16, 128), np.inf, np.float32))
    with pytest.raises(ValueError, match=r"shape \[1, 5, 1, 16, 128\], this session takes \[1..=2, 5, 4, 16, 128\]"):
        session.predict(np.full((1, 5, 1, 16, 128), 10.0, np.float32))


def test_weights_path_refused(aw, tmp_path):
    with pytest.raises(FileNotFoundError, match="no-such-dir"):
        aw.Model.load(tmp_path / "no-such-dir" / "w.safetensors")
    with pytest.raises(OSError, match=f"{tmp_path}.*is a directory"):
        aw.Model.load(tmp_path)


def test_stream_refuses(aw, f16_model):
    st = aw.StreamPredictor(f16_model, {"HEIGHT": 16, "WIDTH": 128})
    with pytest.raises(ValueError, match=r"scan: shape \[4\], expected \[n, 4\] KITTI"):
        st.push(np.zeros(4, np.float32), 0)
    with pytest.raises(ValueError, match="scan: dtype int64, " + FLOAT_ONLY):
        st.push(np.zeros((10, 4), np.int64), 0)
