"""Robot logs, the simulator and the odometry from Python: the same readers and the same
numbers as the CLI (`predict --scans LOG --out X.mcap`, `simulate`, `odometry`)."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

import atppnet_wgpu as aw
from conftest import F16_WEIGHTS, ROOT

LOGS = os.path.join(ROOT, "tests", "fixtures", "logs")


def expected(name: str) -> np.ndarray:
    """The points tools/make_log_fixtures.py wrote (float32 [n, 4], all scans)."""
    return np.fromfile(os.path.join(LOGS, f"{name}.expected.bin"), dtype="<f4").reshape(-1, 4)


@pytest.mark.parametrize("name", ["plain", "ros1", "ouster", "f64", "nan_zero", "bigendian", "rosbag2"])
def test_log_fixtures_decode_to_the_generators_points(name):
    meta = json.load(open(os.path.join(LOGS, "expected.json")))[name]
    log = aw.RobotLog(os.path.join(LOGS, meta["path"]))
    assert log.topic == meta["topic"]
    assert len(log) == len(meta["scans"])
    assert log.stamps == [s["stamp_ns"] for s in meta["scans"]]
    assert log.frame_ids == [s["frame_id"] for s in meta["scans"]]
    scans = [log[i] for i in range(len(log))]
    assert [len(s) for s in scans] == [s["points"] for s in meta["scans"]]
    got = np.concatenate(scans)
    assert got.dtype == np.float32 and got.shape[1] == 4
    np.testing.assert_array_equal(got, expected(name))
    assert log[-1].shape == scans[-1].shape


def test_bad_logs_raise_with_the_engines_message():
    with pytest.raises(ValueError, match="lidar_front|lidar_rear"):
        aw.RobotLog(os.path.join(LOGS, "two_topics.mcap"))
    assert len(aw.RobotLog(os.path.join(LOGS, "two_topics.mcap"), topic="/lidar_front")) > 0
    with pytest.raises(ValueError, match="rosbags-convert"):
        aw.RobotLog(os.path.join(LOGS, "drive.bag"))
    with pytest.raises(ValueError, match="/nope"):
        aw.RobotLog(os.path.join(LOGS, "plain.mcap"), topic="/nope")
    with pytest.raises(FileNotFoundError):
        aw.RobotLog(os.path.join(LOGS, "missing.mcap"))
    log = aw.RobotLog(os.path.join(LOGS, "plain.mcap"))
    with pytest.raises(IndexError):
        log[len(log)]
    cut = aw.RobotLog(os.path.join(LOGS, "truncated.mcap"))
    assert cut.warnings and "cut off" in cut.warnings[0]


def test_simulated_log_and_folder_hold_the_same_scans(tmp_path):
    folder, log_path = tmp_path / "drive", tmp_path / "drive.mcap"
    a = aw.simulate(str(folder), seed=7, frames=2, scenario="open")
    b = aw.simulate(str(log_path), seed=7, frames=2, scenario="open")
    assert a == b and len(a) == 2
    log = aw.RobotLog(str(log_path))
    assert log.topic == "/velodyne_points" and log.period_ns == 100_000_000
    for i in range(2):
        bin_ = np.fromfile(folder / "velodyne" / f"{i:06d}.bin", dtype="<f4").reshape(-1, 4)
        np.testing.assert_array_equal(log[i], bin_)
    with pytest.raises(OSError, match="drive.mcap"):
        aw.simulate(str(log_path), seed=7, frames=2, scenario="open")
    with pytest.raises(ValueError, match="tunnel"):
        aw.simulate(str(tmp_path / "x"), scenario="tunnel")


def test_predict_log_writes_the_clis_mcap(tmp_path, cli):
    src = os.path.join(LOGS, "plain.mcap")
    out_py, out_cli = tmp_path / "py.mcap", tmp_path / "cli.mcap"
    model = aw.Model.load(F16_WEIGHTS)
    stream = aw.StreamPredictor(model, sensor={"HEIGHT": 16, "WIDTH": 128}, tuning="cpu")
    log = aw.RobotLog(src)
    s = aw.predict_log(stream, log, str(out_py))
    cli("predict", "--scans", src, "--out", str(out_cli), "--weights", F16_WEIGHTS,
        "--height", "16", "--width", "128", "--tuning", "cpu", "--force-sensor")
    assert s["scans"] == len(log) and s["topic"] == log.topic
    # Windows of M scans inside one scene (the fixture has a gap: two scenes).
    sizes = [log.scenes.count(k) for k in sorted(set(log.scenes))]
    assert len(sizes) > 1
    assert s["windows"] == sum(max(0, n - model.n_past + 1) for n in sizes) > 0
    assert s["clouds"] == s["windows"] * model.n_future
    for k in range(1, model.n_future + 1):
        topic = f"/atppnet/prediction/step{k}"
        a, b = aw.RobotLog(str(out_py), topic=topic), aw.RobotLog(str(out_cli), topic=topic)
        assert a.stamps == b.stamps
        for i in range(len(a)):
            np.testing.assert_array_equal(a[i], b[i])


def test_odometry_tracks_a_simulated_drive_like_the_cli(tmp_path, cli):
    seq = tmp_path / "seq"
    aw.simulate(str(seq), seed=21, frames=6, scenario="city")
    odo = aw.Odometry(85.0)
    assert odo.voxel == pytest.approx(0.85)
    poses = []
    for i in range(6):
        pts = np.fromfile(seq / "velodyne" / f"{i:06d}.bin", dtype="<f4").reshape(-1, 4)
        poses.append(odo.register(pts))
        if i == 2:
            branch = odo.copy()
    assert odo.frames == 6 and branch.frames == 3
    assert poses[0].dtype == np.float64 and poses[0].shape == (4, 4)
    np.testing.assert_array_equal(poses[0], np.eye(4))
    cli("odometry", "--scans", str(seq), "--output", str(tmp_path / "poses.txt"), "-q")
    want = np.loadtxt(tmp_path / "poses.txt").reshape(-1, 3, 4)
    # Same code, same f64 arithmetic, same thread-count-independent sums: same bits up to
    # the 9 significant digits the KITTI pose file keeps.
    np.testing.assert_allclose(np.stack(poses)[:, :3, :], want, rtol=0, atol=1e-6)
    with pytest.raises(ValueError, match=r"\[n, 3\]"):
        odo.register(np.zeros((4, 2), np.float32))
    with pytest.raises(RuntimeError, match="no point"):
        odo.register(np.full((4, 3), 500.0, np.float32))
    assert odo.frames == 6


def test_fuzz_logs_and_odometry(tmp_path):
    """Cut and corrupted fixture bytes into RobotLog, random arrays into Odometry and
    bad arguments into simulate: each call returns or raises a Python exception."""
    allowed = (ValueError, TypeError, OverflowError, OSError, RuntimeError, IndexError)
    r = np.random.default_rng(1820)
    counts: dict[str, int] = {}

    def call(name, fn, *a, **kw):
        counts[name] = counts.get(name, 0) + 1
        try:
            return fn(*a, **kw)
        except allowed:
            return None

    raw = open(os.path.join(LOGS, "plain.mcap"), "rb").read()
    odo = aw.Odometry(40.0, strict=False)
    for i in range(60):
        b = bytearray(raw[: int(r.integers(0, len(raw)))])
        for _ in range(int(r.integers(0, 4))):
            if b:
                b[int(r.integers(len(b)))] = int(r.integers(256))
        p = tmp_path / f"f{i}.mcap"
        p.write_bytes(bytes(b))
        log = call("RobotLog", aw.RobotLog, str(p))
        if log is not None:
            for k in (0, len(log) - 1, len(log)):
                call("RobotLog[i]", lambda k=k: log[k])
        shape = (int(r.integers(0, 300)), int(r.choice([3, 4, 5, 2, 7])))
        dt = [np.float32, np.float64, np.int32, np.float16][int(r.integers(4))]
        pts = (r.normal(size=shape) * 10.0 ** r.integers(-2, 3)).astype(dt)
        if pts.size and r.integers(3) == 0 and pts.dtype.kind == "f":
            pts.flat[int(r.integers(pts.size))] = np.nan
        call("Odometry.register", odo.register, pts)
        call("Odometry", aw.Odometry, float(r.choice([85.0, -1.0, 0.0, np.nan])),
             voxel=[None, 0.0, -2.0, 0.5][int(r.integers(4))], min_range=float(r.choice([0.0, 100.0])))
    call("simulate", aw.simulate, str(tmp_path / "s"), frames=0)
    call("simulate", aw.simulate, str(tmp_path / "s"), sensor="vlp16")
    call("simulate", aw.simulate, str(tmp_path / "s"), realism="perfect")
    print("fuzz calls:", counts, "total", sum(counts.values()))
    assert set(counts) >= {"RobotLog", "Odometry.register", "Odometry", "simulate"}
    assert not (tmp_path / "s").exists()
