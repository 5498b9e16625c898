"""The cue registry: the built-in cues per task, and a cue added from a test file alone."""

from __future__ import annotations

import dataclasses

import torch
from torch import nn

from sanet.model import build_model
from sanet.model.config import PlusConfig
from sanet.model.cues import Cue, applicable, register, registered, unregister
from sanet.tasks import MANIPULATION, PATROL

from .helpers import TINY, make_plus_inputs, make_targets

PLUS = dataclasses.replace(TINY, plus=PlusConfig(geo_dim=16, stream_dropout=0.0))


def test_each_task_gets_its_cues():
    assert [c.name for c in registered()] == ["keypoint", "yaw"]
    assert [c.name for c in applicable(PATROL, PLUS.plus)] == ["yaw"]
    assert [c.name for c in applicable(MANIPULATION, PLUS.plus)] == ["keypoint"]
    assert applicable(PATROL, dataclasses.replace(PLUS.plus, yaw_head=False)) == ()
    model = build_model(PATROL, PLUS)
    assert model.use_yaw and not model.use_keypoint and hasattr(model, "yaw")


class StepCue(Cue):
    """The expert's last step length as a motion cue and an output, with a learnt scale."""

    name = "test_step"

    def applies(self, task, plus) -> bool:
        return True

    def build(self, model) -> None:
        model.test_step_scale = nn.Parameter(torch.tensor(1.0))

    def activity_width(self, model) -> int:
        return 1

    def features(self, model, feats, x, activity) -> None:
        step = model.geometry.speeds(x.geometry)[:, -1:]  # (B, 1)
        feats["test_step"] = model.test_step_scale * step
        activity.append(step)

    def outputs(self, model, feats, out) -> None:
        out["test_step"] = feats["test_step"][:, 0]

    def loss(self, model, outputs, targets) -> dict:
        return {"test_step": ((outputs["test_step"] - 1.0) ** 2).mean()}


def test_a_cue_from_a_test_file_is_built_trained_and_served(tmp_path):
    import onnx

    from sanet.model.export import export_onnx

    register(StepCue())
    try:
        torch.manual_seed(0)
        model = build_model(PATROL, PLUS)
        assert [c.name for c in model.cues] == ["yaw", "test_step"]
        out = model(**make_plus_inputs(PLUS, PATROL, batch=3))
        assert out["test_step"].shape == (3,)
        targets = make_targets(model, 3)
        targets["position"] = torch.rand(3, 3)
        loss, parts = model.loss(out, targets)
        assert parts["test_step"] > 0
        loss.backward()
        assert model.test_step_scale.grad is not None and model.test_step_scale.grad != 0
        n_activity = model.activity.in_features
        model.eval()
        path = export_onnx(model, tmp_path / "m.onnx", make_plus_inputs(PLUS, PATROL, batch=2))
        assert "test_step" in [o.name for o in onnx.load(str(path)).graph.output]  # served
    finally:
        unregister("test_step")
    plain = build_model(PATROL, PLUS)
    assert n_activity == plain.activity.in_features + 1  # its motion cue feeds the action
    assert "test_step" not in plain(**make_plus_inputs(PLUS, PATROL))
