"""The reproduction report: the paper's Tables 2-5 with our numbers beside theirs."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from sanet.paper import TABLE2_SANET as PAPER_TABLE2
from sanet.paper import TABLE2_TWO_STREAM as PAPER_TWO_STREAM
from sanet.paper import TABLE3_ABLATIONS as PAPER_ABLATIONS
from sanet.paper import TABLE3_CLAIMS as ABLATION_CLAIMS
from sanet.paper import TABLE4_CENTROID as PAPER_CENTROID_TYPICAL
from sanet.paper import TABLE5 as PAPER_ROBUST
from sanet.training.report import markdown_table, paper_summary, plot_accuracy_bars

NOISE = ("boxes", "human", "dim")  # the scenarios of the paper's noise test

MARGIN = 1.0  # percentage points: a difference smaller than this is "no change"
HEADS4 = ("X", "Y", "theta", "action")  # the patrol heads every table shows


def episodes_summary(per_episode: dict[str, dict[str, float]]) -> dict[str, dict[str, float]]:
    """Mean and std over episodes (percent) of per-episode accuracies."""
    heads = sorted({h for a in per_episode.values() for h in a})
    out = {}
    for h in heads:
        v = np.array([a[h] for a in per_episode.values() if h in a and np.isfinite(a[h])]) * 100
        if len(v):
            out[h] = {"mean": float(v.mean()), "std": float(v.std()), "folds": len(v)}
    return out


def folds_summary(
    per_fold: dict[str, dict[str, float]], folds: list[str]
) -> dict[str, dict[str, float]]:
    """Mean and std (percent) of per-fold accuracies over the given folds only."""
    return episodes_summary({f: per_fold[f] for f in folds if f in per_fold})


def paired_change(full: dict[str, dict[str, float]], ablated: dict[str, dict[str, float]],
                  head: str) -> tuple[float, float, int] | None:  # fmt: skip
    """Ablated minus full accuracy (points), mean and std over the folds both ran."""
    common = sorted(set(full) & set(ablated))
    d = [100 * (ablated[f][head] - full[f][head]) for f in common
         if head in full[f] and head in ablated[f]]  # fmt: skip
    return (float(np.mean(d)), float(np.std(d)), len(d)) if d else None


def robust_summaries(rob: dict[str, Any]) -> dict[str, dict[str, dict[str, float]]]:
    """ "SA-Net noise", "Centroid occlusion", ...: mean ± std over the held-out episodes."""
    agg = {}
    for method, key in (("SA-Net", "sanet"), ("Centroid", "centroid")):
        noise = {f"{s}/{e}": a for s in NOISE for e, a in rob[key][s].items()}
        agg[f"{method} noise"] = episodes_summary(noise)
        agg[f"{method} occlusion"] = episodes_summary(rob[key]["occlusion"])
    return agg


def ablation_baseline(r: dict[str, Any]) -> tuple[dict[str, Any], str]:
    """SA-Net's summary on the folds the ablations ran, and a label naming those folds."""
    full_folds = r["sanet_patrol"].get("per_fold", {})
    abl_folds = sorted(
        {f for res in r["ablations"].values() for f in res.get("per_fold", {})}, key=int
    )
    if not (full_folds and abl_folds):
        return r["sanet_patrol"]["summary"], "all folds"
    return folds_summary(full_folds, abl_folds), f"folds {', '.join(abl_folds)}"


def write_report_plots(r: dict[str, Any], out: Path) -> None:
    """The report's bar charts, as PNGs in ``out`` (``render_report`` links those it finds)."""
    full = r["sanet_patrol"]["summary"]
    plots = {"typical.png": ({"SA-Net": full, "centroid": r["centroid_patrol"]["summary"],
                              "two-stream CNN": r["two_stream_patrol"]["summary"]},
                             "patrol, typical conditions: k-fold CV"),
             "ablations.png": ({"SA-Net full": ablation_baseline(r)[0],
                                **{f"w/o {a[3:]}": res["summary"] for a, res in r["ablations"].items()}},
                               "ablations (same folds)"),
             "robustness.png": (robust_summaries(r["robustness"]), "held-out noise and occlusion episodes")}  # fmt: skip
    for name, (groups, title) in plots.items():
        plot_accuracy_bars(groups, HEADS4, out / name, title)


