"""Regenerate the golden artifacts in ``tests/artifacts/`` (the recipe: ``tests/golden.py``).

Run ``.venv/bin/python scripts/make_test_artifacts.py`` after a deliberate change of a file
format, a checkpoint's architecture or the sample cache key, and commit the changed files
with the change: ``tests/test_golden.py`` fails until then. Deterministic (seeded weights,
fixed inputs, one thread): a second run writes the same bytes. The new artifacts are built in
a folder beside the old ones and swapped in only when complete; ``tests/artifacts/README.md``
is kept.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import golden  # noqa: E402  (tests/golden.py: shared with the test that reads the artifacts)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=golden.ARTIFACTS, help="default: tests/artifacts")
    out = p.parse_args(argv).out
    torch.set_num_threads(1)
    tmp = out.with_name(out.name + ".partial")
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        golden.write_artifacts(tmp)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    out.mkdir(parents=True, exist_ok=True)
    for name in golden.GENERATED:
        old = out / name
        if old.is_dir():
            shutil.rmtree(old)
        elif old.exists():
            old.unlink()
        (tmp / name).rename(old)
    tmp.rmdir()
    for name in golden.GENERATED:
        files = (
            [f for f in (out / name).rglob("*") if f.is_file()]
            if (out / name).is_dir()
            else [out / name]
        )
        print(f"{out / name}: {len(files)} file(s), {sum(f.stat().st_size for f in files)} bytes")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
