"""A fingerprint of a data set's content: what a sample cache or a training run was made from.

The sample cache is keyed by it (with the sample settings and the box source), so that
deleting, adding (``generate --resume`` of another shard) or relabelling an episode gives a
new cache instead of the stale samples of the old data; a training run records it, so
that ``--resume`` on changed data is refused rather than mixing two data sets.

What it covers: the task in ``meta.json``; per complete episode its name, the bytes of
``labels.csv``, ``camera.json`` and ``episode.json`` (SHA-256), and the name and size of
every image. It does not hash the image bytes (SHA-256 ran at 1.2 GB/s in memory on
these CPUs, so a data set of several GB would cost seconds of reading and hashing on
every command): an image rewritten in place with other content of exactly the same
size goes unnoticed. It does not depend on
file times or on where the data set lies, so a copied data set keeps its caches.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

from sanet.data.format import RecordingSet

EPISODE_FILES = ("labels.csv", "camera.json", "episode.json")
IMAGE_FOLDERS = ("rgb", "depth", "mask", "background")


def episode_fingerprint(path: str | os.PathLike) -> str:
    """SHA-256 (hex) over one episode folder's label/camera/info bytes and its image sizes."""
    path = Path(path)
    h = hashlib.sha256(path.name.encode())
    for name in EPISODE_FILES:
        f = path / name
        h.update(f"\n{name}:".encode())
        h.update(hashlib.sha256(f.read_bytes()).digest() if f.exists() else b"-")
    for sub in IMAGE_FOLDERS:
        h.update(f"\n{sub}/".encode())
        folder = path / sub
        if not folder.is_dir():
            continue
        with os.scandir(folder) as it:
            entries = sorted((e.name, e.stat().st_size) for e in it if e.is_file())
        for name, size in entries:
            h.update(f"{name}={size};".encode())
    return h.hexdigest()


def data_fingerprint(root: str | os.PathLike) -> str:
    """A short hex digest of a data set's content (see the module docstring)."""
    rs = RecordingSet(root)
    h = hashlib.sha256(json.dumps(rs.meta.get("task"), sort_keys=True).encode())
    for p in rs.episode_paths:
        h.update(f"\n{episode_fingerprint(p)}".encode())
    return h.hexdigest()[:16]
