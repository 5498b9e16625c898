"""The reproduction report: the paper's Tables 2-5 with our numbers beside theirs."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from sanet.decoding import DECODE_MODES, REPORT_DECODE
from sanet.paper import (
    PENETRATION,
    TABLE2_SANET,
    TABLE2_TWO_STREAM,
    TABLE3_ABLATIONS,
    TABLE3_CLAIMS,
    TABLE4_CENTROID,
    TABLE4_SANET,
    TABLE5,
)
from sanet.training.report import markdown_table, paper_summary, plot_accuracy_bars

MARGIN = 1.0  # percentage points: a difference smaller than this is "no change"
HEADS4 = ("X", "Y", "theta", "action")  # the patrol heads every table shows
HEADS5 = ("X", "Y", "Z", "theta", "action")
NOISE = ("boxes", "human", "dim")  # the scenarios of the paper's noise test
TARGETS = {"X": 97.0, "Y": 97.0, "theta": 97.0, "action": 95.0}  # sanet+ decoded, checked


# the reproduction's held-out robustness scenarios (Table 5), in the paper's order
ROBUSTNESS = ("boxes", "human", "dim", "occlusion")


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


def paired_change(
    full: dict[str, dict[str, float]], ablated: dict[str, dict[str, float]], head: str
) -> tuple[float, float, int] | None:
    """Ablated minus full accuracy (points), mean and std over the folds both ran."""
    common = sorted(set(full) & set(ablated))
    d = [
        100 * (ablated[f][head] - full[f][head])
        for f in common
        if head in full[f] and head in ablated[f]
    ]
    return (float(np.mean(d)), float(np.std(d)), len(d)) if d else None


def robust_summaries(rob: dict[str, Any], key: str) -> dict[str, dict[str, dict[str, float]]]:
    """Per test (noise, occlusion, new hallway): mean ± std over its held-out episodes."""
    if key not in rob:
        return {}
    tests = {
        "noise": [f"patrol_{s}" for s in NOISE],
        "occlusion": ["patrol_occlusion"],
        "new hallway": ["patrol_new_hallway"],
    }
    out = {}
    for test, sets in tests.items():
        eps = {f"{s}/{e}": a for s in sets if s in rob[key] for e, a in rob[key][s].items()}
        if eps:
            out[test] = episodes_summary(eps)
    return out


def _step(r: dict[str, Any], name: str) -> dict[str, Any] | None:
    return r["steps"].get(name)


def _summ(r: dict[str, Any], name: str, key: str = "summary", mode: str | None = None):
    s = _step(r, name)
    if not s:
        return None
    if mode is not None:
        return (s.get(key) or {}).get(mode)
    return s.get(key)


def write_report_plots(r: dict[str, Any], out: Path) -> None:
    """The report's bar charts, as PNGs in ``out`` (``render_report`` links those it finds)."""
    groups = {
        "SA-Net (paper net), episode split": _summ(r, "cv_patrol_paper_episode"),
        "SA-Net (paper net), frame split": _summ(r, "cv_patrol_paper_frame"),
        "sanet+ raw": _summ(r, "cv_patrol_plus_episode"),
        "sanet+ decoded": _summ(r, "cv_patrol_plus_episode", "summary_decoded", REPORT_DECODE),
        "centroid": _summ(r, "centroid_patrol"),
        "two-stream CNN": _summ(r, "two_stream_patrol"),
    }
    groups = {k: v for k, v in groups.items() if v}
    if groups:
        plot_accuracy_bars(groups, HEADS4, out / "typical.png", "patrol: k-fold CV")
    rob = _step(r, "robustness")
    if rob:
        rg = {}
        for key, name in (
            ("sanet", "SA-Net"),
            ("sanet_plus_decoded", "sanet+ decoded"),
            ("centroid", "centroid"),
        ):
            for test, s in robust_summaries(rob, key).items():
                rg[f"{name}, {test}"] = s
        if rg:
            plot_accuracy_bars(rg, HEADS4, out / "robustness.png", "held-out episodes")


