"""Accuracy tables laid out like the paper's, and confusion-matrix figures."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from sanet.data.format import atomic_write_bytes, atomic_write_text
from sanet.paper import TABLE2_SANET
from sanet.training.metrics import (  # noqa: F401 (re-exported for the report writers)
    balanced_accuracy,
    confusion_matrix,
    summarize_folds,
)
from sanet.training.pose_metrics import pose_lines

COLUMNS = ("X", "Y", "Z", "theta", "action")
NAMES = {"theta": "θ"}


def fmt_cell(s: dict[str, float] | None) -> str:
    return "---" if s is None else f"{s['mean']:.2f} ± {s['std']:.2f}"


def markdown_table(
    rows: list[tuple[str, str, dict[str, dict[str, float]] | None]],
    columns: tuple[str, ...] = COLUMNS,
) -> str:
    """A Markdown table with one row per (task, method, summary)."""
    lines = [
        "| Task | Method | " + " | ".join("θ" if c == "theta" else c for c in columns) + " |",
        "|---|---|" + "---|" * len(columns),
    ]
    for task, method, summ in rows:
        summ = summ or {}
        lines.append(
            f"| {task} | {method} | " + " | ".join(fmt_cell(summ.get(c)) for c in columns) + " |"
        )
    return "\n".join(lines) + "\n"


def paper_summary(table: dict[str, tuple[float, float]]) -> dict[str, dict[str, float]]:
    return {h: {"mean": m, "std": s} for h, (m, s) in table.items()}


def cv_report(cv: dict[str, Any], task) -> str:
    """Markdown report of one cross-validation run (``cv.json``), beside the paper's Table 2.

    Rows: accuracy and balanced accuracy (mean per-class recall), raw and sequence-decoded;
    then per-class recall per head, the relative heads, and one line per fold with its
    training (epochs, where the validation curve peaked, why it stopped, time).
    """
    task_name = task.name
    boxes = cv.get("config", {}).get("run", {}).get("sample", {}).get("boxes", "gt")
    label = cv.get("label", "SA-Net")
    cols = tuple(c for c in COLUMNS if c in cv["summary"])
    rows = [
        (task_name, f"{label} (ours, {boxes} boxes): accuracy", cv["summary"]),
        (task_name, "... balanced accuracy", cv.get("summary_balanced")),
    ]
    for mode, summ in cv.get("summary_decoded", {}).items():
        rows.append((task_name, f"... decoded ({mode}): accuracy", summ))
        rows.append(
            (task_name, f"... decoded ({mode}): balanced", cv["summary_decoded_balanced"][mode])
        )
    if cv.get("summary_end_to_end"):
        rows.append(
            (task_name, "... end to end (missed detections count wrong)", cv["summary_end_to_end"])
        )
    live = cv.get("summary_live")
    if live:
        what = f"... live ({live['detector']}, tracker, online decoder; misses wrong)"
        rows.append((task_name, f"{what}: accuracy", live["decoded"]["accuracy"]))
        rows.append((task_name, "... live: balanced", live["decoded"]["balanced"]))
        rows.append((task_name, "... live raw: accuracy", live["raw"]["accuracy"]))
    if task_name in TABLE2_SANET:
        rows.append(
            (
                task_name,
                "SA-Net (paper, physical, frame split)",
                paper_summary(TABLE2_SANET[task_name]),
            )
        )
    folds = cv["folds"]
    text = [f"# Cross-validation: {label} on {task_name}\n\n", markdown_table(rows, cols)]
    text.append(
        f"\n{len(folds)} folds ({cv.get('split_text', cv.get('split', ''))}), "
        f"{cv.get('num_episodes', '?')} episodes, {cv.get('num_samples', '?')} samples; "
        f"seed {cv.get('seed', '?')}; {cv.get('seconds', 0):.0f} s of training and testing.\n"
    )
    if live:
        text.append(
            f"\nLive, end to end (`sanet stream`'s runtime on each fold's held-out episodes, "
            f"{live['folds']} folds): robots found in {100 * live['recall']:.2f} % of the "
            f"{live['robot_frames']} scored robot-frames, {live['false_experts']} false experts "
            f"({live['false_per_100_frames']:.2f} per 100 frames); latency per frame median "
            f"{live['latency_ms_median']:.1f} ms (median of the folds' medians), p99 "
            f"{live['latency_ms_p99']:.1f} ms (the worst fold's)." + "\n"
        )
        if live.get("pose"):
            text.append(
                "\nContinuous pose and velocity of the found robot-frames (the mean of the "
                "folds' figures; `measured`: the frame's regression, `filtered`: the track's "
                "causal filter, the result's `pose` and `velocity`; `smoothed`: the whole "
                "track; motions from the labels, see `sanet.training.pose_metrics`):\n\n"
                + "\n".join(pose_lines(live["pose"]))
                + "\n"
            )
    if cv.get("missing_folds"):
        text.append(
            f"\n**Missing folds** (not run yet): {cv['missing_folds']}; the summary "
            "covers the folds present only.\n"
        )
    text.append("\n" + recall_table(folds, task))
    if cv.get("summary_segments"):
        text.append("\n" + segment_table(cv["summary_segments"]))
    rel = {h: v for h, v in cv["summary"].items() if h.startswith("d")}
    if rel:
        text.append(
            "\nRelative-offset heads (training aid): "
            + ", ".join(f"{h} {fmt_cell(v)}" for h, v in sorted(rel.items()))
            + "\n"
        )
    text.append(
        "\n| fold | test samples | epochs (best) | stopped by | train s | "
        + " | ".join(NAMES.get(c, c) for c in cols)
        + " |\n|---|---|---|---|---|"
        + "---|" * len(cols)
        + "\n"
    )
    for f in folds:
        info = f.get("info", {})
        accs = " | ".join(
            f"{100 * f['accuracy'][c]:.1f}" if c in f["accuracy"] else "" for c in cols
        )
        text.append(
            f"| {f.get('name', f['fold'])} | {f['test_samples']} | {info.get('epochs_run', '')} "
            f"({info.get('best_epoch', '')}) | {info.get('stopped_by', '')} | "
            f"{info.get('train_seconds', 0) or 0:.0f} | {accs} |\n"
        )
    return "".join(text)


SEGMENT_COLUMNS = ("tolerant", "edit", "f1@10", "f1@25", "f1@50")


def segment_table(summary: dict[str, dict[str, dict[str, float]]]) -> str:
    """The action's segment scores (:func:`~sanet.training.metrics.segment_scores`) per
    mode (raw, and each decoding), fold mean ± std in percent."""
    lines = [
        "Action segments (tolerant: frames right within one frame of an action change; "
        "segmental edit score; F1 at IoU 0.10 / 0.25 / 0.50):\n\n",
        "| action | " + " | ".join(SEGMENT_COLUMNS) + " |\n",
        "|---|" + "---|" * len(SEGMENT_COLUMNS) + "\n",
    ]
    for mode in sorted(summary, key=lambda m: (m != "raw", m)):
        row = summary[mode]
        lines.append(f"| {mode} | " + " | ".join(fmt_cell(row.get(c)) for c in SEGMENT_COLUMNS))
        lines.append(" |\n")
    return "".join(lines)


def recall_table(folds: list[dict[str, Any]], task) -> str:
    """Per-class recall (%), mean over folds, raw and decoded, one row per head; and each
    class's held-out samples over all folds, which say how much a class's recall (and the
    balanced accuracy, which weighs every class alike) rests on."""
    names = {"theta": list(task.orientations), "action": list(task.actions)}
    lines = [
        "Per-class recall (%, mean over the folds holding the class; `samples`: the class's "
        "held-out samples over all folds):\n\n| head | | classes |\n|---|---|---|\n"
    ]
    modes = [None] + sorted({m for f in folds for m in f.get("decoded", {})})
    modes += [m for m in ("live raw", "live") if any("live" in f for f in folds)]
    for h in (*task.state_heads, "action"):
        support = [
            np.asarray(f["scores"][h]["confusion"]).sum(1) for f in folds if h in f["scores"]
        ]
        if not support:  # no fold scored this head
            continue
        labels = names.get(h, [str(i) for i in range(len(support[0]))])
        cells = ", ".join(
            f"{n} {int(c)}" for n, c in zip(labels, np.sum(support, 0), strict=True) if c
        )
        lines.append(f"| {NAMES.get(h, h)} | samples | {cells} |\n")
        for mode in modes:
            rec = [_recall(f, mode, h) for f in folds]
            rec = [r for r in rec if r is not None]
            if not rec:
                continue
            with np.errstate(all="ignore"):
                import warnings

                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", RuntimeWarning)
                    mean = np.nanmean(np.asarray(rec, dtype=float), axis=0)
            cells = ", ".join(
                f"{n} {100 * v:.0f}" for n, v in zip(labels, mean, strict=True) if np.isfinite(v)
            )
            lines.append(f"| {NAMES.get(h, h)} | {mode or 'raw'} | {cells} |\n")
    return "".join(lines)


def _recall(fold: dict[str, Any], mode: str | None, head: str) -> list[float] | None:
    """A fold's per-class recall of ``head``: raw (``None``), decoded by ``mode``, or of the
    live rows (``"live raw"``, ``"live"``: decoded); None where the fold has none."""
    if mode in ("live raw", "live"):
        live = fold.get("live", {}).get("raw" if mode == "live raw" else "decoded", {})
        return live[head]["recall"] if head in live else None
    src = fold["scores"] if mode is None else fold.get("decoded", {}).get(mode, {})
    return src[head]["recall"] if head in src else None


def plot_learning_curves(folds: list[dict[str, Any]], heads: tuple[str, ...], path) -> bool:
    """Train (dashed) and validation (solid) accuracy per epoch, one panel per head, one
    colour per fold; returns False when no fold logged curves."""
    curves = [(f.get("name", f["fold"]), f.get("info", {}).get("curves")) for f in folds]
    curves = [(n, c) for n, c in curves if c and c.get("epoch")]
    if not curves:
        return False
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(heads), figsize=(3.0 * len(heads), 3.0), squeeze=False)
    for ax, h in zip(axes[0], heads, strict=True):
        for i, (name, c) in enumerate(curves):
            colour = f"C{i % 10}"
            for split, style in (("train", "--"), ("val", "-")):
                ys = c.get(f"{split}/acc_{h}")
                if ys:
                    pts = [
                        (e, 100 * y) for e, y in zip(c["epoch"], ys, strict=True) if y is not None
                    ]
                    if pts:
                        ax.plot(
                            *zip(*pts, strict=True),
                            style,
                            color=colour,
                            lw=1,
                            label=f"{name} {split}" if h == heads[0] else None,
                        )
        ax.set_title(NAMES.get(h, h))
        ax.set_xlabel("epoch", fontsize=8)
        ax.set_ylim(0, 100)
    axes[0][0].set_ylabel("accuracy (%)")
    fig.legend(fontsize=6, loc="lower center", ncol=min(6, 2 * len(curves)))
    fig.subplots_adjust(bottom=0.3)
    save_figure(fig, path)
    return True


def plot_confusions(
    confusions: dict[str, np.ndarray],
    names: dict[str, list[str]],
    path: str | os.PathLike,
    title: str = "",
) -> None:
    """One PNG with a normalised confusion matrix per head."""
    plt = _pyplot()
    heads = list(confusions)
    fig, axes = plt.subplots(1, len(heads), figsize=(3.2 * len(heads), 3.4), squeeze=False)
    for ax, h in zip(axes[0], heads, strict=True):
        m = np.asarray(confusions[h], dtype=np.float64)
        norm = m / np.maximum(m.sum(1, keepdims=True), 1)
        ax.imshow(norm, vmin=0, vmax=1, cmap="Blues")
        ax.set_title(h)
        labels = names.get(h)
        if labels and len(labels) <= 8:
            ax.set_xticks(range(len(labels)), labels, rotation=45, fontsize=7)
            ax.set_yticks(range(len(labels)), labels, fontsize=7)
        ax.set_xlabel("predicted", fontsize=8)
        ax.set_ylabel("true", fontsize=8)
    if title:
        fig.suptitle(title)
    save_figure(fig, path)


def _pyplot():
    """matplotlib.pyplot on the headless Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path: str | os.PathLike) -> None:
    """Write a matplotlib figure as PNG atomically, and close it."""
    import io

    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    _pyplot().close(fig)
    atomic_write_bytes(path, buf.getvalue())


