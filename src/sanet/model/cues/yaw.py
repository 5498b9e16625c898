"""``yaw``: a ground robot's heading per crop, from its shape and/or the orientation stream.

Each crop's yaw relative to the line of sight (cos, sin) is regressed from where the
expert's back-projected pixels sit per height band (:func:`~sanet.model.geometry.
shape_moments`: along and across the line of sight; ``PlusConfig.yaw_from="shape"``)
and/or the orientation stream's per-step maps (``"crops"``), then turned by the
calibrated bearing of that line into a world heading. Its agreement with each class
heading is a learned-scale term of the theta logits, the rotation between consecutive
crops a motion cue of the action, and the regression at ``t`` (and the shape it read)
feeds the pose uncertainty head. Trained by the squared error of the heading vector.
Planar tasks with ``PlusConfig.yaw_head``.
"""

from __future__ import annotations

import torch
from torch import nn

from sanet.model.coordinate import fc
from sanet.model.cues.base import Cue, register
from sanet.model.geometry import rotation_between, shape_moments, to_world_heading


class YawCue(Cue):
    name = "yaw"

    def applies(self, task, plus) -> bool:
        return plus.yaw_head and task.motion_model.heading

    def build(self, model) -> None:
        plus, config = model.plus, model.config
        c, h, w = config.feature_shapes()["orientation"]
        model.yaw_crops, model.yaw_shape = plus.yaw_from != "shape", plus.yaw_from != "crops"
        n_yaw = c * h * w * model.yaw_crops + 3 * plus.shape_bands * model.yaw_shape
        hidden = config.fc_dim // 4
        deep = [fc(hidden, hidden, 0.0)] if model.yaw_shape else []  # moments: not linear
        model.yaw = nn.Sequential(fc(n_yaw, hidden, 0.0), *deep, nn.Linear(hidden, 2))
        model.shape = (plus.shape_bands, plus.shape_height)
        model.yaw_scale = nn.Parameter(torch.tensor(2.0))
        heading = torch.tensor(model.task.orientation_yaws, dtype=torch.float32)
        model.register_buffer(
            "class_headings", torch.stack([heading.cos(), heading.sin()], 1), persistent=False
        )  # (n_theta, 2)

    def needs_world(self, model) -> bool:
        return model.yaw_shape

    def activity_width(self, model) -> int:
        return 2 * (model.config.time_steps - 1)  # the rotation between the crops' yaws

    def sigma_width(self, model) -> int:
        return 3 + 3 * model.plus.shape_bands * model.yaw_shape

    def features(self, model, feats, x, activity) -> None:
        bearings = model.geometry.bearings(x.geometry)  # (B, T, 2)
        reads = [x.steps.flatten(2).float()] if model.yaw_crops else []
        if model.yaw_shape:  # where the expert's parts sit, per crop (B, T, 3 bands)
            weight = x.crops[:, :, 4] * (x.crops[:, :, 3] > 0)
            scale = model.world.grid.scale
            reads.append(shape_moments(x.world, weight, bearings, scale, *model.shape))
        relative = model.yaw(torch.cat(reads, -1)).float()
        if model.yaw_shape:  # the shape read at t, for the heading's uncertainty
            feats["yaw_read"] = reads[-1][:, -1]
        feats["yaw"] = to_world_heading(relative, bearings)  # (B, T, 2)
        activity.append(rotation_between(feats["yaw"]))  # (B, 2 (T-1))

    def sigma_inputs(self, model, feats) -> list:
        yaw = feats["yaw"][:, -1]  # (B, 2): its length is the regression's confidence
        reads = [yaw, yaw.norm(dim=1, keepdim=True)]
        return reads + ([feats["yaw_read"]] if "yaw_read" in feats else [])

    def outputs(self, model, feats, out) -> None:
        out["yaw"] = feats["yaw"]

    def theta(self, model, feats, logits):
        agree = feats["yaw"][:, -1] @ model.class_headings.T  # (B, n_theta)
        return logits + model.yaw_scale * agree.to(logits.dtype)

    def loss(self, model, outputs, targets) -> dict:
        if "yaw" not in targets:  # (B, T) radians, NaN where unknown
            return {}
        target = targets["yaw"].float()[:, -outputs["yaw"].shape[1] :]
        valid = torch.isfinite(target)
        target = torch.where(valid, target, 0.0)  # no NaN anywhere in the graph
        unit = torch.stack([target.cos(), target.sin()], -1)
        err = ((outputs["yaw"].float() - unit) ** 2).sum(-1)
        return {"yaw": err[valid].mean() if bool(valid.any()) else err.sum() * 0.0}


register(YawCue())
