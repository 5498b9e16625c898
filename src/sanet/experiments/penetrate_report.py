"""The penetration experiment's results: ``results.json``'s summaries, ``report.md`` and
``penetration.png``.

Success rates are summarised like the paper's: the mean and (population) std of the
per-set success over ``sets`` sets of consecutive runs; the count of successes over all
runs and its 95% Wilson interval show how little 30 binary runs resolve, and the success
over the planner's replayed decisions (other rollout seeds) how much of it was luck. The
table gives, per recogniser, the success rate with the paper's number beside it, the
learnt policies' agreement with the patrol world's true controller, the recognition
accuracy on the frames where a patroller was in view, and how many trajectories the
observer got; the random-start attacker is the lower bound and "some start time is safe"
the ceiling of any choice of start time. The plot shows the success bars beside the
paper's, and per run how recognition accuracy relates to policy agreement and to success.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from sanet.data.format import atomic_write_text, read_json
from sanet.training.report import _pyplot, save_figure

# Paper, Section 4.6: success rate (%) over 3 sets of 10 runs, mean and std.
PAPER_SUCCESS = {"sanet": (63.3, 8.2), "centroid": (43.9, 7.2)}
LABELS = {
    "gt": "ground truth (upper bound)",
    "sanet": "learnt recogniser",  # results written before the network was recorded
    "centroid": "centroid method",
    "random": "random start (lower bound)",
    "feasible": "some start time is safe (ceiling)",
}
RECOGNIZERS = ("gt", "sanet", "centroid")  # the order every table and plot lists them in
ARCH_LABELS = {"sanet+": "sanet+ (learnt)", "paper": "SA-Net, the paper's network (learnt)"}


def recognizer_label(name: str, entry: dict[str, Any] | None = None) -> str:
    """A recogniser's name in the reports: the learnt one named by its network."""
    arch = (entry or {}).get("arch")
    return ARCH_LABELS.get(arch, LABELS[name]) if name == "sanet" else LABELS.get(name, name)


