"""``sanet reproduce``: the paper's evaluation (Tables 2-5, Section 4.6) on the simulated worlds.

Steps (each writes its JSON under ``OUT/steps/`` and is skipped when that JSON exists, so
an interrupted run resumes where it stopped; CV steps also keep their finished folds):

1. data: a typical patrol set in the lab hallway, held-out robustness sets (``boxes``,
   ``human``, ``dim``: the paper's noise test; ``occlusion``: its 50% occlusion test), a
   held-out hallway appearance, and a manipulation set;
2. Table 2: the paper's network (``paper``) under the paper's frame split and under the
   episode split, and ``sanet+`` (raw and sequence-decoded) under the episode split, on
   patrol and on manipulation; the two-stream CNN on the same patrol folds (action only);
3. generalisation: leave one vantage point out, both networks;
4. Table 3: the paper's four ablations, each a CV of the same model with one switch off,
   on the first ``ablation_folds`` folds, compared paired with the full model there; and the
   ``sanet+`` additions switched off one at a time, the same way;
5. Table 4: the centroid method on the same folds (calibrated on the training folds);
6. Table 5: both networks trained on all typical episodes and the centroid method
   calibrated on them, scored on every robustness episode and on the new hallway;
7. Section 4.6: the penetration game by IRL from what each recogniser sees (when the
   ``lfo`` experiment is available);
8. ``report.md`` + ``results.json``.

Every training is bounded by ``budget_min`` minutes of wall clock (the epochs are planned
after the first one). Each network trains with its own recipe: the paper's network at most
``epochs`` epochs, stopping early when validation (``val_fraction`` of the training
episodes) stops improving for ``patience`` epochs, with ``class_weights``; sanet+ with the
recogniser's recipe, the one ``sanet cv --arch sanet+`` and the main job use (``plus_epochs``,
``plus_val_fraction``, ``plus_class_weights``: by default 14 epochs, no validation share, no
class weights, the last epoch kept), so that its rows are the recogniser users train. The
report says, per fold, how long it trained and where its curve peaked.
"""

from __future__ import annotations

import json
import os
import platform
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sanet.data.format import RecordingSet, atomic_write_json, atomic_write_text
from sanet.decoding import REPORT_DECODE
from sanet.experiments.report import ROBUSTNESS
from sanet.sim.presets import preset_overrides
from sanet.training.config import ABLATIONS, RunConfig

# sanet+ additions switched off one at a time (PlusConfig fields; box_geometry takes the
# position head and what needs it with it, the position head the cell likelihood; the yaw
# head reads the shape moments by default, and can read the crops' features instead)
PLUS_ABLATIONS = {
    "no_world_coords": {"world_coords": False},
    "no_foreground": {"foreground": False},
    "no_motion": {"motion": False},
    "no_position_head": {"position_head": False, "cell_likelihood": False},
    "no_cell_likelihood": {"cell_likelihood": False},
    "no_yaw_head": {"yaw_head": False},
    "yaw_from_crops": {"yaw_from": "crops"},
    "no_keypoint_head": {"keypoint_head": False},
    "no_moving_head": {"moving_head": False},
    "no_prev_action": {"prev_action": False},
    "no_box_geometry": {
        "box_geometry": False,
        "position_head": False,
        "keypoint_head": False,
        "cell_likelihood": False,
        "moving_head": False,
        "prev_action": False,
        "yaw_head": False,
    },
    "no_stream_dropout": {"stream_dropout": 0.0},
}

# The lab-like hallway of the main job (the ``lab_hallway`` preset): one building, four
# vantage points looking along the corridor dealt out in turn, an observer parked at marked
# spots (little jitter).
LAB_HALLWAY: dict[str, Any] = preset_overrides("lab_hallway", "patrol")
NEW_HALLWAY_SEED = 7  # the held-out appearance: a building no training episode shows


