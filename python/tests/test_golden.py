"""Session.predict against `atppnet predict` on the committed goldens: the same bits
(same adapter, same kernel forms, same precision; both run the engine's Session), and
within issue #2's tolerances of the PyTorch reference's output stored in the golden
(rv max abs 0.05 m, mean abs 2e-3 m, mask logits max abs 0.02, as tests/golden_net.rs)."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import F16_WEIGHTS, read_safetensors, write_safetensors


def bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float32).view(np.uint32)


def cli_predict(cli, tmp_path, weights, past, *flags):
    inp, out = tmp_path / "in.safetensors", tmp_path / "out.safetensors"
    write_safetensors(str(inp), {"past": past})
    cli("predict", "--weights", weights, "--input", str(inp), "--output", str(out), *flags)
    return read_safetensors(str(out))


@pytest.mark.parametrize("tuning,precision", [("auto", "f32"), ("cpu-nosg", "f32"), ("gpu", "f16")])
def test_f16_case_equals_cli(aw, cli, tmp_path, f16_model, f16_io, tuning, precision):
    past = f16_io["past"]
    want = cli_predict(cli, tmp_path, F16_WEIGHTS, past, "--tuning", tuning, "--precision", precision)
    b, m, c, h, w = past.shape
    s = aw.Session(f16_model, b, h, w, tuning=tuning, precision=precision, channels=c)
    rv, ml = s.predict(past)
    assert rv.dtype == ml.dtype == np.float32
    assert rv.shape == ml.shape == (b, f16_model.n_future, h, w)
    np.testing.assert_array_equal(bits(rv), bits(want["rv"]))
    np.testing.assert_array_equal(bits(ml), bits(want["mask_logits"]))
    if precision == "f32":
        d = np.abs(rv - f16_io["rv"])
        assert d.max() <= 0.05 and d.mean() <= 2e-3, (d.max(), d.mean())
        assert np.abs(ml - f16_io["mask_logits"]).max() <= 0.02


def test_winograd_equals_cli(aw, cli, tmp_path, f16_io):
    """The Winograd F(2x2,3x3) cells, forced (`winograd="f2"`, the model loaded with
    their weights): the CLI's bits, and issue #2's tolerances of the PyTorch output."""
    past = f16_io["past"]
    want = cli_predict(cli, tmp_path, F16_WEIGHTS, past, "--winograd", "f2")
    b, m, c, h, w = past.shape
    model = aw.Model.load(F16_WEIGHTS, winograd=True)
    s = aw.Session(model, b, h, w, channels=c, winograd="f2")
    rv, ml = s.predict(past)
    np.testing.assert_array_equal(bits(rv), bits(want["rv"]))
    np.testing.assert_array_equal(bits(ml), bits(want["mask_logits"]))
    d = np.abs(rv - f16_io["rv"])
    assert d.max() <= 0.05 and d.mean() <= 2e-3, (d.max(), d.mean())
    assert np.abs(ml - f16_io["mask_logits"]).max() <= 0.02
    # Not the direct forms' bits: the other form ran.
    direct, _ = aw.Session(model, b, h, w, channels=c).predict(past)
    assert not np.array_equal(bits(rv), bits(direct))


def test_fewer_samples_are_padded(aw, f16_model, f16_io):
    """One sample in a batch-2 session is padded (empty frames, as the CLI's last batch)
    and gives the bits that sample has next to any other sample."""
    past = f16_io["past"]
    b, m, c, h, w = past.shape
    with aw.Session(f16_model, 2, h, w, channels=c) as s:
        rv1, ml1 = s.predict(past)
        other = np.where(past > 0, past * 0.5 + 1.0, past).astype(np.float32)
        rv2, ml2 = s.predict(np.concatenate([past, other]))
    assert rv1.shape == (1, f16_model.n_future, h, w) and rv2.shape == (2, f16_model.n_future, h, w)
    np.testing.assert_array_equal(bits(rv1), bits(rv2[:1]))
    np.testing.assert_array_equal(bits(ml1), bits(ml2[:1]))
    assert not np.array_equal(rv2[0], rv2[1])
