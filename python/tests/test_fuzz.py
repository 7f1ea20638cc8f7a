"""Random shapes, dtypes and values into every function: each call returns or raises a
Python exception (ValueError, TypeError, OverflowError, OSError, RuntimeError); the
interpreter never crashes. The calls made per function are counted and printed
(`pytest -s`) and reported in the terminal summary (conftest.py's hook)."""

from __future__ import annotations

import numpy as np

ALLOWED = (ValueError, TypeError, OverflowError, OSError, RuntimeError)
DTYPES = [np.float32, np.float64, np.float16, np.int32, np.int64, np.uint8, np.bool_,
          np.complex64, object]
COUNTS: dict[str, int] = {}


def rand_array(r: np.random.Generator, shape=None):
    if shape is None:
        shape = tuple(int(x) for x in r.integers(0, 6, size=r.integers(0, 5)))
    dt = DTYPES[r.integers(len(DTYPES))]
    kind = r.integers(6)
    if dt is object:
        a = np.empty(shape, object)
    else:
        with np.errstate(over="ignore", invalid="ignore"):
            a = (r.normal(size=shape) * 10.0 ** r.integers(-3, 6)).astype(dt)
    if kind == 0 and a.size and np.issubdtype(a.dtype, np.floating):
        a.flat[r.integers(a.size)] = [np.nan, np.inf, -np.inf][r.integers(3)]
    if kind == 1 and a.ndim:
        a = a[..., ::-1] if r.integers(2) else np.asfortranarray(a)
    if kind == 2:
        return a.tolist()
    return a


def call(name, fn, *args, **kw):
    COUNTS[name] = COUNTS.get(name, 0) + 1
    try:
        return fn(*args, **kw)
    except ALLOWED:
        return None


def test_fuzz_every_function(aw, f16_model, tmp_path):
    r = np.random.default_rng(2121)
    sess = aw.Session(f16_model, 2, 16, 128)
    stream = aw.StreamPredictor(f16_model, {"HEIGHT": 16, "WIDTH": 128})
    sensors = [None, "kitti", "nuscenes", "bogus", {"HEIGHT": 16, "WIDTH": 128}, {"FOV_UP": "x"},
               {"HEIGHT": -3}, {"MASK_THRESHOLD": 2.0}, 42, [1, 2]]
    for i in range(40):
        shape5 = (int(r.integers(0, 3)), int(r.choice([1, 5, 6])), int(r.integers(0, 3)), 16,
                  int(r.choice([128, 64, 0])))
        call("Session.predict", sess.predict, rand_array(r, shape5))
        call("Session.predict", sess.predict, rand_array(r))
        n = int(r.integers(0, 50))
        call("StreamPredictor.push", stream.push, rand_array(r, (n, int(r.integers(2, 7)))),
             int(r.integers(0, 2**63)))
        call("project", aw.project, rand_array(r, (n, int(r.choice([3, 4, 5])))),
             sensors[r.integers(len(sensors))])
        call("reproject", aw.reproject, rand_array(r, (int(r.integers(0, 9)), int(r.integers(0, 9)))),
             rand_array(r) if r.integers(2) else None, sensors[r.integers(len(sensors))])
        a, b = rand_array(r, (int(r.integers(0, 40)), int(r.choice([3, 3, 2]))), ), rand_array(r)
        call("chamfer_distance", aw.chamfer_distance, a, b, per_point=bool(r.integers(2)))
        k = int(r.integers(0, 4))
        call("chamfer_distance_batch", aw.chamfer_distance_batch,
             [rand_array(r, (int(r.integers(0, 9)), 3)) for _ in range(k)],
             [rand_array(r, (int(r.integers(0, 9)), 3)) for _ in range(int(r.integers(0, 4)))])
        junk = tmp_path / f"junk{i}.safetensors"
        junk.write_bytes(r.bytes(int(r.integers(0, 200))))
        call("Model.load", aw.Model.load, str(junk), sensors[r.integers(len(sensors))])
        call("Session", aw.Session, f16_model, int(r.integers(-2, 3)), int(r.choice([0, 7, 16, -1])),
             int(r.choice([0, 100, 128])), tuning=str(r.choice(["auto", "x"])),
             precision=str(r.choice(["f32", "f64"])), channels=int(r.integers(0, 3)) or None,
             winograd=str(r.choice(["auto", "off", "f2", "f4", "f9"])))
        call("adapters", aw.adapters, str(r.choice(["vulkan", "gl", "zz", ""])) if r.integers(2) else None)
        call("Context", aw.Context, adapter=str(r.choice(["llvmpipe", "lava", "none"])))
        call("StreamPredictor", aw.StreamPredictor, f16_model, sensors[r.integers(len(sensors))],
             tuning=str(r.choice(["auto", "nope"])))
    print("fuzz calls:", COUNTS, "total", sum(COUNTS.values()))
    assert set(COUNTS) >= {"Session.predict", "StreamPredictor.push", "project", "reproject",
                           "chamfer_distance", "chamfer_distance_batch", "Model.load", "Session",
                           "adapters", "Context", "StreamPredictor"}
    # The session still works after all of it.
    assert sess.predict(np.full((1, 5, 1, 16, 128), 10.0, np.float32))[0].shape == (1, 5, 16, 128)