# -- summaries ------------------------------------------------------------------------------
def summarize_sets(values: list[float], sets: int) -> dict[str, Any]:
    """Mean and (population) std in percent over the sets of consecutive runs."""
    per_set = [100.0 * float(np.mean(v)) for v in np.array_split(np.asarray(values, float), sets)]
    return {"mean": float(np.mean(per_set)), "std": float(np.std(per_set)), "per_set": per_set}


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95% Wilson score interval (percent) of a success rate from ``n`` binary runs."""
    if n == 0:
        return (float("nan"), float("nan"))
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (100 * max(0.0, centre - half), 100 * min(1.0, centre + half))


def mean_std(values: list[float]) -> dict[str, float]:
    """Mean and (population) std of the finite values (NaN when there are none)."""
    v = np.asarray([x for x in values if x is not None and np.isfinite(x)], dtype=np.float64)
    return {
        "mean": float(v.mean()) if len(v) else float("nan"),
        "std": float(v.std()) if len(v) else float("nan"),
    }


def load_results(out: Path, config: dict[str, Any]) -> dict[str, Any]:
    """The results of earlier calls in ``out`` (same configuration), to add recognisers to."""
    path = out / "results.json"
    old = read_json(path) if path.exists() else {}
    return {
        "config": config,
        "paper": {k: {"mean": m, "std": s} for k, (m, s) in PAPER_SUCCESS.items()},
        "recognizers": old.get("recognizers", {}),
        "timings": old.get("timings", {}),
    }


def aggregate_runs(
    per_run: list[dict], sets: int, tag: dict, rec_s: float, play_s: float
) -> dict[str, Any]:
    """One recogniser's entry of ``results.json``: success over the sets (with the count of
    successes and its 95% interval), policy agreement, recognition accuracy, the runs."""
    acc_keys = ("X", "Y", "theta", "action", "state_action", "recognised")
    acc_keys += tuple(k for k in per_run[0]["accuracy"] if k.startswith("recall_"))
    return {
        "tag": tag,
        "success": {
            **summarize_sets([float(r["success"]) for r in per_run], sets),
            "successes": int(sum(r["success"] for r in per_run)),
            "runs": len(per_run),
            "ci95": wilson_interval(int(sum(r["success"] for r in per_run)), len(per_run)),
        },
        "success_replayed": summarize_sets(
            [float(np.mean([r["success"], *r.get("replays", [])])) for r in per_run], sets
        ),
        "policy_agreement": mean_std([100 * r["policy_agreement"] for r in per_run]),
        "accuracy": {
            k: mean_std([100 * r["accuracy"].get(k, float("nan")) for r in per_run])
            for k in acc_keys
        },
        "trajectories_per_patroller": mean_std(
            [float(np.mean(r["trajectories"])) for r in per_run]
        ),
        "recognition_s": rec_s,
        "play_s": play_s,
        "runs": per_run,
    }


def _pm(s: dict[str, float] | None, digits: int = 1) -> str:
    if not s or s.get("mean") is None or not np.isfinite(s["mean"]):
        return "---"
    return f"{s['mean']:.{digits}f} ± {s['std']:.{digits}f}"


def render_markdown(results: dict[str, Any]) -> str:
    cfg, rec = results["config"], results["recognizers"]
    paper = results["paper"]
    g = cfg["game"]
    lines = [
        "# Penetrating the patrol: IRL from recognised state-action pairs (paper Section 4.6)",
        "",
        f"{cfg['runs']} runs in {cfg['sets']} sets, seed {cfg['seed']}; the attacker watches from "
        f"`{cfg['vantage']}` for {cfg['observe_seconds']:.0f} s at {cfg['fps']:g} Hz, learns each "
        f"patroller from {cfg['observe']['count']} trajectories of {cfg['observe']['length']} "
        f"primitives by {'online' if cfg['online'] else 'batch'} MCE IRL (`{cfg['features']}` "
        f"features), then may start within {g['max_wait']:.0f} s and drives "
        f"{results['game']['run_seconds']:.1f} s from {tuple(g['start'])} to {tuple(g['goal'])} at "
        f"{g['speed']} m/s; a patroller sees {g['fov_range']} m within ±{g['fov_half_angle_deg']}°.",
        "",
        "| Method | Success % (ours) | runs (95% CI %) | over planner seeds % | Success % (paper) "
        "| Policy agreement % | State-action acc. % | Recognised % | Trajectories / patroller |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name in RECOGNIZERS:
        if name not in rec:
            continue
        r = rec[name]
        s = r["success"]
        ci = f"{s['successes']}/{s['runs']} ({s['ci95'][0]:.0f}-{s['ci95'][1]:.0f})"
        lines.append(
            f"| {recognizer_label(name, rec.get(name))} | {_pm(s)} | {ci} | {_pm(r.get('success_replayed'))} | "
            f"{_pm(paper.get(name))} | "
            f"{_pm(r['policy_agreement'])} | {_pm(r['accuracy']['state_action'])} | "
            f"{_pm(r['accuracy']['recognised'])} | {_pm(r['trajectories_per_patroller'])} |"
        )
    for name in ("random", "feasible"):
        lines.append(
            f"| {recognizer_label(name, rec.get(name))} | {_pm(results[name]['success'])} | --- | --- | --- | --- | --- | --- "
            "| --- |"
        )
    if "sanet" in rec:
        tag = rec["sanet"]["tag"]
        lines += [
            "",
            f"{recognizer_label('sanet', rec['sanet'])}: model `{tag['model']}`, detector "
            f"`{tag['detector']}`; the paper's column is its SA-Net's.",
        ]
    lines += [
        "",
        "Recognition on the observed frames (%, mean ± std over runs): accuracy per head, and "
        "the recall of each action (the share of its frames recognised as it):",
        "",
        "| Method | X | Y | θ | action | recall forward | stop | turn_left | turn_right |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    heads = ("X", "Y", "theta", "action", *(f"recall_{a}" for a in ACTIONS))
    for name in RECOGNIZERS:
        if name in rec:
            a = rec[name]["accuracy"]
            lines.append(
                f"| {recognizer_label(name, rec.get(name))} | "
                + " | ".join(_pm(a.get(h)) for h in heads)
                + " |"
            )
    lines += ["", *accuracy_vs_success(rec)]
    lines += ["", "![success and recognition](penetration.png)", "", "Per set (success %):", ""]
    for name in RECOGNIZERS:
        if name in rec:
            sets = ", ".join(f"{v:.0f}" for v in rec[name]["success"]["per_set"])
            lines.append(f"- {recognizer_label(name, rec.get(name))}: {sets}")
    t = results.get("timings", {})
    lines += [
        "",
        "Wall time (s): "
        + ", ".join(f"{k} {v:.0f}" for k, v in sorted(t.items()))
        + "; "
        + ", ".join(
            f"{n} recognition {r['recognition_s']:.0f}, play {r['play_s']:.0f}"
            for n, r in rec.items()
        )
        + ".",
    ]
    return "\n".join(lines) + "\n"


BINS = (0, 40, 60, 80, 101)
ACTIONS = ("forward", "stop", "turn_left", "turn_right")


def accuracy_vs_success(rec: dict[str, Any]) -> list[str]:
    """Success of the runs of every recogniser pooled by their state-action accuracy."""
    runs = [
        (100 * r["accuracy"].get("state_action", np.nan), r["success"], r["policy_agreement"])
        for v in rec.values()
        for r in v["runs"]
    ]
    if not runs:
        return []
    acc = np.array([a for a, _, _ in runs])
    ok = np.array([s for _, s, _ in runs], dtype=float)
    agr = np.array([g for _, _, g in runs]) * 100
    lines = [
        "Recognition accuracy and success, every recogniser's runs pooled by their "
        "state-action accuracy on the observed frames:",
        "",
        "| state-action accuracy % | runs | success % | policy agreement % |",
        "|---|---|---|---|",
    ]
    for lo, hi in zip(BINS, BINS[1:], strict=False):
        sel = (acc >= lo) & (acc < hi)
        if sel.any():
            lines.append(
                f"| {lo}-{min(hi, 100)} | {int(sel.sum())} | {100 * ok[sel].mean():.1f} | "
                f"{agr[sel].mean():.1f} |"
            )
    return lines


def plot(results: dict[str, Any], path: str | Path) -> None:
    plt = _pyplot()
    rec = results["recognizers"]
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4))
    names = [n for n in RECOGNIZERS if n in rec] + ["random", "feasible"]
    ours = [rec[n]["success"] if n in rec else results[n]["success"] for n in names]
    x = np.arange(len(names))
    ax.bar(
        x - 0.2,
        [s["mean"] for s in ours],
        0.4,
        yerr=[s["std"] for s in ours],
        capsize=3,
        label="ours",
    )
    paper = [results["paper"].get(n) for n in names]
    ax.bar(
        x + 0.2,
        [p["mean"] if p else 0 for p in paper],
        0.4,
        yerr=[p["std"] if p else 0 for p in paper],
        capsize=3,
        hatch="//",
        label="paper",
    )
    ticks = [recognizer_label(n, rec.get(n)).split(" (")[0] for n in names]
    ax.set_xticks(x, ticks, rotation=20, ha="right")
    ax.set_ylabel("success % (mean ± std over sets)")
    ax.set_ylim(0, 105)
    ax.legend(loc="upper center")
    for n in names:
        if n not in rec:
            continue
        runs = rec[n]["runs"]
        acc = [100 * r["accuracy"].get("state_action", np.nan) for r in runs]
        agr = [100 * r["policy_agreement"] for r in runs]
        ok = np.array([r["success"] for r in runs])
        sc = bx.scatter(np.array(acc)[ok], np.array(agr)[ok], marker="o", label=f"{n}: success")
        bx.scatter(
            np.array(acc)[~ok],
            np.array(agr)[~ok],
            marker="x",
            color=sc.get_facecolor()[0],
            label=f"{n}: seen",
        )
    bx.set_xlabel("state-action recognition accuracy on observed frames (%)")
    bx.set_ylabel("policy agreement with the true patrol (%)")
    bx.legend(fontsize=7, loc="lower right")
    save_figure(fig, path)


def write_report(results: dict[str, Any], out: str | Path) -> Path:
    out = Path(out)
    plot(results, out / "penetration.png")
    path = out / "report.md"
    atomic_write_text(path, render_markdown(results))
    return path