def _image(out: Path, name: str, alt: str) -> str:
    return f"![{alt}]({name})\n" if (out / name).exists() else ""


def _mean(s: dict[str, Any] | None, h: str) -> float | None:
    return None if not s or h not in s else s[h]["mean"]


def _claim(ok: bool | None) -> str:
    return "n/a" if ok is None else ("holds" if ok else "**does not hold**")


def _cv_rows(r: dict[str, Any], task: str, label: str) -> list[tuple]:
    """Table 2 rows of one task: both networks, both splits, raw/balanced/decoded."""
    rows = []
    for step, method in (
        (f"cv_{task}_paper_frame", "SA-Net (paper's network), frame split"),
        (f"cv_{task}_paper_episode", "SA-Net (paper's network), episode split"),
        (f"cv_{task}_plus_episode", "sanet+, episode split"),
    ):
        s = _step(r, step)
        if not s:
            continue
        rows.append((label, f"{method}: accuracy", s["summary"]))
        rows.append((label, "... balanced accuracy", s.get("summary_balanced")))
        for mode in (REPORT_DECODE, *(m for m in DECODE_MODES[1:] if m != REPORT_DECODE)):
            dec = (s.get("summary_decoded") or {}).get(mode)
            if dec and "plus" in step:
                rows.append((label, f"... decoded ({mode})", dec))
                rows.append(
                    (label, f"... decoded ({mode}), balanced", s["summary_decoded_balanced"][mode])
                )
    return rows


def _training_lines(r: dict[str, Any]) -> list[str]:
    lines = [
        "| CV | fold | epochs run (planned) | best epoch | stopped by | train min |",
        "|---|---|---|---|---|---|",
    ]
    for name, s in r["steps"].items():
        if not name.startswith("cv_") or not s or "training" not in s:
            continue
        for f, info in sorted(s["training"].items(), key=lambda kv: int(kv[0])):
            if not info:
                continue
            lines.append(
                f"| {name[3:]} | {f} | {info.get('epochs_run')} ({info.get('planned_epochs')}) | "
                f"{info.get('best_epoch')} | {info.get('stopped_by')} | "
                f"{(info.get('train_seconds') or 0) / 60:.1f} |"
            )
    return lines


def _ablation_table(
    r: dict[str, Any], full_step: str, variants: list[str], paper: bool
) -> list[str]:
    full = _step(r, full_step)
    if not full:
        return []
    lines = ["| ablation | X | Y | θ | action | paper's claim |", "|---|---|---|---|---|---|"]
    for v in variants:
        s = _step(r, f"{full_step}_{v}")
        if not s:
            continue
        cells = []
        for h in HEADS4:
            pc = paired_change(full.get("per_fold", {}), s.get("per_fold", {}), h)
            cells.append("" if pc is None else f"{pc[0]:+.2f} ± {pc[1]:.2f}")
        claim = ""
        if paper:
            checks = []
            for h in TABLE3_CLAIMS[v]:
                pc = paired_change(full.get("per_fold", {}), s.get("per_fold", {}), h)
                checks.append(f"{h} lower: {_claim(None if pc is None else -pc[0] > MARGIN)}")
            claim = "; ".join(checks)
        lines.append(f"| {v} | " + " | ".join(cells) + f" | {claim} |")
    return lines


def _plus_recipe(cfg: dict[str, Any]) -> str:
    """sanet+'s training recipe in words (runs made before it had its own: the paper's)."""
    if "plus_epochs" not in cfg:
        return "with the same recipe"
    val = cfg["plus_val_fraction"]
    kept = f"validation share {val}" if val else "no validation share, the last epoch kept"
    return (
        f"at most {cfg['plus_epochs']} epochs, {kept}, loss weights `{cfg['plus_class_weights']}`"
    )


def _rank(order, key) -> int:
    """``key``'s place in ``order``; keys it does not name go last."""
    return order.index(key) if key in order else len(order)


