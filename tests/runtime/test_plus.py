"""The runtime with a calibrated sanet+ model and its sequence decoder."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sanet.data.format import Episode, RecordingSet
from sanet.decoding import DECODER_NAME, TransitionModel
from sanet.runtime import RuntimeConfig, StreamRuntime

from .helpers import make_model


@pytest.fixture(scope="module")
def plus_model(tmp_path_factory, synthetic_dataset):
    """A random sanet+ checkpoint with a decoder counted on the synthetic labels."""
    path = make_model(tmp_path_factory.mktemp("plus") / "model", arch="sanet+")
    seqs = []
    for ep in RecordingSet(synthetic_dataset).episodes():
        for e in range(ep.num_experts):
            r = ep.rows(e)
            seqs.append({h: r[h] for h in ("frame", "X", "Y", "theta", "action")})
    model = TransitionModel.fit(RecordingSet(synthetic_dataset).task, seqs, fps=10.0)
    (path / DECODER_NAME).write_text(json.dumps(model.to_dict()))
    return path


def test_sanet_plus_onnx_matches_eager_and_decodes_online(plus_model, episode):
    ep = Episode(episode)
    runs = {}
    for backend in ("onnx", "eager"):
        rt = StreamRuntime(RuntimeConfig(str(plus_model), backend=backend, lag=1))
        rt.start(ep.name, ep.camera, ep.background())
        runs[backend] = [rt.process(ep.rgb(t), ep.depth_mm(t), float(t)) for t in range(6)]
    for a, b in zip(runs["onnx"], runs["eager"], strict=True):
        for ea, eb in zip(a.experts, b.experts, strict=True):
            for h in ea.probs:
                np.testing.assert_allclose(ea.probs[h], eb.probs[h], atol=1e-4)
    last = runs["onnx"][-1].experts
    assert len(last) == 2
    # lag 1: frame 5's call settles frame 4 of each track, with class names for the heading
    assert all(e.decoded is not None and e.decoded.frame == 4 for e in last)
    assert set(last[0].decoded.labels) == {"X", "Y", "theta", "action"}
    assert last[0].decoded.labels["action"] in ("forward", "stop", "turn_left", "turn_right")


def test_sanet_plus_needs_the_calibration(plus_model, episode):
    rt = StreamRuntime(RuntimeConfig(str(plus_model), decode="none"))
    ep = Episode(episode)
    rt.start("folder without camera.json", None, ep.background())
    with pytest.raises(ValueError, match="needs the camera calibration"):
        rt.process(ep.rgb(0), ep.depth_mm(0), 0.0)
