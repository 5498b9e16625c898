"""``keypoint``: an end effector's labelled point and pointing, found in every crop.

A learnt spatial soft-argmax over the expert's pixels, read in the crop's world
coordinates (:class:`~sanet.model.keypoint.KeypointHead`), finds the labelled point (an
arm's tool centre point) and a second point per crop. The labelled point at ``t`` plus
a learnt reach along the pointing becomes the position head's base where found, and
its offset from the median point and the pointing go to the position correction; its
motion ``t-1 -> t`` is a learned-scale term of the action logits and its steps are
motion cues; the pointing (second point -> labelled point) is a learned-scale term of
the theta logits (its cosine to each class's axis). Trained by the keypoint's own
position error (smooth L1) and the pointing's 1 - cosine to the labelled class's axis.
Cartesian tasks with ``PlusConfig.keypoint_head``.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from sanet.model.cues.base import Cue, register
from sanet.model.geometry import direction_evidence, signed_axes
from sanet.model.keypoint import KeypointHead


class KeypointCue(Cue):
    name = "keypoint"
    POINTING_EPS = 0.01  # metres: pointings much shorter than this say little

    def applies(self, task, plus) -> bool:
        return plus.keypoint_head and not task.motion_model.heading

    def build(self, model) -> None:
        plus, config = model.plus, model.config
        cond = model.orientation.num_features if plus.keypoint_film else 0
        model.keypoint = KeypointHead(
            model.crop_chans, config.filters // 2, config.batch_norm, 2, plus.keypoint_stem, cond
        )
        model.keypoint_scale = nn.Parameter(torch.tensor(4.0))
        model.pointing_scale = nn.Parameter(torch.tensor(4.0))
        model.reach = nn.Parameter(torch.zeros(()))  # metres along the pointing
        model.register_buffer(
            "pointing_axes", signed_axes(model.task.orientations), persistent=False
        )  # (n_theta, 3)

    def needs_world(self, model) -> bool:
        return True

    def activity_width(self, model) -> int:
        return 3 * (model.config.time_steps - 1)  # the keypoint's displacements

    def position_width(self, model) -> int:
        return 2 * model.task.ndim  # vs the median point, and the pointing

    def features(self, model, feats, x, activity) -> None:
        """The labelled point at ``t`` plus the learnt reach along the pointing becomes the
        base position where found, its motion ``t-1 -> t`` the action's evidence, the
        pointing at ``t`` theta's."""
        weight = x.crops[:, :, 4] * (x.crops[:, :, 3] > 0)  # the expert's pixels with depth
        # which end is which, read from the orientation stream without training it: attached,
        # the position loss pulled the features theta shares (dev fold 1: point+z 43 -> 13)
        cond = feats["orientation"].detach() if model.plus.keypoint_film else None
        points, valid = model.keypoint(x.crops_in, x.world, weight, cond)  # (B,T,2,3), (B,T)
        nd, scale = model.task.ndim, model.world.grid.scale
        point, ok = points[:, :, 0], valid[:, -1:]  # the labelled point per crop; found at t
        base = feats["base_position"]
        pointing = (point[:, -1] - points[:, -1, 1]) * scale * ok  # (B, 3) metres
        unit = pointing / torch.sqrt((pointing**2).sum(1, keepdim=True) + self.POINTING_EPS**2)
        reach = (model.reach * unit / scale)[:, :nd]  # grid units along the pointing
        feats["keypoint"] = point[:, -1, :nd] + reach
        feats["pointing"] = pointing
        feats["pointing_evidence"] = direction_evidence(
            pointing, model.pointing_axes, self.POINTING_EPS
        )  # (B, n_theta)
        feats["keypoint_offset"] = torch.cat(  # vs the median point, and the pointing
            [(point[:, -1, :nd] - base) * ok, (pointing / scale)[:, :nd]], 1
        )
        feats["base_position"] = torch.where(ok > 0, feats["keypoint"], base)
        both = valid[:, 1:] * valid[:, :-1]  # (B, T-1)
        steps = (point[:, 1:] - point[:, :-1]) * both.unsqueeze(-1)  # (B, T-1, 3) grid units
        activity.append(steps.flatten(1))
        if model.config.time_steps > 1:  # t-1 -> t, metres
            metres = steps[:, -1] * scale
            feats["keypoint_evidence"] = model.geometry.direction_evidence(metres)  # (B, n_act)

    def position_inputs(self, model, feats) -> list:
        return [feats["keypoint_offset"]]

    def outputs(self, model, feats, out) -> None:
        if model.plus.position_head:
            out["keypoint"] = feats["keypoint"]
        out["pointing"] = feats["pointing"]

    def theta(self, model, feats, logits):
        ev = model.pointing_scale * feats["pointing_evidence"]
        return logits + ev.to(logits.dtype)

    def action(self, model, feats, logits):
        if "keypoint_evidence" not in feats:
            return logits
        kp = model.keypoint_scale * feats["keypoint_evidence"]
        return logits + kp.to(logits.dtype)

    def loss(self, model, outputs, targets) -> dict:
        parts = {}
        if "keypoint" in outputs and "position" in targets:  # the keypoint alone finds it too
            target = model.world.grid(targets["position"].float())[:, : model.task.ndim]
            parts["keypoint"] = F.smooth_l1_loss(outputs["keypoint"].float(), target)
        if "theta" in targets:  # along the labelled class's axis
            axis = model.pointing_axes[targets["theta"]]  # (B, 3), zero for non-axis classes
            v = outputs["pointing"].float()
            cos = (v * axis).sum(1) / torch.sqrt((v**2).sum(1) + self.POINTING_EPS**2)
            has = axis.abs().sum(1) > 0
            parts["pointing"] = (1 - cos)[has].mean() if bool(has.any()) else cos.sum() * 0.0
        return parts


register(KeypointCue())
