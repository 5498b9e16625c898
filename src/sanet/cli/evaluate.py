"""``sanet evaluate MODEL DATA``: per-head accuracy, balanced accuracy and confusion matrices;
``--live``: the episodes streamed through the runtime and scored end to end."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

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
    p.add_argument(
        "--live",
        action="store_true",
        help="stream each episode through the runtime as `sanet stream` runs it (detector, "
        "tracker, online decoder) and score it end to end: robots found, false experts, "
        "per-head accuracy with misses counted wrong, latency (writes live.json with --out)",
    )
    p.add_argument("--detector", default="mog2", help="--live: mog2 or a detector folder")
    p.add_argument(
        "--episodes",
        nargs="+",
        help="--live: only these episodes (names); the centroid method, calibrated on the "
        "others, is scored beside the continuous pose",
    )
    p.add_argument("--max-experts", type=int, default=0, help="--live: observed-robot count")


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


def run_live(a: argparse.Namespace) -> int:
    from sanet.data.format import atomic_write_json
    from sanet.training.live import LiveConfig, evaluate_live, live_line

    cfg = LiveConfig(detector=a.detector, max_experts=a.max_experts)
    ref = None
    if a.episodes:  # the centroid method, calibrated on the others, beside the pose scores
        from sanet.data.format import RecordingSet
        from sanet.experiments.baselines import centroid_reference

        others = [e.name for e in RecordingSet(a.data).episodes() if e.name not in a.episodes]
        ref = centroid_reference(a.data, others)
    res = evaluate_live(a.model, a.data, a.episodes, cfg, reference=ref)
    print(live_line(res))
    if res.get("pose"):
        from sanet.training.pose_metrics import pose_lines

        print("\n".join(pose_lines(res["pose"])))
    for kind in ("raw", "decoded"):
        for h, s in res[kind].items():
            rec = " ".join(f"{100 * r:.0f}" if r == r else "-" for r in s["recall"])
            print(
                f"  {kind:>7} {h:>6}: {100 * s['accuracy']:6.2f} / {100 * s['balanced']:6.2f}"
                f"  recall {rec}"
            )
    if a.out is not None:
        atomic_write_json(Path(a.out) / "live.json", res)
    return 0


def run(a: argparse.Namespace) -> int:
    from sanet.training.api import evaluate_model

    if a.live:
        return run_live(a)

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
