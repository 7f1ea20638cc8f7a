"""Robot-log fixtures for tests/robotlog.rs (issue 18), written with the ROS tools' own
Python libraries, no ROS install:

    python3 -m venv /tmp/venv-logs
    /tmp/venv-logs/bin/pip install -r tools/requirements-logs.txt
    /tmp/venv-logs/bin/python tools/make_log_fixtures.py [--out tests/fixtures/logs]

Pinned (tools/requirements-logs.txt): rosbags 0.11.9 (rosbag1 / rosbag2 writers, CDR
and ROS 1 serializers, rosbags-convert), mcap 1.6.0 (the raw MCAP writer),
mcap-ros2-support 0.6.0 (its own CDR encoder for the plain log), numpy 2.4.6.

Every stamp is fixed and every array comes from a seeded generator, so a second run
writes the same bytes (check: run twice into two folders and `cmp` every file). Each
fixture's expected points (what a reader must decode: row-major order, points with a
non-finite coordinate or at exactly (0, 0, 0) dropped, x, y, z, intensity as float32,
intensity 0 when the cloud has none) are written by this script from the same arrays
it serialized: `expected.json` (per scan: stamp, frame, point count) and
`<name>.expected.bin` (float32 little-endian [n, 4], all scans in stamp order).
"""

import argparse
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
from mcap.writer import CompressionType, Writer
from mcap_ros2.writer import Writer as Ros2Writer
from rosbags.rosbag1 import Writer as Bag1Writer
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Bag2Writer
from rosbags.typesys import Stores, get_typestore

TS = get_typestore(Stores.ROS2_HUMBLE)
TS1 = get_typestore(Stores.ROS1_NOETIC)  # ROS 1's Header, with its `seq`
PC2 = "sensor_msgs/msg/PointCloud2"
MSGDEF2 = TS.generate_msgdef(PC2, ros_version=2)[0]
MSGDEF1 = TS1.generate_msgdef(PC2, ros_version=1)[0]
T0 = 1_700_000_000_000_000_000  # first stamp, ns
PERIOD = 100_000_000  # 10 Hz
LIB = "atppnet-fixtures"
FLOAT32, FLOAT64, UINT8, UINT16, UINT32 = 7, 8, 2, 4, 6
NP = {2: "u1", 4: "u2", 6: "u4", 7: "f4", 8: "f8"}


def layout(fields, step):
    """fields: [(name, offset, datatype)] -> structured dtype of itemsize `step`."""
    return np.dtype({
        "names": [f[0] for f in fields],
        "formats": [NP[f[2]] for f in fields],
        "offsets": [f[1] for f in fields],
        "itemsize": step,
    })


def points(rng, n, zeros=0):
    """n points at 2-60 m in random directions; `zeros` of them at the origin."""
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    p = d * rng.uniform(2, 60, size=(n, 1))
    p[rng.choice(n, zeros, replace=False)] = 0
    return p


