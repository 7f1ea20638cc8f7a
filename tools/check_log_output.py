"""Checks an MCAP log written by `atppnet predict --scans LOG --out pred.mcap` with three
independent readers (not run in CI; pinned in tools/requirements-logs.txt):

    /work/venvs/logs/bin/python tools/check_log_output.py pred.mcap [--input drive.mcap]
        [--steps 5] [--frame velodyne] [--folder PRED_DIR]

1. mcap-ros2-support decodes every message through the file's own schema (so the
   `ros2msg` definition must be complete); each prediction is a PointCloud2 with
   height 1, x/y/z FLOAT32 at 0/4/8, point_step 12, row_step 12 * width, little-endian,
   its header stamp equal to the record's log time;
2. rosbags reads the file as a rosbag2 MCAP and deserializes the clouds with its own
   CDR decoder; its points equal mcap-ros2-support's;
3. rerun converts it (`rerun mcap convert pred.mcap -o pred.rrd`) and checks it
   (`rerun mcap check pred.mcap`) without error.

With --input, the stamps are checked against the source log: step k of a prediction
made from the scan stamped t is stamped t + k * (median period of the input topic), and
the copied input messages are byte-identical to the input's. With --folder, the clouds
equal bit for bit those `atppnet predict --scans DIR --out PRED_DIR --format bin` wrote
from the same scans as a folder (`PRED_DIR/<frame>/<frame+k>.bin`, windows in order).
Exit code 1 on any failure.
"""

import argparse
import subprocess
import sys
import tempfile
from collections import defaultdict
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

PREFIX = "/atppnet/prediction/step"


def fail(msg):
    print("FAIL:", msg)
    sys.exit(1)


def check_mcap_ros2(path, frame):
    """Decodes every message; returns {step: [(stamp, points)]} and the copied messages."""
    preds = defaultdict(list)
    copied = defaultdict(list)
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        if header.profile != "ros2":
            fail(f"profile is {header.profile!r}, not ros2")
        for schema, channel, message, msg in reader.iter_decoded_messages(log_time_order=True):
            if not channel.topic.startswith(PREFIX):
                copied[channel.topic].append((message.log_time, message.data))
                continue
            if schema.name != "sensor_msgs/msg/PointCloud2" or schema.encoding != "ros2msg":
                fail(f"{channel.topic}: schema {schema.name} / {schema.encoding}")
            if channel.message_encoding != "cdr" or "offered_qos_profiles" not in channel.metadata:
                fail(f"{channel.topic}: encoding {channel.message_encoding}, metadata {channel.metadata}")
            step = int(channel.topic[len(PREFIX):])
            stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
            if stamp != message.log_time:
                fail(f"{channel.topic}: header stamp {stamp} != log time {message.log_time}")
            if frame and msg.header.frame_id != frame:
                fail(f"{channel.topic}: frame_id {msg.header.frame_id!r}, expected {frame!r}")
            fields = [(fl.name, fl.offset, fl.datatype, fl.count) for fl in msg.fields]
            if fields != [("x", 0, 7, 1), ("y", 4, 7, 1), ("z", 8, 7, 1)]:
                fail(f"{channel.topic}: fields {fields}")
            if (msg.height, msg.point_step, msg.row_step, msg.is_bigendian) != (1, 12, 12 * msg.width, False):
                fail(f"{channel.topic}: height {msg.height} point_step {msg.point_step} row_step {msg.row_step}")
            pts = np.frombuffer(bytes(msg.data), dtype="<f4").reshape(-1, 3)
            if len(pts) != msg.width:
                fail(f"{channel.topic}: {len(pts)} points for width {msg.width}")
            preds[step].append((stamp, pts))
    return preds, copied


def check_rosbags(path, preds):
    """rosbags' own reader and CDR decoder give the same clouds."""
    n = 0
    with AnyReader([Path(path)]) as r:
        conns = [c for c in r.connections if c.topic.startswith(PREFIX)]
        got = defaultdict(list)
        for conn, t, raw in r.messages(connections=conns):
            msg = r.deserialize(raw, conn.msgtype)
            pts = np.frombuffer(bytes(msg.data), dtype="<f4").reshape(-1, 3)
            got[int(conn.topic[len(PREFIX):])].append((t, pts))
            n += 1
    for step, items in preds.items():
        a = sorted(items, key=lambda x: x[0])
        b = sorted(got[step], key=lambda x: x[0])
        if len(a) != len(b) or any(x[0] != y[0] or not np.array_equal(x[1], y[1]) for x, y in zip(a, b)):
            fail(f"rosbags and mcap-ros2-support disagree on step {step}")
    return n


