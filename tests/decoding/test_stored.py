"""The decoder on stored posteriors of a trained sanet+: the labels of the golden file."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from sanet.decoding.hmm import HMMDecoder, TransitionModel, decode_samples

DATA = Path(__file__).with_name("data")
HEADS = ("X", "Y", "theta", "action")


@pytest.fixture(scope="module")
def stored():
    model = TransitionModel.from_dict(json.loads((DATA / "patrol_decoder.json").read_text()))
    z = np.load(DATA / "patrol_tracks.npz")
    n = sum(k.endswith("_frame") for k in z.files)
    frames = np.concatenate([z[f"t{j}_frame"] for j in range(n)])
    tracks = np.concatenate([np.full(len(z[f"t{j}_frame"]), j) for j in range(n)])
    probs = {h: np.concatenate([z[f"t{j}_{h}"] for j in range(n)]) for h in (*HEADS, "prev_action")}
    return model, probs, tracks, frames


@pytest.mark.parametrize(
    "mode, lag",
    [("viterbi", 0), ("posterior", 0), ("online", 0), ("online", 1), ("online", 2)],
)
def test_labels_on_stored_posteriors_are_the_golden_ones(stored, mode, lag):
    model, probs, tracks, frames = stored
    want = json.loads((DATA / "patrol_expected.json").read_text())
    got = decode_samples(model, probs, tracks, frames, mode, lag)
    key = f"{mode}{lag if mode == 'online' else ''}"
    for h in HEADS:
        assert got[h].tolist() == want[key][h], f"{key} {h}"


def test_the_backward_step_is_the_forward_steps_adjoint(stored):
    """For any messages x, y: sum_s P(x)_s B(y)_s = sum_s' F(x)_s' P(y)_s' (in probability),
    so forward-backward and the online decoder's smoothing use one transition; also with a
    per-step action table (the arm's moving head) and across the impossible states."""
    from scipy.special import logsumexp

    dec = HMMDecoder(stored[0])
    rng = np.random.default_rng(0)
    act = np.log(rng.dirichlet(np.ones(dec.na), dec.na))
    for log_action in (None, act):
        for _ in range(3):
            x, y = rng.normal(0, 3, (2, *dec.shape))
            x[0, 0] = y[1, 1] = -1e9
            lhs = logsumexp(x + dec.back_step(y, log_action))
            rhs = logsumexp(dec.forward_step(x, log_action) + y)
            assert lhs == pytest.approx(rhs, rel=1e-12, abs=1e-9)
