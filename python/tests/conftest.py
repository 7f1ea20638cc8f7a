"""Shared fixtures: the repository's goldens, the `atppnet` CLI built by `cargo test`,
and a numpy-only safetensors reader (the tests need nothing beyond numpy and pytest)."""

from __future__ import annotations

import json
import os
import shutil
import struct
import subprocess

import numpy as np
import pytest

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
GOLDEN = os.path.join(ROOT, "tests", "golden", "net")
F16_WEIGHTS = os.path.join(GOLDEN, "f16.weights.safetensors")

_DTYPES = {"F32": np.float32, "F64": np.float64, "F16": np.float16, "I64": np.int64}


def read_safetensors(path: str) -> dict[str, np.ndarray]:
    """Every tensor of a safetensors file (the dtypes the goldens use)."""
    with open(path, "rb") as f:
        raw = f.read()
    n = struct.unpack("<Q", raw[:8])[0]
    header = json.loads(raw[8:8 + n])
    body = raw[8 + n:]
    out = {}
    for name, t in header.items():
        if name == "__metadata__":
            continue
        lo, hi = t["data_offsets"]
        out[name] = np.frombuffer(body[lo:hi], dtype=_DTYPES[t["dtype"]]).reshape(t["shape"])
    return out


def write_safetensors(path: str, tensors: dict[str, np.ndarray]) -> None:
    """float32 tensors as a safetensors file (the CLI's --input)."""
    header, blobs, off = {}, [], 0
    for name in sorted(tensors):
        b = np.ascontiguousarray(tensors[name], dtype="<f4").tobytes()
        header[name] = {"dtype": "F32", "shape": list(tensors[name].shape),
                        "data_offsets": [off, off + len(b)]}
        blobs.append(b)
        off += len(b)
    h = json.dumps(header).encode()
    h += b" " * ((8 - len(h) % 8) % 8)
    with open(path, "wb") as f:
        f.write(struct.pack("<Q", len(h)) + h + b"".join(blobs))


def cli_path() -> str:
    """The `atppnet` binary: $ATPPNET_CLI, else the checkout's target/{debug,release}."""
    env = os.environ.get("ATPPNET_CLI")
    if env:
        return env
    target = os.environ.get("CARGO_TARGET_DIR", os.path.join(ROOT, "target"))
    for profile in ("debug", "release"):
        p = os.path.join(target, profile, "atppnet")
        if os.path.exists(p):
            return p
    found = shutil.which("atppnet")
    if found:
        return found
    pytest.fail("no atppnet CLI: build it (cargo build) or set ATPPNET_CLI")


@pytest.fixture(scope="session")
def cli():
    path = cli_path()

    def run(*args: str) -> subprocess.CompletedProcess:
        r = subprocess.run([path, *args], capture_output=True, text=True)
        assert r.returncode == 0, f"atppnet {' '.join(args)}: {r.stderr}"
        return r

    return run


@pytest.fixture(scope="session")
def aw():
    import atppnet_wgpu

    return atppnet_wgpu


@pytest.fixture(scope="session")
def f16_model(aw):
    return aw.Model.load(F16_WEIGHTS)


@pytest.fixture(scope="session")
def f16_io():
    return read_safetensors(os.path.join(GOLDEN, "f16.io.safetensors"))


@pytest.fixture(scope="session")
def session(aw, f16_model):
    """One batch-2 session on the f16 golden's model, shared (planning one costs seconds)."""
    return aw.Session(f16_model, 2, 16, 128, channels=4)


def pytest_terminal_summary(terminalreporter):
    """The fuzz pass's call counts (test_fuzz.COUNTS), also under `-q` and without `-s`."""
    import sys

    counts = getattr(sys.modules.get("test_fuzz"), "COUNTS", None)
    if counts:
        terminalreporter.write_line(f"fuzz: {sum(counts.values())} calls, no crash: " +
                                    ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
