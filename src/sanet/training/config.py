"""Run configuration: the model, the samples and the optimisation, saved beside every result."""

from __future__ import annotations

import functools
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from sanet.data.geometry import GeometryConfig
from sanet.data.samples import SampleConfig
from sanet.detection.crop import CropConfig
from sanet.model.config import ARCHS, ModelConfig, PlusConfig
from sanet.settings import from_dict

# Input size presets (frame (H, W), crops (H, W)): "paper" is the model's default
# (frame 240x320, crops 100x150 as H x W); "quick" halves both, about 4.5x cheaper to train.
SIZES: dict[str, tuple[tuple[int, int], tuple[int, int]]] = {
    "paper": ((240, 320), (100, 150)),
    "quick": ((120, 160), (50, 75)),
}
# sanet+'s coordinate stream sees a preset's frame average-pooled to about 30 x 40
# (``PlusConfig.frame_pool``: 4 for "quick", 8 for "paper"; why: docs/design/sanet_plus.md).
# Explicit frame sizes keep PlusConfig's default, 1.
PLUS_COORD_FRAME = (30, 40)
CLASS_WEIGHTS = ("none", "inverse")  # TrainConfig.class_weights


def preset_frame_pool(frame_size: tuple[int, int]) -> int:
    """The largest pooling that leaves a preset's frame at least ``PLUS_COORD_FRAME``."""
    return max(1, min(f // c for f, c in zip(frame_size, PLUS_COORD_FRAME, strict=True)))


# The recogniser sanet users run: the paper's streams given the calibration, foreground and
# motion cues (docs/design/sanet_plus.md; figures: the README's Results). The reproduction
# asks for arch="paper" where it measures the paper's.
DEFAULT_ARCH = "sanet+"
# sanet+'s per-step weight-average decay (TrainConfig.ema_decay): softer posteriors, which
# the sequence decoder weighs better (docs/design/training.md).
SANET_PLUS_EMA_DECAY = 0.995


@functools.cache
def cpu_has_bf16() -> bool:
    """True when the CPU computes bfloat16 natively (AVX512-BF16 or AMX-BF16): there, bf16
    autocast with channels-last roughly doubles a training step; elsewhere it is emulated."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return False
    flags = set()
    for line in text.splitlines():
        if line.startswith("flags"):
            flags.update(line.split(":", 1)[1].split())
            break
    return bool(flags & {"avx512_bf16", "amx_bf16"})


def resolve_precision(precision: str, accelerator: str) -> str:
    """``"auto"`` -> ``"bf16-mixed"`` on GPUs and on CPUs with native bf16, else ``"32-true"``."""
    if precision != "auto":
        return precision
    import torch

    if accelerator in ("gpu", "cuda") or (accelerator == "auto" and torch.cuda.is_available()):
        return "bf16-mixed" if torch.cuda.is_bf16_supported() else "16-mixed"
    return "bf16-mixed" if cpu_has_bf16() else "32-true"


@dataclass
class TrainConfig:
    """Optimisation settings.

    Attributes:
        epochs: maximum epochs (early stopping or the budget may end sooner).
        batch_size: samples per step.
        lr, weight_decay: AdamW settings; the learning rate follows a one-cycle schedule
            (warm-up over the first epoch, cosine decay to the planned end, see
            :mod:`sanet.training.schedule`).
        budget_min: wall-clock budget of the run in minutes: after the first epoch, the
            number of epochs is planned to fit it (at most ``epochs``). ``None``: no budget.
        class_weights: ``"none"`` (the paper's plain sum of cross-entropies) or
            ``"inverse"`` (each head's classes weighted by inverse training frequency,
            as in the lab's public port).
        logit_adjust: heads trained with the logit-adjusted loss (Menon et al., ICLR 2021):
            inside the loss only, each of their logits is offset by the log of its class's
            training prior, so the network learns the balanced posterior (the class
            likelihood up to a constant) and no prior pulls a rare class down; the sequence
            decoder then divides no prior out of those heads (the transitions carry it).
        patience: epochs without validation improvement before stopping (0 = never stop early).
        val_fraction: share of the training episodes, in [0, 1), held out for validation:
            early stopping (``patience``) and the best checkpoint by validation accuracy. 0
            (the default): every training episode trains, for the planned epochs, and the
            last epoch is kept (why: ``docs/design/training.md``).
        ema_decay: 0 (off) or the per-step decay of an exponential moving average of the
            weights and batch-norm statistics (Lightning's ``EMAWeightAveraging``); the
            average is what the run keeps, evaluates and saves as its model.
            :meth:`RunConfig.make` sets :data:`SANET_PLUS_EMA_DECAY` for ``sanet+``
            unless given; the paper's network trains without (``docs/design/training.md``).
        augment: RGB-D augmentation on the training samples.
        seed: seeds data order, augmentation and initialisation.
        threads: torch intra-op threads (0 = one per core the process may use).
        accelerator, devices, strategy, num_nodes: passed to the Lightning Trainer
            (e.g. ``"gpu"``, ``4``, ``"ddp"``) for multi-GPU/multi-node data-parallel runs.
        precision: Lightning precision string (``"32-true"``, ``"bf16-mixed"``, ...) or
            ``"auto"``: bf16 mixed precision where the hardware has it natively (see
            :func:`resolve_precision`), fp32 elsewhere.
        channels_last: channels-last memory order for the network and its 4D inputs.
        in_memory: hold the sample cache in RAM during training (else memory-mapped).
        keep_heap: keep freed memory in the process heap while training instead of
            handing each large block back to the OS (see
            :func:`sanet.training.fit.kept_heap`; glibc only, no effect elsewhere): a
            step's activations are allocated afresh every step, and a fresh page costs a
            page fault and a zeroing by the kernel.
    """

    epochs: int = 40
    batch_size: int = 64
    lr: float = 3e-3
    weight_decay: float = 1e-4
    budget_min: float | None = None
    class_weights: str = "none"
    logit_adjust: tuple[str, ...] = ()
    patience: int = 6
    val_fraction: float = 0.0
    ema_decay: float = 0.0
    augment: bool = True
    seed: int = 0
    threads: int = 0
    accelerator: str = "auto"
    devices: int | str = "auto"
    strategy: str = "auto"
    num_nodes: int = 1
    precision: str = "auto"
    channels_last: bool = True
    in_memory: bool = True
    keep_heap: bool = True

    def __post_init__(self) -> None:
        if self.epochs < 1 or self.batch_size < 1:
            raise ValueError(
                f"epochs and batch_size must be >= 1, got {self.epochs}, {self.batch_size}"
            )
        if self.lr <= 0:
            raise ValueError(f"lr must be positive, got {self.lr}")
        if self.budget_min is not None and self.budget_min <= 0:
            raise ValueError(f"budget_min must be positive minutes, got {self.budget_min}")
        if self.class_weights not in CLASS_WEIGHTS:
            raise ValueError(
                f"class_weights must be one of {CLASS_WEIGHTS}, got {self.class_weights!r}"
            )
        self.logit_adjust = tuple(self.logit_adjust)
        if not all(isinstance(h, str) and h for h in self.logit_adjust):
            raise ValueError(f"logit_adjust must name heads, got {self.logit_adjust!r}")
        if self.logit_adjust and self.class_weights != "none":
            raise ValueError(
                "logit_adjust and class_weights 'inverse' both undo the prior: pick one"
            )
        if not 0.0 <= self.val_fraction < 1.0:
            raise ValueError(f"val_fraction must be in [0, 1), got {self.val_fraction}")
        if not 0.0 <= self.ema_decay < 1.0:
            raise ValueError(f"ema_decay must be in [0, 1) (0: off), got {self.ema_decay}")
        if self.patience < 0:
            raise ValueError(f"patience must be >= 0, got {self.patience}")
        if self.threads < 0:
            raise ValueError(f"threads must be >= 0 (0: one per core), got {self.threads}")


@dataclass
class RunConfig:
    """Everything that defines a training run; saved as JSON beside its checkpoints."""

    model: ModelConfig = field(default_factory=ModelConfig)
    sample: SampleConfig = field(default_factory=SampleConfig)
    train: TrainConfig = field(default_factory=TrainConfig)

    def __post_init__(self) -> None:
        m, s = self.model, self.sample
        if tuple(m.frame_size) != tuple(s.frame_size) or tuple(m.crop_size) != tuple(
            s.crop.out_size
        ):
            raise ValueError(
                f"model sizes (frame {m.frame_size}, crop {m.crop_size}) must match the sample sizes "
                f"(frame {s.frame_size}, crop {s.crop.out_size})"
            )
        if m.seq_len != s.num_frames:
            raise ValueError(f"model seq_len {m.seq_len} != sample num_frames {s.num_frames}")
        if m.use_detection != s.use_detection:
            raise ValueError("model.use_detection and sample.use_detection must agree")
        if m.plus is not None and not (m.use_depth and m.use_detection):
            raise ValueError(
                "sanet+ needs depth and detection (its geometry is back-projected from the depth "
                "of the detected expert): the no_depth and no_detection ablations are of the "
                "paper's network (--arch paper)"
            )
        if (m.plus is not None) != s.calibrated:
            raise ValueError(
                "a sanet+ model needs calibrated samples and the paper's model plain ones"
            )
        if m.plus is not None and m.plus.max_depth != s.max_depth:
            raise ValueError(
                f"model plus.max_depth {m.plus.max_depth} != sample max_depth {s.max_depth}"
            )

    def to_dict(self) -> dict[str, Any]:
        return {
            "model": self.model.to_dict(),
            "sample": self.sample.to_dict(),
            "train": asdict(self.train),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RunConfig:
        return from_dict(cls, d)

    @classmethod
    def make(
        cls,
        frame_size: tuple[int, int] | None = None,
        crop_size: tuple[int, int] | None = None,
        ablation: str | None = None,
        boxes: str = "gt",
        size: str = "paper",
        arch: str = DEFAULT_ARCH,
        plus: dict[str, Any] | None = None,
        robot: Any = None,
        **train: Any,
    ) -> RunConfig:
        """A consistent run config for given input sizes and an optional paper ablation.

        Sizes come from the ``size`` preset (:data:`SIZES`) unless given explicitly.
        ``arch`` is ``"paper"`` (the paper's network) or ``"sanet+"`` (with calibrated
        inputs; ``plus`` overrides :class:`~sanet.model.config.PlusConfig` fields; a size
        preset also sets its ``frame_pool``, :func:`preset_frame_pool`).

        ``ablation`` is one of :data:`ABLATIONS`: ``"no_relative"``, ``"no_temporal"``,
        ``"no_depth"``, ``"no_detection"``. ``boxes`` picks the crops' box source
        (``"gt"``, ``"mog2"`` or a trained detector's folder). ``robot`` (the data set's
        :class:`~sanet.robots.RobotSpec`) sets what follows the robot's size where the
        defaults (the default ground robot's) differ: sanet+'s shape-band height
        (:meth:`PlusConfig.shape_height_for`) unless ``plus`` sets it, and a ground robot's
        foreground geometry (:meth:`GeometryConfig.for_ground_robot`).
        """
        if size not in SIZES:
            raise ValueError(f"unknown size {size!r}; known: {', '.join(SIZES)}")
        if arch not in ARCHS:
            raise ValueError(f"unknown arch {arch!r}; known: {', '.join(ARCHS)}")
        if plus and arch != "sanet+":
            raise ValueError("plus settings apply to arch 'sanet+' only")
        if arch == "sanet+" and frame_size is None:
            plus = {"frame_pool": preset_frame_pool(SIZES[size][0]), **(plus or {})}
        geometry = None
        if robot is not None and robot.builtin != "arm":
            if arch == "sanet+" and "shape_height" not in (plus or {}):
                height = PlusConfig.shape_height_for(robot.height)
                if height != PlusConfig().shape_height:
                    plus = {**(plus or {}), "shape_height": height}
            ground = GeometryConfig.for_ground_robot(robot)
            geometry = ground if ground != GeometryConfig() else None
        plus_cfg = PlusConfig(**(plus or {})) if arch == "sanet+" else None
        frame_size = frame_size or SIZES[size][0]
        crop_size = crop_size or SIZES[size][1]
        flags = {
            "use_relative": True,
            "use_temporal": True,
            "use_depth": True,
            "use_detection": True,
        }
        if ablation is not None:
            if ablation not in ABLATIONS:
                raise ValueError(f"unknown ablation {ablation!r}; known: {', '.join(ABLATIONS)}")
            flags[ABLATIONS[ablation]] = False
        model = ModelConfig(
            frame_size=tuple(frame_size), crop_size=tuple(crop_size), plus=plus_cfg, **flags
        )
        sample = SampleConfig(
            frame_size=tuple(frame_size),
            crop=CropConfig(out_size=tuple(crop_size)),
            use_detection=flags["use_detection"],
            boxes=boxes,
            geometry=geometry,
            calibrated=plus_cfg is not None,
            mask_by_depth=plus_cfg is not None,
        )
        if train.get("ema_decay") is None:
            train["ema_decay"] = SANET_PLUS_EMA_DECAY if plus_cfg is not None else 0.0
        return cls(model=model, sample=sample, train=TrainConfig(**train))


# paper Table 3 ablation -> the ModelConfig switch it turns off
ABLATIONS = {
    "no_relative": "use_relative",
    "no_temporal": "use_temporal",
    "no_depth": "use_depth",
    "no_detection": "use_detection",
}
