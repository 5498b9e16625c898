"""Data-parallel training on CPU (gloo): two processes against one at the same global batch."""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.slow


def train(data, out, *args: str) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "sanet.cli.main", "train", str(data), "--out", str(out)]
    cmd += ["--size", "quick", "--epochs", "6", "--seed", "0", "--accelerator", "cpu"]
    return subprocess.run(
        [*cmd, *args, "--no-progress"], capture_output=True, text=True, timeout=600
    )


def epoch_losses(run) -> list[tuple[int, float]]:
    with open(run / "logs" / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    return [(int(r["step"]), float(r["train/loss"])) for r in rows if r.get("train/loss")]


def test_two_processes_train_as_one_at_the_same_global_batch(synthetic_dataset, tmp_path):
    from sanet.training.api import evaluate_model

    one = train(synthetic_dataset, tmp_path / "one", "--devices", "1", "--batch-size", "16")
    two = train(
        synthetic_dataset,
        tmp_path / "two",
        *("--devices", "2", "--strategy", "ddp", "--batch-size", "8", "--threads", "1"),
    )
    assert one.returncode == 0 and two.returncode == 0, two.stderr[-2000:]
    # one closing line and one model with its decoder, written by rank 0
    assert two.stdout.count("trained 6 epochs") == 1, two.stdout
    assert (tmp_path / "two" / "model" / "decoder.json").exists()
    a, b = epoch_losses(tmp_path / "one"), epoch_losses(tmp_path / "two")
    assert [s for s, _ in a] == [s for s, _ in b]  # the same optimiser steps, epoch by epoch
    for (_, la), (_, lb) in zip(a, b, strict=True):  # other shuffles, the same descent
        assert abs(la - lb) <= 0.15 * la, (a, b)
    assert b[-1][1] < 0.5 * b[0][1]  # it learnt
    ev = [
        evaluate_model(tmp_path / r / "model", synthetic_dataset, progress=False, decode="none")
        for r in ("one", "two")
    ]
    for h in ("theta", "action"):
        assert abs(ev[0]["accuracy"][h] - ev[1]["accuracy"][h]) <= 0.15, (h, ev[0]["accuracy"])
    cfg = json.loads((tmp_path / "two" / "model" / "config.json").read_text())
    assert cfg["extra"]["run"]["train"]["devices"] == 2
