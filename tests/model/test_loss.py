"""multitask_loss: sum of per-head cross-entropies, class weights, missing/ignored heads."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from sanet.model import multitask_loss


def fake_logits(seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return {
        h: torch.randn(5, n, generator=g, requires_grad=True)
        for h, n in [("X", 4), ("theta", 3), ("action", 2)]
    }


TARGETS = {
    "X": torch.tensor([0, 1, 2, 3, 0]),
    "theta": torch.tensor([2, 2, 1, 0, 1]),
    "action": torch.tensor([1, 0, 1, 1, 0]),
}


def test_is_the_sum_of_cross_entropies():
    logits = fake_logits()
    loss, parts = multitask_loss(logits, TARGETS)
    expected = {h: F.cross_entropy(logits[h], TARGETS[h]).item() for h in logits}
    assert parts.keys() == {*logits, "loss"}
    for h, v in expected.items():
        assert parts[h] == pytest.approx(v)
    assert loss.item() == pytest.approx(sum(expected.values()))
    assert parts["loss"] == pytest.approx(loss.item())
    loss.backward()
    assert all(v.grad is not None and v.grad.abs().sum() > 0 for v in logits.values())


def test_class_weights():
    logits = fake_logits()
    w = torch.tensor([1.0, 5.0], dtype=torch.float64)  # other dtype: cast to the logits'
    loss, parts = multitask_loss(logits, TARGETS, class_weights={"action": w})
    weighted = F.cross_entropy(logits["action"], TARGETS["action"], weight=w.float()).item()
    assert parts["action"] == pytest.approx(weighted)
    assert parts["action"] != pytest.approx(
        F.cross_entropy(logits["action"], TARGETS["action"]).item()
    )
    assert parts["X"] == pytest.approx(F.cross_entropy(logits["X"], TARGETS["X"]).item())


def test_heads_without_targets_are_skipped():
    logits = fake_logits()
    targets = {k: v for k, v in TARGETS.items() if k != "theta"}
    targets["dX"] = torch.zeros(5, dtype=torch.long)  # a target without a head: ignored too
    loss, parts = multitask_loss(logits, targets)
    assert "theta" not in parts and "dX" not in parts
    assert loss.item() == pytest.approx(parts["X"] + parts["action"])


def test_ignore_index_and_all_ignored_head():
    logits = fake_logits()
    targets = dict(TARGETS)
    targets["X"] = torch.tensor([0, -100, -100, 3, -100])
    targets["theta"] = torch.full((5,), -100)
    loss, parts = multitask_loss(logits, targets)
    keep = targets["X"] != -100
    assert parts["X"] == pytest.approx(
        F.cross_entropy(logits["X"][keep], targets["X"][keep]).item()
    )
    assert parts["theta"] == 0.0
    assert torch.isfinite(loss)


def test_errors():
    logits = fake_logits()
    with pytest.raises(ValueError, match="no head"):
        multitask_loss(logits, {"Z": torch.zeros(5, dtype=torch.long)})
    with pytest.raises(ValueError, match="shape"):
        multitask_loss(logits, TARGETS, class_weights={"X": torch.ones(3)})
    with pytest.raises(ValueError, match="unknown heads"):
        multitask_loss(logits, TARGETS, class_weights={"Z": torch.ones(3)})


def test_logit_offsets_shift_only_the_loss():
    """The logit-adjusted loss is the cross-entropy of logits + offsets; a rare class's
    logit is then pushed up less by its samples and down less by the others'."""
    logits = fake_logits()
    prior = torch.tensor([0.9, 0.1])
    off = {"action": prior.log()}
    loss, parts = multitask_loss(logits, TARGETS, logit_offsets=off)
    adjusted = F.cross_entropy(logits["action"] + prior.log(), TARGETS["action"]).item()
    assert parts["action"] == pytest.approx(adjusted)
    assert parts["X"] == pytest.approx(F.cross_entropy(logits["X"], TARGETS["X"]).item())
    loss.backward()
    plain = {h: v.detach().clone().requires_grad_() for h, v in fake_logits().items()}
    multitask_loss(plain, TARGETS)[0].backward()
    # class 1 (prior 0.1): the adjusted loss wants a larger raw logit for it than the plain one
    assert logits["action"].grad[:, 1].sum() < plain["action"].grad[:, 1].sum()
    with pytest.raises(ValueError, match="logit_offsets.*shape"):
        multitask_loss(logits, TARGETS, logit_offsets={"X": torch.zeros(3)})
    with pytest.raises(ValueError, match="logit_offsets for unknown heads"):
        multitask_loss(logits, TARGETS, logit_offsets={"Z": torch.zeros(3)})
