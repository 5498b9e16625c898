"""Training samples of a recorded data set: a cached index and a ``torch`` Dataset.

Decoding four PNGs per sample every epoch would dominate training on a CPU, so the
samples of a data set are built once (:func:`build_cache`: each frame is decoded
once, masked, cropped and resized by :func:`sanet.data.samples.build_sample`) into
``.npy`` arrays under ``DIR/cache/KEY/`` (memory-mapped when read), with ``KEY`` a
hash of the sample config, the box source and the data's fingerprint
(:func:`sanet.data.fingerprint.data_fingerprint`), so a changed data set (an episode
deleted, added or relabelled) gets a new cache and the superseded one is removed. The
cache is written to ``KEY.partial-PID/`` and renamed into place, so an interrupted build
is simply redone; a failed build removes its folder, and the folders of builds whose
process died (killed) are removed by the next build.

Which boxes cut the crops is a *box source*: ground truth from the labels (default,
for upper bounds and until a detector is trained) or a detector's boxes (see
:mod:`sanet.detection`), so that training sees what inference will see.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import Dataset
from tqdm import tqdm

from sanet import heads as aux_heads
from sanet.data.boxes import BoxSource, gt_boxes
from sanet.data.boxes import box_source as make_box_source
from sanet.data.fingerprint import data_fingerprint
from sanet.data.format import Episode, RecordingSet, atomic_write_json, dumps_json, read_json
from sanet.data.samples import SampleConfig, build_sample, to_tensors
from sanet.layout import NUM_GEOMETRY
from sanet.tasks.spec import TaskSpec

ARRAYS = ("frame_rgb", "frame_depth", "crop_rgb", "crop_depth")
CALIBRATED_ARRAYS = ("frame_fg", "crop_fg", "geometry", "frame_K", "crop_K", "pose")
CACHE_VERSION = 4  # 2: positions.npy and the calibrated arrays; 3: foreground flow; 4: yaws.npy
# (a change of how calibrated samples are cut shows in their key's resolved geometry)
# the rule of `mask_others(own_box=...)`; 2: kept only in the own box; 3: a box inside the
# other's takes the depth of its pixels apart from the other's
DEPTH_MASK_VERSION = 3


def _valid(b: np.ndarray) -> bool:
    return bool(b[0] >= 0 and b[2] > b[0] and b[3] > b[1])


def sample_index(
    episode: Episode, task: TaskSpec, cfg: SampleConfig, boxes: dict[int, np.ndarray]
) -> list[tuple[int, int]]:
    """The (frame, expert) pairs of an episode that make samples.

    A pair qualifies when the frame has ``num_frames - 1`` predecessors, the expert is
    on the grid with every label defined, visible at least ``min_visible`` and its box at
    ``t`` is known.
    """
    pairs = []
    for e in range(episode.num_experts):
        r = episode.rows(e)
        ok = r["visible"] >= cfg.min_visible
        for h in task.heads:
            ok &= r[h] >= 0
        for t in r["frame"][ok]:
            if t >= cfg.num_frames - 1 and _valid(boxes[e][t]):
                pairs.append((int(t), e))
    return sorted(pairs)


def _yaws_at(rows: dict[str, np.ndarray], frames: range) -> list[float]:
    """The expert's labelled yaw at each of ``frames`` (NaN where labels.csv has no row)."""
    j = np.searchsorted(rows["frame"], np.asarray(frames))
    j = np.minimum(j, len(rows["frame"]) - 1)
    hit = rows["frame"][j] == np.asarray(frames)
    return np.where(hit, rows["yaw"][j], np.nan).tolist()


def gt_sample_counts(root: str | os.PathLike, cfg: SampleConfig) -> dict[str, int]:
    """Samples each episode would give with ground-truth boxes: the denominator of the
    end-to-end accuracy of a detector-fed model, whose misses make no sample."""
    rs = RecordingSet(root)
    task = rs.task
    return {ep.name: len(sample_index(ep, task, cfg, gt_boxes(ep))) for ep in rs.episodes()}


