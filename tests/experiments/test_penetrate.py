"""The penetration experiment end to end: CLI, results, report, reuse, errors, recognisers."""

import json
from types import SimpleNamespace

import numpy as np
import pytest

from sanet.cli.main import main
from sanet.data.format import Episode
from sanet.experiments.penetrate import PenetrationConfig, run_penetration
from sanet.experiments.penetrate_data import (
    assign_to_experts,
    recognise_gt,
    recognise_sanet,
    recognition_accuracy,
)

ARGS = ["--runs", "2", "--sets", "2", "--observe-seconds", "20", "--seed", "3", "--workers", "1"]


@pytest.fixture(scope="module")
def gt_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("pen") / "out"
    assert main(["lfo", "penetrate", "--recognizer", "gt", "--out", str(out), *ARGS]) == 0
    return out


def test_cli_gt_end_to_end(gt_run):
    res = json.loads((gt_run / "results.json").read_text())
    gt = res["recognizers"]["gt"]
    assert {"mean", "std", "per_set", "ci95"} <= set(gt["success"]) and len(
        gt["success"]["per_set"]
    ) == 2
    assert (
        gt["success"]["runs"] == 2
        and 0 <= gt["success"]["ci95"][0] <= gt["success"]["ci95"][1] <= 100
    )
    assert all(v in (0.0, 100.0) for v in gt["success"]["per_set"])  # one run per set
    assert res["paper"] == {
        "sanet": {"mean": 63.3, "std": 8.2},
        "centroid": {"mean": 43.9, "std": 7.2},
    }
    assert 0.0 <= res["random"]["success"]["mean"] <= res["feasible"]["success"]["mean"] <= 100.0
    assert gt["accuracy"]["state_action"]["mean"] == 100.0  # ground truth recognises itself
    assert 0.0 <= gt["policy_agreement"]["mean"] <= 100.0
    assert all(len(r["replays"]) == 3 for r in gt["runs"])  # the decision with 3 other seeds
    assert 0.0 <= gt["success_replayed"]["mean"] <= 100.0
    assert len(gt["runs"]) == 2 and {"start_s", "predicted_success", "trajectories"} <= set(
        gt["runs"][0]
    )
    report = (gt_run / "report.md").read_text()
    assert "63.3 ± 8.2" not in report  # no SA-Net row without the sanet recognizer
    assert "ground truth (upper bound)" in report and "random start (lower bound)" in report
    assert (gt_run / "penetration.png").stat().st_size > 1000
    assert len(list((gt_run / "data" / "observe" / "episodes").iterdir())) == 2
    assert len(list((gt_run / "data" / "observe" / "truth").iterdir())) == 2


def test_rerun_reuses_the_folder_and_other_configs_are_refused(gt_run, capsys):
    before = (
        (gt_run / "data" / "observe" / "episodes" / "ep_00000" / "episode.json").stat().st_mtime_ns
    )
    old = json.loads((gt_run / "results.json").read_text())["recognizers"]["gt"]["runs"]
    assert main(["lfo", "penetrate", "--recognizer", "gt", "--out", str(gt_run), *ARGS]) == 0
    again = json.loads((gt_run / "results.json").read_text())["recognizers"]["gt"]["runs"]
    assert [r["success"] for r in again] == [r["success"] for r in old]  # deterministic
    assert [r["start_s"] for r in again] == [r["start_s"] for r in old]
    assert (
        gt_run / "data" / "observe" / "episodes" / "ep_00000" / "episode.json"
    ).stat().st_mtime_ns == before
    other = [a if a != "20" else "25" for a in ARGS]
    assert main(["lfo", "penetrate", "--recognizer", "gt", "--out", str(gt_run), *other]) == 2
    assert "another configuration" in capsys.readouterr().err
    assert json.loads((gt_run / "results.json").read_text())["recognizers"]["gt"]["runs"] == again


@pytest.mark.parametrize(
    "rec,message",
    [
        (["sanet"], "exactly one MODEL"),
        (["gt", "x"], "takes no argument"),
        (["yolo"], "unknown recognizer"),
        (["sanet", "/no/such/model"], "no such SA-Net model"),
    ],
)
def test_bad_recognizers_are_one_line_errors(tmp_path, capsys, rec, message):
    assert (
        main(["lfo", "penetrate", "--recognizer", *rec, "--out", str(tmp_path / "o"), *ARGS]) == 2
    )
    assert message in capsys.readouterr().err


