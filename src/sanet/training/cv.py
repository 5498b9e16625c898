"""The cross-validation engine: one fold plan, one loop, one scorer, for every method.

**Splits** (:func:`plan_folds`), all over the samples of one sample cache:

* ``episode`` (default): every episode lies wholly in one fold. Consecutive frames of a
  recording are near-identical, so a frame split puts almost the same image on both
  sides and measures memory, not recognition. Folds are *stratified* by the episode's
  vantage point and scenario: episodes of each stratum are dealt out in turn (in a seeded
  shuffle), each to the fold that holds the fewest samples among the folds with the
  fewest episodes of that stratum.
* ``frame``: the paper's protocol (Section 4.2): samples, stratified by their
  (theta, action) class, dealt into k folds regardless of episode.
* ``vantage``: leave one vantage point out: one fold per vantage point of the data set
  (``folds`` is ignored), trained on the others.
* ``appearance``: leave one hallway appearance out (episodes record theirs), one fold
  per appearance.

Inside each training part a stratified ``val_fraction`` of the episodes (of the
samples, for the frame split) is held out for validation (early stopping, best
checkpoint) where the run asks for one (the default, 0, trains on all of it and keeps the
last epoch); the test fold is never looked at during training.

**Methods** plug in as a :class:`Method`: ``run_fold(fold, out_dir) -> FoldOutput``
(class probabilities or hard labels for the fold's test samples). SA-Net is
:class:`SANetMethod`; the baselines live in :mod:`sanet.experiments.baselines`.

**Results accumulate per fold**: each fold's scores go to ``OUT/foldK/result.json`` as
soon as the fold ends; a later call finds them and runs only the missing folds, and
``cv.json``/``report.md`` are rebuilt from every fold present, stating which are missing.
``OUT/cv_config.json`` pins what the folder holds (method, run config, split, seed): a
call with another configuration is refused instead of mixing results.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from sanet.data.dataset import SampleCache, build_cache, gt_sample_counts
from sanet.data.format import RecordingSet, atomic_write_json, dumps_json, read_json
from sanet.decoding import DECODE_MODES, TransitionModel, decode_samples
from sanet.training.config import RunConfig
from sanet.training.live import LiveConfig, Reference, evaluate_live
from sanet.training.metrics import score, segment_scores, summarize_folds
from sanet.training.outdir import read_back_run

SPLITS = ("episode", "frame", "vantage", "appearance")
SPLIT_TEXT = {
    "episode": "stratified by vantage/scenario, split by episode",
    "frame": "stratified by (theta, action) class, split by frame (the paper's protocol)",
    "vantage": "leave one vantage point out (train on the others)",
    "appearance": "leave one hallway appearance out (train on the others)",
}

#: the training episodes' names -> a reference method for the live pose scores
ReferenceFactory = Callable[[list[str]], Reference]


# -- fold plans -------------------------------------------------------------------------
def episode_strata(root: str | os.PathLike) -> dict[str, str]:
    """Stratum (``vantage/scenario``) of each episode of a data set, by episode name."""
    out = {}
    for ep in RecordingSet(root).episodes():
        out[ep.name] = f"{ep.camera.vantage or '?'}/{ep.info.get('scenario', 'typical')}"
    return out


def episode_groups(root: str | os.PathLike, key: str) -> dict[str, str]:
    """Group of each episode for a leave-one-group-out split (``vantage`` or ``appearance``)."""
    out = {}
    for ep in RecordingSet(root).episodes():
        if key == "vantage":
            out[ep.name] = ep.camera.vantage or "?"
        else:
            value = ep.info.get("appearance")
            if value is None:
                raise ValueError(
                    f"{ep.path}/episode.json: no 'appearance' recorded; generate the data set with "
                    "--set appearance_seed=[a,b,...] to split by hallway appearance"
                )
            out[ep.name] = str(value)
    return out


def stratified_episode_folds(
    episodes: list[str], strata: dict[str, str], sizes: dict[str, int], k: int, seed: int = 0
) -> list[list[str]]:
    """Deal episodes into ``k`` folds, balanced per stratum and by sample count."""
    if k < 2:
        raise ValueError(f"need at least 2 folds, got {k}")
    if len(episodes) < k:
        raise ValueError(
            f"{len(episodes)} episodes cannot fill {k} folds split by episode; generate more episodes"
        )
    rng = np.random.default_rng(seed)
    folds: list[list[str]] = [[] for _ in range(k)]
    load = np.zeros(k)
    by_stratum: dict[str, list[str]] = {}
    for e in sorted(episodes):
        by_stratum.setdefault(strata.get(e, "?"), []).append(e)
    for s in sorted(by_stratum):
        eps = list(by_stratum[s])
        rng.shuffle(eps)
        count = np.zeros(k)
        for e in eps:
            cand = np.flatnonzero(count == count.min())
            f = int(cand[np.argmin(load[cand])])
            folds[f].append(e)
            count[f] += 1
            load[f] += sizes.get(e, 0)
    return [sorted(f) for f in folds]


def stratified_sample_folds(strata: np.ndarray, k: int, seed: int = 0) -> list[np.ndarray]:
    """Deal sample indices into ``k`` folds, each stratum in turn (seeded shuffle)."""
    if len(strata) < k:
        raise ValueError(f"{len(strata)} samples cannot fill {k} folds")
    rng = np.random.default_rng(seed)
    folds: list[list[int]] = [[] for _ in range(k)]
    start = 0
    for s in np.unique(strata):
        idx = np.flatnonzero(strata == s)
        rng.shuffle(idx)
        for j, i in enumerate(idx):
            folds[(start + j) % k].append(int(i))
        start += len(idx)  # the next stratum starts where this one ended: folds stay even
    return [np.sort(np.asarray(f, dtype=np.int64)) for f in folds]


def fold_plan(
    names: list[str],
    strata: dict[str, str],
    sizes: dict[str, int],
    folds: int,
    seed: int,
    val_fraction: float,
) -> list[tuple[list[str], list[str], list[str]]]:
    """(train, validation, test) episode names of every fold of the episode split."""
    split = stratified_episode_folds(names, strata, sizes, folds, seed)
    return [_with_val(f, split, names, strata, sizes, seed, val_fraction) for f in range(folds)]


def _with_val(f, split, names, strata, sizes, seed, val_fraction):
    test_eps = split[f]
    train_eps = [n for n in names if n not in set(test_eps)]
    val_eps: list[str] = []
    if val_fraction > 0 and len(train_eps) >= 2:
        kv = max(2, round(1 / val_fraction))
        val_eps = stratified_episode_folds(
            train_eps, strata, sizes, min(kv, len(train_eps)), seed + f
        )[0]
        train_eps = [n for n in train_eps if n not in val_eps]
    return sorted(train_eps), val_eps, sorted(test_eps)


@dataclass
class Fold:
    """One fold: sample indices of the cache and the episodes they come from."""

    index: int
    name: str
    train: np.ndarray
    val: np.ndarray
    test: np.ndarray
    train_episodes: list[str]
    val_episodes: list[str]
    test_episodes: list[str]


def cache_episodes(
    root: str | os.PathLike, cache: SampleCache
) -> tuple[list[str], dict[str, str], dict[str, int]]:
    """Episode names of a cache with their strata and sample counts (the inputs of :func:`fold_plan`)."""
    strata = episode_strata(root)
    names = [n for n in cache.episode_names if n in strata]
    sizes = {n: int(np.sum(cache.meta[:, 0] == cache.episode_names.index(n))) for n in names}
    return names, strata, sizes


def episode_indices(cache: SampleCache, names: list[str]) -> np.ndarray:
    ids = [cache.episode_names.index(n) for n in names]
    return np.flatnonzero(np.isin(cache.meta[:, 0], ids))


def plan_folds(
    root: str | os.PathLike,
    cache: SampleCache,
    split: str = "episode",
    folds: int = 5,
    seed: int = 0,
    val_fraction: float = 0.15,
) -> list[Fold]:
    """The folds of a split (see the module docstring); the one plan every method shares."""
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; known: {', '.join(SPLITS)}")
    names, strata, sizes = cache_episodes(root, cache)
    if split == "frame":
        return _frame_folds(cache, names, folds, seed, val_fraction)
    if split == "episode":
        plans = fold_plan(names, strata, sizes, folds, seed, val_fraction)
        labels = [f"fold {f}" for f in range(folds)]
    else:
        groups = episode_groups(root, split)
        values = sorted({groups[n] for n in names})
        if len(values) < 2:
            raise ValueError(
                f"{root}: split {split!r} needs episodes of 2 or more {split}s, got {values}"
            )
        split_eps = [[n for n in names if groups[n] == v] for v in values]
        plans = [
            _with_val(f, split_eps, names, strata, sizes, seed, val_fraction)
            for f in range(len(values))
        ]
        labels = [f"{split} {v}" for v in values]
    return [
        Fold(f, labels[f], *(episode_indices(cache, e) for e in plan), *plan)
        for f, plan in enumerate(plans)
    ]


def _frame_folds(cache: SampleCache, names: list[str], k: int, seed: int, val_fraction: float):
    joint = cache.targets("theta") * 1000 + cache.targets("action")
    split = stratified_sample_folds(joint, k, seed)
    out = []
    for f, test in enumerate(split):
        rest = np.sort(np.concatenate([s for g, s in enumerate(split) if g != f]))
        val = np.zeros(0, np.int64)
        if val_fraction > 0:
            kv = max(2, round(1 / val_fraction))
            val = rest[stratified_sample_folds(joint[rest], kv, seed + f)[0]]
            rest = np.setdiff1d(rest, val)
        eps = [
            sorted({cache.episode_names[i] for i in cache.meta[s, 0]}) for s in (rest, val, test)
        ]
        out.append(Fold(f, f"fold {f}", rest, val, test, *eps))
    return out


# -- methods and scores -----------------------------------------------------------------
@dataclass
class FoldOutput:
    """What a method gives for a fold's test samples (in ``fold.test`` order).

    ``probs``: head -> ``(n, classes)``; or ``labels``: head -> ``(n,)`` with -1 for "no
    answer" (always wrong). ``decoder``: a transition model fitted on the training labels,
    when the method's probabilities are to be sequence-decoded. ``info``: free-form
    (epochs, timings, learning curves).
    """

    probs: dict[str, np.ndarray] | None = None
    labels: dict[str, np.ndarray] | None = None
    decoder: TransitionModel | None = None
    info: dict[str, Any] = field(default_factory=dict)
    model_dir: Path | None = None  # a trained model the runtime can run (the live row)

    def predicted(self) -> dict[str, np.ndarray]:
        if self.labels is not None:
            return self.labels
        return {h: p.argmax(1) for h, p in (self.probs or {}).items()}


class Method(Protocol):
    """A recogniser the CV engine can train and test on one fold."""

    label: str

    def config(self) -> dict[str, Any]: ...

    def run_fold(self, cache: SampleCache, fold: Fold, out_dir: Path) -> FoldOutput: ...


class SANetMethod:
    """SA-Net (either architecture) trained by :func:`sanet.training.fit.fit` per fold."""

    def __init__(self, run: RunConfig, label: str | None = None, progress: bool = False):
        self.run = run
        self.label = label or ("SA-Net" if run.model.arch == "paper" else "sanet+")
        self.progress = progress

    def config(self) -> dict[str, Any]:
        return {"method": "sanet", "run": self.run.to_dict()}

    def run_fold(self, cache: SampleCache, fold: Fold, out_dir: Path) -> FoldOutput:
        from sanet.training.fit import fit, predict

        fr = fit(  # an interrupted fold continues from its last epoch's checkpoint
            cache,
            fold.train,
            fold.val,
            self.run,
            out_dir,
            resume=True,
            progress=self.progress,
            extra={
                "fold": fold.index,
                "test_episodes": fold.test_episodes,
                "val_episodes": fold.val_episodes,
            },
        )
        probs = predict(fr.model, cache, fold.test)
        np.savez_compressed(
            out_dir / "test_predictions.npz",
            indices=fold.test,
            **{f"prob_{h}": p for h, p in probs.items()},
        )
        info = {
            k: fr.info[k]
            for k in (
                "epochs_run",
                "planned_epochs",
                "best_epoch",
                "stopped_by",
                "train_seconds",
                "seconds_per_epoch",
                "precision",
            )
        }
        info["curves"] = learning_curves(fr.history)
        return FoldOutput(probs=probs, decoder=fr.decoder, info=info, model_dir=fr.model_dir)


def learning_curves(history: list[dict[str, float]]) -> dict[str, list[float | None]]:
    """Per epoch: ``train/acc_<head>``, ``val/acc_<head>``, losses (None where not logged)."""
    by_epoch: dict[int, dict[str, float]] = {}
    for row in history:
        if "epoch" in row:
            by_epoch.setdefault(int(row["epoch"]), {}).update(
                {k: v for k, v in row.items() if k.startswith(("train/", "val/"))}
            )
    keys = sorted({k for r in by_epoch.values() for k in r})
    epochs = sorted(by_epoch)
    return {"epoch": epochs, **{k: [by_epoch[e].get(k) for e in epochs] for k in keys}}


def score_fold(
    cache: SampleCache, fold: Fold, output: FoldOutput, decode: Sequence[str], lag: int = 2
) -> dict[str, Any]:
    """Per-head scores of a fold's output, raw and, with a decoder, sequence-decoded."""
    task = cache.task
    heads = [h for h in (*task.state_heads, "action", *task.relative_heads)]
    y = {h: cache.targets(h)[fold.test] for h in heads}
    pred = output.predicted()
    result: dict[str, Any] = {
        "fold": fold.index,
        "name": fold.name,
        "test_episodes": fold.test_episodes,
        "val_episodes": fold.val_episodes,
        "train_samples": len(fold.train),
        "val_samples": len(fold.val),
        "test_samples": len(fold.test),
        "scores": {h: asdict(s) for h, s in score(task, y, pred, heads).items()},
        "info": output.info,
    }
    result["accuracy"] = {h: s["accuracy"] for h, s in result["scores"].items()}
    tracks = cache.meta[fold.test][:, [0, 2]]
    frames = cache.meta[fold.test, 1]
    # the action's segments, raw and decoded (what a trajectory's consumer sees)
    segments = {"raw": pred} if "action" in pred else {}
    if output.probs is not None and output.decoder is not None and decode:
        result["decoded"] = {}
        for mode in decode:
            lab = decode_samples(output.decoder, output.probs, tracks, frames, mode, lag)
            s = score(task, y, lab, list(lab))
            result["decoded"][mode] = {h: asdict(v) for h, v in s.items()}
            segments[mode] = lab
    result["segments"] = {
        m: segment_scores(y["action"], lab["action"], tracks, frames) for m, lab in segments.items()
    }
    return result


