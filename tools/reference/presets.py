"""The reference's configuration presets: sensor data sections (KITTI, nuScenes) and
`make_cfg`, the whole `hparams.yaml`-style dict for an architecture. Shared by the
golden generator and the training script."""

from __future__ import annotations


KITTI_DATA = dict(FOV_UP=3.0, FOV_DOWN=-25.0, MIN_RANGE=1.0, MAX_RANGE=85.0,
                  MEAN=[10.839, 0.005, 0.494, -1.13, 0], STD=[9.314, 11.521, 8.262, 0.828, 1],
                  DATASET_NAME="KITTIOdometry")
NUSC_DATA = dict(FOV_UP=10.0, FOV_DOWN=-30.0, MIN_RANGE=1.0, MAX_RANGE=70.0,
                 MEAN=[10.0, 0.0, 0.0, -1.0, 0], STD=[10.0, 10.0, 8.0, 1.0, 1],
                 DATASET_NAME="nuScenes")


def make_cfg(data, H, W, channels, skips, ch3d, tks=(2,), M=5, N=5, seed=43):
    d = dict(data)
    return {
        "DATA_CONFIG": {
            "COMPUTE_MEAN_AND_STD": False,
            "DATALOADER": {"NUM_WORKER": 1, "SHUFFLE": True},
            "DATASET_NAME": d.pop("DATASET_NAME"),
            "FOV_DOWN": d["FOV_DOWN"], "FOV_UP": d["FOV_UP"],
            "GENERATE_FILES": False,
            "HEIGHT": H, "WIDTH": W,
            "MAX_RANGE": d["MAX_RANGE"], "MIN_RANGE": d["MIN_RANGE"],
            "MEAN": d["MEAN"], "STD": d["STD"],
        },
        "EXPERIMENT": {"ID": "ATPPNet", "SEED": seed},
        "MODEL": {
            "3D_CHANNELS": list(ch3d),
            "CHANNELS": list(channels),
            "CIRCULAR_PADDING": True,
            "MASK_THRESHOLD": 0.5,
            "NORM": "batch",
            "N_CHANNELS_PER_GROUP": 16,
            "N_FUTURE_STEPS": N,
            "N_PAST_STEPS": M,
            "SKIP_IF_3D_CHANNEL_SIZE": [],
            "SKIP_IF_CHANNEL_SIZE": list(skips),
            "TEMPORAL_KERNEL_SIZE": list(tks),
            "USE": {"INTENSITY": False, "XYZ": False},
        },
        "TEST": {"N_DOWNSAMPLED_POINTS_CD": -1, "SAVE_POINT_CLOUDS": False},
        "TRAIN": {"BATCH_SIZE": 2, "LR": 0.0003, "LR_DECAY": 0.99, "LR_EPOCH": 1,
                  "MAX_EPOCH": 50, "LOSS_WEIGHT_CHAMFER_DISTANCE": 0.0,
                  "LOSS_WEIGHT_MASK": 1.0, "LOSS_WEIGHT_RANGE_VIEW": 1.0},
    }
