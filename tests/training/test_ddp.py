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


DDP = ("--devices", "2", "--strategy", "ddp", "--batch-size", "8", "--threads", "1")


@pytest.fixture(scope="module")
def runs(synthetic_dataset, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ddp")
    one = train(synthetic_dataset, tmp / "one", "--devices", "1", "--batch-size", "16")
    two = train(synthetic_dataset, tmp / "two", *DDP)
    assert one.returncode == 0 and two.returncode == 0, two.stderr[-2000:]
    return tmp, two


def test_two_processes_train_as_one_at_the_same_global_batch(synthetic_dataset, runs):
    from sanet.training.api import evaluate_model

    tmp_path, two = runs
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


def test_a_killed_data_parallel_training_resumes_to_the_same_weights(synthetic_dataset, runs):
    import os
    import signal
    import time

    from safetensors.numpy import load_file

    tmp, _ = runs
    out = tmp / "killed"
    cmd = [sys.executable, "-m", "sanet.cli.main", "train", str(synthetic_dataset), "--out"]
    cmd += [str(out), "--size", "quick", "--epochs", "6", "--seed", "0", "--accelerator", "cpu"]
    p = subprocess.Popen([*cmd, *DDP, "--no-progress"], start_new_session=True)
    log = out / "logs" / "metrics.csv"
    t_end = time.monotonic() + 300
    while time.monotonic() < t_end and p.poll() is None:
        if log.exists() and len(log.read_text().splitlines()) >= 4:  # header + 3 epochs
            break
        time.sleep(0.2)
    os.killpg(p.pid, signal.SIGKILL)  # every process of the training, at once
    p.wait()
    assert not (out / "model").exists()
    resumed = train(synthetic_dataset, out, *DDP, "--resume")
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    a = load_file(tmp / "two" / "model" / "model.safetensors")
    b = load_file(out / "model" / "model.safetensors")
    assert a.keys() == b.keys() and all((a[k] == b[k]).all() for k in a)
    assert [s for s, _ in epoch_losses(out)] == [s for s, _ in epoch_losses(tmp / "two")]
