"""Calibrating and scoring the centroid baseline on the samples SA-Net is scored on.

* **Samples.** A (frame, expert) pair is scored exactly when it is a sample of SA-Net's
  cache for the same :class:`~sanet.data.samples.SampleConfig` (ground-truth boxes):
  pass the :class:`~sanet.data.dataset.SampleCache` itself, or let
  :func:`scoring_samples` rebuild its index with :func:`sanet.data.dataset.sample_index`
  (the same function :func:`~sanet.data.dataset.build_cache` uses) without cutting
  crops. Labels are the episode's own; a sample whose marker was not found is wrong
  on every head, and the detection rate is reported beside the accuracies.
* **Calibration** (:func:`calibrate`) reads the training episodes only. The marker's
  nominal colour comes from the data set's ``meta.json`` (any ``marker_rgb``/
  ``marker_color`` entry of the generator config) or the caller. The rendered marker
  is shaded (its lit top and its sides differ by ~80 levels of ``L``), so its colour is
  not its material's: :func:`refine_centers` takes the training boxes' pixels of the
  marker's hue and clusters them (k-means) into ``shades`` Lab centres, each
  thresholded with the same box (CMVision-style colour classes merged into one
  mask). Then a two-stage grid search
  maximises the mean training accuracy over the state heads and the action: first the
  detection thresholds (``tol_l x tol_ab x min_area``) at default tracking settings,
  then the track settings (``window x surface_offset x move_factor``) at the best
  detection. ``fallback_theta`` is the most frequent training orientation.
* **Cross-validation**: :class:`~sanet.experiments.baselines.methods.CentroidMethod` in
  the CV engine (:mod:`sanet.training.cv`), on SA-Net's folds.
"""

from __future__ import annotations

import itertools
import os
import time
from collections.abc import Iterable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from sanet.data.dataset import SampleCache, gt_boxes, sample_index
from sanet.data.format import Episode, RecordingSet
from sanet.data.samples import SampleConfig
from sanet.experiments.baselines.centroid import (
    CentroidConfig,
    episode_blobs,
    episode_boxes,
    predict_episode,
    predict_from_blobs,
    rgb_to_lab,
)
from sanet.tasks.spec import TaskSpec

Samples = dict[str, np.ndarray]  # episode name -> (m, 2) int64 rows (frame, expert)


@dataclass(frozen=True)
class CalibrationGrid:
    """The values tried by :func:`calibrate` (pixel areas are for 320 x 240 frames).

    Stage 1 tries ``tol_l x tol_ab x min_area`` (27 settings) at the tracking defaults
    of :class:`CentroidConfig`; stage 2 tries ``window x surface_offset x move_factor``
    (27) at the best detection. On the 6-episode typical patrol set (320 x 240, seed 0)
    calibration on all episodes chose Lab centres (55, 148, 156), (88, 157, 168),
    (145, 171, 189), ``tol_l`` 35, ``tol_ab`` 12, ``min_area`` 8, ``window`` 6,
    ``surface_offset`` 0.06, ``move_factor`` 3; the 5 CV folds chose the same up to
    ``tol_ab`` 8 (one fold), ``min_area`` 3 (three) and ``window`` 12 / ``move_factor``
    1.5 (one).
    """

    tol_l: tuple[float, ...] = (20.0, 35.0, 50.0)
    tol_ab: tuple[float, ...] = (5.0, 8.0, 12.0)
    min_area: tuple[int, ...] = (3, 8, 20)
    window: tuple[int, ...] = (3, 6, 12)
    surface_offset: tuple[float, ...] = (0.0, 0.03, 0.06)
    move_factor: tuple[float, ...] = (1.5, 3.0, 5.0)
    refine_center: bool = True
    shades: int = 3  # Lab centres per marker colour (lit top, shaded sides)
    center_stride: int = 5  # every n-th training frame is used to refine the Lab centre

    def __post_init__(self) -> None:
        for name in ("tol_l", "tol_ab", "min_area", "window", "surface_offset", "move_factor"):
            if not getattr(self, name):
                raise ValueError(f"CalibrationGrid.{name} needs at least one value")
        if self.shades < 1:
            raise ValueError(f"shades must be >= 1, got {self.shades}")
        if self.center_stride < 1:
            raise ValueError(f"center_stride must be >= 1, got {self.center_stride}")


def marker_colors(meta: dict[str, Any]) -> list[tuple[float, float, float]]:
    """Marker colour(s) as 0..255 RGB found in a data set's meta.json (``[]`` if none)."""
    found: list[Any] = []

    def walk(o: Any) -> None:
        if isinstance(o, dict):
            for k, v in o.items():
                key = str(k).lower()
                if "marker" in key and ("rgb" in key or "colo" in key):
                    found.append(v)
                else:
                    walk(v)
        elif isinstance(o, list):
            for v in o:
                walk(v)

    walk(meta)
    out = []
    for v in found:
        arr = np.asarray(v, dtype=np.float64)
        for c in arr.reshape(-1, arr.shape[-1]) if arr.ndim and arr.shape[-1] in (3, 4) else []:
            c = c[:3] * (255.0 if c[:3].max() <= 1.0 else 1.0)
            out.append(tuple(float(x) for x in c))
    return list(dict.fromkeys(out))


