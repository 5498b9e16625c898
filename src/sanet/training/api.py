"""Whole-data-set entry points behind ``sanet train``, ``sanet evaluate`` and ``sanet predict``."""

from __future__ import annotations

import csv
import io
import json
import os
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from sanet import heads as aux_heads
from sanet.data.dataset import SampleCache, build_cache
from sanet.data.format import RecordingSet, atomic_write_json, atomic_write_text
from sanet.decoding import REPORT_DECODE, decode_samples, load_decoder
from sanet.decoding.pose import PoseFilterConfig, smooth_track
from sanet.model.io import load_checkpoint
from sanet.runtime.schema import pose_of
from sanet.training.config import RunConfig
from sanet.training.cv import cache_episodes, episode_indices, stratified_episode_folds
from sanet.training.fit import FitResult, fit, predict
from sanet.training.metrics import score, segment_scores
from sanet.training.report import plot_confusions

POSE_COLUMNS = ("pose_", "velocity_")  # the prefixes of the continuous columns


def train_dataset(
    root: str | os.PathLike,
    run: RunConfig,
    out_dir: str | os.PathLike,
    resume: bool = False,
    progress: bool = True,
) -> FitResult:
    """Train on a whole data set, holding out a stratified share of episodes for validation."""
    cache = SampleCache(build_cache(root, run.sample, progress=progress))
    names, strata, sizes = cache_episodes(root, cache)
    val: list[str] = []
    if run.train.val_fraction > 0 and len(names) >= 2:
        k = min(len(names), max(2, round(1 / run.train.val_fraction)))
        val = stratified_episode_folds(names, strata, sizes, k, run.train.seed)[0]
    train = [n for n in names if n not in val]
    return fit(
        cache,
        episode_indices(cache, train),
        episode_indices(cache, val),
        run,
        out_dir,
        resume=resume,
        progress=progress,
        extra={"data": str(root), "val_episodes": val},
    )


def run_config_of(model_dir: str | os.PathLike) -> RunConfig:
    """The run config a trained model was made with (stored in its config.json)."""
    cfg = json.loads((Path(model_dir) / "config.json").read_text())
    try:
        return RunConfig.from_dict(cfg["extra"]["run"])
    except KeyError:
        raise ValueError(
            f"{model_dir}/config.json: no run config (extra.run); was it saved by sanet train?"
        ) from None


def predict_dataset(
    model_dir: str | os.PathLike,
    root: str | os.PathLike,
    progress: bool = True,
    regressions: tuple[str, ...] = (),
) -> tuple[SampleCache, np.ndarray, dict[str, np.ndarray]]:
    """Class probabilities of a trained model on every sample of a data set (and the
    ``regressions`` it has, see :func:`~sanet.training.fit.predict`)."""
    model, task, _, _ = load_checkpoint(model_dir)
    run = run_config_of(model_dir)
    data_task = RecordingSet(root).task  # checked before the (long) cache build
    if data_task.to_dict() != task.to_dict():
        what = "is" if data_task.name != task.name else "has other settings than"
        raise ValueError(
            f"{root}: the data set's task {data_task.name!r} {what} the model's task "
            f"{task.name!r} ({model_dir}); evaluate a model on data of the task it was trained on"
        )
    cache = SampleCache(build_cache(root, run.sample, progress=progress))
    idx = np.arange(len(cache))
    return cache, idx, predict(model, cache, idx, regressions=regressions)


def track_poses(
    cache: SampleCache,
    idx: np.ndarray,
    regressions: dict[str, np.ndarray],
    probs: dict[str, np.ndarray],
    cfg: PoseFilterConfig | None = None,
) -> list[tuple[dict[str, float], dict[str, float]] | None]:
    """Each sample's pose and velocity (the result schema's ``pose`` and ``velocity``) from
    its expert's whole track in its episode, smoothed (:func:`~sanet.decoding.pose.smooth_track`
    over the samples' regressions, frame times from the episode's rate, one second a frame
    where the data set records none); None for a model without a position output."""
    task = cache.task
    out: list = [None] * len(idx)
    if "position" not in regressions:
        return out
    tracks: dict[tuple[int, int], list[int]] = {}
    for k, i in enumerate(idx):
        ep, _, expert = (int(v) for v in cache.meta[i])
        tracks.setdefault((ep, expert), []).append(k)
    for (ep, _), ks in tracks.items():
        ks.sort(key=lambda k: int(cache.meta[idx[k], 1]))
        fps = cache.fps.get(cache.episode_names[ep], 0.0) or 1.0
        stamps = [int(cache.meta[idx[k], 1]) / fps for k in ks]
        z = [
            pose_of(
                task,
                {r: v[k] for r, v in regressions.items()},
                {h: probs[h][k] for h in ("theta", "action") if h in probs},
            )
            for k in ks
        ]
        est = smooth_track(stamps, z, task.motion_model.heading, task.ndim, cfg)
        for k, e in zip(ks, est, strict=True):
            out[k] = None if e is None else (e.pose(), e.velocity())
    return out


def decode_dataset(
    model_dir: str | os.PathLike,
    cache: SampleCache,
    idx: np.ndarray,
    probs: dict[str, np.ndarray],
    mode: str,
    decoder_settings: dict[str, Any] | None = None,
) -> dict[str, np.ndarray] | None:
    """Sequence-decoded classes of a data set's samples (None for ``mode="none"``), with the
    model's decoder or, given ``decoder_settings``, its tables decoded with those settings
    (:meth:`~sanet.decoding.TransitionModel.with_settings`)."""
    if mode == "none":
        return None
    decoder = load_decoder(model_dir)
    if decoder is None:
        raise FileNotFoundError(
            f"{model_dir}/decoder.json: the model has no decoder (trained before decoding "
            "existed); use --decode none or retrain"
        )
    if decoder_settings:
        decoder = decoder.with_settings(**decoder_settings)
    meta = cache.meta[idx]
    return decode_samples(decoder, probs, meta[:, [0, 2]], meta[:, 1], mode)