# -- the loop ---------------------------------------------------------------------------
@dataclass
class CVResult:
    folds: list[dict[str, Any]]
    summary: dict[str, dict[str, float]]
    summary_balanced: dict[str, dict[str, float]]
    summary_decoded: dict[str, dict[str, dict[str, float]]]
    missing: list[int]
    path: Path


def run_cv(
    root: str | os.PathLike,
    cache: SampleCache,
    method: Method,
    folds: list[Fold],
    out_dir: str | os.PathLike,
    only_folds: Sequence[int] | None = None,
    decode: Sequence[str] = DECODE_MODES[1:],
    split: str = "episode",
    seed: int = 0,
    end_to_end: dict[str, int] | None = None,
    live: LiveConfig | None = None,
    live_reference: ReferenceFactory | None = None,
) -> CVResult:
    """Train and test ``method`` on ``folds`` (or ``only_folds`` of them) into ``out_dir``.

    ``end_to_end``: test samples each episode would have with ground-truth boxes (detector
    boxes make no sample for a missed expert; the end-to-end rows count those wrong).
    ``live``: also stream each fold's test episodes through the runtime with the fold's
    model and score them end to end (:func:`~sanet.training.live.evaluate_live`; splits
    that hold whole episodes out, for methods that leave a model the runtime runs);
    ``live_reference``: training episodes -> the reference method its pose scores compare
    with (e.g. the centroid method calibrated on them).
    """
    out = Path(out_dir)
    known = [f.index for f in folds]
    if only_folds is not None:
        bad = sorted(set(only_folds) - set(known))
        if bad:
            raise ValueError(f"--only-folds {bad}: this split has folds {known}")
    pinned = {
        "config": method.config(),
        "label": method.label,
        "split": split,
        "seed": seed,
        "fold_indices": known,
        "data": str(Path(root).resolve()),
        "cache": cache.path.name,
    }
    _pin(out, pinned)
    for fold in folds:
        if only_folds is not None and fold.index not in only_folds:
            continue
        path = out / f"fold{fold.index}" / "result.json"
        if path.exists():
            continue  # done by an earlier call into the same folder
        t0 = time.time()
        (out / f"fold{fold.index}").mkdir(parents=True, exist_ok=True)
        output = method.run_fold(cache, fold, out / f"fold{fold.index}")
        result = score_fold(cache, fold, output, decode)
        result["seconds"] = time.time() - t0
        if live is not None and output.model_dir is not None and split != "frame":
            t1 = time.time()
            ref = live_reference(fold.train_episodes) if live_reference else None
            result["live"] = evaluate_live(
                output.model_dir, root, fold.test_episodes, live, reference=ref
            )
            result["live"]["seconds"] = time.time() - t1
        if end_to_end is not None:
            n_gt = sum(end_to_end.get(e, 0) for e in fold.test_episodes)
            result["gt_test_samples"] = n_gt
            result["accuracy_end_to_end"] = {
                h: a * len(fold.test) / n_gt if n_gt else float("nan")
                for h, a in result["accuracy"].items()
            }
        atomic_write_json(path, result)
    return collect(out, cache, method.label, split, known)


