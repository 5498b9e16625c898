"""Run folders that never lose a result: who may write into ``--out``, and the log on resume.

``sanet train`` and ``sanet cv`` write models, checkpoints, logs and CV results into
``--out``. :func:`claim_run_dir` (or :func:`run_dir` around the work) decides, before any
work, whether they may:

* a missing or empty folder becomes a new run: ``sanet-run.json`` records what it is (the
  kind, the data set's fingerprint, the run config, the folds);
* a non-empty folder is refused unless it is this command's own run *and* the call says it
  continues it (``--resume``; for CV also ``--only-folds``, which adds folds); then every
  setting that shapes the results (sizes, epochs and schedule, seed, folds, the data set's
  content) must be the recorded one, and what differs is named in the error. Only the
  run-time settings (:data:`RUNTIME_FIELDS`: threads, devices...) may change;
* ``--force`` replaces an earlier run: its own files (:data:`ARTEFACTS`) are removed, other
  files in the folder are left alone.

:func:`preserved_log` keeps ``logs/metrics.csv`` across a resume (Lightning's CSV logger
deletes the file when it starts): the rows logged before the interruption stay, the
re-run epochs replace theirs. :func:`finished_folds` says which CV folds are complete.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from sanet.data.fingerprint import data_fingerprint
from sanet.data.format import (
    RecordingSet,
    atomic_write_json,
    atomic_write_text,
    dumps_json,
    read_json,
)
from sanet.training.checkpoint_io import recover_tree
from sanet.training.config import RunConfig

RUN_FILE = "sanet-run.json"
# train config fields that only say how to run, not what is computed: they may change on resume
RUNTIME_FIELDS = ("threads", "accelerator", "devices", "strategy", "num_nodes")
# what --force removes, per kind of run ("fold*" matches the CV's per-fold folders)
ARTEFACTS = {
    "train": ("checkpoints", "logs", "model", RUN_FILE),
    "cv": (
        "fold*",
        "cv.json",
        "cv_config.json",
        "report.md",
        "confusion.png",
        "curves.png",
        RUN_FILE,
    ),
}
HINTS = {  # what to say next to a differing setting
    "train.epochs": "a resumed run keeps its learning-rate schedule; start a new run "
    "(another --out) to train for more epochs",
    "model.frame_size": "set by --size",
    "model.crop_size": "set by --size",
}


def run_identity(
    kind: str, data: str | os.PathLike, run: RunConfig, folds: int | None = None
) -> dict[str, Any]:
    """What defines a run's results: kind, data content, run config (less run-time fields)."""
    if kind not in ARTEFACTS:
        raise ValueError(f"unknown run kind {kind!r}; known: {', '.join(ARTEFACTS)}")
    RecordingSet(data).episodes()  # a bad data set fails here, before a folder is claimed
    cfg = json.loads(dumps_json(run.to_dict()))  # as it reads back from sanet-run.json
    cfg["train"] = {k: v for k, v in cfg["train"].items() if k not in RUNTIME_FIELDS}
    ident: dict[str, Any] = {
        "kind": kind,
        "data": str(Path(data).resolve()),
        "data_fingerprint": data_fingerprint(data),
        "run": cfg,
    }
    if folds is not None:
        ident["folds"] = folds
    return ident


def claim_run_dir(
    out: str | os.PathLike, identity: dict[str, Any], resume: bool = False, force: bool = False
) -> Path:
    """Make ``out`` this run's folder, or refuse with a clear error (see module docstring).

    Returns the folder. Raises ``FileExistsError`` for a folder that may not be written
    and ``ValueError`` (naming every differing setting) for a resume that does not match.
    """
    out = Path(out)
    kind = identity["kind"]
    if out.exists() and not out.is_dir():
        raise FileExistsError(f"{out}: exists and is not a directory; --out needs a directory")
    contents = [p for p in out.iterdir() if p.name != RUN_FILE] if out.exists() else []
    if contents and force:
        remove_artefacts(out, kind)
    elif contents:
        old = _recorded_identity(out, kind)
        if old is None:
            raise FileExistsError(
                f"{out}: output directory exists, is not empty and holds no sanet {kind} run; "
                "choose another --out, or pass --force to write into it anyway"
            )
        if old["kind"] != kind:
            raise FileExistsError(
                f"{out}: holds a sanet {old['kind']} run, not a {kind} run; choose another --out"
            )
        if not resume:
            cont = "--resume to continue it" + (
                ", --only-folds to add folds" if kind == "cv" else ""
            )
            raise FileExistsError(
                f"{out}: holds an earlier {kind} run ({', '.join(sorted(p.name for p in contents))}); "
                f"pass {cont}, --force to replace it, or choose another --out"
            )
        diff = differences(old, identity)
        if diff:
            raise ValueError(f"{out}: cannot continue the run in it: " + "; ".join(diff))
        if kind == "train":
            recover_tree(out / "checkpoints" / "last.ckpt")
        if (out / RUN_FILE).exists():
            return out
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(out / RUN_FILE, identity)
    return out


