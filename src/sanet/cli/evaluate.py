"""``sanet evaluate MODEL DATA``: per-head accuracy, balanced accuracy and confusion matrices."""

from __future__ import annotations

import argparse
import json

from sanet.cli.common import key_value, out_dir
from sanet.decoding import DECODE_MODES, REPORT_DECODE


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("model", help="model directory (RUN/model from sanet train)")
    p.add_argument("data", help="data set directory")
    p.add_argument("--out", type=out_dir, help="write evaluation.json and confusion.png here")
    p.add_argument(
        "--decode",
        choices=DECODE_MODES,
        default=REPORT_DECODE,
        help=f"also score sequence-decoded tracks (default {REPORT_DECODE}: each frame's most "
        "probable class over its whole track; none: raw only)",
    )
    p.add_argument(
        "--decoder-set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="decode with this DecoderConfig setting instead of the model's (JSON value, "
        "e.g. next_look=0 or evidence_power=1); repeatable; recorded in evaluation.json. "
        "Measure settings on a development set, not on the data you report",
    )


def decoder_settings(items: list[str]) -> dict[str, object]:
    """``KEY=VALUE`` strings -> decoder setting overrides (values read as JSON)."""
    out: dict[str, object] = {}
    for item in items:
        key, value = key_value(item, "--decoder-set")
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError as e:
            raise ValueError(f"--decoder-set {item!r}: the value is not JSON ({e})") from e
    return out


def run(a: argparse.Namespace) -> int:
    from sanet.training.api import evaluate_model

    res = evaluate_model(
        a.model, a.data, a.out, decode=a.decode, decoder_settings=decoder_settings(a.decoder_set)
    )
    print(f"{res['samples']} samples; accuracy / balanced accuracy (%)")
    for h, acc in res["accuracy"].items():
        line = f"  {h:>7}: {100 * acc:6.2f} / {100 * res['balanced'][h]:6.2f}"
        if h in res.get("decoded", {}):
            d = res["decoded"][h]
            line += f"   {a.decode}: {100 * d['accuracy']:6.2f} / {100 * d['balanced']:6.2f}"
        print(line)
    for mode, seg in res.get("segments", {}).items():
        print(
            f"  action segments ({mode}): edit {100 * seg['edit']:.1f}, F1@50 "
            f"{100 * seg['f1@50']:.1f}, right within one frame of a change {100 * seg['tolerant']:.1f}"
        )
    return 0