@dataclass
class ReproduceConfig:
    """Sizes of a reproduction run. ``quick()`` is small enough for CI."""

    seed: int = 0
    patrol_episodes: int = 40
    frames: int = 50
    # 3 Hz: the observer keeps every 10th frame of a 30 Hz Kinect; at 10 Hz the patrollers
    # (0.3 m/s) move 3 cm between t-2, t-1 and t, too little for orientation and action
    fps: float = 3.0
    width: int = 320
    height: int = 240
    robust_episodes: int = 5  # per robustness scenario, as the paper's 5 runs each
    appearance_episodes: int = 8  # in the held-out hallway
    manipulation_episodes: int = 20
    folds: int = 5
    size: str = "quick"
    # the paper's network: at most ``epochs``, patience and the budget end a training sooner
    epochs: int = 40
    patience: int = 6
    # the share of each training part that validates (early stopping, best checkpoint)
    val_fraction: float = 0.15
    budget_min: float | None = 3.5  # wall-clock minutes per training (both networks)
    class_weights: str = "inverse"
    # sanet+: the recogniser's own recipe (TrainConfig's defaults at the main job's epochs)
    plus_epochs: int = 14
    plus_val_fraction: float = 0.0
    plus_class_weights: str = "none"
    # the ablations run on the first ``ablation_folds`` folds of the same split (the paper ran
    # them "on a smaller data set") and are compared with the full model on those same folds
    ablation_folds: int | None = 2
    two_stream_epochs: int = 6
    workers: int = 2
    ablations: tuple[str, ...] = tuple(ABLATIONS)
    plus_ablations: tuple[str, ...] = (
        "no_world_coords",
        "no_motion",
        "no_box_geometry",
        "no_stream_dropout",
        "no_yaw_head",
    )
    vantage_split: bool = True
    penetration_runs: int = 30
    penetration_sets: int = 3
    patrol_world: dict[str, Any] = field(default_factory=lambda: dict(LAB_HALLWAY))

    def __post_init__(self) -> None:
        if self.patrol_episodes < self.folds:
            raise ValueError(
                f"patrol_episodes ({self.patrol_episodes}) must be >= folds ({self.folds})"
            )
        if self.ablation_folds is not None and not 1 <= self.ablation_folds <= self.folds:
            raise ValueError(
                f"ablation_folds must be 1..folds ({self.folds}), got {self.ablation_folds}"
            )
        if self.fps <= 0:
            raise ValueError(f"fps must be positive, got {self.fps}")
        if 0 < self.manipulation_episodes < self.folds:
            raise ValueError(f"manipulation_episodes must be 0 or >= folds ({self.folds})")
        unknown = set(self.ablations) - set(ABLATIONS)
        if unknown:
            raise ValueError(f"unknown ablations {sorted(unknown)}; known: {', '.join(ABLATIONS)}")
        unknown = set(self.plus_ablations) - set(PLUS_ABLATIONS)
        if unknown:
            raise ValueError(
                f"unknown plus_ablations {sorted(unknown)}; known: {', '.join(PLUS_ABLATIONS)}"
            )

    @classmethod
    def quick(cls, seed: int = 0) -> ReproduceConfig:
        return cls(
            seed=seed,
            patrol_episodes=6,
            frames=40,
            width=160,
            height=120,
            robust_episodes=1,
            appearance_episodes=2,
            manipulation_episodes=3,
            folds=3,
            epochs=1,
            plus_epochs=1,
            budget_min=None,
            ablation_folds=2,
            two_stream_epochs=1,
            plus_ablations=("no_motion",),
            penetration_runs=2,
            penetration_sets=1,
        )


