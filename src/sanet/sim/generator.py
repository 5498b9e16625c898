"""The generator core: seeded episodes of any world, rendered, labelled and written to disk.

``generate(out, GeneratorConfig(...), RunOptions(...))`` plans each episode with its
world (:class:`sanet.sim.world.World`), renders RGB, sensor-realistic depth and the
instance mask of every frame plus a background image, labels every expert with
:func:`sanet.labeling.label_track` and writes the episode with
:mod:`sanet.data.format` (atomically: an interrupted episode stays ``.partial``).

Reproducibility: episode ``i`` draws everything from ``SeedSequence([seed, i])``, so
its bytes do not depend on which worker or shard makes it, nor on the order. The run
options (workers, shard, resume, progress) are not part of the recorded config.

Adding a world: write a module with a config dataclass and a class implementing the
World protocol, and add one factory to :data:`WORLDS`.
"""

from __future__ import annotations

import contextlib
import ctypes
import multiprocessing as mp
import os
import queue
import shutil
import signal
import sys
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from tqdm import tqdm

from sanet.data.format import open_for_writing
from sanet.settings import to_dict
from sanet.sim.config import GeneratorConfig, make_world
from sanet.sim.episode import write_episode
from sanet.sim.scenarios import get_scenario


@dataclass(frozen=True)
class RunOptions:
    """How to run a generation; none of it changes the output bytes."""

    workers: int = 1
    shard: tuple[int, int] = (0, 1)  # (i, n): episodes with index % n == i
    resume: bool = False
    progress: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.workers, int) or not 1 <= self.workers <= 64:
            raise ValueError(f"workers must be an integer in [1, 64], got {self.workers!r}")
        i, n = self.shard
        if not (isinstance(i, int) and isinstance(n, int) and n >= 1 and 0 <= i < n):
            raise ValueError(f"shard must be i/n with 0 <= i < n, got {i}/{n}")


def parse_shard(text: str) -> tuple[int, int]:
    """``"i/n"`` -> ``(i, n)``, with a clear error for anything else."""
    try:
        i, n = (int(p) for p in text.split("/"))
    except ValueError:
        raise ValueError(f"shard must look like i/n (e.g. 0/4), got {text!r}") from None
    if not (n >= 1 and 0 <= i < n):
        raise ValueError(f"shard must be i/n with 0 <= i < n, got {text!r}")
    return i, n


def versions() -> dict[str, str]:
    import cv2

    import sanet

    return {
        "sanet": sanet.__version__,
        "mujoco": mujoco.__version__,
        "numpy": np.__version__,
        "opencv": cv2.__version__,
    }


def build_meta(cfg: GeneratorConfig) -> dict[str, Any]:
    """meta.json of a generation (the same for every shard, worker count and resume)."""
    world = make_world(cfg.world, cfg.world_config)
    robot = getattr(world, "robot", None)  # the one training sizes for (the tallest)
    robots = getattr(world, "robots", ())
    return {
        "task": world.task.to_dict(),
        **({"robot": to_dict(robot)} if robot is not None else {}),
        **({"robots": [to_dict(r) for r in robots]} if len(robots) > 1 else {}),
        "generator": cfg.to_dict(),
        "seed": cfg.seed,
        "world": cfg.world,
        "scenario": asdict(get_scenario(cfg.scenario)),
        "versions": versions(),
    }


def restored_meta(meta: dict[str, Any]) -> dict[str, Any]:
    """An existing data set's meta.json with its generator config read as today's code reads
    it (fields added since take their defaults), so that a data set begun by an earlier
    version resumes when today's settings are the ones it was made with."""
    try:
        return {**meta, "generator": GeneratorConfig(**meta["generator"]).to_dict()}
    except (KeyError, TypeError, ValueError):  # not restorable: compared as written
        return meta


def pending_episodes(root: Path, cfg: GeneratorConfig, shard: tuple[int, int]) -> list[int]:
    """Indices of this shard's episodes that are not complete yet."""
    i, n = shard
    done = {p.parent.name for p in (root / "episodes").glob("ep_*/episode.json")}
    return [e for e in range(i, cfg.episodes, n) if f"ep_{e:05d}" not in done]


# -- workers --------------------------------------------------------------------------------
_WORKER: dict[str, Any] = {}
PR_SET_PDEATHSIG = 1  # linux/prctl.h


