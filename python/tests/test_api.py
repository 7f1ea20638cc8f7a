"""Shapes, dtypes, the model's description, the context, and bad input raising Python
exceptions with the engine's messages."""

from __future__ import annotations

import json
import pydoc

import numpy as np
import pytest

from conftest import F16_WEIGHTS


def test_model_describes_itself(aw, f16_model):
    a = f16_model.arch
    for key in ("channels", "levels", "channels_3d", "n_past", "n_future", "in_channels",
                "lstm_layers", "parameters", "sensor"):
        assert key in a, key
    assert a["n_past"] == f16_model.n_past == 5 and a["n_future"] == 5
    assert a["sensor"]["HEIGHT"] == 16 and a["sensor"]["WIDTH"] == 128
    cfg = f16_model.config
    assert isinstance(cfg, dict) and cfg["DATA_CONFIG"]["HEIGHT"] == 16
    assert cfg["MODEL"]["CHANNELS"] == a["channels"]
    assert str(f16_model.path).endswith("f16.weights.safetensors")
    over = aw.Model.load(F16_WEIGHTS, sensor="nuscenes")
    assert over.sensor["MAX_RANGE"] == 70.0


def test_context_is_one_per_process(aw, session):
    ctx = aw.Context()
    assert ctx.name == session.adapter
    assert aw.Context(adapter=ctx.name[:4].upper()).name == ctx.name
    with pytest.raises(RuntimeError, match="already open"):
        aw.Context(adapter="no-such-adapter")
    with pytest.raises(RuntimeError, match="already open"):
        aw.Context(limits="default" if ctx.limits == "adapter" else "adapter")
    with pytest.raises(ValueError, match="unknown backend `nope`"):
        aw.Context(backend="nope")
    names = [a["name"] for a in aw.adapters()]
    assert ctx.name in names
    assert {"name", "backend", "device_type", "driver"} <= set(aw.adapters()[0])


def test_predict_shapes_and_conversions(aw, session, f16_io):
    past = f16_io["past"]
    rv, ml = session.predict(past)
    assert session.input_shape == [2, 5, 4, 16, 128] and session.output_shape == [2, 5, 16, 128]
    assert rv.shape == ml.shape == (1, 5, 16, 128) and rv.dtype == np.float32
    rv64, ml64 = session.predict(past.astype(np.float64))
    np.testing.assert_array_equal(rv64, rv)
    strided = np.ascontiguousarray(past[:, :, ::-1])[:, :, ::-1]
    assert not strided.flags["C_CONTIGUOUS"]
    np.testing.assert_array_equal(session.predict(strided)[0], rv)
    two, _ = session.predict(np.concatenate([past, past]))
    assert two.shape == (2, 5, 16, 128)


def test_bad_input_raises_the_engine_message(aw, session, f16_model, f16_io, tmp_path):
    past = f16_io["past"]
    with pytest.raises(ValueError, match=r"past: shape \[5, 4, 16, 128\], expected \[B, M, C, H, W\]"):
        session.predict(past[0])
    with pytest.raises(ValueError, match="dtype int32"):
        session.predict(past.astype(np.int32))
    with pytest.raises(ValueError, match=r"this session takes \[1..=2, 5, 4, 16, 128\]"):
        session.predict(np.concatenate([past] * 3))
    nan = past.copy()
    nan[0, 1, 0, 3, 4] = np.nan
    with pytest.raises(ValueError, match="NaN at flat index"):
        session.predict(nan)
    with pytest.raises(ValueError, match="outside the physical range"):
        session.predict(past * 1e6)
    with pytest.raises(ValueError, match="H must be a positive multiple"):
        aw.Session(f16_model, 1, 15, 128)
    with pytest.raises(ValueError, match="batch size is 0"):
        aw.Session(f16_model, 0, 16, 128)
    with pytest.raises(ValueError, match="unknown tuning `fast`"):
        aw.Session(f16_model, 1, 16, 128, tuning="fast")
    with pytest.raises(ValueError, match="unknown precision `f8`"):
        aw.Session(f16_model, 1, 16, 128, precision="f8")
    with pytest.raises(ValueError, match="unknown winograd `f3`"):
        aw.Session(f16_model, 1, 16, 128, winograd="f3")
    with pytest.raises(ValueError, match="winograd f4 .* has no kernel form yet"):
        aw.Session(f16_model, 1, 16, 128, winograd="f4")
    with pytest.raises(ValueError, match="winograd f2 needs the Winograd weights"):
        aw.Session(f16_model, 1, 16, 128, winograd="f2")
    with pytest.raises(FileNotFoundError, match="missing.safetensors"):
        aw.Model.load(tmp_path / "missing.safetensors")
    junk = tmp_path / "junk.safetensors"
    junk.write_bytes(b"\x07" * 64)
    with pytest.raises(ValueError, match="junk.safetensors"):
        aw.Model.load(junk)
    with pytest.raises(ValueError, match="DATA_CONFIG.FOV_UP"):
        aw.project(np.zeros((3, 4), np.float32), {"FOV_UP": -40.0})
    with pytest.raises(ValueError, match="unknown sensor `velodyne`"):
        aw.project(np.zeros((3, 4), np.float32), "velodyne")
    with pytest.raises(ValueError, match=r"expected \[n, 4\] KITTI points"):
        aw.project(np.zeros((3, 3), np.float32))


def test_closed_session_and_stream(aw, f16_model, f16_io):
    s = aw.Session(f16_model, 1, 16, 128, channels=4)
    s.close()
    s.close()  # closing twice is allowed
    assert s.closed
    with pytest.raises(RuntimeError, match="session is closed"):
        s.predict(f16_io["past"])
    with pytest.raises(RuntimeError, match="session is closed"):
        s.gpu_bytes
    st = aw.StreamPredictor(f16_model, {"HEIGHT": 16, "WIDTH": 128})
    with pytest.raises(ValueError, match=r"\[n, 5\] nuScenes"):
        st.push(np.zeros((10, 3), np.float32))
    st.close()
    with pytest.raises(RuntimeError, match="stream is closed"):
        st.push(np.zeros((10, 4), np.float32))


def test_help_explains_shapes(aw):
    text = pydoc.render_doc(aw.Session, renderer=pydoc.plaintext)
    assert "[b, M, C, H, W]" in text and "[b, N, H, W]" in text and "float32" in text
    assert "[n, 4]" in pydoc.render_doc(aw.StreamPredictor, renderer=pydoc.plaintext)
    assert "per_point" in (aw.chamfer_distance.__doc__ or "")


def test_roofline_matches_the_cli(aw, cli):
    # The same measurement as `atppnet bench --roofline --json`: the same keys, rates
    # that are rates (numbers differ run to run: it is a benchmark, not a golden).
    r = aw.roofline()
    out = cli("bench", "--roofline", "--json")
    assert out.returncode == 0, out.stderr
    js = json.loads(out.stdout)
    assert set(r) <= set(js), set(r) - set(js)
    assert r["adapter"] == js["adapter"] == aw.Context().name
    for d in (r, js):
        assert d["fma_f32_gflops"] > 0 and d["mul_add_f32_gflops"] > 0 and d["copy_gbps"] > 0
        assert d["fma_single_f32_gflops"] > 0 and d["load_scalar_gps"] > 0 and d["load_vec4_gps"] > 0
        assert (d["fma_f16_gflops"] is None) == (d["mul_add_f16_gflops"] is None)
