"""Small synthetic LiDAR scenes for golden inputs (deterministic, numpy only).

A ground plane, two walls along the road, a few parked boxes and one moving box.
The sensor drives forward along +x; each frame is ray-cast on a jittered grid
denser than the image, perturbed, thinned (dropout), and projected with the
spec's projection (metrics_ref.project_scan), which leaves natural -1 holes
(sky, beyond MAX_RANGE, dropout, pixel collisions lost to nearer points).
"""

from __future__ import annotations

import math

import numpy as np

from .metrics_ref import project_scan

SENSOR_HEIGHT = 1.73


def _ray_boxes(d, boxes):
    """d [R, 3] unit rays from the origin; boxes [K, 2, 3] (min, max) -> t [R]."""
    t_best = np.full(d.shape[0], np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / np.where(np.abs(d) < 1e-12, 1e-12, d)
    for lo, hi in boxes:
        t1 = lo[None, :] * inv
        t2 = hi[None, :] * inv
        tmin = np.max(np.minimum(t1, t2), axis=1)
        tmax = np.min(np.maximum(t1, t2), axis=1)
        hit = (tmax >= np.maximum(tmin, 0.0)) & (tmin > 0.0)
        t_best = np.where(hit & (tmin < t_best), tmin, t_best)
    return t_best


def make_world(rng: np.random.Generator):
    """Static boxes (world frame) plus a moving box (pos, velocity, size)."""
    boxes = []
    # walls / building fronts on both sides of the road, with gaps
    for side in (-1.0, 1.0):
        y0 = side * rng.uniform(7.0, 11.0)
        x = -40.0
        while x < 80.0:
            length = rng.uniform(8.0, 25.0)
            height = rng.uniform(2.5, 9.0)
            lo = np.array([x, y0 if side > 0 else y0 - 1.0, -SENSOR_HEIGHT])
            hi = np.array([x + length, (y0 + 1.0) if side > 0 else y0, -SENSOR_HEIGHT + height])
            boxes.append((lo, hi))
            x += length + rng.uniform(1.0, 6.0)
    # parked cars / poles / bushes
    for _ in range(10):
        cx = rng.uniform(-30.0, 60.0)
        cy = rng.choice([-1.0, 1.0]) * rng.uniform(3.0, 6.5)
        sx, sy, sz = rng.uniform(0.4, 4.5), rng.uniform(0.4, 2.0), rng.uniform(0.8, 3.0)
        lo = np.array([cx - sx / 2, cy - sy / 2, -SENSOR_HEIGHT])
        hi = np.array([cx + sx / 2, cy + sy / 2, -SENSOR_HEIGHT + sz])
        boxes.append((lo, hi))
    moving = dict(pos=np.array([rng.uniform(8.0, 20.0), rng.uniform(-2.5, 2.5), 0.0]),
                  vel=np.array([rng.uniform(-1.5, 1.5), rng.uniform(-0.3, 0.3), 0.0]),
                  size=np.array([4.2, 1.8, 1.6]))
    return boxes, moving


def scan(world, frame: int, data_cfg: dict, rng: np.random.Generator,
         ego_speed: float = 1.0, oversample: int = 2, dropout: float = 0.06,
         noise: float = 0.02) -> np.ndarray:
    """Points [P, 3] in the sensor frame for time step `frame`."""
    boxes, moving = world
    H, W = int(data_cfg["HEIGHT"]), int(data_cfg["WIDTH"])
    up = math.radians(float(data_cfg["FOV_UP"]))
    down = math.radians(float(data_cfg["FOV_DOWN"]))
    ego = np.array([ego_speed * frame, 0.0, 0.0])
    nr, nc = H * oversample, W * oversample
    pitch = down + (np.arange(nr) + rng.uniform(0, 1, nr)) / nr * (up - down)
    yaw = -math.pi + (np.arange(nc)[None, :] + rng.uniform(0, 1, (nr, nc))) / nc * 2 * math.pi
    pitch = np.broadcast_to(pitch[:, None], (nr, nc))
    d = np.stack([np.cos(pitch) * np.cos(yaw), np.cos(pitch) * np.sin(yaw), np.sin(pitch)],
                 axis=-1).reshape(-1, 3)
    # boxes relative to the sensor
    rel = [(lo - ego, hi - ego) for lo, hi in boxes]
    c = moving["pos"] + moving["vel"] * frame - ego
    half = moving["size"] / 2
    rel.append((np.array([c[0] - half[0], c[1] - half[1], -SENSOR_HEIGHT]),
                np.array([c[0] + half[0], c[1] + half[1], -SENSOR_HEIGHT + moving["size"][2]])))
    t = _ray_boxes(d, rel)
    with np.errstate(divide="ignore"):
        tg = np.where(d[:, 2] < -1e-6, -SENSOR_HEIGHT / d[:, 2], np.inf)
    t = np.minimum(t, tg)
    keep = np.isfinite(t) & (rng.uniform(0, 1, t.shape) > dropout)
    pts = d[keep] * t[keep, None]
    pts = pts + rng.normal(0.0, noise, pts.shape)
    return pts


def sequence(data_cfg: dict, n_past: int, n_future: int, seed: int,
             ego_speed: float = 1.0, pixel_dropout: float = 0.03):
    """(past [M, 4, H, W], future [N, 4, H, W]) float32 range images."""
    rng = np.random.default_rng(seed)
    world = make_world(rng)
    frames = []
    for f in range(-n_past + 1, n_future + 1):
        img = project_scan(scan(world, f, data_cfg, rng, ego_speed), data_cfg)
        holes = rng.uniform(0, 1, img.shape[1:]) < pixel_dropout
        img[:, holes] = -1.0
        frames.append(img)
    arr = np.stack(frames).astype(np.float32)
    return arr[:n_past], arr[n_past:]