def scoring_samples(
    root: str | os.PathLike, cache: SampleCache | None = None, sample: SampleConfig | None = None
) -> Samples:
    """The (frame, expert) pairs SA-Net is scored on, per episode name."""
    if cache is not None:
        return {
            n: cache.meta[cache.meta[:, 0] == i][:, 1:].astype(np.int64)
            for i, n in enumerate(cache.episode_names)
        }
    rs = RecordingSet(root)
    task, cfg = rs.task, sample or SampleConfig()
    out = {}
    for ep in rs.episodes():
        pairs = sample_index(ep, task, cfg, gt_boxes(ep))
        out[ep.name] = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    return out


def _episode(root: str | os.PathLike, name: str) -> Episode:
    return Episode(Path(root) / "episodes" / name)


def score(
    task: TaskSpec,
    preds: dict[str, dict[str, np.ndarray]],
    episodes: dict[str, Episode],
    samples: Samples,
) -> dict[str, Any]:
    """Accuracy per head and detection rate of predictions on the samples of ``preds``' episodes."""
    heads = (*task.state_heads, "action")
    hits = dict.fromkeys(heads, 0)
    found = n = 0
    for name, p in preds.items():
        pairs = samples.get(name, np.zeros((0, 2), np.int64))
        if not len(pairs):
            continue
        f, e = pairs[:, 0], pairs[:, 1]
        lab = episodes[name].labels
        table = {h: np.full(p["detected"].shape, -2, np.int64) for h in heads}
        for h in heads:
            table[h][lab["frame"], lab["expert"]] = lab[h]
        for h in heads:
            hits[h] += int(np.sum(p[h][f, e] == table[h][f, e]))
        found += int(np.sum(p["detected"][f, e]))
        n += len(pairs)
    acc = {h: hits[h] / n if n else float("nan") for h in heads}
    return {"accuracy": acc, "detection_rate": found / n if n else float("nan"), "num_samples": n}


def _objective(result: dict[str, Any]) -> float:
    return float(np.mean(list(result["accuracy"].values())))


def refine_centers(
    episodes: Iterable[Episode],
    nominal: list[tuple[float, float, float]],
    shades: int,
    stride: int,
    hue_tol_deg: float = 12.0,
    min_chroma: float = 0.3,
) -> tuple[tuple[float, float, float], ...]:
    """Lab centres of the rendered marker, ``shades`` per nominal colour (0..255 RGB).

    Marker pixels are those inside the experts' ground-truth boxes whose hue (angle in the
    ``a, b`` plane) is within ``hue_tol_deg`` of the nominal colour's and whose chroma is at
    least ``min_chroma`` of its: shading changes lightness and chroma, hardly the hue.
    Their ``shades`` k-means centres in Lab (lit top, shaded sides) are the centres. A colour
    with fewer than 20 such pixels keeps its nominal Lab.
    """
    nom = [rgb_to_lab(np.array(c, dtype=np.uint8)).astype(np.float64) for c in nominal]
    picked: list[list[np.ndarray]] = [[] for _ in nom]
    for ep in episodes:
        boxes = episode_boxes(ep)
        for f in range(0, ep.num_frames, stride):
            bs = boxes[f][boxes[f][:, 0] >= 0]
            if not len(bs):
                continue
            lab = rgb_to_lab(ep.rgb(f))
            for x1, y1, x2, y2 in bs:
                px = lab[y1:y2, x1:x2].reshape(-1, 3).astype(np.float64)
                a, b = px[:, 1] - 128, px[:, 2] - 128
                for i, c in enumerate(nom):
                    ca, cb = c[1] - 128, c[2] - 128
                    dh = np.degrees(np.angle(np.exp(1j * (np.arctan2(b, a) - np.arctan2(cb, ca)))))
                    ok = (np.abs(dh) <= hue_tol_deg) & (
                        np.hypot(a, b) >= min_chroma * np.hypot(ca, cb)
                    )
                    picked[i].append(px[ok])
    out: list[tuple[float, float, float]] = []
    for c, p in zip(nom, picked, strict=True):
        p = np.concatenate(p) if p else np.zeros((0, 3))
        if len(p) < 20:
            out.append(tuple(float(v) for v in c))
            continue
        # k-means in Lab (seeded); the shades lie along a line from dark sides to lit top
        cv2.setRNGSeed(0)
        sub = p[np.random.default_rng(0).permutation(len(p))[:50_000]].astype(np.float32)
        k = min(shades, len(sub))
        crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 0.1)
        _, _, cent = cv2.kmeans(sub, k, None, crit, 3, cv2.KMEANS_PP_CENTERS)
        out.extend(tuple(float(round(v, 1)) for v in c) for c in sorted(cent.tolist()))
    return tuple(out)


