"""Run configuration: the model, the samples and the optimisation, saved beside every result."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from sanet.data.samples import SampleConfig
from sanet.detection.crop import CropConfig
from sanet.model.config import ModelConfig


@dataclass
class TrainConfig:
    """Optimisation settings.

    Attributes:
        epochs: maximum epochs (early stopping may end sooner).
        batch_size: samples per step.
        lr, weight_decay: AdamW settings; the learning rate follows a cosine schedule.
        class_weights: ``"none"`` (the paper's plain sum of cross-entropies) or
            ``"inverse"`` (each head's classes weighted by inverse training frequency,
            as in the lab's public port).
        patience: epochs without validation improvement before stopping (0 = never stop early).
        val_fraction: share of the training episodes held out for validation/early stopping.
        augment: RGB-D augmentation on the training samples.
        seed: seeds data order, augmentation and initialisation.
        threads: torch intra-op threads (0 = leave torch's default).
        accelerator, devices, strategy, num_nodes: passed to the Lightning Trainer
            (e.g. ``"gpu"``, ``4``, ``"ddp"``) for multi-GPU/multi-node data-parallel runs.
        precision: Lightning precision string (``"32-true"``, ``"bf16-mixed"``, ...).
    """

    epochs: int = 8
    batch_size: int = 32
    lr: float = 2e-3
    weight_decay: float = 1e-4
    class_weights: str = "none"
    patience: int = 3
    val_fraction: float = 0.15
    augment: bool = True
    seed: int = 0
    threads: int = 0
    accelerator: str = "auto"
    devices: int | str = "auto"
    strategy: str = "auto"
    num_nodes: int = 1
    precision: str = "32-true"

    def __post_init__(self) -> None:
        if self.epochs < 1 or self.batch_size < 1:
            raise ValueError(
                f"epochs and batch_size must be >= 1, got {self.epochs}, {self.batch_size}"
            )
        if self.lr <= 0:
            raise ValueError(f"lr must be positive, got {self.lr}")
        if self.class_weights not in ("none", "inverse"):
            raise ValueError(
                f"class_weights must be 'none' or 'inverse', got {self.class_weights!r}"
            )
        if not 0.0 <= self.val_fraction < 1.0:
            raise ValueError(f"val_fraction must be in [0, 1), got {self.val_fraction}")
        if self.patience < 0:
            raise ValueError(f"patience must be >= 0, got {self.patience}")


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

    def to_dict(self) -> dict[str, Any]:
        return {
            "model": self.model.to_dict(),
            "sample": self.sample.to_dict(),
            "train": asdict(self.train),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RunConfig:
        return cls(model=ModelConfig.from_dict(d["model"]), sample=SampleConfig.from_dict(d["sample"]),
                   train=TrainConfig(**d["train"]))  # fmt: skip

    @classmethod
    def make(
        cls,
        frame_size: tuple[int, int] = (240, 320),
        crop_size: tuple[int, int] = (100, 150),
        ablation: str | None = None,
        boxes: str = "gt",
        **train: Any,
    ) -> RunConfig:
        """A consistent run config for given input sizes and an optional paper ablation.

        ``ablation`` is one of :data:`ABLATIONS`: ``"no_relative"``, ``"no_temporal"``,
        ``"no_depth"``, ``"no_detection"``. ``boxes`` picks the crops' box source
        (``"gt"``, ``"mog2"`` or a trained detector's folder).
        """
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
        model = ModelConfig(frame_size=tuple(frame_size), crop_size=tuple(crop_size), **flags)
        sample = SampleConfig(frame_size=tuple(frame_size), crop=CropConfig(out_size=tuple(crop_size)),
                              use_detection=flags["use_detection"], boxes=boxes)  # fmt: skip
        return cls(model=model, sample=sample, train=TrainConfig(**train))


# paper Table 3 ablation -> the ModelConfig switch it turns off
ABLATIONS = {
    "no_relative": "use_relative",
    "no_temporal": "use_temporal",
    "no_depth": "use_depth",
    "no_detection": "use_detection",
}
