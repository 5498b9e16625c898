"""SANet: the three-stream state-action recognition network of the paper (Section 3)."""

from __future__ import annotations

import torch
from torch import Tensor, nn

from sanet.model.action import ActionStream
from sanet.model.config import ModelConfig
from sanet.model.coordinate import CoordinateStream
from sanet.model.loss import multitask_loss
from sanet.model.orientation import CropEncoder, OrientationStream
from sanet.tasks.spec import TaskSpec


class SANet(nn.Module):
    """Jointly classify an expert's state (X, Y[, Z], theta) and action from RGB-D frames.

    ::

        coordinate stream (frame at t)
          frame (B,C,H,W) -> Conv3x9 -> Pool -> Conv3x9 x2 -> Pool -> Conv3x9 x2 -> Pool
                          -> FC -> FC = f_coord --+--> dX, dY[, dZ]    (relative logits)
                                                  |          |
                                                  +-- cat ---+--> FC --> X, Y[, Z]
        shared crop encoder (crops at t-2, t-1, t)
          crops (B,T,C,h,w) -> TD-Conv/2 -> TD-Conv/2 -> TD-Pool 4/3 = enc
        orientation stream
          enc -> TD-Conv/2 -> flatten(T,C,h,w) -> FC = f_orient
          cat(f_orient, f_coord) ---------------------------------------> theta
        action stream
          enc -> ConvLSTM/2 -> ConvLSTM/2 (last state) -> flatten = f_motion
          cat(f_motion, f_coord, f_orient) -> FC -----------------------> action

    (``/2``: stride 2; Pools: max-pool 4/3, 2/3, 2/2; all convs 32 filters, see ModelConfig.)

    Inputs come normalised from the data pipeline: RGB in [0, 1], depth in metres divided
    by a maximum depth, 0 meaning "no reading". The depth channel is last. With
    ``config.depth_mask`` the model appends a validity channel (depth > 0) to every input
    so invalid pixels are not mistaken for near ones; with ``use_depth=False`` it slices
    depth off; with ``use_temporal=False`` it keeps only the crop at t. The data pipeline
    therefore always delivers the same tensors, whatever the ablation.

    ``forward`` returns pre-softmax logits keyed by head name in ``self.heads`` order
    (``task.heads`` without the relative heads when ``use_relative=False``).
    """

    def __init__(self, task: TaskSpec, config: ModelConfig | None = None) -> None:
        super().__init__()
        self.task = task
        self.config = config = config or ModelConfig()
        sizes = task.head_sizes()
        coord = {k: sizes[k] for k in task.state_heads if k != "theta"}
        relative = {k: sizes[k] for k in task.relative_heads} if config.use_relative else {}
        self.heads: tuple[str, ...] = tuple(
            h for h in task.heads if config.use_relative or h not in task.relative_heads
        )

        self.coordinate = CoordinateStream(config, coord, relative)
        self.encoder = CropEncoder(config)
        self.orientation = OrientationStream(config, self.coordinate.num_features, sizes["theta"])
        state_dim = self.coordinate.num_features + self.orientation.num_features
        self.action = ActionStream(config, state_dim, sizes["action"])

    # -- inputs ---------------------------------------------------------------------
    input_names: tuple[str, ...] = ("frame", "crops")  # forward's arguments, by name
    aux_heads: tuple[str, ...] = ()  # class outputs that are no task head (sanet.layout)

    def prepare(self, x: Tensor) -> Tensor:
        """Select and augment the channels of a frame (B,C,H,W) or crops (B,T,C,h,w)."""
        if not self.config.use_depth:
            return x[..., :3, :, :]
        if self.config.depth_mask:
            valid = (x[..., 3:4, :, :] > 0).to(x.dtype)  # 1 where the sensor gave a depth
            x = torch.cat([x, valid], dim=-3)
        return x

    def _check_inputs(self, frame: Tensor, crops: Tensor) -> None:
        cfg = self.config
        want_f = (cfg.in_chans, *cfg.frame_size)
        if frame.ndim != 4 or tuple(frame.shape[1:]) != want_f:
            raise ValueError(
                f"frame must be (B, {', '.join(map(str, want_f))}), got {tuple(frame.shape)}"
            )
        want_c = (cfg.in_chans, *cfg.crop_size)
        t_ok = crops.ndim == 5 and (crops.shape[1] == cfg.seq_len or not cfg.use_temporal)
        if not t_ok or tuple(crops.shape[2:]) != want_c:
            raise ValueError(
                f"crops must be (B, {cfg.seq_len}, {', '.join(map(str, want_c))}), got {tuple(crops.shape)}"
            )
        if crops.shape[0] != frame.shape[0]:
            raise ValueError(
                f"frame and crops batch sizes differ: {frame.shape[0]} vs {crops.shape[0]}"
            )

    # -- network --------------------------------------------------------------------
    def forward_features(self, frame: Tensor, crops: Tensor) -> dict[str, Tensor]:
        """Per-stream features before fusion and heads.

        Returns ``coordinate`` (B, fc_dim), ``orientation`` (B, fc_dim) and ``motion``
        (B, C*h*w), the flattened last ConvLSTM state.
        """
        if not (torch.jit.is_tracing() or torch.compiler.is_compiling()):
            self._check_inputs(frame, crops)
        if not self.config.use_temporal:
            crops = crops[:, -1:]  # (B, 1, C, h, w): frame t only
        frame = self.prepare(frame)  # (B, C', H, W)
        crops = self.prepare(crops)  # (B, T, C', h, w)

        f_coord = self.coordinate.forward_features(frame)  # (B, fc_dim)
        enc = self.encoder(crops)  # (B, T, F, h', w'), shared by orientation and action
        f_orient = self.orientation.forward_features(enc)  # (B, fc_dim)
        f_motion = self.action.forward_features(enc)  # (B, F*h''*w'')
        return {"coordinate": f_coord, "orientation": f_orient, "motion": f_motion}

    def forward_head(self, feats: dict[str, Tensor]) -> dict[str, Tensor]:
        """Fuse the stream features and classify every head."""
        f_coord, f_orient = feats["coordinate"], feats["orientation"]
        logits = self.coordinate.forward_head(f_coord)  # X, Y[, Z] and dX, dY[, dZ]
        logits["theta"] = self.orientation.forward_head(f_orient, f_coord)
        logits["action"] = self.action.forward_head(feats["motion"], f_coord, f_orient)
        return {k: logits[k] for k in self.heads}

    def forward(self, frame: Tensor, crops: Tensor) -> dict[str, Tensor]:
        """frame: (B, C, H, W) at t; crops: (B, T, C, h, w) at t-2, t-1, t -> logits."""
        return self.forward_head(self.forward_features(frame, crops))

    def loss(
        self,
        outputs: dict[str, Tensor],
        targets: dict[str, Tensor],
        class_weights: dict[str, Tensor] | None = None,
        logit_offsets: dict[str, Tensor] | None = None,
    ) -> tuple[Tensor, dict[str, float]]:
        """The paper's loss: the sum of per-head cross-entropies (:func:`multitask_loss`)."""
        return multitask_loss(outputs, targets, class_weights, logit_offsets=logit_offsets)

    def num_params(self) -> int:
        return sum(p.numel() for p in self.parameters())
