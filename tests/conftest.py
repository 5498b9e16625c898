"""Shared tiny seeded fixtures: a synthetic data set in the on-disk format (no renderer)."""

from __future__ import annotations

import numpy as np
import pytest

from sanet.data.format import (
    LABEL_COLUMNS,
    CameraInfo,
    EpisodeWriter,
    depth_to_mm,
    open_for_writing,
)
from sanet.detection.base import GroundTruthDetector
from sanet.labeling import label_track
from sanet.tasks import PATROL

H, W = 48, 64


def write_synthetic_dataset(root, episodes=6, frames=14, seed=0):
    """Two square 'robots' moving on a flat background; labels from their poses.

    Expert k moves along x in lane y = 1 + 2k; its square's colour encodes nothing,
    its column in the image encodes its x cell, its brightness its orientation.
    """
    rng = np.random.default_rng(seed)
    open_for_writing(
        root,
        {"task": PATROL.to_dict(), "generator": {"synthetic": True}, "seed": seed},
        resume=False,
    )
    for ei in range(episodes):
        w = EpisodeWriter(root, ei)
        bg_rgb = np.full((H, W, 3), 60, np.uint8)
        bg_depth = np.full((H, W), 5000, np.uint16)
        w.write_background(bg_rgb, bg_depth)
        times = np.arange(frames) * 0.1
        rows = []
        tracks = []
        for k in range(2):
            x0 = rng.uniform(0.3, 4.0)
            v = rng.choice([0.0, 0.3])
            yaw = rng.choice([0.0, np.pi / 2, np.pi, -np.pi / 2])
            poses = np.zeros((frames, 4))
            poses[:, 0] = x0 + v * times
            poses[:, 1] = 0.75 + k
            poses[:, 3] = yaw
            tracks.append(poses)
        for t in range(frames):
            rgb, depth = bg_rgb.copy(), bg_depth.copy()
            mask = np.zeros((H, W), np.uint8)
            for k, poses in enumerate(tracks):
                cx = int(poses[t, 0] * 10)
                cy = 12 + 20 * k
                shade = 100 + int(40 * ((poses[t, 3] + np.pi) % (2 * np.pi)))
                rgb[cy - 5 : cy + 5, cx : cx + 8] = (shade % 256, 30 * k, 200)
                depth[cy - 5 : cy + 5, cx : cx + 8] = depth_to_mm(np.array(1.0 + poses[t, 0] / 2))[
                    ()
                ]
                mask[cy - 5 : cy + 5, cx : cx + 8] = k + 1
            w.write_frame(t, rgb, depth, mask)
        for k, poses in enumerate(tracks):
            lab = label_track(PATROL, times, poses, (0, 2))
            for t in range(frames):
                cx, cy = int(poses[t, 0] * 10), 12 + 20 * k
                r = dict.fromkeys(LABEL_COLUMNS, -1)
                r.update(
                    frame=t,
                    time=times[t],
                    expert=k,
                    x=poses[t, 0],
                    y=poses[t, 1],
                    z=0.0,
                    yaw=poses[t, 3],
                    x1=cx,
                    y1=cy - 5,
                    x2=cx + 8,
                    y2=cy + 5,
                    visible=1.0,
                )
                r.update({h: int(v[t]) for h, v in lab.items()})
                rows.append(r)
        cam = CameraInfo(
            width=W,
            height=H,
            fx=50.0,
            fy=50.0,
            cx=W / 2,
            cy=H / 2,
            T_world_camera=np.eye(4).tolist(),
            observer_cell=[0, 2],
            vantage=f"v{ei % 2}",
        )
        w.finish(cam, rows, {"frames": frames, "scenario": "typical", "seed": seed + ei})
    return root


@pytest.fixture
def one_torch_thread():
    """Torch on one thread for the test: tiny nets on a shared 2-core machine, where two
    threads waiting on each other made a tiny training step 5-50x slower (measured 40-60 s
    against 3 s)."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="session")
def synthetic_dataset(tmp_path_factory):
    return write_synthetic_dataset(tmp_path_factory.mktemp("synthetic") / "ds")


@pytest.fixture(scope="session")
def trained_tiny_model(synthetic_dataset, tmp_path_factory):
    """The default recogniser (sanet+) trained one epoch on the synthetic set at a tiny input
    size by ``sanet train``, shared by the slow tests that only use a trained model."""
    import sanet.cli.common as common
    from sanet.cli.main import main

    run = tmp_path_factory.mktemp("trained_tiny_model") / "run"
    argv = ["train", str(synthetic_dataset), "--out", str(run), "--size", "quick"]
    with pytest.MonkeyPatch.context() as mp:
        mp.setitem(common.SIZES, "quick", ((48, 64), (30, 45)))
        assert main([*argv, "--epochs", "1", "--no-progress"]) == 0
    return run / "model"


@pytest.fixture
def lab_frames(synthetic_dataset, tmp_path):
    """Episode 0 of the synthetic set as a lab records a folder of raw frames: ``rgb/``,
    ``depth/`` and ``background/`` (the empty scene), no labels and no ``camera.json``."""
    import shutil

    ep = synthetic_dataset / "episodes" / "ep_00000"
    folder = tmp_path / "frames"
    for sub in ("rgb", "depth", "background"):
        shutil.copytree(ep / sub, folder / sub)
    return folder


class DroppingDetector:
    """The ground-truth replay of an episode with chosen frames missing (every box, or
    expert 0's) and no track ids, for box sources and streams that must cope with misses."""

    def __init__(self, episode, drop_all=(), drop_expert0=()):
        self.gt = GroundTruthDetector.for_episode(episode)
        self.drop_all, self.drop0 = set(drop_all), set(drop_expert0)

    def reset(self, background=None):
        self.gt.reset()

    def detect(self, rgb, depth):
        t = self.gt.frame
        dets = [d.with_track(None) for d in self.gt.detect(rgb, depth)]  # no cheating on ids
        if t in self.drop_all:
            return []
        if t in self.drop0:
            return dets[1:]
        return dets