def die_with_parent(parent: int, stop: Any) -> None:
    """End this worker when the generating process ends, however it ends.

    The parent's own clean-up (Ctrl-C, SIGTERM, an error) sets ``stop``; a parent killed
    with SIGKILL cannot clean up, so on Linux the kernel kills the worker with it
    (``prctl(PR_SET_PDEATHSIG, SIGKILL)``, through ctypes: the standard library has no
    wrapper). Everywhere, a watchdog thread also exits when ``stop`` is set or the parent
    is gone (``getppid()`` changes when the worker is re-parented). A worker killed
    mid-episode leaves only ``ep_XXXXX.partial/``, which readers ignore and a resumed
    run redoes from scratch.
    """
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)

    def watch() -> None:
        while not stop.wait(0.2):
            if os.getppid() != parent:
                os._exit(1)
        os._exit(1)

    threading.Thread(target=watch, name="parent-watchdog", daemon=True).start()


def _init_worker(progress: Any, stop: Any, parent: int) -> None:
    import cv2

    # Ctrl-C reaches the whole process group: the parent alone decides what happens
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent(parent, stop)
    cv2.setNumThreads(1)
    _WORKER["progress"] = progress


def _worker_episode(root: str, cfg: GeneratorConfig, index: int) -> int:
    key = ("world", cfg.world, repr(cfg.world_config))
    if _WORKER.get("key") != key:
        _WORKER["key"], _WORKER["world"] = key, make_world(cfg.world, cfg.world_config)
    q = _WORKER["progress"]
    write_episode(_WORKER["world"], cfg, Path(root), index, on_frame=lambda: q.put(1))
    return index


def generate(
    out: str | Path, cfg: GeneratorConfig, run: RunOptions | None = None
) -> dict[str, Any]:
    """Generate (or, with ``run.resume``, complete) the data set in ``out``.

    Returns a summary: episodes written and skipped, frames written, seconds.
    An existing non-empty ``out`` without ``resume`` is an error that leaves it intact.
    An interruption (an exception, ``KeyboardInterrupt``) stops the workers and removes
    the half-made episodes of this call; complete episodes stay, and ``resume`` makes
    the rest, byte-identical to an uninterrupted run.
    """
    run = run or RunOptions()
    root = open_for_writing(
        out, build_meta(cfg), resume=run.resume, shared=run.shard[1] > 1, restore=restored_meta
    )
    todo = pending_episodes(root, cfg, run.shard)
    shard_total = len(range(run.shard[0], cfg.episodes, run.shard[1]))
    start = time.perf_counter()
    bar = tqdm(
        total=len(todo) * cfg.frames,
        unit="frame",
        desc=f"generate {cfg.world}",
        disable=not run.progress,
        dynamic_ncols=True,
    )
    try:
        if run.workers == 1 or len(todo) <= 1:
            world = make_world(cfg.world, cfg.world_config)
            for index in todo:
                write_episode(world, cfg, root, index, on_frame=lambda: bar.update(1))
        else:
            _run_pool(root, cfg, todo, min(run.workers, len(todo)), bar)
    except BaseException:
        remove_partial_episodes(root, todo)
        raise
    finally:
        bar.close()
    seconds = time.perf_counter() - start
    return {
        "out": str(root),
        "written": len(todo),
        "skipped": shard_total - len(todo),
        "frames": len(todo) * cfg.frames,
        "seconds": seconds,
    }


def remove_partial_episodes(root: Path, indices: list[int]) -> None:
    """Remove the ``.partial`` folders of these episodes (after their writers stopped)."""
    for i in indices:
        p = root / "episodes" / f"ep_{i:05d}.partial"
        if p.exists():
            shutil.rmtree(p, ignore_errors=True)


def _run_pool(root: Path, cfg: GeneratorConfig, todo: list[int], workers: int, bar: tqdm) -> None:
    """Episodes in spawned worker processes (each makes its own renderers).

    A process pool executor rather than ``multiprocessing.Pool``: a worker that dies
    (killed, out of memory, failing to start) breaks the pool with an error instead of
    being replaced silently while the caller waits forever. On any exit but success
    the workers are stopped (not waited for: an episode can take minutes) before the
    caller removes what they left half-made; see :func:`die_with_parent` for a parent
    that is killed outright.
    """
    ctx = mp.get_context("spawn")
    progress = ctx.Queue()
    stop = ctx.Event()

    def drain(timeout: float | None) -> None:
        with contextlib.suppress(queue.Empty):
            bar.update(progress.get(timeout=timeout) if timeout else progress.get_nowait())
            while True:
                bar.update(progress.get_nowait())

    pool = ProcessPoolExecutor(
        workers, mp_context=ctx, initializer=_init_worker, initargs=(progress, stop, os.getpid())
    )
    try:
        futures = [pool.submit(_worker_episode, str(root), cfg, i) for i in todo]
        while not all(f.done() for f in futures):
            drain(0.2)
            failed = next((f for f in futures if f.done() and f.exception() is not None), None)
            if failed is not None:
                raise failed.exception()
        drain(None)
    except BaseException:
        stop.set()  # every worker exits within 0.2 s, wherever it is
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown(wait=True)
