"""The README's results table, generated from the committed result files.

    python scripts/results.py collect NAME RESULT.json [--time GNU_TIME_FILE] [--keep K ...]
    python scripts/results.py render            # rewrite the README's table
    python scripts/results.py check             # exit 1 if the README's table is stale

``collect`` copies the summary of a run's result file (a ``sanet cv`` ``cv.json``, a
``sanet evaluate --live`` ``live.json``, a benchmark's ``--json`` output, ...) into
``docs/results/NAME.json`` (per-fold details dropped, ``--keep`` keys only if given), with
the machine it ran on and, from GNU time's ``-v`` output, its wall time and peak memory.
``render`` fills the table between the README's ``results:begin`` and ``results:end``
markers from ``docs/results/rows.toml``: one row per entry, its figures a Python format
string over the result file (``{r[summary][X][mean]:.2f}``; ``:.1%`` for a fraction,
``:ms`` for seconds as minutes and seconds), beside the command that makes it and the
machine it ran on. ``tests/test_readme.py`` runs ``check``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import sys
from pathlib import Path

try:
    import tomllib
except ImportError:  # Python 3.10: the same parser, as a package (the dev extra)
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results"
README = ROOT / "README.md"
BEGIN, END = "<!-- results:begin -->", "<!-- results:end -->"
DROP = ("folds", "config", "curves")


def machine() -> str:
    """The CPU in words: cores, model, and whether it has native bf16."""
    model, flags = platform.processor() or "unknown CPU", ""
    try:
        info = Path("/proc/cpuinfo").read_text()
        model = re.search(r"model name\s*:\s*(.*)", info).group(1).strip()
        flags = re.search(r"flags\s*:\s*(.*)", info).group(1)
    except (OSError, AttributeError):
        pass
    bf16 = "with bf16" if "avx512_bf16" in flags or "amx_bf16" in flags else "fp32 only"
    return f"{os.cpu_count()}-core {model} ({bf16})"


def gnu_time(path: Path) -> dict[str, float]:
    text = path.read_text()
    out = {}
    m = re.search(r"Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): (\S+)", text)
    if m:
        parts = [float(x) for x in m.group(1).split(":")]
        out["wall_seconds"] = sum(v * 60**i for i, v in enumerate(reversed(parts)))
    m = re.search(r"Maximum resident set size \(kbytes\): (\d+)", text)
    if m:
        out["peak_rss_mb"] = int(m.group(1)) / 1024
    return out


def collect(name: str, src: Path, time_file: Path | None, keep: list[str] | None) -> Path:
    doc = json.loads(src.read_text())
    doc = {k: v for k, v in doc.items() if (k in keep if keep else k not in DROP)}
    doc["source"] = str(src)
    doc["machine"] = machine()
    if time_file is not None:
        doc.update(gnu_time(time_file))
    RESULTS.mkdir(parents=True, exist_ok=True)
    out = RESULTS / f"{name}.json"
    tmp = out.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")
    os.replace(tmp, out)
    return out


class _Minutes(float):
    """Seconds that format as ``M min S s`` with the ``ms`` format spec."""

    def __format__(self, spec: str) -> str:
        if spec == "ms":
            m, s = divmod(round(self), 60)
            return f"{m} min {s} s"
        return format(float(self), spec)


def _wrap(v):
    if isinstance(v, dict):
        return {k: _wrap(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_wrap(x) for x in v]
    if isinstance(v, float) and not isinstance(v, bool):
        return _Minutes(v)
    return v


def table() -> str:
    rows = tomllib.loads((RESULTS / "rows.toml").read_text())["row"]
    lines = ["| what | figures | command | machine |", "|---|---|---|---|"]
    for row in rows:
        doc = _wrap(json.loads((RESULTS / row["file"]).read_text()))
        cells = [row[k] for k in ("what", "figures", "command")]
        cells.append(row.get("machine", "{r[machine]}"))
        try:
            cells = [c.format(r=doc) for c in cells]
        except (KeyError, IndexError, ValueError) as e:
            raise SystemExit(f"docs/results/rows.toml: row {row['what']!r}: {e!r}") from None
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def rendered(readme: str) -> str:
    if BEGIN not in readme or END not in readme:
        raise SystemExit(f"{README}: no {BEGIN} ... {END} markers")
    head, rest = readme.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    return f"{head}{BEGIN}\n{table()}{END}{tail}"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("collect")
    c.add_argument("name")
    c.add_argument("src", type=Path)
    c.add_argument("--time", type=Path)
    c.add_argument("--keep", nargs="+")
    sub.add_parser("render")
    sub.add_parser("check")
    a = p.parse_args(argv)
    if a.cmd == "collect":
        print(collect(a.name, a.src, a.time, a.keep))
        return 0
    text = README.read_text()
    new = rendered(text)
    if a.cmd == "check":
        if new != text:
            print(
                "README.md's results table is not what docs/results/ gives: run "
                "python scripts/results.py render",
                file=sys.stderr,
            )
            return 1
        return 0
    README.write_text(new)
    return 0


if __name__ == "__main__":
    sys.exit(main())