def _pin(out: Path, pinned: dict[str, Any]) -> None:
    path = out / "cv_config.json"
    if path.exists():
        old = read_json(path)
        with contextlib.suppress(AttributeError, KeyError, TypeError):  # (settings added since)
            if old["config"]["method"] == "sanet":
                old["config"]["run"] = read_back_run(old["config"]["run"])
        if dumps_json(old) != dumps_json(pinned):
            diff = sorted(k for k in pinned if dumps_json(old.get(k)) != dumps_json(pinned[k]))
            raise ValueError(
                f"{out}: holds a cross-validation with another {', '.join(diff)}; "
                "use another --out (its results are kept)"
            )
    elif out.exists() and any(p.name != "sanet-run.json" for p in out.iterdir()):
        raise FileExistsError(
            f"{out}: exists, is not empty and is not a cross-validation folder; use another --out"
        )
    atomic_write_json(path, pinned)


def collect(out: Path, cache: SampleCache, label: str, split: str, known: list[int]) -> CVResult:
    """Rebuild ``cv.json`` from every ``foldK/result.json`` present."""
    folds = []
    for k in known:
        p = out / f"fold{k}" / "result.json"
        if p.exists():
            folds.append(read_json(p))
    missing = [k for k in known if k not in {f["fold"] for f in folds}]

    def summ(key: str, mode: str | None = None) -> dict[str, dict[str, float]]:
        rows = []
        for f in folds:
            src = f["scores"] if mode is None else f.get("decoded", {}).get(mode)
            if src is not None:
                rows.append({h: s[key] for h, s in src.items()})
        return summarize_folds(rows)

    modes = sorted({m for f in folds for m in f.get("decoded", {})})
    result = CVResult(
        folds=folds,
        summary=summ("accuracy"),
        summary_balanced=summ("balanced"),
        summary_decoded={m: summ("accuracy", m) for m in modes},
        missing=missing,
        path=out / "cv.json",
    )
    doc = {
        "label": label,
        "split": split,
        "split_text": SPLIT_TEXT[split],
        "folds": folds,
        "missing_folds": missing,
        "summary": result.summary,
        "summary_balanced": result.summary_balanced,
        "summary_decoded": result.summary_decoded,
        "summary_decoded_balanced": {m: summ("balanced", m) for m in modes},
        "summary_segments": {
            m: summarize_folds(
                [
                    {k: v for k, v in f["segments"][m].items() if k != "segments"}
                    for f in folds
                    if m in f.get("segments", {})
                ]
            )
            for m in sorted({m for f in folds for m in f.get("segments", {})})
        },
        "summary_end_to_end": summarize_folds(
            [f["accuracy_end_to_end"] for f in folds if "accuracy_end_to_end" in f]
        )
        or None,
        "summary_live": live_summary(folds),
        "num_samples": len(cache),
        "num_episodes": len(cache.episode_names),
        "seconds": float(sum(f.get("seconds", 0.0) for f in folds)),
        **{k: v for k, v in read_json(out / "cv_config.json").items() if k != "label"},
    }
    atomic_write_json(result.path, doc)
    return result