def plot_accuracy_bars(
    groups: dict[str, dict[str, dict[str, Any]]],
    heads: tuple[str, ...],
    path: str | os.PathLike,
    title: str = "",
) -> None:
    """Grouped bars (mean ± std, percent) per head for several methods.

    ``groups``: method -> summary (head -> {"mean", "std"}), as the CV reports hold them;
    a head a method lacks is left out.
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(3.2 + 1.9 * len(heads), 3.6))
    width = 0.8 / max(len(groups), 1)
    for i, (method, summary) in enumerate(groups.items()):
        shift = (i - (len(groups) - 1) / 2) * width
        hs = [h for h in heads if h in summary]
        ax.bar(
            [heads.index(h) + shift for h in hs],
            [summary[h]["mean"] for h in hs],
            width,
            yerr=[summary[h].get("std", 0) for h in hs],
            label=method,
            capsize=2,
        )
    ax.set_xticks(range(len(heads)), heads)
    ax.set_ylim(0, 100)
    ax.set_ylabel("accuracy (%)")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))  # beside the bars
    if title:
        ax.set_title(title)
    save_figure(fig, path)


def write_cv_outputs(cv: dict[str, Any], task, out_dir: str | os.PathLike) -> Path:
    """``report.md``, ``confusion.png`` (summed over folds) and ``curves.png`` for a ``cv.json``."""
    out = Path(out_dir)
    folds = cv["folds"]
    heads = tuple(h for h in (*task.state_heads, "action") if folds and h in folds[0]["scores"])
    report = cv_report(cv, task)
    if heads:
        conf = {
            h: np.sum([np.asarray(f["scores"][h]["confusion"]) for f in folds], axis=0)
            for h in heads
        }
        names = {"theta": list(task.orientations), "action": list(task.actions)}
        plot_confusions(
            conf, names, out / "confusion.png", title=f"{cv.get('label', '')} — {task.name}"
        )
        if plot_learning_curves(folds, heads, out / "curves.png"):
            report += "\n![learning curves: train dashed, validation solid](curves.png)\n"
        report += "\n![confusion matrices, summed over folds](confusion.png)\n"
    atomic_write_text(out / "report.md", report)
    return out / "report.md"
