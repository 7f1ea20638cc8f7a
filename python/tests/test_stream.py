"""StreamPredictor and project/reproject against the CLI on simulated KITTI scans:
`atppnet predict --scans` (the engine's streaming predictor; the f16 golden's weights,
KITTI geometry at 16 x 128) writes the
clouds the stream must return, `atppnet preprocess` the images `project` must return,
bit for bit."""

from __future__ import annotations

import glob
import os

import numpy as np
import pytest

from conftest import F16_WEIGHTS


@pytest.fixture(scope="module")
def sim(cli, tmp_path_factory):
    d = tmp_path_factory.mktemp("sim")
    cli("simulate", "--out", str(d / "seq"), "--seed", "7", "--frames", "6")
    scans = sorted(glob.glob(str(d / "seq" / "velodyne" / "*.bin")))
    assert len(scans) == 6
    return d, [np.fromfile(p, dtype=np.float32).reshape(-1, 4) for p in scans]


def test_stream_equals_predict_scans(aw, cli, sim, f16_model):
    d, scans = sim
    out = d / "pred"
    cli("predict", "--scans", str(d / "seq"), "--out", str(out), "--weights", F16_WEIGHTS)
    stream = aw.StreamPredictor(f16_model)
    m, n = f16_model.n_past, f16_model.n_future
    got = {}
    for i, scan in enumerate(scans):
        clouds = stream.push(scan, i)
        if i < m - 1:
            assert clouds is None and len(stream) == i + 1
            continue
        assert len(clouds) == n
        got[i] = clouds
    assert sorted(got) == [4, 5]
    for i, clouds in got.items():
        for k, c in enumerate(clouds, start=1):
            assert c.dtype == np.float32 and c.ndim == 2 and c.shape[1] == 3
            want = np.fromfile(os.path.join(out, f"{i:06}", f"{i + k:06}.bin"), np.float32).reshape(-1, 4)
            np.testing.assert_array_equal(c.view(np.uint32), want[:, :3].view(np.uint32))
    stream.reset()
    assert len(stream) == 0 and stream.push(scans[0]) is None


def test_project_equals_preprocess(aw, cli, sim):
    d, scans = sim
    out = d / "proc"
    cli("preprocess", "--scans", str(d / "seq"), "--out", str(out), "--sensor", "kitti",
        "--height", "16", "--width", "512", "-q")
    sensor = {"HEIGHT": 16, "WIDTH": 512}  # any image size
    for i in (0, 5):
        img = aw.project(scans[i], sensor)
        assert img.shape == (5, 16, 512) and img.dtype == np.float32
        rng = np.load(out / "range" / f"{i:06}.npy")
        xyz = np.load(out / "xyz" / f"{i:06}.npy")
        inten = np.load(out / "intensity" / f"{i:06}.npy")
        np.testing.assert_array_equal(img[0], rng)
        np.testing.assert_array_equal(img[1:4], np.moveaxis(xyz[..., :3], -1, 0))
        np.testing.assert_array_equal(img[4], inten)
    # float64 input is converted: the same image
    np.testing.assert_array_equal(aw.project(scans[0].astype(np.float64), sensor), aw.project(scans[0], sensor))


def test_reproject_matches_stream_clouds(aw, sim, f16_model):
    """reproject(rv, mask) of a batch-1 Session on the stream's window gives the
    stream's clouds (the stream equals a batch-1 session bit for bit)."""
    _, scans = sim
    sensor = f16_model.sensor
    m = f16_model.n_past
    frames = np.stack([aw.project(s, sensor)[:1] for s in scans[:m]])[None]
    s = aw.Session(f16_model, 1, sensor["HEIGHT"], sensor["WIDTH"])
    rv, ml = s.predict(frames)
    stream = aw.StreamPredictor(f16_model)
    for i in range(m):
        clouds = stream.push(scans[i])
    for k, c in enumerate(clouds):
        pts = aw.reproject(rv[0, k], ml[0, k], sensor)
        np.testing.assert_array_equal(pts, c)
    # without a mask every positive range is a point
    assert len(aw.reproject(rv[0, 0], None, sensor)) == int((rv[0, 0] > 0).sum())