def _mean_nested(docs: list[Any]) -> Any:
    """The mean of same-shaped nested dicts of numbers, over the keys they all have."""
    if isinstance(docs[0], dict):
        keys = [k for k in docs[0] if all(isinstance(d, dict) and k in d for d in docs)]
        return {k: _mean_nested([d[k] for d in docs]) for k in keys}
    return float(np.mean(docs))


def live_summary(folds: list[dict[str, Any]]) -> dict[str, Any] | None:
    """Mean and std over the folds of the live rows (see :func:`run_cv`), or None."""
    rows = [f["live"] for f in folds if "live" in f]
    if not rows:
        return None
    out: dict[str, Any] = {
        kind: {
            key: summarize_folds([{h: s[key] for h, s in r[kind].items()} for r in rows])
            for key in ("accuracy", "balanced")
        }
        for kind in ("raw", "decoded")
    }
    counts = ("robot_frames", "found", "false_experts", "frames")
    out.update({k: int(sum(r[k] for r in rows)) for k in counts})
    out["recall"] = out["found"] / out["robot_frames"] if out["robot_frames"] else float("nan")
    out["false_per_100_frames"] = 100 * out["false_experts"] / max(out["frames"], 1)
    out["latency_ms_median"] = float(np.median([r["latency_ms"]["median"] for r in rows]))
    out["latency_ms_p99"] = float(np.max([r["latency_ms"]["p99"] for r in rows]))
    poses = [r["pose"] for r in rows if "pose" in r]
    if poses:  # the folds' figures, averaged (every key all the folds have)
        out["pose"] = _mean_nested(poses)
    out["detector"] = rows[0]["config"]["detector"]
    out["folds"] = len(rows)
    return out


def cross_validate(
    root: str | os.PathLike,
    run: RunConfig,
    out_dir: str | os.PathLike,
    folds: int = 5,
    cache: SampleCache | None = None,
    progress: bool = True,
    label: str | None = None,
    only_folds: list[int] | None = None,
    split: str = "episode",
    decode: Sequence[str] = DECODE_MODES[1:],
    live: LiveConfig | None = None,
    live_reference: ReferenceFactory | None = None,
) -> CVResult:
    """k-fold CV of SA-Net (``run``) on a data set: :func:`run_cv` with :class:`SANetMethod`
    (``live``, ``live_reference``: the live rows, see :func:`run_cv`)."""
    cache = cache or SampleCache(build_cache(root, run.sample, progress=progress))
    plan = plan_folds(root, cache, split, folds, run.train.seed, run.train.val_fraction)
    e2e = gt_sample_counts(root, run.sample) if run.sample.boxes != "gt" else None
    method = SANetMethod(run, label, progress)
    return run_cv(
        root,
        cache,
        method,
        plan,
        out_dir,
        only_folds,
        decode,
        split,
        run.train.seed,
        e2e,
        live,
        live_reference,
    )
