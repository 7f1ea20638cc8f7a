"""The converter's entry points (the console script, `python tools/convert_checkpoint.py`
and `python -m tools.convert_checkpoint`) and the torch drop-in. torch is not in CI (its
wheel is ~5 GB): there these tests check what works without it, and the drop-in's
torch path runs where torch is installed (README "In Python" says how it was run)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT

try:
    import torch  # noqa: F401
    HAVE_TORCH = True
except ImportError:
    HAVE_TORCH = False


@pytest.mark.parametrize("argv", [
    [os.path.join(ROOT, "tools", "convert_checkpoint.py")],
    ["-m", "tools.convert_checkpoint"],
    ["-m", "atppnet_wgpu._convert"],
])
def test_converter_entry_points_start(argv):
    r = subprocess.run([sys.executable, *argv, "--help"], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert "--hparams" in r.stdout and "--dtype" in r.stdout


def test_console_script_installed():
    exe = shutil.which("atppnet-convert", path=os.path.dirname(sys.executable))
    assert exe, "atppnet-convert not installed beside the interpreter"
    r = subprocess.run([exe, "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "atppnet-convert" in r.stdout, r.stderr


@pytest.mark.skipif(HAVE_TORCH, reason="checks the message shown without torch")
def test_converter_without_torch_says_what_to_install(tmp_path):
    r = subprocess.run([sys.executable, "-m", "atppnet_wgpu._convert", str(tmp_path / "m.ckpt"),
                        "-o", str(tmp_path / "m.safetensors")], capture_output=True, text=True)
    assert r.returncode != 0 and "atppnet-wgpu[torch]" in r.stderr


@pytest.mark.skipif(not HAVE_TORCH, reason="torch not installed (not in CI)")
def test_torch_drop_in_matches_the_numpy_api(aw):
    import torch

    from atppnet_wgpu.torch import ChamferDistance

    r = np.random.default_rng(3)
    a = torch.from_numpy(r.normal(size=(2, 300, 3)).astype(np.float32))
    b = torch.from_numpy(r.normal(size=(2, 200, 3)).astype(np.float32))
    d1, d2 = ChamferDistance()(a, b)
    assert d1.shape == (2, 300) and d2.shape == (2, 200) and d1.dtype == torch.float32
    for i in range(2):
        w1, w2 = aw.chamfer_distance(a[i].numpy(), b[i].numpy(), per_point=True)
        np.testing.assert_array_equal(d1[i].numpy(), w1)
        np.testing.assert_array_equal(d2[i].numpy(), w2)
    e1, e2 = ChamferDistance()(a[:1, :0], b[:1])
    assert e1.shape == (1, 0) and torch.isinf(e2).all()