def _image(out: Path, name: str, alt: str) -> str:
    return f"![{alt}]({name})\n" if (out / name).exists() else ""


def _mean(s: dict[str, Any] | None, h: str) -> float | None:
    return None if not s or h not in s else s[h]["mean"]


def _claim(ok: bool | None) -> str:
    return "n/a" if ok is None else ("holds" if ok else "**does not hold**")


def render_report(r: dict[str, Any], out: Path) -> str:
    cfg = r["config"]
    full = r["sanet_patrol"]["summary"]
    lines = ["# SA-Net reproduction on the simulated worlds\n",
             f"Made by `sanet reproduce` ({'--quick' if cfg['patrol_episodes'] <= 6 else 'full'}), seed {cfg['seed']}; "
             f"{cfg['folds']}-fold CV split by episode, input size preset `{cfg['size']}`, {cfg['epochs']} epochs max. "
             "Ours are mean ± std over folds (Tables 2-4) or over episodes (Table 5); the paper's numbers are from "
             "its physical robots, so they are a reference, not a target to match digit for digit.\n"]  # fmt: skip

    gen = r["generate"]
    lines.append("## Data\n")
    lines.append("| set | episodes | frames | generation s |\n|---|---|---|---|")
    for name, g in gen.items():
        if isinstance(g, dict) and "written" in g:
            lines.append(
                f"| {name} | {g['written'] + g['skipped']} | {g['frames']} (this run) | {g['seconds']:.0f} |"
            )
    lines.append(f"\nPatrol CV samples: {r['sanet_patrol'].get('num_samples')} "
                 f"({r['sanet_patrol'].get('num_episodes')} episodes, {cfg['frames']} frames each at "
                 f"{cfg['width']}x{cfg['height']}).\n")  # fmt: skip

    lines.append("## Table 2: 5-fold cross-validation\n")
    rows = [("Patrolling", "SA-Net (ours)", full), ("Patrolling", "SA-Net (paper)", paper_summary(PAPER_TABLE2["patrol"])),
            ("Patrolling", "Two-stream CNN (ours)", r["two_stream_patrol"]["summary"]),
            ("Patrolling", "Two-stream CNN (paper)", paper_summary(PAPER_TWO_STREAM["patrol"]))]  # fmt: skip
    if "sanet_manipulation" in r:
        rows += [("Manipulation", "SA-Net (ours)", r["sanet_manipulation"]["summary"]),
                 ("Manipulation", "SA-Net (paper)", paper_summary(PAPER_TABLE2["manipulation"])),
                 ("Manipulation", "Two-stream CNN (paper)", paper_summary(PAPER_TWO_STREAM["manipulation"]))]  # fmt: skip
    lines.append(markdown_table(rows))
    lines.append(_image(out, "typical.png", "SA-Net, centroid and two-stream CNN per head"))
    lines.append(
        _image(out, "cv/patrol_full/confusion.png", "SA-Net confusion matrices, all test folds")
    )

    lines.append("## Table 3: ablations (patrolling)\n")
    full_folds = r["sanet_patrol"].get("per_fold", {})
    same, tag = ablation_baseline(r)
    lines.append(f"Each ablation is the same model with one switch off, trained and tested on the "
                 f"same episodes as SA-Net ({tag} of the split).\n")  # fmt: skip
    rows = [("Patrolling", f"SA-Net full (ours, {tag})", same)]
    for a, res in r["ablations"].items():
        rows.append(("Patrolling", f"w/o {a[3:]} (ours)", res["summary"]))
        rows.append(("Patrolling", f"w/o {a[3:]} (paper)", paper_summary(PAPER_ABLATIONS[a])))
    lines.append(markdown_table(rows, HEADS4))
    lines.append("Does each ablation lower the heads the paper says it lowers? Change = ablated minus "
                 f"full, paired by fold (mean ± std); it holds if the mean drop exceeds {MARGIN:.0f} point.\n")  # fmt: skip
    lines.append("| ablation | head | full | ablated | change | claim |\n|---|---|---|---|---|---|")
    for a, res in r["ablations"].items():
        for h in ABLATION_CLAIMS[a]:
            f, v = _mean(same, h), _mean(res["summary"], h)
            pc = paired_change(full_folds, res.get("per_fold", {}), h)
            if pc is None and f is not None and v is not None:
                pc = (v - f, 0.0, 0)
            ok = None if pc is None else -pc[0] > MARGIN
            change = "" if pc is None else f"{pc[0]:+.2f} ± {pc[1]:.2f}"
            lines.append(f"| {a} | {h} | {f or 0:.2f} | {v or 0:.2f} | {change} | {_claim(ok)} |")
    lines.append("")
    lines.append(_image(out, "ablations.png", "SA-Net and its ablations per head"))

    cen = r["centroid_patrol"]["summary"]
    lines.append("## Table 4: SA-Net vs the centroid method, typical conditions\n")
    lines.append(markdown_table([
        ("Patrolling", "SA-Net (ours)", full), ("Patrolling", "Centroid (ours)", cen),
        ("Patrolling", "SA-Net (paper, physical)", paper_summary({"X": (97.23, 0.29), "Y": (98.12, 0.49),
                                                                   "theta": (96.25, 0.67), "action": (96.16, 0.68)})),
        ("Patrolling", "Centroid (paper, physical)", paper_summary(PAPER_CENTROID_TYPICAL)),
    ], HEADS4))  # fmt: skip
    det = r["centroid_patrol"].get("detection")
    if det and "detection" in det:
        lines.append(
            f"Centroid marker detection rate: {det['detection']['mean']:.1f}% of samples.\n"
        )

    rob = r["robustness"]
    lines.append(
        "## Table 5: robustness (trained/calibrated on typical episodes, tested on held-out ones)\n"
    )
    rows = []
    agg = robust_summaries(rob)
    for test in ("noise", "occlusion"):
        for method in ("SA-Net", "Centroid"):
            rows.append((test, f"{method} (ours)", agg[f"{method} {test}"]))
            rows.append(
                (test, f"{method} (paper)", paper_summary(PAPER_ROBUST[f"{method} {test}"]))
            )
    lines.append(markdown_table(rows, HEADS4))
    lines.append(
        _image(
            out, "robustness.png", "SA-Net and centroid on held-out noise and occlusion episodes"
        )
    )
    lines.append("Per scenario (ours, mean over episodes):\n")
    rows = [
        (s, m, episodes_summary(rob[k][s]))
        for s in rob["sanet"]
        for m, k in (("SA-Net", "sanet"), ("Centroid", "centroid"))
    ]
    lines.append(markdown_table(rows, HEADS4))

    lines.append("## The paper's orderings\n")
    lines.append("| claim | ours | holds |\n|---|---|---|")
    for h in HEADS4:
        s, c = _mean(full, h), _mean(cen, h)
        ok = None if s is None or c is None else s > c
        lines.append(
            f"| SA-Net above centroid on {h} (typical) | {s or 0:.2f} vs {c or 0:.2f} | {_claim(ok)} |"
        )
    for test in ("noise", "occlusion"):
        for h in HEADS4:
            s, c = _mean(agg[f"SA-Net {test}"], h), _mean(agg[f"Centroid {test}"], h)
            ok = None if s is None or c is None else s > c
            lines.append(
                f"| SA-Net above centroid on {h} under {test} | {s or 0:.2f} vs {c or 0:.2f} | {_claim(ok)} |"
            )
    ts = _mean(r["two_stream_patrol"]["summary"], "action")
    sa = _mean(full, "action")
    lines.append(f"| SA-Net above the two-stream CNN on action | {sa or 0:.2f} vs {ts or 0:.2f} | "
                 f"{_claim(None if ts is None or sa is None else sa > ts)} |")  # fmt: skip

    lines.append("\n## Wall times\n")
    for k, v in r.get("step_seconds", {}).items():
        if v is not None:
            lines.append(f"- {k}: {v / 60:.1f} min")
    for a, res in r["ablations"].items():
        lines.append(f"- cv ablation {a}: {res.get('seconds', 0) / 60:.1f} min")
    lines.append(f"\nMachine: {r['machine']['platform']}, {r['machine']['cpus']} CPUs.\n")
    return "\n".join(lines) + "\n"