def cache_key(
    cfg: SampleConfig, source_name: str, fingerprint: str = "", task: TaskSpec | None = None
) -> str:
    """The cache folder name: a hash of the sample settings, the box source, the data and
    the cache layout version; for calibrated samples of ``task`` also the geometry settings
    they are cut with (the task's defaults where ``cfg.geometry`` is None, so a change of a
    default builds a new cache instead of reusing one cut with the old)."""
    sample = cfg.to_dict()
    key = {
        "sample": sample,
        "boxes": source_name,
        "data": fingerprint,
        "version": CACHE_VERSION,
    }
    if sample["mask_by_depth"]:
        key["depth_mask"] = DEPTH_MASK_VERSION
    else:  # the paper's masking: the keys of caches cut before the switch existed
        del sample["mask_by_depth"]
    if task is not None and cfg.calibrated:
        key["geometry"] = cfg.geometry_for(task).to_dict()
    if not cfg.calibrated or not cfg.depth_resolution:  # no effect: the keys of earlier caches
        del sample["depth_resolution"]
    return hashlib.sha256(dumps_json(key).encode()).hexdigest()[:12]


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    return True


def remove_stale_partials(cache_dir: Path) -> list[Path]:
    """Remove ``*.partial-PID`` build folders whose process is gone (killed mid-build)."""
    removed = []
    for p in cache_dir.glob("*.partial-*"):
        pid = p.name.rpartition("-")[2]
        if pid.isdigit() and int(pid) != os.getpid() and not _pid_alive(int(pid)):
            shutil.rmtree(p, ignore_errors=True)
            removed.append(p)
    return removed


def remove_superseded(cache_dir: Path, current: Path) -> list[Path]:
    """Remove caches of the same sample settings and box source built from older data."""
    info = read_json(current / "index.json")
    removed = []
    for p in cache_dir.iterdir():
        if p == current or not (p / "index.json").is_file():
            continue
        with contextlib.suppress(ValueError, OSError):
            old = read_json(p / "index.json")
            same = (old.get("sample_config"), old.get("box_source")) == (
                info["sample_config"],
                info["box_source"],
            )
            if same and old.get("data_fingerprint") != info["data_fingerprint"]:
                shutil.rmtree(p, ignore_errors=True)
                removed.append(p)
    return removed


def build_cache(
    root: str | os.PathLike,
    cfg: SampleConfig,
    box_source: BoxSource | None = None,
    source_name: str | None = None,
    progress: bool = True,
) -> Path:
    """Build (or find) the sample cache of a data set; returns its folder.

    Without an explicit ``box_source``, the boxes are those ``cfg.boxes`` names.
    """
    if box_source is None:
        if cfg.boxes == "gt":
            box_source, source_name = gt_boxes, "gt"
        else:  # a detector's boxes (detect, track, assign to the labelled experts)
            box_source, source_name = make_box_source(cfg.boxes)
    source_name = source_name or "custom"
    rs = RecordingSet(root)
    fingerprint = data_fingerprint(root)
    final = Path(root) / "cache" / cache_key(cfg, source_name, fingerprint, rs.task)
    if (final / "index.json").exists():
        return final
    # one scratch folder per process: two runs building the same cache at once (say a CV
    # and its ablation started side by side) must not delete each other's half-built files
    tmp = final.with_name(f"{final.name}.partial-{os.getpid()}")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    remove_stale_partials(final.parent)
    try:
        _fill_cache(tmp, rs, cfg, box_source, source_name, fingerprint, progress)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    try:
        os.replace(tmp, final)
    except OSError:
        if not (final / "index.json").exists():
            raise
        shutil.rmtree(tmp)  # another process finished the same cache first: use that one
    remove_superseded(final.parent, final)
    return final


