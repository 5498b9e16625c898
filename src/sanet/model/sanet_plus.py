"""``sanet+``: the paper's three streams, given what a calibrated observer knows.

The streams, the relative heads and the fusion are the paper's (:class:`SANet`); what
changes is what they see and what the heads are told::

    frame (B,5,H,W) = RGB-D + foreground      crops (B,T,5,h,w), frame_K/crop_K (B,4), pose (B,3,4)
      + validity + world x,y,z (grid units, back-projected through K and pose) [+ CoordConv]
      [average-pooled by frame_pool]
      crops also + (crop_t - crop_t-1) RGB-D motion channels
        |                                           |
    coordinate stream (paper)                 crop encoder -> orientation / action streams (paper)
        |                                           |
    geometry (B,T,G): central foreground point, floor contact, validity, box; their motion;
      and how much the expert's pixels change between crops (a turn on the spot changes its
      look but moves no point)
      -> GeometryEncoder MLP = f_geo ---------------+--> every head's fusion
      -> position head: continuous (x, y[, z]) in grid units = the central foreground point
           (else the floor contact) + a learnt correction (regressed, smooth L1)
           -> soft one-hot per axis -> X, Y[, Z] fusion and a direct, learned-scale logit term
      -> motion evidence (direction of the central point's motion, t-2 -> t) -> a direct,
         learned-scale logit term of theta (planar tasks) or of the action (cartesian)
    orientation stream's per-step maps [and/or the crop's shape moments: where the expert's
      back-projected pixels sit per height band, along and across the line of sight]
      -> yaw head (planar tasks): each crop's yaw relative
      to the line of sight (cos, sin; regressed) -> rotated by the calibrated bearing of that
      line = world heading per crop -> its agreement with each class heading, a direct
      logit term of theta; the rotation between consecutive crops -> the action's evidence
    crops + their world coordinates -> keypoint head (cartesian tasks): learnt soft-argmaxes
      over the expert's pixels = the labelled point (an arm's tool centre point) and a second
      point, per crop, world grid units [its heat maps modulated by the orientation stream's
      features: which end of the arm the fingertips are is not a local question]
      -> the labelled point at t: the position head's base (instead of the median point);
         its motion t-1 -> t: a direct, learned-scale logit term of the action
      -> second point -> labelled point at t = the pointing: a direct, learned-scale logit
         term of theta (cosine to each class's axis), and a learnt reach along it for the
         position (trained on the labelled class's axis, 1 - cosine)
    the motion cues (speeds, flow, look change, keypoint steps) -> [moving head (tasks
      without a stop action): still / moving since t-1, for the sequence decoder]
    the action's fused features + the motion cues -> [previous-action head: the action of
      t-1 (the motion between the first two crops), the decoder's second look at t-1]

Each addition is a :class:`~sanet.model.config.PlusConfig` switch, so its worth is
measured by ablation. The yaw and keypoint heads are cues (:mod:`sanet.model.cues`, a
file each): the model builds those that apply from the registry and calls each at the
same points of its forward pass and loss. The model's extra outputs (``position``, ``yaw``, ``keypoint``,
``pointing``, ``pose_logstd``: the cues' and the position's regressions; ``moving``:
:mod:`sanet.heads`) are not task heads.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from sanet import heads as aux_registry
from sanet.model import cues as cue_registry
from sanet.model.action import ActionStream
from sanet.model.config import ModelConfig
from sanet.model.coordinate import CoordinateStream, fc
from sanet.model.geometry import (
    NUM_GEOMETRY,
    GeometryEncoder,
    WorldCoordinates,
    appearance_change,
    cell_log_likelihood,
    soft_one_hot,
)
from sanet.model.loss import multitask_loss
from sanet.model.orientation import CropEncoder, OrientationStream
from sanet.model.sanet import SANet
from sanet.tasks.spec import TaskSpec


class SANetPlus(SANet):
    """SA-Net with calibrated geometry, foreground and motion inputs (see module docstring)."""

    input_names = ("frame", "crops", "geometry", "frame_K", "crop_K", "pose")

    def __init__(self, task: TaskSpec, config: ModelConfig) -> None:
        nn.Module.__init__(self)
        if config.plus is None:
            raise ValueError("SANetPlus needs config.plus (a PlusConfig)")
        if not config.use_depth or config.in_chans != 4:
            raise ValueError("sanet+ needs RGB-D inputs (use_depth=True, in_chans=4)")
        self.task, self.config = task, config
        plus = self.plus = config.plus
        sizes = task.head_sizes()
        self.coord_names = [k for k in task.state_heads if k != "theta"]
        coord = {k: sizes[k] for k in self.coord_names}
        relative = {k: sizes[k] for k in task.relative_heads} if config.use_relative else {}
        self.heads = tuple(
            h for h in task.heads if config.use_relative or h not in task.relative_heads
        )
        extra = 3 * plus.world_coords + plus.foreground
        frame_chans = config.net_in_chans + extra
        crop_chans = self.crop_chans = frame_chans + 4 * plus.motion
        self.world = WorldCoordinates(task, plus.max_depth)

        motion = task.motion_model
        # the cues it reads beside the streams (sanet.model.cues), built in registry order
        self.cues = cue_registry.applicable(task, plus)
        self.use_cell_likelihood = plus.cell_likelihood and motion.heading
        self.use_moving = plus.moving_head and task.stop_action is None  # (needs box_geometry)
        # the action of t-1 as the motion between the first two crops: a task without a stop
        # action labels a still frame with the last motion's action, which no crop shows
        self.use_prev = (  # (needs box_geometry)
            plus.prev_action and task.stop_action is not None and config.time_steps >= 3
        )
        geo = plus.geo_dim if plus.box_geometry else 0
        rbf = sum(coord.values()) if plus.position_head else 0
        self.coordinate = CoordinateStream(config, coord, relative, frame_chans, geo + rbf)
        self.encoder = CropEncoder(config, crop_chans)
        self.orientation = OrientationStream(
            config, self.coordinate.num_features + geo, sizes["theta"]
        )
        state_dim = self.coordinate.num_features + self.orientation.num_features + geo
        self.action = ActionStream(config, state_dim, sizes["action"])
        if plus.box_geometry:
            change = 2 * (config.time_steps - 1) if plus.motion and plus.foreground else 0
            self.geometry = GeometryEncoder(task, NUM_GEOMETRY, config.time_steps, geo, change)
        if plus.position_head:  # (+ what the cues give the correction)
            n_pos = geo + sum(c.position_width(self) for c in self.cues)
            self.position = nn.Sequential(
                fc(n_pos, config.fc_dim, 0.0),
                nn.Linear(config.fc_dim, task.ndim),
            )
            nn.init.normal_(self.position[-1].weight, std=1e-3)  # start at the geometric estimate
            nn.init.zeros_(self.position[-1].bias)
            self.rbf_scale = nn.Parameter(torch.full((len(coord),), 4.0))
        for cue in self.cues:
            cue.build(self)
        if plus.box_geometry:  # motion evidence straight into the head it names
            self.motion_head = motion.motion_head
            self.forward_class = task.actions.index("forward") if motion.heading else -1
            self.motion_scale = nn.Parameter(torch.tensor(4.0))
            # and a linear read of "how far did it move, how did its pixels flow, how much did
            # its look change" into the action logits: a turn on the spot changes the look and
            # makes the near side flow (right for a left turn) but moves no point
            t = config.time_steps
            n_in = t * (t - 1) // 2 + 3 * (t - 1)  # speeds, foreground flow
            n_in += 2 * (t - 1) if plus.motion and plus.foreground else 0  # appearance change
            n_in += sum(c.activity_width(self) for c in self.cues)
            self.activity = nn.Linear(n_in, sizes["action"])
            nn.init.zeros_(self.activity.weight)
            nn.init.zeros_(self.activity.bias)
        # still or moving since t-1, from the same cues: where the task has no stop action
        # a still frame's action label is the last motion's, which the decoder must carry
        if self.use_moving:
            self.moving = nn.Sequential(
                nn.BatchNorm1d(n_in), nn.Linear(n_in, 32), nn.ReLU(), nn.Linear(32, 2)
            )
        # the action of t-1 (the motion between the first two crops), for the decoder
        if self.use_prev:
            self.prev_action = nn.Linear(config.fc_dim, sizes["action"])
            self.prev_activity = nn.Linear(n_in, sizes["action"])
            nn.init.zeros_(self.prev_activity.weight)
            nn.init.zeros_(self.prev_activity.bias)
        extra = [aux_registry.get(n) for n in plus.aux_heads]
        self.extra_heads = nn.ModuleDict(
            {h.name: h.build(n_in, len(h.classes(task))) for h in extra if h.applies(task)}
        )
        self.aux_heads = ("moving",) * self.use_moving + ("prev_action",) * self.use_prev
        self.aux_heads += tuple(self.extra_heads)
        # last and on a forked generator, so that every other layer starts and trains as
        # it does without it
        self.use_sigma = plus.pose_sigma and plus.position_head
        if self.use_sigma:  # log std of the position per axis (+ the heading), from what
            # the position and yaw regressions read, detached: it trains no feature
            n_sig = geo + sum(c.position_width(self) for c in self.cues) + task.ndim
            n_sig += sum(c.sigma_width(self) for c in self.cues)
            with torch.random.fork_rng(devices=[]):  # (the global generator untouched)
                self.pose_sigma = nn.Sequential(
                    nn.Linear(n_sig, 64), nn.ReLU(), nn.Linear(64, task.ndim + self.use_yaw)
                )

    @property
    def use_yaw(self) -> bool:
        return any(c.name == "yaw" for c in self.cues)

    @property
    def use_keypoint(self) -> bool:
        return any(c.name == "keypoint" for c in self.cues)

    # -- inputs -----------------------------------------------------------------------
    def _channels(self, x: Tensor, K: Tensor, pose: Tensor, world: Tensor | None = None) -> Tensor:
        """RGB-D + foreground ``(B, [T,] 5, h, w)`` -> the stream's input channels (``world``:
        its world coordinates, when the caller has them already)."""
        plus = self.plus
        rgbd, fg = x[..., :4, :, :], x[..., 4:5, :, :]
        parts = [rgbd, (rgbd[..., 3:4, :, :] > 0).to(x.dtype)]  # + depth validity
        if plus.world_coords:
            if world is None:
                world = self.world(rgbd[..., 3, :, :], K, pose)
            parts.append(world.to(x.dtype))
        if plus.foreground:
            parts.append(fg)
        return torch.cat(parts, dim=-3)

    def forward_features(
        self,
        frame: Tensor,
        crops: Tensor,
        geometry: Tensor,
        frame_K: Tensor,
        crop_K: Tensor,
        pose: Tensor,
    ) -> dict[str, Tensor]:
        if not self.config.use_temporal:
            crops, geometry = crops[:, -1:], geometry[:, -1:]
        frame_in = self._channels(frame, frame_K, pose)  # (B, C', H, W)
        crop_world = None  # (B, T, 3, h, w) grid units, for the channels and the cues
        if any(c.needs_world(self) for c in self.cues):
            crop_world = self.world(crops[:, :, 3], crop_K, pose)
        crops_in = self._channels(crops, crop_K, pose, crop_world)  # (B, T, C', h, w)
        if self.plus.motion:
            rgbd = crops[:, :, :4]
            diff = torch.cat([torch.zeros_like(rgbd[:, :1]), rgbd[:, 1:] - rgbd[:, :-1]], dim=1)
            crops_in = torch.cat([crops_in, diff], dim=2)  # (B, T, C'+4, h, w)

        if self.plus.frame_pool > 1:  # (B, C', H/p, W/p)
            frame_in = F.avg_pool2d(frame_in, self.plus.frame_pool)
        feats = {"coordinate": self.coordinate.forward_features(frame_in)}  # (B, fc_dim)
        enc = self.encoder(crops_in)  # (B, T, F, h', w')
        feats["orientation"], steps = self.orientation.forward_steps(enc)  # (B, fc_dim), per step
        feats["motion"] = self.action.forward_features(enc)  # (B, F*h''*w'')
        if self.plus.box_geometry:
            change = None
            if self.plus.motion and self.plus.foreground:  # how much the robot's look changes
                change = appearance_change(crops, self.plus.max_depth)  # (B, 2 (T-1))
            feats["geometry"] = self.geometry(geometry, change)  # (B, geo_dim)
            speeds = self.geometry.speeds(geometry)  # (B, pairs)
            activity = [speeds, self.geometry.flow(geometry)]  # (B, pairs), (B, 3 (T-1))
            feats["base_position"] = self.geometry.base_position(geometry, self.task.ndim)
            feats["motion_evidence"] = self.geometry.motion_evidence(geometry)  # (B, n_dir)
            x = cue_registry.CueInputs(crops, crops_in, crop_world, steps, geometry)
            for cue in self.cues:  # their features, and their motion cues after these
                cue.features(self, feats, x, activity)
            feats["activity"] = torch.cat(activity if change is None else [*activity, change], 1)
        return feats

    def _pose_logstd(self, feats: dict[str, Tensor], correct: list[Tensor], pos: Tensor) -> Tensor:
        """(B, ndim [+ 1]) log standard deviations of the position (grid units) and the
        heading (radians), from the regressions' inputs and results, detached."""
        reads = [*correct, pos]
        for cue in self.cues:
            reads += cue.sigma_inputs(self, feats)
        x = torch.cat([r.detach().float() for r in reads], 1)
        return self.pose_sigma(x).clamp(-7.0, 3.0)

    def _stream_dropout(self, *feats: Tensor) -> list[Tensor]:
        """Zero the image-state features of a random share of the samples (training only)."""
        p = self.plus.stream_dropout
        if not self.training or p == 0:
            return list(feats)
        keep = (torch.rand(feats[0].shape[0], 1, device=feats[0].device) >= p).to(feats[0].dtype)
        return [f * keep / (1 - p) for f in feats]

    def forward_head(self, feats: dict[str, Tensor]) -> dict[str, Tensor]:
        f_coord, f_orient = feats["coordinate"], feats["orientation"]
        geo = [feats["geometry"]] if "geometry" in feats else []
        if geo:  # with calibrated evidence to fall back on, the image streams are dropped out
            f_coord, f_orient = self._stream_dropout(f_coord, f_orient)
        out: dict[str, Tensor] = {}
        extra = list(geo)
        if self.plus.position_head:
            # the geometric estimate plus a correction learnt from the geometry, grid units
            correct = geo + [t for c in self.cues for t in c.position_inputs(self, feats)]
            pos = feats["base_position"] + self.position(torch.cat(correct, 1))
            out["position"] = pos
            bumps = [
                soft_one_hot(pos[:, i], self.task.grid_shape[i], self.plus.rbf_sigma)
                for i in range(len(self.coord_names))
            ]
            extra.extend(bumps)
        logits = self.coordinate.forward_head(f_coord, torch.cat(extra, 1) if extra else None)
        if self.plus.position_head:
            for i, k in enumerate(self.coord_names):  # evidence straight from the position
                logits[k] = logits[k] + self.rbf_scale[i] * bumps[i]
                if self.use_cell_likelihood:  # the regressed position decides, but near edges
                    n, sigma = self.task.grid_shape[i], self.plus.cell_sigma
                    ll = cell_log_likelihood(pos[:, i].detach(), n, sigma)
                    logits[k] = logits[k] + ll.to(logits[k].dtype)
        logits["theta"] = self.orientation.forward_head(f_orient, torch.cat([f_coord, *geo], 1))
        if "geometry" in feats:  # (the cues' features come with the box geometry)
            for cue in self.cues:  # their outputs, and their evidence of theta
                cue.outputs(self, feats, out)
                logits["theta"] = cue.theta(self, feats, logits["theta"])
        if self.use_sigma:
            out["pose_logstd"] = self._pose_logstd(feats, correct, pos)
        state = torch.cat([f_coord, *geo], 1)
        fused = self.action.fused(feats["motion"], state, f_orient)  # (B, fc_dim)
        logits["action"] = self.action.head(fused)
        if self.use_prev:  # the same features and cues, read for the motion t-2 -> t-1
            out["prev_action"] = self.prev_action(fused) + self.prev_activity(feats["activity"])
        if "motion_evidence" in feats:  # heading (planar) or action (cartesian) from the motion
            logits["action"] = logits["action"] + self.activity(feats["activity"])
            for cue in self.cues:
                logits["action"] = cue.action(self, feats, logits["action"])
            evidence = self.motion_scale * feats["motion_evidence"]
            if self.motion_head == "theta":  # a heading only from a translation: a robot
                # turning on the spot also shifts its median point a little, in no heading
                k = self.forward_class
                p_fwd = torch.softmax(logits["action"].float(), 1)[:, k : k + 1]
                evidence = evidence * p_fwd.to(evidence.dtype)
            logits[self.motion_head] = logits[self.motion_head] + evidence
        if self.use_moving:  # a read-out for the decoder: it trains no feature it reads
            out["moving"] = self.moving(feats["activity"].detach())  # (B, 2): still, moving
        for name, head in self.extra_heads.items():  # registered heads read the same cues
            out[name] = head(feats["activity"].detach())
        out.update({k: logits[k] for k in self.heads})
        return out

    def forward(
        self,
        frame: Tensor,
        crops: Tensor,
        geometry: Tensor,
        frame_K: Tensor,
        crop_K: Tensor,
        pose: Tensor,
    ) -> dict[str, Tensor]:
        """Logits per head (and ``position``, grid units) from the calibrated inputs."""
        return self.forward_head(
            self.forward_features(frame, crops, geometry, frame_K, crop_K, pose)
        )

    def _sigma_nll(self, outputs: dict[str, Tensor], targets: dict[str, Tensor]) -> Tensor:
        """Negative log-likelihood of the detached regression errors under ``pose_logstd``:
        Gaussian per position axis, von Mises for the heading (concentration 1 / std^2)."""
        s = outputs["pose_logstd"].float()
        nd = self.task.ndim
        target = self.world.grid(targets["position"].float())[:, :nd]
        err = (outputs["position"].detach().float() - target) ** 2
        nll = (0.5 * err * torch.exp(-2 * s[:, :nd]) + s[:, :nd]).sum(1).mean()
        if self.use_yaw and "yaw" in targets:
            yaw_t = targets["yaw"].float()[:, -1]
            valid = torch.isfinite(yaw_t)
            yaw_t = torch.where(valid, yaw_t, 0.0)
            v = outputs["yaw"][:, -1].detach().float()
            cos = (v[:, 0] * yaw_t.cos() + v[:, 1] * yaw_t.sin()) / v.norm(dim=1).clamp_min(1e-6)
            kappa = torch.exp(-2 * s[:, nd])
            vm = kappa * (1 - cos) + torch.log(torch.special.i0e(kappa))
            nll = nll + (vm[valid].mean() if bool(valid.any()) else vm.sum() * 0.0)
        return nll

    def loss(
        self,
        outputs: dict[str, Tensor],
        targets: dict[str, Tensor],
        class_weights: dict[str, Tensor] | None = None,
        logit_offsets: dict[str, Tensor] | None = None,
    ) -> tuple[Tensor, dict[str, float]]:
        """The paper's summed cross-entropies plus the position regression (smooth L1) and
        the yaw regression (squared error of the heading vector)."""
        logits = {k: v for k, v in outputs.items() if k in self.heads}
        total, parts = multitask_loss(logits, targets, class_weights, logit_offsets=logit_offsets)
        if "position" in outputs and "position" in targets:
            target = self.world.grid(targets["position"].float())[:, : self.task.ndim]
            reg = F.smooth_l1_loss(outputs["position"].float(), target)
            total = total + reg
            parts["position"] = reg.item()
            parts["loss"] = total.item()
        for cue in self.cues:  # each cue's own terms
            for name, term in cue.loss(self, outputs, targets).items():
                total = total + term
                parts[name] = term.item()
                parts["loss"] = total.item()
        for aux in self.aux_heads:  # -1: no sample of the track at t-1 to tell
            if aux in outputs and aux in targets:
                part, _ = multitask_loss({aux: outputs[aux]}, targets, ignore_index=-1)
                total = total + part
                parts[aux] = part.item()
                parts["loss"] = total.item()
        if "pose_logstd" in outputs and "position" in targets:
            nll = self._sigma_nll(outputs, targets)
            total = total + nll
            parts["pose_nll"] = nll.item()
            parts["loss"] = total.item()
        return total, parts