@contextlib.contextmanager
def run_dir(
    out: str | os.PathLike, identity: dict[str, Any], resume: bool = False, force: bool = False
) -> Iterator[Path]:
    """:func:`claim_run_dir` for the length of a ``with`` block: a run that fails before it
    wrote anything (bad data, say) gives its claim back, so the folder is as it was."""
    out = Path(out)
    existed = out.exists()
    claim_run_dir(out, identity, resume, force)
    try:
        yield out
    except BaseException:
        if not [p for p in out.iterdir() if p.name != RUN_FILE]:
            (out / RUN_FILE).unlink(missing_ok=True)
            if not existed:
                out.rmdir()
        raise


def _recorded_identity(out: Path, kind: str) -> dict[str, Any] | None:
    """The identity in ``sanet-run.json``, or what a run made before it existed tells."""
    if (out / RUN_FILE).exists():
        return read_json(out / RUN_FILE)
    legacy = {  # runs written before sanet-run.json: a partial identity from their files
        "train": (out / "model" / "config.json", ("extra", "run")),
        "cv": (out / "cv.json", ("run",)),
    }
    for k, (path, keys) in legacy.items():
        if path.exists() or (k == "train" and (out / "checkpoints").is_dir()):
            old: dict[str, Any] = {"kind": k}
            with contextlib.suppress(ValueError, KeyError, TypeError):
                run = read_json(path)
                for key in keys:
                    run = run[key]
                run["train"] = {f: v for f, v in run["train"].items() if f not in RUNTIME_FIELDS}
                old["run"] = run
            return old
    return None


def read_back_run(run: dict[str, Any]) -> dict[str, Any]:
    """A recorded run config as this version reads it back: a setting added since the run
    started takes the value that reproduces that run (its config's legacy default, e.g.
    ``model.plus.moving_head`` off), so a run from before an upgrade can be continued
    unless it really differs. A config this version cannot read is returned as it is."""
    try:
        return json.loads(dumps_json(RunConfig.from_dict(run).to_dict()))
    except (KeyError, TypeError, ValueError):
        return run


def differences(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    """Human-readable differences between a recorded run identity and the requested one."""
    out = []
    if old.get("data_fingerprint", new["data_fingerprint"]) != new["data_fingerprint"]:
        out.append(
            f"the data set changed since the run started (fingerprint {old['data_fingerprint']}, "
            f"now {new['data_fingerprint']}: episodes added, removed or relabelled; data "
            f"{old.get('data')} then, {new['data']} now)"
        )
    if "folds" in new and old.get("folds", new["folds"]) != new["folds"]:
        out.append(f"--folds {new['folds']} given, the run has {old['folds']} folds")
    if "run" in old:
        run = read_back_run(old["run"])
        run["train"] = {k: v for k, v in run["train"].items() if k not in RUNTIME_FIELDS}
        a, b = _flatten(run), _flatten(new["run"])
        for key in sorted(set(a) | set(b)):
            if a.get(key) != b.get(key):
                hint = f" ({HINTS[key]})" if key in HINTS else ""
                out.append(f"{key}: {a.get(key)!r} in the run, {b.get(key)!r} given{hint}")
    return out


def _flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, dict):
            flat.update(_flatten(v, f"{prefix}{k}."))
        else:
            flat[f"{prefix}{k}"] = v
    return flat


def remove_artefacts(out: Path, kind: str) -> None:
    """Remove an earlier run's own files (``--force``); anything else in ``out`` stays."""
    for pattern in ARTEFACTS[kind]:
        for p in out.glob(pattern):
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p)
            else:
                p.unlink()


def finished_folds(out: str | os.PathLike) -> list[int]:
    """CV folds of ``out`` whose ``result.json`` is written (the last file of a fold)."""
    out = Path(out)
    found = [p.parent.name[4:] for p in out.glob("fold*/result.json")] if out.is_dir() else []
    return sorted(int(f) for f in found if f.isdigit())


@contextlib.contextmanager
def preserved_log(path: str | os.PathLike, enabled: bool = True) -> Iterator[None]:
    """Keep the rows of a CSV log (``epoch`` column) that a resumed run's logger would delete.

    On entry the log is moved to ``NAME.before-resume``; on exit (also after a failure or
    an interruption) the kept rows, those of epochs before the first epoch the resumed run
    logged, and the new rows are written back atomically. A process killed in between
    leaves the ``.before-resume`` file, which the next resume merges first.
    """
    path = Path(path)
    kept = path.with_name(path.name + ".before-resume")
    if not enabled:
        yield
        return
    if path.exists():
        if kept.exists():  # an earlier resume was killed: its rows come after the kept ones
            atomic_write_text(kept, _merge(kept.read_text(), path.read_text()))
            path.unlink()
        else:
            os.replace(path, kept)
    try:
        yield
    finally:
        if kept.exists():
            new = path.read_text() if path.exists() else ""
            atomic_write_text(path, _merge(kept.read_text(), new))
            kept.unlink()


def _merge(old_text: str, new_text: str) -> str:
    """Rows of ``old`` before the first epoch in ``new``, then ``new``; union of the columns."""
    old = list(csv.DictReader(io.StringIO(old_text)))
    new = list(csv.DictReader(io.StringIO(new_text)))

    def epoch(r: dict[str, str]) -> float:
        try:
            return float(r.get("epoch") or "inf")
        except ValueError:
            return float("inf")

    first = min((epoch(r) for r in new), default=float("inf"))
    rows = [r for r in old if epoch(r) < first] + new
    cols = list(dict.fromkeys(c for r in (old + new) for c in r))
    buf = io.StringIO()
    w = csv.DictWriter(buf, cols, lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()
