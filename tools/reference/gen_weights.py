"""Deterministic weight generator shared with the Rust test harness.

For flat row-major index i (u64):
    z = (seed + i + 0x9E3779B97F4A7C15) mod 2^64
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) mod 2^64
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) mod 2^64
    z = z ^ (z >> 31)
    u = z >> 40                                  (24-bit integer)
    value = float32(float32(u) * 2^-23 - 1) * float32(scale)   (multiply in f32)

float32(u) * 2^-23 - 1 is exact in float32, so only the last multiply rounds.

Run as a script: self-test, writes tests/golden/generator_check.json.
"""

from __future__ import annotations

import json
import os
import sys

import numpy as np

GOLDEN_RATIO = np.uint64(0x9E3779B97F4A7C15)
M1 = np.uint64(0xBF58476D1CE4E5B9)
M2 = np.uint64(0x94D049BB133111EB)


def gen_flat(seed: int, scale: float, count: int) -> np.ndarray:
    """`count` float32 values of the generator stream (seed, scale)."""
    with np.errstate(over="ignore"):
        i = np.arange(count, dtype=np.uint64)
        z = i + np.uint64(seed % (1 << 64)) + GOLDEN_RATIO
        z = (z ^ (z >> np.uint64(30))) * M1
        z = (z ^ (z >> np.uint64(27))) * M2
        z = z ^ (z >> np.uint64(31))
    u = (z >> np.uint64(40)).astype(np.float32)
    base = (u * np.float32(2.0 ** -23) - np.float32(1.0)).astype(np.float32)
    return (base * np.float32(scale)).astype(np.float32)


def gen_tensor(seed: int, scale: float, shape) -> np.ndarray:
    shape = [int(s) for s in shape]
    n = int(np.prod(shape)) if shape else 1
    return gen_flat(seed, scale, n).reshape(shape)


def _scalar_reference(seed: int, scale: float, i: int) -> np.float32:
    """Pure-Python big-int version, for the self-test."""
    mask = (1 << 64) - 1
    z = (seed + i + 0x9E3779B97F4A7C15) & mask
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & mask
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & mask
    z = z ^ (z >> 31)
    u = z >> 40
    base = np.float32(np.float32(u) * np.float32(2.0 ** -23) - np.float32(1.0))
    return np.float32(base * np.float32(scale))


def f32_repr(v) -> float:
    """A Python float equal to the float32 value (json prints it exactly)."""
    return float(np.float32(v))


def main():
    root = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
    out = os.path.join(root, "tests", "golden", "generator_check.json")
    vals = gen_flat(1, 1.0, 4)
    # self-test: vectorised == scalar big-int, for a few seeds/scales/indices
    for seed in (0, 1, 12345, (1 << 64) - 1, 0xDEADBEEFCAFEBABE):
        for scale in (1.0, 0.037, 3.5):
            v = gen_flat(seed, scale, 64)
            for i in (0, 1, 7, 63):
                r = _scalar_reference(seed, scale, i)
                assert v[i] == r, (seed, scale, i, v[i], r)
    assert np.all(np.abs(gen_flat(7, 1.0, 100000)) <= 1.0)
    os.makedirs(os.path.dirname(out), exist_ok=True)
    with open(out, "w") as f:
        json.dump({"seed": 1, "scale": 1.0, "values": [f32_repr(x) for x in vals]}, f)
        f.write("\n")
    print("generator seed=1 scale=1.0 first 4:", [repr(float(x)) for x in vals])
    print("wrote", out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