def test_config_is_validated():
    with pytest.raises(ValueError, match="multiple of sets"):
        PenetrationConfig(runs=10, sets=3)
    with pytest.raises(ValueError, match="unknown vantage"):
        PenetrationConfig(vantage="roof")
    with pytest.raises(ValueError, match="starts where it watches"):
        PenetrationConfig(vantage="east_end")


def test_assignment_and_the_sanet_adapter(gt_run):
    """Detections go to the patroller whose true box they overlap; a fake runtime that
    returns one-hot probabilities of the true labels in shuffled order is recognised as the
    ground truth (a model folder without a decoder: its raw labels)."""
    truth = np.array([[10, 10, 20, 20], [50, 10, 60, 30], [-1, -1, -1, -1]])
    assert assign_to_experts([(52, 12, 61, 29), (11, 9, 21, 19)], truth).tolist() == [1, 0, -1]
    assert assign_to_experts([(200, 200, 210, 210)], truth).tolist() == [-1, -1, -1]
    ep = Episode(gt_run / "data" / "observe" / "episodes" / "ep_00000")
    gt = recognise_gt(ep, 0.25)
    rows = {
        (int(f), int(e)): i
        for i, (f, e) in enumerate(zip(ep.labels["frame"], ep.labels["expert"], strict=True))
    }

    sizes = {"X": 18, "Y": 6, "theta": 4, "action": 4}

    class FakeRuntime:
        def start(self, source, camera, background):
            assert background is not None and camera is not None

        def process(self, rgb, depth, stamp, frame):
            out = []
            for e in (1, 0):
                i = rows[(frame, e)]
                if gt["X"][frame, e] >= 0:
                    box = tuple(int(ep.labels[c][i]) for c in ("x1", "y1", "x2", "y2"))
                    probs = {h: np.eye(sizes[h])[int(gt[h][frame, e])] for h in gt}
                    out.append(SimpleNamespace(box=box, probs=probs))
            return SimpleNamespace(experts=out)

    rec = recognise_sanet(ep, FakeRuntime(), str(gt_run))
    assert all(np.array_equal(rec[h], gt[h]) for h in gt)
    acc = recognition_accuracy(rec, ep, 0.25, ("forward", "stop", "turn_left", "turn_right"))
    assert acc["state_action"] == 1.0 and acc["recall_forward"] == 1.0


@pytest.mark.slow
def test_sanet_recognizer_with_a_tiny_trained_model(gt_run, tmp_path):
    """A one-epoch model trained with the CLI on the observed episodes themselves, then the
    full experiment with it: plumbing, not accuracy."""
    data = gt_run / "data" / "observe"
    model = tmp_path / "tiny"
    assert (
        main(
            [
                "train",
                str(data),
                "--out",
                str(model),
                "--size",
                "quick",
                "--epochs",
                "1",
                "--threads",
                "1",
                "--no-progress",
                "--val-fraction",
                "0.5",
            ]
        )
        == 0
    )
    cfg = PenetrationConfig(runs=2, sets=2, seed=3, observe_seconds=20.0)
    res = run_penetration(gt_run, [("sanet", str(model / "model"))], cfg, workers=1)
    s = res["recognizers"]["sanet"]
    assert set(res["recognizers"]) == {"gt", "sanet"}  # gt's results are kept beside
    assert 0.0 <= s["accuracy"]["recognised"]["mean"] <= 100.0 and len(s["runs"]) == 2
    report = (gt_run / "report.md").read_text()
    assert s["tag"]["model"].endswith("model") and "63.3 ± 8.2" in report
    # the learnt row is named by its network (sanet train's default), not as the paper's
    assert s["arch"] == "sanet+" and "| sanet+ (learnt) |" in report and "| SA-Net |" not in report


def test_the_learnt_recognizer_is_named_by_its_network():
    from sanet.experiments.penetrate_report import recognizer_label

    assert recognizer_label("sanet", {"arch": "paper"}) == "SA-Net, the paper's network (learnt)"
    assert recognizer_label("sanet", {"arch": "sanet+"}) == "sanet+ (learnt)"
    assert recognizer_label("sanet", {}) == "learnt recogniser"  # results from before the name
    assert recognizer_label("centroid") == "centroid method"