def evaluate_model(
    model_dir: str | os.PathLike,
    root: str | os.PathLike,
    out_dir: str | os.PathLike | None = None,
    progress: bool = True,
    decode: str = REPORT_DECODE,
    decoder_settings: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Per-head accuracy, balanced accuracy, per-class recall and confusion matrices of a
    trained model on a data set, raw and (``decode``) sequence-decoded (with the decoder's
    settings changed by ``decoder_settings``, recorded), and the action's segment scores
    (:func:`~sanet.training.metrics.segment_scores`)."""
    if decoder_settings and decode == "none":
        raise ValueError("decoder settings were given but --decode none decodes nothing")
    cache, idx, probs = predict_dataset(model_dir, root, progress)
    task = cache.task
    heads = [h for h in probs if h in cache.heads]  # (not an auxiliary head such as moving)
    y = {h: cache.targets(h)[idx] for h in heads}
    raw_pred = {h: probs[h].argmax(1) for h in heads}
    raw = score(task, y, raw_pred, heads)
    result: dict[str, Any] = {
        "model": str(model_dir),
        "data": str(root),
        "samples": len(idx),
        "accuracy": {h: s.accuracy for h, s in raw.items()},
        "balanced": {h: s.balanced for h, s in raw.items()},
        "scores": {h: asdict(s) for h, s in raw.items()},
        "confusion": {h: s.confusion for h, s in raw.items()},
    }
    decoded = decode_dataset(model_dir, cache, idx, probs, decode, decoder_settings)
    tracks, frames = cache.meta[idx][:, [0, 2]], cache.meta[idx, 1]
    if "action" in y:
        result["segments"] = {
            "raw": segment_scores(y["action"], raw_pred["action"], tracks, frames)
        }
    if decoded is not None:
        dec = score(task, y, decoded, list(decoded))
        result["decode"] = decode
        result["decoder_settings"] = dict(decoder_settings or {})
        result["decoded"] = {h: asdict(s) for h, s in dec.items()}
        if "action" in y:
            result["segments"][decode] = segment_scores(
                y["action"], decoded["action"], tracks, frames
            )
    if out_dir is not None:
        out = Path(out_dir)
        atomic_write_json(out / "evaluation.json", result)
        task = cache.task
        heads = [h for h in (*task.state_heads, "action") if h in result["confusion"]]
        plot_confusions(
            {h: np.asarray(result["confusion"][h]) for h in heads},
            {"theta": list(task.orientations), "action": list(task.actions)},
            out / "confusion.png",
        )
    return result


def write_predictions(
    cache: SampleCache,
    idx: np.ndarray,
    probs: dict[str, np.ndarray],
    path: str | os.PathLike,
    fmt: str = "csv",
    decoded: dict[str, np.ndarray] | None = None,
    poses: list | None = None,
) -> None:
    """Per-sample predictions with class probabilities, as CSV or JSON lines (written
    atomically); ``decoded`` adds a ``<head>_decoded`` column per decoded head, ``poses``
    (:func:`track_poses`) the ``pose_*`` and ``velocity_*`` columns."""
    task = cache.task
    names = {
        "theta": task.orientations,
        "action": task.actions,
        **{h: aux_heads.get(h).classes(task) for h in aux_heads.names()},
    }
    heads = list(probs)
    rows = []
    for k, i in enumerate(idx):
        ep, frame, expert = (int(v) for v in cache.meta[i])
        r: dict[str, Any] = {
            "task": task.name,
            "episode": cache.episode_names[ep],
            "frame": frame,
            "expert": expert,
            "box": [int(v) for v in cache.boxes[i]],
        }
        for h in heads:
            c = int(probs[h][k].argmax())
            r[h] = names[h][c] if h in names else c
            r[f"p_{h}"] = round(float(probs[h][k, c]), 6)
            if fmt == "jsonl":
                r[f"probs_{h}"] = [round(float(v), 6) for v in probs[h][k]]
        for h, v in (decoded or {}).items():
            c = int(v[k])
            r[f"{h}_decoded"] = names[h][c] if h in names else c
        if poses is not None and poses[k] is not None:
            for key, d in zip(("pose", "velocity"), poses[k], strict=True):
                r.update({f"{key}_{n}": round(float(x), 6) for n, x in d.items()})
        rows.append(r)
    if fmt == "jsonl":
        atomic_write_text(path, "".join(json.dumps(r) + "\n" for r in rows))
    elif fmt == "csv":
        buf = io.StringIO()
        dec_cols = [f"{h}_decoded" for h in (decoded or {})]
        dec_cols += list(dict.fromkeys(c for r in rows for c in r if c.startswith(POSE_COLUMNS)))
        cols = (
            ["episode", "frame", "expert", "x1", "y1", "x2", "y2"]
            + [c for h in heads for c in (h, f"p_{h}")]
            + dec_cols
        )
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(cols)
        for r in rows:
            w.writerow(
                [r["episode"], r["frame"], r["expert"], *r["box"]]
                + [r[c] for h in heads for c in (h, f"p_{h}")]
                + [r.get(c, "") for c in dec_cols]
            )
        atomic_write_text(path, buf.getvalue())
    else:
        raise ValueError(f"unknown prediction format {fmt!r}; use 'csv' or 'jsonl'")
