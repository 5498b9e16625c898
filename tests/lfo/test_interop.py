"""The exports read by the libraries they are for: LeRobot's ``LeRobotDataset`` (items, task
text, a DataLoader over ``delta_timestamps`` chunks) and imitation's ``serialize.load``.

The loaders run in a subprocess with ``.venv/interop`` (``requirements/interop.txt``,
installed by ``scripts/setup.sh``; ``SANET_INTEROP`` names another folder) on the path;
without it these tests skip and say why.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sanet.lfo.export import export_files
from sanet.lfo.trajectories import load_trajectories

ROOT = Path(__file__).resolve().parents[2]
INTEROP = Path(os.environ.get("SANET_INTEROP", ROOT / ".venv" / "interop"))
HELPER = Path(__file__).with_name("interop_load.py")

pytestmark = pytest.mark.skipif(
    not (INTEROP / "lerobot").is_dir() or not (INTEROP / "imitation").is_dir(),
    reason=f"LeRobot and imitation are not installed in {INTEROP} "
    "(bash scripts/setup.sh installs requirements/interop.txt there)",
)


@pytest.fixture(scope="module")
def gt(synthetic_dataset):
    return load_trajectories(synthetic_dataset)


def _load(kind: str, target: Path, tmp_path: Path) -> dict:
    env = {**os.environ, "HF_HOME": str(tmp_path / "hf"), "HF_HUB_OFFLINE": "1"}
    run = subprocess.run(
        [sys.executable, str(HELPER), str(INTEROP), kind, str(target)],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    return json.loads(run.stdout.strip().splitlines()[-1])


def _write(files: dict[str, bytes], root: Path) -> None:
    for rel, data in files.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_bytes(data)


def test_lerobot_dataset_loads_the_export(gt, tmp_path):
    task, trajs, source = gt
    _write(export_files(trajs, task, "lerobot", source), tmp_path / "lerobot")
    got = _load("lerobot", tmp_path / "lerobot", tmp_path)
    n = sum(map(len, trajs))
    assert got["len"] == n and got["num_episodes"] == len(trajs) and got["fps"] == 10
    assert got["tasks"] == got["batch_tasks"] == ["observed patrol expert"]
    states = np.concatenate([tr.states[:-1] for tr in trajs])
    actions = np.concatenate([tr.actions for tr in trajs])
    episode = np.concatenate([[e] * len(tr) for e, tr in enumerate(trajs)])
    np.testing.assert_array_equal(got["state"], states)
    np.testing.assert_array_equal(got["action"], actions)
    np.testing.assert_array_equal(got["episode_index"], episode)
    np.testing.assert_allclose(got["pose"], np.concatenate([tr.poses[:-1] for tr in trajs]), 1e-5)
    # chunks: the state one step back and the action one step ahead, padded at episode ends
    first = np.r_[True, episode[1:] != episode[:-1]]
    last = np.r_[episode[1:] != episode[:-1], True]
    prev = np.where(first[:, None], states, np.roll(states, 1, 0))
    nxt = np.where(last, actions, np.roll(actions, -1))
    np.testing.assert_array_equal(np.array(got["chunk_state"])[:, 0], prev)
    np.testing.assert_array_equal(np.array(got["chunk_state"])[:, 1], states)
    np.testing.assert_array_equal(
        np.array(got["chunk_state_pad"]), np.c_[first, np.zeros_like(first)]
    )
    np.testing.assert_array_equal(np.array(got["chunk_action"])[:, 1], nxt)
    np.testing.assert_array_equal(np.array(got["chunk_action_pad"])[:, 1], last)


def test_imitation_loads_the_npz(gt, tmp_path):
    task, trajs, source = gt
    (tmp_path / "t.npz").write_bytes(export_files(trajs, task, "npz", source)[""])
    got = _load("imitation", tmp_path / "t.npz", tmp_path)
    assert len(got["obs"]) == len(trajs)
    for tr, obs, acts, term, frames in zip(
        trajs, got["obs"], got["acts"], got["terminal"], got["frames"], strict=True
    ):
        np.testing.assert_array_equal(obs, tr.states)
        np.testing.assert_array_equal(acts, tr.actions)
        assert term == tr.terminal and frames == tr.frames[:-1].tolist()
    assert got["transitions"] == sum(map(len, trajs))
    np.testing.assert_array_equal(got["next_obs"], np.concatenate([tr.states[1:] for tr in trajs]))
