"""Accuracy tables laid out like the paper's, and confusion-matrix figures."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from sanet.data.format import atomic_write_bytes, atomic_write_text

# The paper's Table 2 (5-fold CV on its physical data), in percent: mean, std.
PAPER_TABLE2: dict[str, dict[str, tuple[float, float]]] = {
    "patrol": {
        "X": (98.85, 0.02),
        "Y": (99.97, 0.014),
        "theta": (99.99, 0.01),
        "action": (99.74, 0.01),
    },
    "manipulation": {
        "X": (97.64, 0.02),
        "Y": (95.22, 0.01),
        "Z": (96.16, 0.49),
        "theta": (98.17, 0.04),
        "action": (99.13, 0.02),
    },  # fmt: skip
}
COLUMNS = ("X", "Y", "Z", "theta", "action")


def confusion_matrix(y: np.ndarray, pred: np.ndarray, n: int) -> np.ndarray:
    """Counts ``[true, predicted]`` of an ``n``-class head."""
    m = np.zeros((n, n), dtype=np.int64)
    np.add.at(m, (np.asarray(y, dtype=np.int64), np.asarray(pred, dtype=np.int64)), 1)
    return m


def summarize_folds(fold_accs: list[dict[str, float]]) -> dict[str, dict[str, float]]:
    """Per head: mean and (population) std of the fold accuracies, in percent."""
    heads = sorted({h for a in fold_accs for h in a})
    out = {}
    for h in heads:
        v = np.array([a[h] for a in fold_accs if h in a and np.isfinite(a[h])]) * 100
        if len(v):
            out[h] = {"mean": float(v.mean()), "std": float(v.std()), "folds": len(v)}
    return out


def fmt_cell(s: dict[str, float] | None) -> str:
    return "---" if s is None else f"{s['mean']:.2f} ± {s['std']:.2f}"


def markdown_table(
    rows: list[tuple[str, str, dict[str, dict[str, float]] | None]],
    columns: tuple[str, ...] = COLUMNS,
) -> str:
    """A Markdown table with one row per (task, method, summary)."""
    lines = ["| Task | Method | " + " | ".join("θ" if c == "theta" else c for c in columns) + " |",
             "|---|---|" + "---|" * len(columns)]  # fmt: skip
    for task, method, summ in rows:
        summ = summ or {}
        lines.append(
            f"| {task} | {method} | " + " | ".join(fmt_cell(summ.get(c)) for c in columns) + " |"
        )
    return "\n".join(lines) + "\n"


def paper_summary(table: dict[str, tuple[float, float]]) -> dict[str, dict[str, float]]:
    return {h: {"mean": m, "std": s} for h, (m, s) in table.items()}


def cv_report(cv: dict[str, Any], task_name: str) -> str:
    """Markdown report of one cross-validation run, beside the paper's Table 2."""
    boxes = cv.get("boxes", "gt")
    rows = [
        (task_name, f"{cv.get('label', 'SA-Net')} (ours, simulated, {boxes} boxes)", cv["summary"])
    ]
    if cv.get("summary_end_to_end"):
        rows.append(
            (task_name, "... end to end (missed detections count wrong)", cv["summary_end_to_end"])
        )
    if task_name in PAPER_TABLE2:
        rows.append((task_name, "SA-Net (paper, physical)", paper_summary(PAPER_TABLE2[task_name])))
    text = [f"# Cross-validation: {task_name}\n", markdown_table(rows)]
    rel = {h: s for h, s in cv["summary"].items() if h.startswith("d")}
    if rel:
        text.append("\nRelative-offset heads (training aid): " +
                    ", ".join(f"{h} {fmt_cell(s)}" for h, s in sorted(rel.items())) + "\n")  # fmt: skip
    text.append(f"\n{len(cv['folds'])} folds, {cv.get('num_episodes', '?')} episodes, "
                f"{cv.get('num_samples', '?')} samples; split: {cv.get('split', '')}; "
                f"wall time {cv.get('seconds', 0):.0f} s.\n")  # fmt: skip
    for f in cv["folds"]:
        accs = ", ".join(f"{h} {100 * a:.2f}" for h, a in f["accuracy"].items())
        text.append(
            f"- fold {f['fold']}: {f['test_samples']} test samples, {f['epochs_run']} epochs: {accs}\n"
        )
    return "".join(text)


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
        ax.bar([heads.index(h) + shift for h in hs], [summary[h]["mean"] for h in hs], width,
               yerr=[summary[h].get("std", 0) for h in hs], label=method, capsize=2)  # fmt: skip
    ax.set_xticks(range(len(heads)), heads)
    ax.set_ylim(0, 100)
    ax.set_ylabel("accuracy (%)")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))  # beside the bars
    if title:
        ax.set_title(title)
    save_figure(fig, path)


def write_cv_outputs(cv: dict[str, Any], task, out_dir: str | os.PathLike) -> Path:
    """``report.md`` and ``confusion.png`` (summed over folds) for a ``cv.json``."""
    out = Path(out_dir)
    atomic_write_text(out / "report.md", cv_report(cv, task.name))
    heads = [
        h for h in (*task.state_heads, "action") if cv["folds"] and h in cv["folds"][0]["confusion"]
    ]
    conf = {h: np.sum([np.asarray(f["confusion"][h]) for f in cv["folds"]], axis=0) for h in heads}
    names = {"theta": list(task.orientations), "action": list(task.actions)}
    plot_confusions(
        conf, names, out / "confusion.png", title=f"{cv.get('label', 'SA-Net')} — {task.name}"
    )
    return out / "report.md"