class Reproduction:
    """Runs the steps of a reproduction into ``out`` (resumable) and writes the report."""

    def __init__(
        self,
        out: str | os.PathLike,
        cfg: ReproduceConfig,
        progress: bool = False,
        threads: int = 0,
    ):
        """``threads``: torch threads per training (0 = one per core). Not part of the
        configuration, but not free of effect: another thread count sums floats in another
        order, so a training is repeatable at one count only (the reproduction's patrol CV
        at one thread a job against two threads: decoded action 95.17 both, X 98.25 vs
        98.40, theta 97.18 vs 97.13)."""
        self.out, self.cfg, self.progress, self.threads = Path(out), cfg, progress, threads
        self.out.mkdir(parents=True, exist_ok=True)
        cfg_path = self.out / "reproduce_config.json"
        if cfg_path.exists():
            old = json.loads(cfg_path.read_text())
            if old != json.loads(json.dumps(asdict(cfg))):
                raise ValueError(
                    f"{cfg_path}: {self.out} holds a run with another configuration; use another --out"
                )
        atomic_write_json(cfg_path, asdict(cfg))

    # -- helpers ------------------------------------------------------------------------
    def _step(self, name: str, fn) -> dict[str, Any]:
        path = self.out / "steps" / f"{name}.json"
        if path.exists():
            return json.loads(path.read_text())
        t0 = time.time()
        result = fn()
        result["seconds"] = time.time() - t0
        atomic_write_json(path, result)
        return result

    def run_config(
        self, arch: str = "paper", ablation: str | None = None, plus: dict | None = None
    ) -> RunConfig:
        c = self.cfg
        paper = arch == "paper"
        return RunConfig.make(
            size=c.size,
            arch=arch,
            ablation=ablation,
            plus=plus,
            epochs=c.epochs if paper else c.plus_epochs,
            patience=c.patience,
            val_fraction=c.val_fraction if paper else c.plus_val_fraction,
            budget_min=c.budget_min,
            class_weights=c.class_weights if paper else c.plus_class_weights,
            seed=c.seed,
            threads=self.threads,
        )

    def data(self, name: str) -> Path:
        return self.out / "data" / name

    # -- steps --------------------------------------------------------------------------
    def generate(self) -> dict[str, Any]:
        from sanet.sim.generator import GeneratorConfig, RunOptions, generate
        from sanet.sim.sensor import SensorConfig

        c = self.cfg
        hallway = dict(c.patrol_world)
        sets = [("patrol", "patrol", "typical", c.patrol_episodes, c.seed, hallway)]
        sets += [
            (f"patrol_{s}", "patrol", s, c.robust_episodes, c.seed + 1000 * (i + 1), hallway)
            for i, s in enumerate(ROBUSTNESS)
        ]
        if c.appearance_episodes:
            new = {**hallway, "appearance_seed": NEW_HALLWAY_SEED}
            sets.append(
                (
                    "patrol_new_hallway",
                    "patrol",
                    "typical",
                    c.appearance_episodes,
                    c.seed + 9000,
                    new,
                )
            )
        if c.manipulation_episodes:
            sets.append(
                ("manipulation", "manipulation", "typical", c.manipulation_episodes, c.seed, {})
            )
        out = {}
        for name, world, scenario, episodes, seed, world_cfg in sets:
            g = GeneratorConfig(
                world=world,
                episodes=episodes,
                frames=c.frames,
                fps=c.fps,
                seed=seed,
                scenario=scenario,
                sensor=SensorConfig(width=c.width, height=c.height),
                world_config=world_cfg,
            )
            out[name] = generate(
                self.data(name),
                g,
                RunOptions(workers=c.workers, resume=True, progress=self.progress),
            )
        return out

    def cv_step(
        self, dataset: str, arch: str, split: str, variant: str | None = None
    ) -> dict[str, Any]:
        """One CV: ``variant`` is a paper ablation (paper) or a PLUS_ABLATIONS key (sanet+)."""
        from sanet.training.cv import cross_validate
        from sanet.training.report import write_cv_outputs

        tag = f"{dataset}_{'plus' if arch == 'sanet+' else arch}_{split}" + (
            f"_{variant}" if variant else ""
        )
        out = self.out / "cv" / tag
        only = None
        if variant is not None and self.cfg.ablation_folds is not None:
            only = list(range(self.cfg.ablation_folds))
        if arch == "paper":
            run = self.run_config("paper", ablation=variant)
        else:
            run = self.run_config("sanet+", plus=PLUS_ABLATIONS[variant] if variant else None)
        label = ("SA-Net" if arch == "paper" else "sanet+") + (f" {variant}" if variant else "")

        def go():
            res = cross_validate(
                self.data(dataset),
                run,
                out,
                folds=self.cfg.folds,
                progress=self.progress,
                label=label,
                only_folds=only,
                split=split,
            )
            cv = json.loads(res.path.read_text())
            write_cv_outputs(cv, RecordingSet(self.data(dataset)).task, out)
            keys = (
                "summary",
                "summary_balanced",
                "summary_decoded",
                "summary_decoded_balanced",
                "num_samples",
                "num_episodes",
                "split",
                "split_text",
                "label",
            )
            r = {k: cv.get(k) for k in keys}
            r["per_fold"] = {str(f["fold"]): f["accuracy"] for f in cv["folds"]}
            r["training"] = {str(f["fold"]): f.get("info", {}) for f in cv["folds"]}
            r["report"] = str(out.relative_to(self.out) / "report.md")
            for f in cv["folds"]:
                r["training"][str(f["fold"])].pop("curves", None)
            return r

        return self._step(f"cv_{tag}", go)

    def two_stream(self) -> dict[str, Any]:
        from sanet.data.dataset import SampleCache, build_cache
        from sanet.experiments.baselines.methods import two_stream_cv
        from sanet.experiments.baselines.two_stream import TwoStreamConfig

        def run():
            cache = SampleCache(
                build_cache(self.data("patrol"), self.run_config().sample, progress=self.progress)
            )
            cfg = TwoStreamConfig(epochs=self.cfg.two_stream_epochs, seed=self.cfg.seed)
            r = two_stream_cv(
                self.data("patrol"),
                cache,
                self.out / "two_stream",
                self.cfg.folds,
                self.cfg.seed,
                cfg,
            )
            return {"summary": r.summary, "summary_balanced": r.summary_balanced}

        return self._step("two_stream_patrol", run)

    def centroid_cv(self) -> dict[str, Any]:
        from sanet.data.dataset import SampleCache, build_cache
        from sanet.experiments.baselines.methods import centroid_cv

        def run():
            cache = SampleCache(
                build_cache(self.data("patrol"), self.run_config().sample, progress=self.progress)
            )
            r = centroid_cv(
                self.data("patrol"), cache, self.out / "centroid", self.cfg.folds, self.cfg.seed
            )
            rates = [f["info"]["detection_rate"] for f in r.folds]
            return {
                "summary": r.summary,
                "summary_balanced": r.summary_balanced,
                "per_fold": {str(f["fold"]): f["accuracy"] for f in r.folds},
                "detection": {
                    "detection": {
                        "mean": 100 * float(np.mean(rates)),
                        "std": 100 * float(np.std(rates)),
                    }
                },
            }

        return self._step("centroid_patrol", run)

    def robustness(self) -> dict[str, Any]:
        def run():
            from sanet.experiments.baselines import calibrate, evaluate_centroid, scoring_samples
            from sanet.training.api import decode_dataset, predict_dataset, train_dataset

            names = [p.name for p in RecordingSet(self.data("patrol")).episode_paths]
            sample = self.run_config().sample
            centroid_cfg = calibrate(
                self.data("patrol"),
                names,
                None,
                scoring_samples(self.data("patrol"), sample=sample),
            )
            sets = [f"patrol_{s}" for s in ROBUSTNESS]
            if self.cfg.appearance_episodes:
                sets.append("patrol_new_hallway")
            out: dict[str, Any] = {"sets": sets, "centroid": {}}
            for arch, key in (("paper", "sanet"), ("sanet+", "sanet_plus")):
                model = train_dataset(
                    self.data("patrol"),
                    self.run_config(arch),
                    self.out / f"robust_model_{key}",
                    progress=self.progress,
                )
                out[key], out[f"{key}_decoded"] = {}, {}
                for s in sets:
                    cache, idx, probs = predict_dataset(
                        model.model_dir, self.data(s), self.progress
                    )
                    out[key][s] = per_episode_accuracy(
                        cache, idx, {h: p.argmax(1) for h, p in probs.items()}
                    )
                    dec = decode_dataset(model.model_dir, cache, idx, probs, REPORT_DECODE)
                    out[f"{key}_decoded"][s] = per_episode_accuracy(cache, idx, dec)
            for s in sets:
                root = self.data(s)
                samples = scoring_samples(root, sample=sample)
                out["centroid"][s] = {
                    ep: evaluate_centroid(root, centroid_cfg, [ep], samples)["accuracy"]
                    for ep in sorted(samples)
                }
            return out

        return self._step("robustness", run)

    def penetration(self) -> dict[str, Any]:
        """Section 4.6 with the sanet+ model trained on every typical episode (robustness)."""
        from sanet.experiments.penetrate import PenetrationConfig, run_penetration
        from sanet.experiments.penetrate_report import recognizer_label

        def run():
            c = self.cfg
            model = self.out / "robust_model_sanet_plus" / "model"
            cfg = PenetrationConfig(
                runs=c.penetration_runs,
                sets=c.penetration_sets,
                seed=c.seed,
                width=c.width,
                height=c.height,
            )
            recognizers = [("gt", None), ("centroid", None), ("sanet", str(model))]
            res = run_penetration(
                self.out / "penetration",
                recognizers,
                cfg,
                workers=c.workers,
                progress=self.progress,
            )
            out = {
                "success": {n: r["success"] for n, r in res["recognizers"].items()},
                "labels": {n: recognizer_label(n, r) for n, r in res["recognizers"].items()},
                "random": res.get("random"),
                "report": "penetration/report.md",
            }
            for n, r in res["recognizers"].items():
                out.setdefault("accuracy", {})[n] = r.get("accuracy")
            return out

        return self._step("penetration", run)

    def step_names(self) -> list[str]:
        """Every step after ``generate``, longest first (the order parallel jobs take them)."""
        c = self.cfg
        names = ["cv_patrol_plus_episode", "cv_patrol_paper_episode", "cv_patrol_paper_frame"]
        if c.vantage_split:
            names += ["cv_patrol_plus_vantage", "cv_patrol_paper_vantage"]
        if c.manipulation_episodes:
            names += [
                "cv_manipulation_plus_episode",
                "cv_manipulation_paper_episode",
                "cv_manipulation_paper_frame",
            ]
        names += ["robustness"]
        names += [f"cv_patrol_paper_episode_{a}" for a in c.ablations]
        names += [f"cv_patrol_plus_episode_{a}" for a in c.plus_ablations]
        return [*names, "two_stream_patrol", "centroid_patrol"]

    def run_step(self, name: str) -> dict[str, Any]:
        """Run (or load) one step by name."""
        if name.startswith("cv_"):
            dataset, arch, split, *variant = name[3:].split("_", 3)
            arch = "sanet+" if arch == "plus" else arch
            if dataset not in ("patrol", "manipulation") or arch not in ("paper", "sanet+"):
                raise ValueError(f"unknown reproduction step {name!r}")
            return self.cv_step(dataset, arch, split, variant[0] if variant else None)
        steps = {
            "robustness": self.robustness,
            "two_stream_patrol": self.two_stream,
            "centroid_patrol": self.centroid_cv,
            "penetration": self.penetration,
        }
        if name not in steps:
            raise ValueError(f"unknown reproduction step {name!r}; known: {self.step_names()}")
        return steps[name]()

    def _build_caches(self) -> None:
        """Build every sample cache the steps share, before parallel jobs read them."""
        from sanet.data.dataset import build_cache

        sets = ["patrol"] + (["manipulation"] if self.cfg.manipulation_episodes else [])
        for s in sets:
            for arch in ("paper", "sanet+"):
                build_cache(self.data(s), self.run_config(arch).sample, progress=self.progress)
        for a in self.cfg.ablations:
            build_cache(
                self.data("patrol"), self.run_config(ablation=a).sample, progress=self.progress
            )

    def run_all(self, jobs: int = 1) -> Path:
        """Every step, then the report. ``jobs`` > 1 runs that many steps at once in
        separate processes (one torch thread each); each step's result is the same."""
        t0 = time.time()
        gen = self._step("generate", self.generate)
        todo = [n for n in self.step_names() if not (self.out / "steps" / f"{n}.json").exists()]
        if jobs > 1 and len(todo) > 1:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor

            self._build_caches()
            ctx = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
                futures = [pool.submit(_pool_step, str(self.out), self.cfg, n) for n in todo]
                for fut in futures:
                    fut.result()  # re-raises a failed step's error here
        steps = {n: self.run_step(n) for n in self.step_names()}  # loads what the jobs wrote
        steps["penetration"] = self.run_step("penetration")  # after the robustness models
        results: dict[str, Any] = {"generate": gen, "steps": steps, "config": asdict(self.cfg)}
        results["machine"] = {"platform": platform.platform(), "cpus": os.cpu_count(), "jobs": jobs}
        results["wall_seconds_this_invocation"] = time.time() - t0
        results["step_seconds"] = {k: v.get("seconds") for k, v in steps.items()}
        atomic_write_json(self.out / "results.json", results)
        from sanet.experiments.report import render_report, write_report_plots

        write_report_plots(results, self.out)
        atomic_write_text(self.out / "report.md", render_report(results, self.out))
        return self.out / "report.md"


def _pool_step(out: str, cfg: ReproduceConfig, name: str) -> str:
    """One step in a worker process of :meth:`Reproduction.run_all` (one thread each)."""
    import cv2
    import torch

    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    Reproduction(out, cfg, threads=1).run_step(name)
    return name


def per_episode_accuracy(
    cache, idx: np.ndarray, labels: dict[str, np.ndarray]
) -> dict[str, dict[str, float]]:
    """Accuracy per head of every episode of a cache: episode -> head -> accuracy."""
    out: dict[str, dict[str, float]] = {}
    eps = cache.meta[idx, 0]
    for e in np.unique(eps):
        sel = eps == e
        out[cache.episode_names[int(e)]] = {
            h: float(np.mean(np.asarray(p)[sel] == cache.targets(h)[idx][sel]))
            for h, p in labels.items()
            if h in cache.heads  # (not an auxiliary head such as moving)
        }
    return out
