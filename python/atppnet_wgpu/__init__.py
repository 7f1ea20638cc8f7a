"""ATPPNet LiDAR range-image prediction and the exact Chamfer distance on any GPU (wgpu).

numpy in, numpy out (float32 results; float16/float64 and non-contiguous inputs are
converted). One GPU context per process, opened on first use; `Context(adapter=...,
backend=...)` chooses it first. Keyword options take the `atppnet` CLI's strings
(`tuning="auto"`, `precision="f16"`). Errors carry the engine's message: ValueError for
bad input, OSError (FileNotFoundError, ...) for unreadable files, RuntimeError for what
the GPU refuses.

    import numpy as np, atppnet_wgpu as aw
    model = aw.Model.load("W.safetensors")
    session = aw.Session(model, 1, 64, 2048)
    rv, mask_logits = session.predict(past)          # past [B, M, C, H, W]
    cd = aw.chamfer_distance(pred_points, true_points)

Robot logs, the simulator and the odometry are here too: `RobotLog(path, topic=None)`
(PointCloud2 scans of an MCAP file or rosbag2 folder), `predict_log(stream, log, out)`,
`simulate(out, seed=...)` (a KITTI folder or an `.mcap` log) and `Odometry(max_range)`.

`atppnet_wgpu.torch.ChamferDistance` replaces the reference's CUDA Chamfer module.
"""

from ._native import (
    Context,
    Model,
    Odometry,
    RobotLog,
    Session,
    StreamPredictor,
    __version__,
    adapters,
    chamfer_distance,
    chamfer_distance_batch,
    predict_log,
    project,
    reproject,
    roofline,
    simulate,
)

__all__ = [
    "Context",
    "Model",
    "Odometry",
    "RobotLog",
    "Session",
    "StreamPredictor",
    "__version__",
    "adapters",
    "chamfer_distance",
    "chamfer_distance_batch",
    "predict_log",
    "project",
    "reproject",
    "roofline",
    "simulate",
]
