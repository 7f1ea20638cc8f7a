"""chamfer_distance against a brute-force numpy reference (all pairs, float64 from the
float32 coordinates: exact nearest neighbours). Tolerance: relative 1e-6 per point and
on the means, as the engine computes each squared distance in float32 (a few ulp,
~2.4e-7 relative) and sums in float64."""

from __future__ import annotations

import numpy as np
import pytest

RTOL = 1e-6


def brute_nearest(q: np.ndarray, t: np.ndarray) -> np.ndarray:
    q64, t64 = q.astype(np.float64), t.astype(np.float64)
    out = np.empty(len(q))
    for i in range(0, len(q), 256):
        d = ((q64[i:i + 256, None, :] - t64[None, :, :]) ** 2).sum(-1)
        out[i:i + 256] = d.min(1)
    return out


def brute_cd(a, b):
    return brute_nearest(a, b).mean() + brute_nearest(b, a).mean()


def clouds():
    r = np.random.default_rng(21)
    lidar = lambda n: (r.normal(size=(n, 3)) * [20, 20, 1.5]).astype(np.float32)  # noqa: E731
    one = np.array([[1.0, 2.0, 3.0]], np.float32)
    line = np.stack([np.linspace(0, 50, 500), np.zeros(500), np.zeros(500)], 1).astype(np.float32)
    grid = np.stack(np.meshgrid(np.arange(20), np.arange(20), [0.0]), -1).reshape(-1, 3).astype(np.float32)
    far = np.concatenate([lidar(300), lidar(300) + 1e4]).astype(np.float32)
    return {
        "random": (lidar(2000), lidar(1500)),
        "one_point_each": (one, one + 0.5),
        "one_vs_many": (one, lidar(800)),
        "identical": (grid, grid.copy()),
        "all_duplicates": (np.repeat(one, 3000, 0), lidar(200)),
        "collinear": (line, line[::7] + 0.01),
        "grid_ties": (grid, grid + 0.5),
        "far_clusters": (far, lidar(400)),
        "big_offset": (lidar(500) + 1e5, lidar(500) + 1e5),
    }


@pytest.mark.parametrize("name", list(clouds()))
def test_chamfer_matches_brute_force(aw, name):
    a, b = clouds()[name]
    want = brute_cd(a, b)
    got = aw.chamfer_distance(a, b)
    assert isinstance(got, float)
    assert got == pytest.approx(want, rel=RTOL, abs=1e-12), name
    d1, d2 = aw.chamfer_distance(a, b, per_point=True)
    assert d1.dtype == d2.dtype == np.float32 and d1.shape == (len(a),) and d2.shape == (len(b),)
    np.testing.assert_allclose(d1, brute_nearest(a, b), rtol=RTOL, atol=1e-12)
    np.testing.assert_allclose(d2, brute_nearest(b, a), rtol=RTOL, atol=1e-12)


def test_batch_equals_one_by_one(aw):
    cs = list(clouds().values())[:4]
    got = aw.chamfer_distance_batch([a for a, _ in cs], [b for _, b in cs])
    assert got == [aw.chamfer_distance(a, b) for a, b in cs]
    with pytest.raises(ValueError, match="2 clouds in list_a, 1 in list_b"):
        aw.chamfer_distance_batch(cs[0][:1] * 2, cs[0][:1])


def test_inputs_converted_and_refused(aw):
    a, b = clouds()["random"]
    want = aw.chamfer_distance(a, b)
    assert aw.chamfer_distance(a.astype(np.float64), b.tolist()) == want
    fortran = np.asfortranarray(a)
    assert aw.chamfer_distance(fortran, b[::-1]) == pytest.approx(want, rel=1e-12)
    with pytest.raises(ValueError, match="cloud a is empty"):
        aw.chamfer_distance(np.zeros((0, 3), np.float32), b)
    with pytest.raises(ValueError, match="cloud b is empty"):
        aw.chamfer_distance(a, np.zeros((0, 3)))
    bad = a.copy()
    bad[7, 1] = np.nan
    with pytest.raises(ValueError, match="point 7"):
        aw.chamfer_distance(bad, b)
    with pytest.raises(ValueError, match=r"expected \[n, 3\]"):
        aw.chamfer_distance(a[:, :2], b)
    with pytest.raises(ValueError, match="dtype int64"):
        aw.chamfer_distance(a.astype(np.int64), b)
