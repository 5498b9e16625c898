"""The library's evaluation helpers: an auxiliary head (``moving``), decoder settings, segments."""

import json

import numpy as np
import pytest

from sanet.data.dataset import SampleCache, build_cache
from sanet.data.samples import SampleConfig
from sanet.decoding import DECODER_NAME, TransitionModel
from sanet.decoding.hmm import label_sequences
from sanet.detection.crop import CropConfig
from sanet.experiments.reproduce import per_episode_accuracy
from sanet.training import api

CFG = SampleConfig(frame_size=(48, 64), crop=CropConfig(out_size=(30, 45)))


def test_scores_skip_an_auxiliary_head_and_predictions_name_its_classes(
    synthetic_dataset, monkeypatch, tmp_path
):
    cache = SampleCache(build_cache(synthetic_dataset, CFG, progress=False))
    idx = np.arange(len(cache))
    probs = {h: np.eye(n)[cache.targets(h)] for h, n in cache.task.head_sizes().items()}
    probs["moving"] = np.tile([0.2, 0.8], (len(idx), 1))  # no label column to score it on
    monkeypatch.setattr(api, "predict_dataset", lambda *a, **k: (cache, idx, probs))
    result = api.evaluate_model("unused", synthetic_dataset, decode="none")
    assert set(result["accuracy"]) == set(cache.heads)
    assert all(v == 1.0 for v in result["accuracy"].values())
    per_episode = per_episode_accuracy(cache, idx, {h: p.argmax(1) for h, p in probs.items()})
    assert all(set(v) == set(cache.heads) for v in per_episode.values())
    api.write_predictions(cache, idx, probs, tmp_path / "p.csv")
    header, first = (tmp_path / "p.csv").read_text().splitlines()[:2]
    assert first.split(",")[header.split(",").index("moving")] == "moving"


def test_evaluate_decodes_with_changed_decoder_settings_and_scores_the_segments(
    synthetic_dataset, monkeypatch, tmp_path
):
    cache = SampleCache(build_cache(synthetic_dataset, CFG, progress=False))
    idx = np.arange(len(cache))
    rng = np.random.default_rng(0)
    probs = {}
    for h, n in cache.task.head_sizes().items():  # right on most frames, confidently wrong on some
        p = np.eye(n)[cache.targets(h)] * 0.9 + 0.1 / n
        wrong = rng.random(len(idx)) < 0.3
        p[wrong] = np.roll(p[wrong], 1, axis=1)
        probs[h] = p
    monkeypatch.setattr(api, "predict_dataset", lambda *a, **k: (cache, idx, probs))
    heads = ["X", "Y", "theta", "action"]
    seqs = label_sequences(
        {h: cache.targets(h) for h in heads}, cache.meta[:, [0, 2]], cache.meta[:, 1]
    )
    model_dir = tmp_path / "model"
    model_dir.mkdir()
    (model_dir / DECODER_NAME).write_text(
        json.dumps(TransitionModel.fit(cache.task, seqs, 10.0).to_dict())
    )
    base = api.evaluate_model(model_dir, synthetic_dataset)
    full = api.evaluate_model(
        model_dir, synthetic_dataset, decoder_settings={"evidence_power": 1.0}
    )
    assert base["decoder_settings"] == {} and full["decoder_settings"] == {"evidence_power": 1.0}
    assert base["decoded"]["theta"]["confusion"] != full["decoded"]["theta"]["confusion"]
    seg = base["segments"]
    assert set(seg) == {"raw", "posterior"} and seg["posterior"]["edit"] > seg["raw"]["edit"]
    with pytest.raises(ValueError, match="unknown decoder settings"):
        api.evaluate_model(model_dir, synthetic_dataset, decoder_settings={"power": 1.0})
    with pytest.raises(ValueError, match="needs a refit"):
        api.evaluate_model(model_dir, synthetic_dataset, decoder_settings={"backoff": 5.0})
    with pytest.raises(ValueError, match="decodes nothing"):
        api.evaluate_model(
            model_dir, synthetic_dataset, decode="none", decoder_settings={"next_look": 0}
        )