def _fill_cache(
    tmp: Path,
    rs: RecordingSet,
    cfg: SampleConfig,
    box_source: BoxSource,
    source_name: str,
    fingerprint: str,
    progress: bool,
) -> None:
    """Build the cache's arrays and index.json in the scratch folder ``tmp``."""
    root, task = rs.root, rs.task
    episodes = rs.episodes()
    plan = []
    for ei, ep in enumerate(episodes):
        boxes = box_source(ep)
        plan.append((ei, ep, boxes, sample_index(ep, task, cfg, boxes)))
    n = sum(len(p[3]) for p in plan)
    if n == 0:
        raise ValueError(
            f"{root}: no usable samples (no expert visible on the grid with {cfg.num_frames} frames)"
        )
    h, w = cfg.frame_size
    ch, cw = cfg.crop.out_size
    T = cfg.num_frames
    shapes = {
        "frame_rgb": ((n, h, w, 3), np.uint8),
        "frame_depth": ((n, h, w), np.uint16),
        "crop_rgb": ((n, T, ch, cw, 3), np.uint8),
        "crop_depth": ((n, T, ch, cw), np.uint16),
    }
    if cfg.calibrated:
        shapes |= {
            "frame_fg": ((n, h, w), np.uint8),
            "crop_fg": ((n, T, ch, cw), np.uint8),
            "geometry": ((n, T, NUM_GEOMETRY), np.float32),
            "frame_K": ((n, 4), np.float32),
            "crop_K": ((n, 4), np.float32),
            "pose": ((n, 3, 4), np.float32),
        }
    arrays = {
        k: np.lib.format.open_memmap(tmp / f"{k}.npy", mode="w+", dtype=dt, shape=s)
        for k, (s, dt) in shapes.items()
    }
    heads = list(task.heads)
    labels = np.zeros((n, len(heads)), dtype=np.int64)
    meta = np.zeros((n, 3), dtype=np.int64)  # episode, frame, expert
    positions = np.zeros((n, 4), dtype=np.float32)  # x, y, z, yaw of the expert (labels.csv)
    yaws = np.full((n, T), np.nan, dtype=np.float32)  # its yaw at each crop's frame (NaN: none)
    box_arr = np.zeros((n, 4), dtype=np.int64)
    i = 0
    bar = tqdm(total=n, desc="building sample cache", disable=not progress, unit="sample")
    for ei, ep, boxes, pairs in plan:
        if not pairs:
            continue
        bg = ep.background()
        cache: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        rows = {e: ep.rows(e) for e in range(ep.num_experts)}
        for t, e in pairs:
            for k in [k for k in cache if k < t - T + 1]:
                del cache[k]
            frames = []
            for f in range(t - T + 1, t + 1):
                if f not in cache:
                    cache[f] = (ep.rgb(f), ep.depth_mm(f))
                frames.append(cache[f])
            others = [
                [boxes[o][f] for o in boxes if o != e and _valid(boxes[o][f])]
                for f in range(t - T + 1, t + 1)
            ]
            s = build_sample(frames, tuple(boxes[e][t]), others, bg, cfg, ep.camera, task)
            for k in arrays:
                arrays[k][i] = s[k]
            r = rows[e]
            j = int(np.searchsorted(r["frame"], t))
            labels[i] = [r[hd][j] for hd in heads]
            positions[i] = [r[c][j] for c in ("x", "y", "z", "yaw")]
            yaws[i] = _yaws_at(r, range(t - T + 1, t + 1))
            meta[i] = (ei, t, e)
            box_arr[i] = boxes[e][t]
            i += 1
            bar.update()
    bar.close()
    for a in arrays.values():
        a.flush()
    names = list(arrays)
    del arrays
    np.save(tmp / "labels.npy", labels)
    np.save(tmp / "meta.npy", meta)
    np.save(tmp / "boxes.npy", box_arr)
    np.save(tmp / "positions.npy", positions)
    np.save(tmp / "yaws.npy", yaws)
    index = {
        "heads": heads,
        "num_samples": n,
        "episodes": [ep.name for ep in episodes],
        "fps": {ep.name: float(ep.info.get("fps", 0.0)) for ep in episodes},
        "sample_config": cfg.to_dict(),
        "box_source": source_name,
        "task": task.to_dict(),
        "arrays": names,
        "version": CACHE_VERSION,
        "data_fingerprint": fingerprint,
    }
    atomic_write_json(tmp / "index.json", index)


