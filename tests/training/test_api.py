"""The library's evaluation helpers with a model that has an auxiliary head (``moving``)."""

import numpy as np

from sanet.data.dataset import SampleCache, build_cache
from sanet.data.samples import SampleConfig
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
