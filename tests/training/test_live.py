"""Live evaluation: results of the runtime scored against labels.csv, misses and false
experts counted."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sanet.data.dataset import gt_boxes, sample_index
from sanet.data.format import Episode, RecordingSet
from sanet.runtime.schema import Decoded, ExpertResult, FrameResult, Released
from sanet.training.live import LiveConfig, score_episode


def one_hot(n: int, i: int) -> np.ndarray:
    p = np.full(n, 0.01)
    p[i] = 1.0
    return p / p.sum()


def test_misses_count_wrong_and_unmatched_results_are_false_experts(synthetic_dataset):
    from sanet.data.samples import SampleConfig

    ep = RecordingSet(synthetic_dataset).episodes()[0]
    task = RecordingSet(synthetic_dataset).task
    cfg = SampleConfig()
    g = gt_boxes(ep)
    scored = sample_index(ep, task, cfg, g)
    sizes = task.head_sizes()
    heads = ("X", "Y", "theta", "action")
    results = []
    for t in range(ep.num_frames):
        r = FrameResult(ep.name, t, float(t))
        for k in sorted(g):
            if g[k][t][0] < 0 or k == 1:  # robot 1 is never found: every frame a miss
                continue
            row = ep.rows(k)
            i = int(np.searchsorted(row["frame"], t))
            probs = {h: one_hot(sizes[h], int(max(row[h][i], 0))) for h in heads}
            e = ExpertResult(10 + k, tuple(int(v) for v in g[k][t]), 0.9, probs)
            if t % 2 == 0:  # decoded in its own frame; the others released by a later one
                e.decoded = Decoded(t, {h: _name(task, h, int(row[h][i])) for h in heads})
            else:
                r.released.append(
                    Released(10 + k, Decoded(t, {"X": 0, "Y": 0, "theta": "N", "action": "stop"}))
                )
            r.experts.append(e)
        r.experts.append(
            ExpertResult(99, (0, 0, 3, 3), 0.5, {h: one_hot(sizes[h], 0) for h in heads})
        )
        results.append(r)
    out = score_episode(ep, results, cfg, task)
    n0 = sum(k == 0 for _, k in scored)
    assert out["found"] == n0 and out["frames"] == ep.num_frames
    assert out["false"] == ep.num_frames  # the (0, 0, 3, 3) box is no robot
    miss = np.array([k == 1 for _, k in scored])
    assert np.all(out["raw"]["X"][miss] == -1)
    assert np.array_equal(out["raw"]["X"][~miss], out["y"]["X"][~miss])
    even = np.array([t % 2 == 0 for t, _ in scored])
    assert np.array_equal(out["decoded"]["X"][~miss & even], out["y"]["X"][~miss & even])
    assert np.all(out["decoded"]["theta"][~miss & ~even] == 0)  # read from `released`


def _name(task, head: str, i: int):
    """The decoder's reading of class ``i`` (a name for theta and action, else the cell)."""
    names = {"theta": task.orientations, "action": task.actions}
    return names[head][i] if head in names else i


@pytest.mark.slow
def test_live_evaluation_of_the_default_recogniser(trained_tiny_model, synthetic_dataset, tmp_path):
    from sanet.cli.main import main
    from sanet.training.live import evaluate_live

    eps = ["ep_00000", "ep_00001"]
    res = evaluate_live(trained_tiny_model, synthetic_dataset, eps, LiveConfig())
    task, sample = RecordingSet(synthetic_dataset).task, _cfg(trained_tiny_model)
    episodes = [Episode(synthetic_dataset / "episodes" / e) for e in eps]
    want = sum(len(sample_index(ep, task, sample, gt_boxes(ep))) for ep in episodes)
    assert res["robot_frames"] == want and res["recall"] > 0.9
    assert res["frames"] == sum(ep.num_frames for ep in episodes)
    for kind in ("raw", "decoded"):
        assert set(res[kind]) == {"X", "Y", "theta", "action"}
        for s in res[kind].values():
            assert 0 <= s["accuracy"] <= 1 and len(s["recall"]) > 1
    assert res["latency_ms"]["median"] > 0
    # sanet+ regresses the pose: the frame's, the track filter's and the smoothed track's
    # are compared with labels.csv's, as are the filter's velocities
    pose = res["pose"]
    assert set(pose) == {"measured", "filtered", "smoothed"}
    for s in pose.values():
        assert s["n"] == res["found"]
        assert s["position_cm"]["p90"] >= s["position_cm"]["median"] > 0
        assert 0 <= s["yaw_deg"]["median"] <= 180
        assert sum(m["n"] for m in s["by_motion"].values()) == s["n"]
        for c in s["coverage"].values():
            assert 0 <= c["1sigma"] <= c["2sigma"] <= 1
    assert "v" not in pose["measured"] and pose["filtered"]["v"]["median"] >= 0
    assert pose["filtered"]["omega"]["p90"] >= pose["filtered"]["omega"]["median"]
    out = tmp_path / "ev"
    argv = [
        "evaluate",
        "--live",
        str(trained_tiny_model),
        str(synthetic_dataset),
        "--out",
        str(out),
    ]
    assert main([*argv, "--episodes", *eps]) == 0
    saved = json.loads((out / "live.json").read_text())
    assert saved["robot_frames"] == want and saved["found"] == res["found"]


def _cfg(model):
    from sanet.runtime.checkpoint import read_model_info

    return read_model_info(model).sample
