"""``sanet predict MODEL DATA --out FILE``: per-frame predictions with class probabilities."""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("model", help="model directory (RUN/model from sanet train)")
    p.add_argument("data", help="data set directory")
    p.add_argument("--out", required=True, help="output file (.csv or .jsonl)")
    p.add_argument("--format", choices=["csv", "jsonl"], help="default: from the file extension")


def run(a: argparse.Namespace) -> int:
    from sanet.training.api import predict_dataset, write_predictions

    fmt = a.format or ("jsonl" if a.out.endswith((".jsonl", ".json")) else "csv")
    cache, idx, probs = predict_dataset(a.model, a.data)
    write_predictions(cache, idx, probs, a.out, fmt)
    print(f"wrote {len(idx)} predictions to {a.out}")
    return 0