def check_rerun(path):
    exe = Path(sys.executable).with_name("rerun")
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "pred.rrd"
        for cmd in ([str(exe), "mcap", "convert", str(path), "-o", str(out)],
                    [str(exe), "mcap", "check", str(path)]):
            r = subprocess.run(cmd, capture_output=True, text=True)
            print("$", " ".join(cmd[1:]), "->", r.returncode, (r.stdout + r.stderr).strip()[-400:])
            if r.returncode != 0:
                fail(f"{' '.join(cmd[1:3])} exited {r.returncode}")
        return out.stat().st_size if out.exists() else 0


def check_against_input(inp, topic, preds, copied):
    """Stamps = source stamp + k * median period; copies byte-identical."""
    with AnyReader([Path(inp)]) as r:
        conns = [c for c in r.connections if c.msgtype == "sensor_msgs/msg/PointCloud2"
                 and (topic is None or c.topic == topic)]
        stamps, raw_msgs = [], []
        for conn, t, raw in r.messages(connections=conns):
            msg = r.deserialize(raw, conn.msgtype)
            s = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
            stamps.append(s or t)
            raw_msgs.append((t, bytes(raw)))
        topic = conns[0].topic
    stamps.sort()
    period = int(np.median([b - a for a, b in zip(stamps, stamps[1:]) if b > a]))
    sources = set(stamps)
    for step, items in preds.items():
        for s, _ in items:
            if s - step * period not in sources:
                fail(f"step {step} stamped {s}: not a source stamp + {step} x {period} ns")
    if topic in copied:
        a = sorted(raw_msgs)
        b = sorted((t, bytes(d)) for t, d in copied[topic])
        if a != b:
            fail(f"copied {topic} differs from the input's messages")
        print(f"copied {topic}: {len(b)} messages, byte-identical to the input")
    print(f"stamps: every prediction = source stamp + k x {period} ns")


def check_against_folder(folder, preds):
    """Window j's step k equals PRED_DIR/<j-th frame>/<frame+k>.bin (x, y, z)."""
    frames = sorted(int(d.name) for d in Path(folder).iterdir() if d.is_dir())
    for step, items in preds.items():
        items = sorted(items, key=lambda x: x[0])
        if len(items) != len(frames):
            fail(f"step {step}: {len(items)} clouds in the log, {len(frames)} windows in {folder}")
        for (_, pts), f in zip(items, frames):
            path = Path(folder) / f"{f:06d}" / f"{f + step:06d}.bin"
            want = np.fromfile(path, dtype="<f4").reshape(-1, 4)[:, :3]
            if not np.array_equal(pts, want):
                fail(f"step {step} of window {f}: differs from {path}")
    n = sum(len(v) for v in preds.values())
    print(f"folder: all {n} clouds bit for bit equal to {folder}'s .bin files")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mcap")
    ap.add_argument("--input", help="the log the predictions were made from")
    ap.add_argument("--topic", help="its PointCloud2 topic (when it has several)")
    ap.add_argument("--steps", type=int, help="expected number of prediction steps")
    ap.add_argument("--frame", help="expected frame_id")
    ap.add_argument("--folder", help="predict --scans DIR --format bin output of the same scans")
    a = ap.parse_args()
    preds, copied = check_mcap_ros2(a.mcap, a.frame)
    if not preds:
        fail("no prediction messages")
    if a.steps and sorted(preds) != list(range(1, a.steps + 1)):
        fail(f"steps {sorted(preds)}, expected 1..{a.steps}")
    counts = {k: len(v) for k, v in sorted(preds.items())}
    print(f"mcap-ros2-support: predictions per step {counts}, copied topics "
          f"{ {k: len(v) for k, v in copied.items()} }")
    print(f"rosbags: {check_rosbags(a.mcap, preds)} prediction clouds, equal to mcap-ros2-support's")
    if a.input:
        check_against_input(a.input, a.topic, preds, copied)
    if a.folder:
        check_against_folder(a.folder, preds)
    print(f"rerun: converted to {check_rerun(a.mcap)} bytes of .rrd")
    print("OK")


if __name__ == "__main__":
    main()
