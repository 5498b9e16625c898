"""Each head of both networks can fit: a small fixed batch is learnt to a loss near zero."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from sanet.model import PlusConfig, build_model
from sanet.tasks import PATROL

from .helpers import TINY, make_inputs, make_plus_inputs, make_targets


@pytest.mark.slow
@pytest.mark.parametrize("arch", ["paper", "sanet+"])
def test_a_small_batch_is_fitted_by_every_head(arch):
    torch.manual_seed(0)
    cfg = dataclasses.replace(TINY, dropout=0.0)
    if arch == "sanet+":
        cfg = dataclasses.replace(cfg, plus=PlusConfig(geo_dim=16, stream_dropout=0.0))
        inputs = make_plus_inputs(cfg, PATROL, batch=8)
    else:
        frame, crops = make_inputs(cfg, batch=8)
        inputs = {"frame": frame, "crops": crops}
    model = build_model(PATROL, cfg).train()
    targets = make_targets(model, 8, seed=3)
    targets["position"] = torch.rand(8, 3) * 4
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    for _ in range(250):  # (150 left Y at 0.13 on one thread of an AMD EPYC: a transient)
        loss, parts = model.loss(model(**inputs), targets)
        opt.zero_grad()
        loss.backward()
        opt.step()
    model.eval()
    with torch.no_grad():
        out = model(**inputs)
        _, parts = model.loss(out, targets)
    for h in model.heads:  # every head: the loss near zero and every sample right
        assert parts[h] < 0.05, (h, parts[h])
        assert torch.equal(out[h].argmax(1), targets[h]), h
