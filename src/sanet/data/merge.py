"""``sanet merge``: shards of one generation written to separate folders, as one data set.

Every shard's ``meta.json`` must describe the same generation (task, generator config,
seed, format): the meta.json of a shard is the one of the whole set, whatever the shard.
Episodes are copied byte for byte; an episode held by two shards must be the same bytes
in both (a shard run twice), anything else is refused naming the episode. Each episode is
copied into ``ep_XXXXX.partial/`` and renamed when complete, as the generator writes them,
so an interrupted merge leaves complete episodes only and a rerun (into the same folder)
completes it.
"""

from __future__ import annotations

import filecmp
import os
import shutil
from pathlib import Path

from sanet.data.format import DataFormatError, check_same_generation, open_for_writing, read_json


def _same_tree(a: Path, b: Path) -> bool:
    files_a = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    files_b = sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    return files_a == files_b and all(filecmp.cmp(a / f, b / f, shallow=False) for f in files_a)


def merge_shards(out: str | os.PathLike, shards: list[str | os.PathLike]) -> dict[str, int]:
    """Copy the complete episodes of ``shards`` into the data set ``out`` (see module
    docstring); returns how many episodes were copied and how many were already there."""
    if not shards:
        raise ValueError("merge: name at least one shard folder")
    metas = []
    for s in shards:
        path = Path(s) / "meta.json"
        if not path.exists():
            raise DataFormatError(f"{path}: missing; {s} is not a data set written by sanet")
        metas.append(read_json(path))
    for s, m in zip(shards[1:], metas[1:], strict=True):
        check_same_generation(metas[0], m, Path(s) / "meta.json", f"merge it with {shards[0]}")
    root = open_for_writing(out, metas[0], resume=False, shared=True)
    (root / "episodes").mkdir(exist_ok=True)
    copied = present = 0
    for s in shards:
        for ep in sorted(Path(s, "episodes").glob("ep_*")):
            if ep.name.endswith(".partial") or not (ep / "episode.json").exists():
                continue  # a shard's unfinished episode: not part of its data set yet
            dest = root / "episodes" / ep.name
            if dest.exists():
                if not _same_tree(ep, dest):
                    raise ValueError(
                        f"{ep}: differs from {dest}, the same episode from another shard"
                    )
                present += 1
                continue
            partial = dest.with_name(dest.name + ".partial")
            if partial.exists():
                shutil.rmtree(partial)
            shutil.copytree(ep, partial)
            partial.rename(dest)
            copied += 1
    return {"copied": copied, "already_there": present}
