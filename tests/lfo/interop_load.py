"""Load a sanet export with its own library's loader and print what it read, as JSON.

Run by ``test_interop.py`` in a subprocess: ``python interop_load.py INTEROP lerobot ROOT``
or ``... imitation FILE.npz``. ``INTEROP`` (the folder ``scripts/setup.sh`` installs
``requirements/interop.txt`` into) goes to the end of the path, so the project's own
packages are the ones imported wherever both have one.
"""

from __future__ import annotations

import json
import sys


def lerobot(root: str) -> dict:
    import torch
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset("local/sanet_export", root=root)
    items = [ds[i] for i in range(len(ds))]
    fps = ds.fps
    chunked = LeRobotDataset(
        "local/sanet_export",
        root=root,
        delta_timestamps={"observation.state": [-1 / fps, 0.0], "action": [0.0, 1 / fps]},
    )
    loader = torch.utils.data.DataLoader(chunked, batch_size=len(chunked), shuffle=False)
    batch = next(iter(loader))
    return {
        "len": len(ds),
        "num_episodes": ds.num_episodes,
        "fps": fps,
        "tasks": sorted({it["task"] for it in items}),
        "state": [it["observation.state"].tolist() for it in items],
        "action": [float(it["action"]) for it in items],
        "episode_index": [int(it["episode_index"]) for it in items],
        "pose": [it["observation.pose"].tolist() for it in items],
        "chunk_state": batch["observation.state"].tolist(),
        "chunk_state_pad": batch["observation.state_is_pad"].tolist(),
        "chunk_action": batch["action"].tolist(),
        "chunk_action_pad": batch["action_is_pad"].tolist(),
        "batch_tasks": sorted(set(batch["task"])),
    }


def imitation(path: str) -> dict:
    from imitation.data import rollout, serialize

    trajs = serialize.load(path)
    flat = rollout.flatten_trajectories(trajs)
    return {
        "obs": [t.obs.tolist() for t in trajs],
        "acts": [t.acts.tolist() for t in trajs],
        "terminal": [bool(t.terminal) for t in trajs],
        "frames": [t.infos["frame"].tolist() for t in trajs],
        "transitions": len(flat),
        "next_obs": flat.next_obs.tolist(),
    }


if __name__ == "__main__":
    interop, kind, target = sys.argv[1:4]
    sys.path.append(interop)
    print(json.dumps({"lerobot": lerobot, "imitation": imitation}[kind](target)))