def render_report(r: dict[str, Any], out: Path) -> str:
    cfg = r["config"]
    quick = cfg["patrol_episodes"] <= 6
    lines = [
        "# SA-Net reproduction on the simulated worlds\n",
        f"Made by `sanet reproduce{' --quick' if quick else ''}`, seed {cfg['seed']}; "
        f"{cfg['folds']}-fold CV, input size preset `{cfg['size']}`; every training at most "
        f"{cfg['budget_min']} min of wall clock; the paper's network at most {cfg['epochs']} "
        f"epochs, validation share {cfg['val_fraction']} and patience {cfg['patience']}, loss "
        f"weights `{cfg['class_weights']}`; sanet+ {_plus_recipe(cfg)}. Ours are mean ± std over "
        "folds (Tables 2-4) or over held-out episodes (Table 5); the paper's numbers come from "
        "its physical robots, a reference, not a target to match digit for digit. "
        "*SA-Net (paper's network)* is the network exactly as the paper describes it; "
        "*sanet+* is the recogniser sanet users run: the same streams given the camera "
        "calibration, a foreground channel and motion cues, and sequence decoding.\n",
    ]
    gen = r["generate"]
    lines.append("## Data\n")
    lines.append("| set | episodes | frames (this run) | generation s |\n|---|---|---|---|")
    # the generator's order (patrol, its held-out sets, manipulation), also after a resume
    # read them back from JSON in key order
    order = ["patrol", *(f"patrol_{x}" for x in (*ROBUSTNESS, "new_hallway")), "manipulation"]
    for name, g in sorted(gen.items(), key=lambda kv: _rank(order, kv[0])):
        if isinstance(g, dict) and "written" in g:
            lines.append(
                f"| {name} | {g['written'] + g['skipped']} | {g['frames']} | {g['seconds']:.0f} |"
            )
    s = _step(r, "cv_patrol_paper_episode") or {}
    lines.append(
        f"\nPatrol CV samples: {s.get('num_samples')} ({s.get('num_episodes')} episodes, "
        f"{cfg['frames']} frames each at {cfg['width']}x{cfg['height']}, {cfg['fps']:g} Hz).\n"
    )

    lines.append("## Table 2: k-fold cross-validation\n")
    rows = _cv_rows(r, "patrol", "Patrolling")
    rows += [
        ("Patrolling", "Two-stream CNN (ours), episode split", _summ(r, "two_stream_patrol")),
        (
            "Patrolling",
            "SA-Net (paper, physical, frame split)",
            paper_summary(TABLE2_SANET["patrol"]),
        ),
        ("Patrolling", "Two-stream CNN (paper)", paper_summary(TABLE2_TWO_STREAM["patrol"])),
    ]
    if cfg["manipulation_episodes"]:
        rows += _cv_rows(r, "manipulation", "Manipulation")
        rows += [
            (
                "Manipulation",
                "SA-Net (paper, physical, frame split)",
                paper_summary(TABLE2_SANET["manipulation"]),
            ),
            (
                "Manipulation",
                "Two-stream CNN (paper)",
                paper_summary(TABLE2_TWO_STREAM["manipulation"]),
            ),
        ]
    lines.append(markdown_table(rows, HEADS5))
    lines.append(
        "**Frame split vs episode split.** Under the paper's protocol (frame split) the test "
        "frames' neighbours, a third of a second away and nearly the same image, are in "
        "training: it measures how well the network fits and interpolates the recordings it "
        "was trained on. Under the episode split every test frame comes from a recording the "
        "model never saw: it measures recognition. The gap between the two rows is what the "
        "paper's numbers leave unmeasured; the episode split is the one sanet reports.\n"
    )
    lines.append(_image(out, "typical.png", "every method per head, patrol"))
    for step in ("cv_patrol_plus_episode", "cv_patrol_paper_frame", "cv_patrol_paper_episode"):
        st = _step(r, step)
        if st and st.get("report"):
            lines.append(
                f"- {step[3:]}: [report with learning curves and per-class recall]({st['report']})"
            )
    lines.append(
        "\n### Training: how long each fold trained and where its validation curve peaked\n"
    )
    lines += _training_lines(r)
    lines.append("")

    if cfg.get("vantage_split"):
        lines.append("## Generalisation: leave one vantage point out\n")
        lines.append("Trained on three vantage points, tested on the fourth (one fold each).\n")
        rows = []
        for step, method in (
            ("cv_patrol_paper_vantage", "SA-Net (paper's network)"),
            ("cv_patrol_plus_vantage", "sanet+"),
        ):
            st = _step(r, step)
            if st:
                rows.append(("Patrolling", f"{method}: accuracy", st["summary"]))
                rows.append(("Patrolling", "... balanced", st.get("summary_balanced")))
                if "plus" in step and st.get("summary_decoded"):
                    rows.append(
                        (
                            "Patrolling",
                            f"... decoded ({REPORT_DECODE})",
                            st["summary_decoded"].get(REPORT_DECODE),
                        )
                    )
        lines.append(markdown_table(rows, HEADS4))

    lines.append("## Table 3: ablations (patrolling)\n")
    lines.append(
        "Each is the full model with one part off, trained and tested on the same "
        f"episodes (the first {cfg['ablation_folds']} folds); change = ablated minus full, "
        "paired by fold, mean ± std (points); the paper's claim holds when the mean drop "
        f"exceeds {MARGIN:.0f} point.\n"
    )
    lines.append("**The paper's network:**\n")
    lines += _ablation_table(r, "cv_patrol_paper_episode", list(cfg["ablations"]), paper=True)
    rows = [
        ("Patrolling", f"w/o {a[3:]} (paper)", paper_summary(TABLE3_ABLATIONS[a]))
        for a in cfg["ablations"]
    ]
    lines.append("\nThe paper's own ablation rows:\n")
    lines.append(markdown_table(rows, HEADS4))
    lines.append("**sanet+ (raw, before decoding): what each addition buys**\n")
    lines += _ablation_table(r, "cv_patrol_plus_episode", list(cfg["plus_ablations"]), paper=False)
    lines.append("")

    cen = _summ(r, "centroid_patrol")
    lines.append("## Table 4: against the centroid method, typical conditions\n")
    rows = [
        ("Patrolling", "SA-Net (paper's network, ours)", _summ(r, "cv_patrol_paper_episode")),
        (
            "Patrolling",
            "sanet+ decoded (ours)",
            _summ(r, "cv_patrol_plus_episode", "summary_decoded", REPORT_DECODE),
        ),
        ("Patrolling", "sanet+ raw (ours)", _summ(r, "cv_patrol_plus_episode")),
        ("Patrolling", "Centroid (ours)", cen),
        ("Patrolling", "SA-Net (paper, physical)", paper_summary(TABLE4_SANET["patrol"])),
        ("Patrolling", "Centroid (paper, physical)", paper_summary(TABLE4_CENTROID)),
    ]
    lines.append(markdown_table(rows, HEADS4))
    det = (_step(r, "centroid_patrol") or {}).get("detection")
    if det and "detection" in det:
        lines.append(
            f"Centroid marker detection rate: {det['detection']['mean']:.1f}% of samples.\n"
        )

    rob = _step(r, "robustness")
    if rob:
        lines.append(
            "## Table 5: robustness (trained on the typical episodes, tested on held-out ones)\n"
        )
        rows = []
        for key, name in (
            ("sanet", "SA-Net (paper's network)"),
            ("sanet_plus", "sanet+ raw"),
            ("sanet_plus_decoded", "sanet+ decoded"),
            ("centroid", "Centroid"),
        ):
            for test, summ in robust_summaries(rob, key).items():
                rows.append((test, f"{name} (ours)", summ))
        for k, v in TABLE5.items():
            rows.append((k.split()[1], f"{k.split()[0]} (paper)", paper_summary(v)))
        lines.append(markdown_table(rows, HEADS4))
        lines.append(
            _image(out, "robustness.png", "held-out noise, occlusion and hallway episodes")
        )

    pen = _step(r, "penetration")
    if pen and "skipped" not in pen:
        lines.append("## Section 4.6: penetrating the patrol by IRL\n")
        lines.append("| recogniser | success % (ours) | paper |\n|---|---|---|")
        from sanet.experiments.penetrate_report import RECOGNIZERS

        success = pen.get("success", {})
        for k in sorted(success, key=lambda k: _rank(RECOGNIZERS, k)):
            v = success[k]
            paper = PENETRATION.get(k)
            lines.append(
                f"| {pen.get('labels', {}).get(k, k)} | {v['mean']:.1f} ± {v['std']:.1f} | "
                f"{'' if paper is None else f'{paper[0]:.1f} ± {paper[1]:.1f}'} |"
            )
        if pen.get("report"):
            lines.append(f"\nFull report: [{pen['report']}]({pen['report']})\n")

    lines.append("## The paper's orderings and sanet+'s targets\n")
    lines.append("| claim | ours | holds |\n|---|---|---|")
    plus_dec = _summ(r, "cv_patrol_plus_episode", "summary_decoded", REPORT_DECODE)
    plus_raw = _summ(r, "cv_patrol_plus_episode")
    plus_bal = _summ(r, "cv_patrol_plus_episode", "summary_decoded_balanced", REPORT_DECODE)
    paper_ep = _summ(r, "cv_patrol_paper_episode")
    paper_fr = _summ(r, "cv_patrol_paper_frame")
    for h in HEADS4:
        v = _mean(paper_fr, h)
        lines.append(
            f"| paper's network, frame split, {h} >= 95 | {v or 0:.2f} | "
            f"{_claim(None if v is None else v >= 95)} |"
        )
    for h in HEADS4:
        v = _mean(plus_dec, h)
        lines.append(
            f"| sanet+ decoded {h} >= {TARGETS[h]:.0f} | {v or 0:.2f} | "
            f"{_claim(None if v is None else v >= TARGETS[h])} |"
        )
        b = _mean(plus_bal, h)
        lines.append(
            f"| sanet+ decoded balanced {h} >= 90 | {b or 0:.2f} | "
            f"{_claim(None if b is None else b >= 90)} |"
        )
    for name, summ in (
        ("sanet+ decoded", plus_dec),
        ("sanet+ raw", plus_raw),
        ("SA-Net (paper's network)", paper_ep),
    ):
        for h in HEADS4:
            s, c = _mean(summ, h), _mean(cen, h)
            ok = None if s is None or c is None else s > c
            lines.append(
                f"| {name} above centroid on {h} | {s or 0:.2f} vs {c or 0:.2f} | {_claim(ok)} |"
            )
    ts, sa = _mean(_summ(r, "two_stream_patrol"), "action"), _mean(paper_ep, "action")
    lines.append(
        f"| SA-Net above the two-stream CNN on action | {sa or 0:.2f} vs {ts or 0:.2f} | "
        f"{_claim(None if ts is None or sa is None else sa > ts)} |"
    )
    if rob:
        for test in ("noise", "occlusion"):
            a = robust_summaries(rob, "sanet_plus_decoded").get(test)
            c = robust_summaries(rob, "centroid").get(test)
            for h in HEADS4:
                s_, c_ = _mean(a, h), _mean(c, h)
                ok = None if s_ is None or c_ is None else s_ > c_
                lines.append(
                    f"| sanet+ decoded above centroid on {h} under {test} | "
                    f"{s_ or 0:.2f} vs {c_ or 0:.2f} | {_claim(ok)} |"
                )

    lines.append("\n## Wall times\n")
    for k, v in r.get("step_seconds", {}).items():
        if v is not None:
            lines.append(f"- {k}: {v / 60:.1f} min")
    lines.append(
        f"\nMachine: {r['machine']['platform']}, {r['machine']['cpus']} CPUs, "
        f"{r['machine']['jobs']} jobs.\n"
    )
    return "\n".join(lines) + "\n"