class SampleCache:
    """A built sample cache: memory-mapped, or held in memory with :meth:`to_memory`."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.info = read_json(self.path / "index.json")
        self.heads: list[str] = self.info["heads"]
        self.task = TaskSpec.from_dict(self.info["task"])
        self.config = SampleConfig.from_dict(self.info["sample_config"])
        names = self.info.get("arrays", ARRAYS)
        self.arrays = {k: np.load(self.path / f"{k}.npy", mmap_mode="r") for k in names}
        self.labels = np.load(self.path / "labels.npy")
        self.meta = np.load(self.path / "meta.npy")
        self.boxes = np.load(self.path / "boxes.npy")
        self.positions = np.load(self.path / "positions.npy")
        self.yaws = np.load(self.path / "yaws.npy")  # (N, T) radians, NaN where unknown
        self.fps: dict[str, float] = self.info.get("fps", {})
        self.episode_names: list[str] = self.info["episodes"]
        self.in_memory = False

    def __len__(self) -> int:
        return len(self.labels)

    def to_memory(self) -> SampleCache:
        """Read every array into RAM (compact dtypes, about 60 KB per ``quick`` sample), so a
        training epoch gathers batches with one indexing call instead of page faults."""
        if not self.in_memory:
            self.arrays = {k: np.ascontiguousarray(v) for k, v in self.arrays.items()}
            self.in_memory = True
        return self

    def targets(self, head: str) -> np.ndarray:
        return self.labels[:, self.heads.index(head)]

    @functools.cached_property
    def moving(self) -> np.ndarray:
        """``(N,)`` int64: 1 where the expert moved between ``t-1`` and ``t`` at the speed
        that labels a frame as moving (``task.linear_threshold``, the action labels' own
        test), 0 where it stood still, -1 where the cache has no sample of the same track at
        ``t-1`` (a track's first sample, a missed box) or its episode's frame rate is unknown.
        """
        out = np.full(len(self), -1, np.int64)
        nd = self.task.ndim
        for i, ((ep, _, _), j) in enumerate(zip(self.meta.tolist(), self.previous, strict=True)):
            fps = self.fps.get(self.episode_names[ep], 0.0)
            if j < 0 or fps <= 0:
                continue
            step = self.positions[i, :nd] - self.positions[j, :nd]
            out[i] = int(np.linalg.norm(step) * fps >= self.task.linear_threshold)
        return out

    @functools.cached_property
    def previous(self) -> np.ndarray:
        """``(N,)`` int64: index of the same track's sample at ``t-1``, -1 where the cache has
        none (a track's first sample, a missed box)."""
        at = {tuple(m): i for i, m in enumerate(self.meta.tolist())}  # (episode, frame, expert)
        return np.array([at.get((ep, t - 1, e), -1) for ep, t, e in self.meta.tolist()], np.int64)

    @functools.cached_property
    def prev_action(self) -> np.ndarray:
        """``(N,)`` int64: the action label of the same track's sample at ``t-1`` (the
        ``prev_action`` output's target), -1 where there is none."""
        prev = self.previous
        return np.where(prev >= 0, self.targets("action")[np.maximum(prev, 0)], -1)

    def aux_target(self, name: str) -> np.ndarray:
        """``(N,)`` int64: the target of the auxiliary head ``name`` (:mod:`sanet.heads`)
        of every sample, -1 where unknown; computed once."""
        memo = self.__dict__.setdefault("_aux_targets", {})
        if name not in memo:
            memo[name] = np.asarray(aux_heads.get(name).target(self), np.int64)
        return memo[name]

    def compact(self, i: int | np.ndarray) -> dict[str, np.ndarray]:
        """Compact arrays of one sample, or of a batch when ``i`` is an index array."""
        return {k: np.asarray(v[i]) for k, v in self.arrays.items()}


class Augment:
    """RGB-D augmentation of a batch of network inputs (training only).

    Colour: brightness and contrast jitter (per sample, the same for its frame and crops).
    Depth: multiplicative noise and pixel dropout to 0 (invalid). Crops: a small random
    shift (per sample, the same for its three frames), standing in for detector box jitter.
    Works on ``frame (B, C, H, W)`` and ``crops (B, T, C, h, w)`` with depth as channel 3.
    """

    def __init__(
        self,
        brightness: float = 0.2,
        contrast: float = 0.2,
        depth_noise: float = 0.01,
        depth_dropout: float = 0.02,
        crop_shift: int = 4,
    ):
        self.brightness, self.contrast = brightness, contrast
        self.depth_noise, self.depth_dropout = depth_noise, depth_dropout
        self.crop_shift = crop_shift

    def __call__(
        self, frame: torch.Tensor, crops: torch.Tensor, g: torch.Generator
    ) -> tuple[torch.Tensor, torch.Tensor]:
        n = frame.shape[0]

        def u(a: float) -> torch.Tensor:  # (B,) uniform in [-a, a]
            return torch.empty(n).uniform_(-a, a, generator=g)

        b, c = 1.0 + u(self.brightness), 1.0 + u(self.contrast)

        def colour(x: torch.Tensor) -> torch.Tensor:  # in place, on a copy of the input
            shape = (n,) + (1,) * (x.ndim - 1)
            rgb, d = x[..., :3, :, :], x[..., 3:4, :, :]
            mean = rgb.mean(dim=(-1, -2, -3), keepdim=True)
            rgb.sub_(mean).mul_(c.view(shape)).add_(mean).mul_(b.view(shape)).clamp_(0.0, 1.0)
            noise = 1.0 + self.depth_noise * torch.randn(d.shape, generator=g)
            drop = torch.rand(d.shape, generator=g) < self.depth_dropout
            d.mul_(noise).masked_fill_(drop, 0.0)
            return x

        frame, crops = colour(frame.clone()), colour(crops.clone())
        s = self.crop_shift
        if s > 0:
            shifts = torch.randint(-s, s + 1, (n, 2), generator=g).tolist()
            crops = torch.stack(
                [
                    torch.roll(x, (dy, dx), dims=(-2, -1))
                    for x, (dy, dx) in zip(crops, shifts, strict=True)
                ]
            )
        return frame, crops


class SANetDataset(Dataset):
    """Samples of a cache (optionally a subset), as network inputs and per-head targets.

    ``ds[k]`` gives one sample; a ``DataLoader`` with a batch sampler calls
    :meth:`__getitems__`, which gathers a whole batch from the cache arrays at once,
    converts it with one vectorised :func:`to_tensors` and augments it as a batch (see
    :func:`batch_loader`): on a CPU this is several times faster than per-sample items.
    """

    def __init__(
        self,
        cache: SampleCache,
        indices: np.ndarray | None = None,
        augment: Augment | None = None,
        seed: int = 0,
    ):
        self.cache = cache
        self.indices = np.arange(len(cache)) if indices is None else np.asarray(indices)
        self.augment = augment
        self.seed = seed
        self.epoch = 0  # set by the trainer so augmentation differs per epoch yet is reproducible

    def __len__(self) -> int:
        return len(self.indices)

    def __getitem__(self, k: int) -> dict[str, Any]:
        batch = self.__getitems__([k])
        return {
            "inputs": {n: v[0] for n, v in batch["inputs"].items()},
            "targets": {h: v[0] for h, v in batch["targets"].items()},
            "index": int(batch["index"][0]),
        }

    def __getitems__(self, ks: list[int]) -> dict[str, Any]:
        idx = self.indices[np.asarray(ks, dtype=np.int64)]
        inputs = to_tensors(self.cache.compact(idx), self.cache.config.max_depth)
        if self.augment is not None:
            # one generator per batch, seeded by what the batch holds: reproducible per epoch
            key = hash((self.seed, self.epoch, *idx[:4].tolist(), len(idx))) & 0x7FFFFFFF
            g = torch.Generator().manual_seed(key)
            inputs["frame"], inputs["crops"] = self.augment(inputs["frame"], inputs["crops"], g)
        labels = torch.from_numpy(self.cache.labels[idx])
        targets = {h: labels[:, j] for j, h in enumerate(self.cache.heads)}
        targets["position"] = torch.from_numpy(self.cache.positions[idx, :3])
        targets["yaw"] = torch.from_numpy(self.cache.yaws[idx])
        for h in aux_heads.names():
            targets[h] = torch.from_numpy(self.cache.aux_target(h)[idx])
        return {"inputs": inputs, "targets": targets, "index": torch.from_numpy(idx)}


def _identity(batch: Any) -> Any:
    return batch


def batch_loader(
    ds: SANetDataset,
    batch_size: int,
    shuffle: bool,
    seed: int,
    drop_last: bool = False,
    workers: int = 0,
) -> torch.utils.data.DataLoader:
    """A DataLoader that fetches whole batches through :meth:`SANetDataset.__getitems__`
    (``workers`` > 0: in that many worker processes, kept across epochs)."""
    g = torch.Generator().manual_seed(seed)
    return torch.utils.data.DataLoader(
        ds,
        batch_size=batch_size,
        shuffle=shuffle,
        generator=g,
        num_workers=workers,
        persistent_workers=workers > 0,
        drop_last=drop_last,
        collate_fn=_identity,
    )
