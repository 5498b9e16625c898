"""``sanet inspect DIR``: a summary of a data set and a contact sheet to look at."""

from __future__ import annotations

import argparse
from pathlib import Path

from sanet.cli.common import int_at_least, out_file


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("data", help="data set directory")
    p.add_argument(
        "--sheet", type=out_file, help="contact sheet PNG path (default: DATA/contact_sheet.png)"
    )
    p.add_argument("--frames", type=int_at_least(1), default=12, help="frames on the contact sheet")
    p.add_argument("--seed", type=int_at_least(0), default=0)


def run(a: argparse.Namespace) -> int:
    from sanet.data.inspect import contact_sheet, format_summary, summarize

    print(format_summary(summarize(a.data)))
    sheet = contact_sheet(
        a.data, a.sheet or Path(a.data) / "contact_sheet.png", n=a.frames, seed=a.seed
    )
    print(f"contact sheet: {sheet}")
    return 0