def calibrate(
    root: str | os.PathLike,
    train_episodes: list[str],
    grid: CalibrationGrid | None = None,
    samples: Samples | None = None,
    marker_rgb: list[tuple[float, float, float]] | None = None,
    base: CentroidConfig | None = None,
) -> CentroidConfig:
    """Thresholds maximising the mean training accuracy; reads ``train_episodes`` only.

    ``samples`` are the scored pairs (default: :func:`scoring_samples` of the default
    SampleConfig, restricted to the training episodes); ``marker_rgb`` (0..255) overrides
    the colour from meta.json.
    """
    t0 = time.time()
    grid, base = grid or CalibrationGrid(), base or CentroidConfig()
    rs = RecordingSet(root)
    task = rs.task
    nominal = marker_rgb or marker_colors(rs.meta)
    if not nominal:
        raise ValueError(f"{root}: meta.json names no marker colour; pass marker_rgb")
    if not train_episodes:
        raise ValueError("calibration needs at least one training episode")
    eps = {n: _episode(root, n) for n in train_episodes}
    if samples is None:
        sc = SampleConfig()
        samples = {
            n: np.asarray(sample_index(ep, task, sc, gt_boxes(ep)), np.int64).reshape(-1, 2)
            for n, ep in eps.items()
        }
    samples = {n: samples[n] for n in train_episodes if n in samples}
    if grid.refine_center:
        centres = refine_centers(eps.values(), nominal, grid.shades, grid.center_stride)
    else:
        centres = tuple(tuple(float(v) for v in rgb_to_lab(np.array(c, np.uint8))) for c in nominal)
    theta = np.concatenate([eps[n].labels["theta"][eps[n].labels["theta"] >= 0] for n in eps])
    base = base.with_(
        lab_centers=centres,
        min_area=1,
        fallback_theta=int(np.bincount(theta).argmax()) if len(theta) else 0,
    )
    det = [base.with_(tol_l=a, tol_ab=b) for a, b in itertools.product(grid.tol_l, grid.tol_ab)]
    blobs = {n: episode_blobs(ep, det) for n, ep in eps.items()}  # [config][frame]

    def run(i: int, cfg: CentroidConfig) -> dict[str, Any]:
        preds = {n: predict_from_blobs(ep, task, cfg, blobs[n][i]) for n, ep in eps.items()}
        return score(task, preds, eps, samples)

    best: tuple[float, int, CentroidConfig, dict[str, Any]] | None = None
    for i, d in enumerate(det):  # stage 1: detection thresholds
        for a in grid.min_area:
            cfg = d.with_(min_area=a)
            r = run(i, cfg)
            if best is None or _objective(r) > best[0]:
                best = (_objective(r), i, cfg, r)
    assert best is not None
    _, i, cfg1, _ = best
    for w, o, m in itertools.product(grid.window, grid.surface_offset, grid.move_factor):
        cfg = cfg1.with_(window=w, surface_offset=o, move_factor=m)  # stage 2: the track
        r = run(i, cfg)
        if _objective(r) > best[0]:
            best = (_objective(r), i, cfg, r)
    _, _, cfg, r = best
    info = {
        "train_episodes": sorted(train_episodes),
        "train_accuracy": r["accuracy"],
        "train_detection_rate": r["detection_rate"],
        "train_samples": r["num_samples"],
        "nominal_rgb": [list(c) for c in nominal],
        "grid": asdict(grid),
        "seconds": time.time() - t0,
    }
    return cfg.with_(info=info)


def evaluate_centroid(
    root: str | os.PathLike,
    cfg: CentroidConfig,
    episodes: list[str] | None = None,
    samples: Samples | None = None,
) -> dict[str, Any]:
    """Accuracy per head and detection rate of a calibrated config on episodes of a data set.

    For robustness tests: calibrate on one data set (typical), evaluate on held-out
    episodes of another (noise, occlusion). ``episodes`` defaults to all of them.
    """
    rs = RecordingSet(root)
    task = rs.task
    names = episodes if episodes is not None else [p.name for p in rs.episode_paths]
    samples = samples if samples is not None else scoring_samples(root)
    eps = {n: _episode(root, n) for n in names}
    preds = {
        n: predict_from_blobs(ep, task, cfg, episode_blobs(ep, [cfg])[0]) for n, ep in eps.items()
    }
    return score(task, preds, eps, samples)


def centroid_reference(
    root: str | os.PathLike, train_episodes: list[str], grid: CalibrationGrid | None = None
):
    """The centroid method calibrated on ``train_episodes`` of ``root``, as a reference for
    the live pose scores (:func:`sanet.training.live.evaluate_live`): ``("centroid",
    episode -> (F, K, 3) world positions)``, NaN where it found no marker; None when the
    data set names no marker colour (a world without the marker, e.g. the arm)."""
    rs = RecordingSet(root)
    if not marker_colors(rs.meta) or not train_episodes:
        return None
    cfg = calibrate(root, train_episodes, grid)
    task = rs.task
    return "centroid", lambda ep: predict_episode(ep, task, cfg)["position"]