class Cloud:
    """One PointCloud2: its fields, rows, and the points a reader must return."""

    def __init__(self, fields, step, xyz, intensity=None, height=1, row_pad=0,
                 big=False, extra=None):
        dt = layout(fields, step)
        if big:
            dt = dt.newbyteorder(">")
        n = len(xyz)
        arr = np.zeros(n, dtype=dt)
        for k, name in enumerate("xyz"):
            arr[name] = xyz[:, k]
        if intensity is not None:
            arr["intensity"] = intensity
        for name, values in (extra or {}).items():
            arr[name] = values
        width = n // height
        rows = arr.tobytes()
        row_step = width * step + row_pad
        data = b"".join(rows[r * width * step:(r + 1) * width * step] + b"\xa5" * row_pad
                        for r in range(height))
        self.fields, self.step, self.height, self.width = fields, step, height, width
        self.row_step, self.big, self.data = row_step, big, data
        x32 = np.stack([arr[c].astype(np.float64) for c in "xyz"], axis=1)
        keep = np.isfinite(x32).all(axis=1) & (x32 != 0).any(axis=1)
        inten = (arr["intensity"].astype(np.float32) if intensity is not None
                 else np.zeros(n, np.float32))
        out = np.concatenate([x32.astype(np.float32), inten[:, None]], axis=1)
        self.expected = out[keep].astype("<f4")

    def ros_msg(self, stamp, frame, ts=TS, seq=0):
        """The rosbags message object (ROS 1's with `ts=TS1`)."""
        Time = ts.types["builtin_interfaces/msg/Time"]
        PointField = ts.types["sensor_msgs/msg/PointField"]
        t = Time(sec=stamp // 10**9, nanosec=stamp % 10**9)
        header = (ts.types["std_msgs/msg/Header"](seq=seq, stamp=t, frame_id=frame) if ts is TS1
                  else ts.types["std_msgs/msg/Header"](stamp=t, frame_id=frame))
        return ts.types[PC2](
            header=header,
            height=self.height, width=self.width,
            fields=[PointField(name=f[0], offset=f[1], datatype=f[2], count=1) for f in self.fields],
            is_bigendian=self.big, point_step=self.step, row_step=self.row_step,
            data=np.frombuffer(self.data, dtype=np.uint8), is_dense=False)

    def ros_dict(self, stamp, frame):
        """The message as mcap-ros2-support's encoder takes it."""
        return {
            "header": {"stamp": {"sec": stamp // 10**9, "nanosec": stamp % 10**9}, "frame_id": frame},
            "height": self.height, "width": self.width,
            "fields": [{"name": f[0], "offset": f[1], "datatype": f[2], "count": 1} for f in self.fields],
            "is_bigendian": self.big, "point_step": self.step, "row_step": self.row_step,
            "data": self.data, "is_dense": False,
        }


KITTI = [("x", 0, FLOAT32), ("y", 4, FLOAT32), ("z", 8, FLOAT32), ("intensity", 12, FLOAT32)]
XYZ = [("x", 0, FLOAT32), ("y", 4, FLOAT32), ("z", 8, FLOAT32)]
VELODYNE = KITTI[:3] + [("intensity", 16, FLOAT32), ("ring", 20, UINT16), ("time", 24, FLOAT32)]
OUSTER = XYZ + [("intensity", 16, UINT16), ("t", 20, UINT32), ("reflectivity", 24, UINT16),
                ("ring", 26, UINT16), ("ambient", 28, UINT16), ("range", 32, UINT32)]
F64 = [("x", 0, FLOAT64), ("y", 8, FLOAT64), ("z", 16, FLOAT64), ("intensity", 24, UINT8)]
BIG = XYZ + [("intensity", 12, UINT16)]


def kitti_cloud(rng, n=40, zeros=0):
    return Cloud(KITTI, 16, points(rng, n, zeros).astype(np.float32),
                 rng.uniform(0, 1, n).astype(np.float32))


class Fixtures:
    def __init__(self, out):
        self.out = out
        self.manifest = {}

    def expect(self, name, path, topic, scans):
        """scans: [(stamp, frame, Cloud)] in stamp order."""
        pts = np.concatenate([c.expected for _, _, c in scans]) if scans else np.zeros((0, 4), "<f4")
        (self.out / f"{name}.expected.bin").write_bytes(pts.tobytes())
        self.manifest[name] = {
            "path": path, "topic": topic,
            "scans": [{"stamp_ns": s, "frame_id": f, "points": len(c.expected)} for s, f, c in scans],
        }

    def raw_mcap(self, path, profile="ros2", **kw):
        f = open(self.out / path, "wb")
        w = Writer(f, **kw)
        w.start(profile=profile, library=LIB)
        return f, w


def plain(fx, rng):
    """ROS 2 CDR through mcap-ros2-support's encoder; /tf, /tf_static beside the clouds;
    a 1 s gap (a new scene) after scan 4; the last scan's header stamp is zero (its log
    time is its stamp)."""
    w = Ros2Writer(str(fx.out / "plain.mcap"), chunk_size=4096)
    schema = w.register_msgdef(PC2, MSGDEF2)
    tf_def = TS.generate_msgdef("tf2_msgs/msg/TFMessage", ros_version=2)[0]
    tf = w.register_msgdef("tf2_msgs/msg/TFMessage", tf_def)
    tfm = {"transforms": [{
        "header": {"stamp": {"sec": T0 // 10**9, "nanosec": 0}, "frame_id": "base_link"},
        "child_frame_id": "velodyne",
        "transform": {"translation": {"x": 0.0, "y": 0.0, "z": 1.73},
                      "rotation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}}]}
    w.write_message("/tf_static", tf, tfm, log_time=T0, publish_time=T0)
    scans = []
    for i in range(8):
        stamp = T0 + i * PERIOD + (10**9 if i >= 5 else 0)
        c = kitti_cloud(rng)
        header_stamp = 0 if i == 7 else stamp
        w.write_message("/velodyne_points", schema, c.ros_dict(header_stamp, "velodyne"),
                        log_time=stamp if i == 7 else stamp + 5_000_000, publish_time=stamp, sequence=i)
        w.write_message("/tf", tf, tfm, log_time=stamp + 1000, publish_time=stamp + 1000)
        scans.append((stamp, "velodyne", c))
    w.finish()
    fx.expect("plain", "plain.mcap", "/velodyne_points", scans)


def rosbag2_folder(fx, rng):
    """A rosbag2 bag folder (metadata.yaml + MCAP storage) from rosbags; xyz only."""
    d = fx.out / "rosbag2"
    shutil.rmtree(d, ignore_errors=True)
    scans = []
    with Bag2Writer(d, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection("/points", PC2, typestore=TS)
        for i in range(5):
            c = Cloud(XYZ, 12, points(rng, 30).astype(np.float32))
            stamp = T0 + i * PERIOD
            w.write(conn, stamp, bytes(TS.serialize_cdr(c.ros_msg(stamp, "lidar"), PC2)))
            scans.append((stamp, "lidar", c))
    fx.expect("rosbag2", "rosbag2", "/points", scans)


def ros1_in_mcap(fx, rng):
    """ROS 1 serialization inside MCAP (message encoding ros1), a Velodyne driver layout."""
    f, w = fx.raw_mcap("ros1.mcap", profile="ros1")
    sid = w.register_schema("sensor_msgs/PointCloud2", "ros1msg", MSGDEF1.encode())
    cid = w.register_channel("/velodyne_points", "ros1", sid)
    scans = []
    for i in range(4):
        n = 36
        c = Cloud(VELODYNE, 32, points(rng, n).astype(np.float32), rng.uniform(0, 255, n).astype(np.float32),
                  extra={"ring": rng.integers(0, 32, n), "time": rng.uniform(0, 0.1, n)})
        stamp = T0 + i * PERIOD
        w.add_message(cid, stamp, bytes(TS1.serialize_ros1(c.ros_msg(stamp, "velodyne", TS1, seq=1000 + i), PC2)), stamp, i)
        scans.append((stamp, "velodyne", c))
    w.finish()
    f.close()
    fx.expect("ros1", "ros1.mcap", "/velodyne_points", scans)


def ouster(fx, rng):
    """An Ouster-like organized cloud: f32 xyz, u16 intensity at offset 16, point_step 48,
    4 x 16, no-return pixels at the origin; lz4 chunks."""
    f, w = fx.raw_mcap("ouster.mcap", compression=CompressionType.LZ4)
    sid = w.register_schema(PC2, "ros2msg", MSGDEF2.encode())
    cid = w.register_channel("/ouster/points", "cdr", sid)
    scans = []
    for i in range(3):
        n = 64
        c = Cloud(OUSTER, 48, points(rng, n, zeros=9).astype(np.float32), rng.integers(0, 65535, n),
                  height=4, extra={"t": rng.integers(0, 10**8, n), "reflectivity": rng.integers(0, 255, n),
                                   "ring": np.repeat(np.arange(4), 16), "range": rng.integers(0, 10**5, n)})
        stamp = T0 + i * PERIOD
        w.add_message(cid, stamp, bytes(TS.serialize_cdr(c.ros_msg(stamp, "os_sensor"), PC2)), stamp, i)
        scans.append((stamp, "os_sensor", c))
    w.finish()
    f.close()
    fx.expect("ouster", "ouster.mcap", "/ouster/points", scans)


def f64_cloud(fx, rng):
    """f64 xyz, u8 intensity, 2 rows padded by 16 bytes each; uncompressed chunks."""
    w = Ros2Writer(str(fx.out / "f64.mcap"), compression=CompressionType.NONE)
    schema = w.register_msgdef(PC2, MSGDEF2)
    scans = []
    for i in range(3):
        n = 40
        c = Cloud(F64, 32, points(rng, n), rng.integers(0, 255, n), height=2, row_pad=16)
        stamp = T0 + i * PERIOD
        w.write_message("/points64", schema, c.ros_dict(stamp, "lidar64"), log_time=stamp, publish_time=stamp)
        scans.append((stamp, "lidar64", c))
    w.finish()
    fx.expect("f64", "f64.mcap", "/points64", scans)


def big_endian(fx, rng):
    """Big-endian CDR and big-endian point data, point_step 14; messages outside chunks."""
    f, w = fx.raw_mcap("bigendian.mcap", use_chunking=False)
    sid = w.register_schema(PC2, "ros2msg", MSGDEF2.encode())
    cid = w.register_channel("/points_be", "cdr", sid)
    scans = []
    for i in range(3):
        n = 25
        c = Cloud(BIG, 14, points(rng, n).astype(np.float32), rng.integers(0, 65535, n), big=True)
        stamp = T0 + i * PERIOD
        msg = bytes(TS.serialize_cdr(c.ros_msg(stamp, "be"), PC2, little_endian=False))
        assert msg[:2] == b"\x00\x00"
        w.add_message(cid, stamp, msg, stamp, i)
        scans.append((stamp, "be", c))
    w.finish()
    f.close()
    fx.expect("bigendian", "bigendian.mcap", "/points_be", scans)


def two_topics(fx, rng):
    """Two PointCloud2 topics: a reader must ask which."""
    w = Ros2Writer(str(fx.out / "two_topics.mcap"))
    schema = w.register_msgdef(PC2, MSGDEF2)
    scans = {"/lidar_front": [], "/lidar_rear": []}
    for i in range(3):
        for t in scans:
            c = kitti_cloud(rng, 20)
            stamp = T0 + i * PERIOD
            w.write_message(t, schema, c.ros_dict(stamp, t[1:]), log_time=stamp, publish_time=stamp)
            scans[t].append((stamp, t[1:], c))
    w.finish()
    for t, s in scans.items():
        fx.expect("two_topics" + t.replace("/", "_"), "two_topics.mcap", t, s)


def nan_zero(fx, rng):
    """NaN, +-inf and (0, 0, 0) points, which a reader drops; (0, 0, 1) is kept."""
    w = Ros2Writer(str(fx.out / "nan_zero.mcap"))
    schema = w.register_msgdef(PC2, MSGDEF2)
    scans = []
    for i in range(2):
        p = points(rng, 30, zeros=4).astype(np.float32)
        p[3, 0], p[7, 1], p[11, 2], p[12] = np.nan, np.inf, -np.inf, (0, 0, 1)
        c = Cloud(KITTI, 16, p, rng.uniform(0, 1, 30).astype(np.float32))
        stamp = T0 + i * PERIOD
        w.write_message("/points", schema, c.ros_dict(stamp, "lidar"), log_time=stamp, publish_time=stamp)
        scans.append((stamp, "lidar", c))
    w.finish()
    fx.expect("nan_zero", "nan_zero.mcap", "/points", scans)


def chunked(fx, rng, name, n):
    """n KITTI scans, one chunk each (zstd); returns the scans and each chunk's byte range."""
    w = Ros2Writer(str(fx.out / name), chunk_size=1)
    schema = w.register_msgdef(PC2, MSGDEF2)
    scans = []
    for i in range(n):
        c = kitti_cloud(rng, 48)
        stamp = T0 + i * PERIOD
        w.write_message("/velodyne_points", schema, c.ros_dict(stamp, "velodyne"), log_time=stamp, publish_time=stamp)
        scans.append((stamp, "velodyne", c))
    w.finish()
    from mcap.reader import make_reader
    with open(fx.out / name, "rb") as f:
        idx = make_reader(f).get_summary().chunk_indexes
    return scans, [(ci.chunk_start_offset, ci.chunk_length) for ci in idx]


def truncated(fx, rng):
    """A recording cut off in its last chunk (a robot that lost power): no summary."""
    scans, chunks = chunked(fx, rng, "truncated.mcap", 6)
    start, length = chunks[-1]
    p = fx.out / "truncated.mcap"
    p.write_bytes(p.read_bytes()[: start + length // 2])
    fx.expect("truncated", "truncated.mcap", "/velodyne_points", scans[:-1])


def bad_logs(fx, rng):
    """Logs a reader must refuse with a named error."""
    scans, chunks = chunked(fx, rng, "corrupt_chunk.mcap", 4)
    p = fx.out / "corrupt_chunk.mcap"
    b = bytearray(p.read_bytes())
    start, length = chunks[2]
    for k in range(start + length // 2, start + length // 2 + 16):
        b[k] ^= 0x5A
    p.write_bytes(bytes(b))

    f, w = fx.raw_mcap("unknown_encoding.mcap")
    sid = w.register_schema(PC2, "ros2msg", MSGDEF2.encode())
    cid = w.register_channel("/points", "json", sid)
    w.add_message(cid, T0, b'{"height": 1}', T0)
    w.finish()
    f.close()

    for name, fields, step in [
        ("no_xyz", [("a", 0, FLOAT32), ("b", 4, FLOAT32), ("c", 8, FLOAT32)], 12),
        ("field_beyond_step", [("x", 0, FLOAT32), ("y", 4, FLOAT32), ("z", 10, FLOAT32)], 12),
    ]:
        w = Ros2Writer(str(fx.out / f"{name}.mcap"))
        schema = w.register_msgdef(PC2, MSGDEF2)
        data = rng.uniform(1, 5, size=(4, 3)).astype("<f4").tobytes()
        msg = {"header": {"stamp": {"sec": T0 // 10**9, "nanosec": 0}, "frame_id": "lidar"},
               "height": 1, "width": 1, "is_bigendian": False, "point_step": step,
               "row_step": step, "data": data[:step], "is_dense": True,
               "fields": [{"name": n, "offset": o, "datatype": t, "count": 1} for n, o, t in fields]}
        w.write_message("/points", schema, msg, log_time=T0, publish_time=T0)
        w.finish()

    bag = fx.out / "drive.bag"
    bag.unlink(missing_ok=True)
    bag_scans = []
    with Bag1Writer(bag) as w:
        conn = w.add_connection("/velodyne_points", PC2, typestore=TS1)
        for i in range(2):
            c = kitti_cloud(rng, 10)
            stamp = T0 + i * PERIOD
            w.write(conn, stamp, bytes(TS1.serialize_ros1(c.ros_msg(stamp, "velodyne", TS1, seq=i), PC2)))
            bag_scans.append((stamp, "velodyne", c))
    d = fx.out / "sqlite_bag"
    shutil.rmtree(d, ignore_errors=True)
    with Bag2Writer(d, version=9, storage_plugin=StoragePlugin.SQLITE3) as w:
        conn = w.add_connection("/points", PC2, typestore=TS)
        c = kitti_cloud(rng, 10)
        w.write(conn, T0, bytes(TS.serialize_cdr(c.ros_msg(T0, "lidar"), PC2)))
    return bag_scans


def converted_bag(fx, scans):
    """drive.bag through the command the reader's refusal prints
    (`rosbags-convert --src drive.bag --dst drive_mcap --dst-storage mcap`): the reader
    must read what it makes."""
    d = fx.out / "drive_mcap"
    shutil.rmtree(d, ignore_errors=True)
    exe = Path(sys.executable).with_name("rosbags-convert")
    subprocess.run([str(exe), "--src", "drive.bag", "--dst", "drive_mcap", "--dst-storage", "mcap"],
                   cwd=fx.out, check=True)
    fx.expect("drive_mcap", "drive_mcap", "/velodyne_points", scans)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="tests/fixtures/logs")
    out = Path(ap.parse_args().out)
    out.mkdir(parents=True, exist_ok=True)
    fx = Fixtures(out)
    rng = np.random.default_rng(18)
    for make in [plain, rosbag2_folder, ros1_in_mcap, ouster, f64_cloud, big_endian,
                 two_topics, nan_zero, truncated]:
        make(fx, rng)
    converted_bag(fx, bad_logs(fx, rng))
    (out / "expected.json").write_text(json.dumps(fx.manifest, indent=1, sort_keys=True) + "\n")
    total = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
    print(f"wrote {len(fx.manifest)} expected logs, {total} bytes, to {out}")


if __name__ == "__main__":
    os.environ.setdefault("PYTHONHASHSEED", "0")
    main()
