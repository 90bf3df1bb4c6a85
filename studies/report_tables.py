"""Markdown tables of report.py's numbers (``analyze``'s dict): the STUDY.md section of a study and its full
report.md (the same plus one row per run); and the v1 studies' table from their study.json."""

from __future__ import annotations

import statistics
from pathlib import Path
from typing import Any

from report_data import METRICS, SUMMARIES, parse_condition

SUMMARY_LABEL = {"chosen": "val-chosen", "final": "final", "last3": "last 3", "auc": "AUC"}


def f2(x: float | None, digits: int = 2) -> str:
    return "-" if x is None else f"{x:.{digits}f}"


def fp(p: float | None) -> str:
    if p is None:
        return "-"
    return f"{p:.3f}" if p >= 0.001 else f"{p:.1e}"


def fci(ci, digits: int = 2) -> str:
    return "-" if ci is None else f"[{ci[0]:.{digits}f}, {ci[1]:.{digits}f}]"


def mean_ci(d: dict[str, Any]) -> str:
    return "-" if d["mean"] is None else f"{d['mean']:.2f} {fci(d['ci'])}"


def short(cond: str) -> str:
    """'scratch n25', 'transfer n50->n25' (source size -> target size)."""
    c = parse_condition(cond)
    if c["source_size"] is None:
        return f"{c['mode']} n{c['size']}"
    return f"{c['mode']} n{c['source_size']}->n{c['size']}"


def _table(head: list[str], rows: list[list[str]]) -> list[str]:
    return [
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
        *("| " + " | ".join(r) + " |" for r in rows),
    ]


def condition_tables(data: dict[str, Any]) -> list[str]:
    steps = data["design"]["steps"]
    lines = [
        "Per run on the test seeds: val-chosen = the checkpoint with the best validation success_once (ties: the "
        f"earliest); final = step {steps[-1]}; last 3 = mean of the last three checkpoints; AUC = trapezoid area "
        f"over steps {steps[0]}-{steps[-1]} divided by {steps[-1] - steps[0]} (step 0, transfer's zero-shot, "
        "left out of all four).",
        "",
    ]
    for m in METRICS:
        rows = [
            [name, f"{c['complete_runs']}/{c['runs']}", *(mean_ci(c[m][s]) for s in SUMMARIES)]
            for name, c in data["conditions"].items()
        ]
        lines += [f"Test {m}, mean over seeds [95% bootstrap interval]:", ""]
        lines += _table(["condition", "runs", *(SUMMARY_LABEL[s] for s in SUMMARIES)], rows) + [""]
    return lines


def comparison_table(data: dict[str, Any], metrics: tuple[str, ...] = METRICS) -> list[str]:
    rows = []
    chosen = [r for r in data["comparisons"] if r["metric"] in metrics]
    for r in chosen:
        w, p = r["welch"], r["permutation"]
        welch = "-" if w["t"] is None else f"t = {w['t']:.2f} ({w['df']:.1f}), p = {fp(w['p'])}"
        rows.append([
            r["family"], f"{short(r['a'])} − {short(r['b'])}", f"{r['metric']} {SUMMARY_LABEL[r['summary']]}",
            f"{r['diff']:+.2f} {fci(r['diff_ci'])}", f2(r["hedges_g"]), welch, fp(w.get("p_holm")),
            f"{fp(p['p'])} ({'exact, ' if p['exact'] else ''}{p['relabelings']})", fp(p.get("p_holm")),
        ])  # fmt: skip
    if not rows:
        return ["No comparisons yet (each side needs two complete runs).", ""]
    head = ["family", "a − b", "outcome", "difference [95% CI]", "Hedges' g", "Welch t (df), p", "Holm",
            "permutation p (relabelings)", "Holm"]  # fmt: skip
    floors = sorted({(r["n_a"], r["n_b"], 2 / r["permutation"]["relabelings"]) for r in chosen
                     if r["permutation"]["exact"]})  # fmt: skip
    floor = "; ".join(f"{a} + {b} seeds: {x:.3f}" for a, b, x in floors)
    return [
        "Seed-level values; the interval resamples each condition's seeds independently. Holm corrects within "
        "one family and one outcome (the val-chosen success_once is the primary outcome, the others secondary). "
        f"The exact permutation p cannot fall below 2 / relabelings ({floor}).",
        "",
        *_table(head, rows),
        "",
    ]


def threshold_table(data: dict[str, Any]) -> list[str]:
    rows = []
    for name, t in data["threshold"].items():
        med = f"{t['km_median']:.0f}" if t["km_median"] is not None else f"> {t['censored_at']}"
        rows.append([name, f"{t['reached']}/{t['runs']}", med, ", ".join(map(str, t["per_run"]))])
    thr = data["design"]["threshold"]
    return [
        f"First test checkpoint with success_once ≥ {thr:g} (step 0 counts for transfer); a run that never "
        'reaches it is censored at the last step ("> S"); median: Kaplan-Meier.',
        "",
        *_table(["condition", "reached", "median steps", "per run (seed order)"], rows),
        "",
    ]


def plateau_table(data: dict[str, Any]) -> list[str]:
    rows = [
        [name, f"{p['best']:.3f} (step {p['best_step']})", f"{p['last3']:.3f}", f"{p['gap']:.3f}",
         "yes" if p["within"] else "no"]
        for name, p in data["plateau"].items()
    ]  # fmt: skip
    pts = data["settings"]["plateau_points"] * 100
    return [
        f"Mean test success_once curve over seeds: has the last-3 mean come within {pts:g} points of the best "
        "checkpoint (the training-length criterion, stated for scratch)?",
        "",
        *_table(["condition", "best", "last 3", "gap", "plateaued"], rows),
        "",
    ]


def variance_table(data: dict[str, Any], metrics: tuple[str, ...] = METRICS) -> list[str]:
    rows = []
    for v in (v for v in data["variance"] if v["metric"] in metrics):
        sds = ", ".join(f"{short(c)} {f2(s, 3)}" for c, s in zip(v["conditions"], v["sds"], strict=True))
        tests = [f"W = {f2(v['tests'][c]['W'])}, p = {fp(v['tests'][c]['p'])}" for c in ("median", "mean")]
        rows.append([v["mode"], f"{v['metric']} {SUMMARY_LABEL[v['summary']]}", sds, *tests])
    if not rows:
        return []
    power = data["variance"][0]["power"]
    ratios = list(power["median"])
    lines = [
        "Seed-to-seed spread across sizes, per mode: Brown-Forsythe (Levene centred on medians) and Levene "
        "(centred on means).",
        "",
        *_table(["mode", "outcome", "sd per size", "Brown-Forsythe", "Levene"], rows),
        "",
        f"Power of these tests: the share of {data['settings']['power_sims']:,} simulated normal data sets "
        "with p < 0.05, sds growing geometrically by the ratio from the largest dataset to the smallest (ratio "
        "1: the false-positive rate):",
        "",
    ]
    power_rows = []
    for v in {v["mode"]: v for v in data["variance"]}.values():
        for c, label in (("median", "Brown-Forsythe"), ("mean", "Levene")):
            cells = [f"{v['power'][c][r]:.2f}" for r in ratios]
            power_rows.append([v["mode"], "/".join(map(str, v["seeds"])), label, *cells])
    head = ["mode", "seeds per size", "test", *(f"sd ratio {float(r):g}" for r in ratios)]
    return lines + _table(head, power_rows) + [""]


def zero_shot_table(data: dict[str, Any]) -> list[str]:
    rows = []
    for name, z in data["zero_shot"].items():
        cells = []
        for split, m in (("test", "success_once"), ("test", "success_at_end"), ("val", "success_once")):
            d = z.get(split, {}).get(m)
            cells.append("-" if d is None else f"{mean_ci(d)}; {d['pooled']['k']}/{d['pooled']['n']} "
                                               f"{fci(d['pooled']['wilson'])}")  # fmt: skip
        rows.append([name, str(z["runs"]), *cells])
    if not rows:
        return []
    return [
        "Zero-shot: each source scored on the target before fine-tuning (step 0): mean over seeds "
        "[bootstrap]; episodes pooled [Wilson].",
        "",
        *_table(["condition", "runs", "test success_once", "test success_at_end", "val success_once"], rows),
        "",
    ]


def forgetting_table(data: dict[str, Any]) -> list[str]:
    rows = []
    for name, f in data["forgetting"].items():
        for m in METRICS:
            d = f[m]
            rows.append([name, m, mean_ci(d["source"]), mean_ci(d["after"]),
                         f"{f2(d['share_kept'])} {fci(d['share_kept_ci'])}"])  # fmt: skip
    if not rows:
        return []
    return [
        "Forgetting, on the source task's test seeds: the source checkpoint, the fine-tuned run's last "
        "checkpoint, and the share kept (mean after / mean source; the interval resamples seeds).",
        "",
        *_table(["condition", "metric", "source", "after fine-tuning", "share kept"], rows),
        "",
    ]


def _rate_ci(r: dict[str, Any]) -> str:
    return f"{r['rate']:.2f} {fci((r['lo'], r['hi']))}"


def pooled_tables(data: dict[str, Any], split: str = "test") -> list[str]:
    names = list(data["pooled"])
    lines = []
    for m in METRICS:
        steps = sorted({r["step"] for n in names for r in data["pooled"][n][split][m]})
        by = {n: {r["step"]: r for r in data["pooled"][n][split][m]} for n in names}
        rows = [[str(s), *(_rate_ci(by[n][s]) if s in by[n] else "-" for n in names)] for s in steps]
        lines += [f"{split.capitalize()} {m} per checkpoint, episodes pooled over seeds [Wilson 95%]:", ""]
        lines += _table(["step", *map(short, names)], rows) + [""]
    return lines


def run_table(data: dict[str, Any]) -> list[str]:
    rows = []
    for r in data["runs"]:
        once, end = r["success_once"], r["success_at_end"]
        reach = str(r["threshold_step"]) if r["threshold_reached"] else f"> {r['threshold_step']}"
        chosen = f"{r['chosen_step']} ({r['chosen_val_success_once']:.2f})"
        scores = [f"{once[s]:.2f} / {end[s]:.2f}" for s in SUMMARIES]
        rows.append([short(r["condition"]), str(r["seed"]), chosen, *scores, reach])
    head = ["condition", "seed", "chosen step (val)", *(f"{SUMMARY_LABEL[s]} once / end" for s in SUMMARIES),
            "steps to threshold"]  # fmt: skip
    return ["Per run, test seeds (success_once / success_at_end):", "", *_table(head, rows), ""]


def study_markdown(data: dict[str, Any]) -> tuple[str, str]:
    """(the STUDY.md section, the full report.md) of one study; the section leaves success_at_end's
    comparisons and variance tests to report.md."""
    steps = data["design"]["steps"]
    intro = (
        f"{len(data['runs'])} complete runs (test and validation seeds at every checkpoint, steps "
        f"{steps[0]}-{steps[-1]}); {len(data['incomplete_runs'])} incomplete, left out. Bootstrap: "
        f"{data['settings']['resamples']:,} resamples of the seeds, seeded."
    )

    def body(metrics: tuple[str, ...], note: str) -> list[str]:
        sections = [
            condition_tables(data), comparison_table(data, metrics), threshold_table(data), plateau_table(data),
            variance_table(data, metrics), zero_shot_table(data), forgetting_table(data), pooled_tables(data),
        ]  # fmt: skip
        return [f"### {data['study']}", "", intro + note, "", *(line for sec in sections for line in sec)]

    where = f" success_at_end's comparisons and variance tests: studies/results/{data['study']}/report.md."
    brief = body(("success_once",), where)
    plots = [f"![{p}]({p})" for p in data.get("plots", [])]
    full = body(METRICS, "") + run_table(data) + plots + [""]
    return "\n".join(brief), "\n".join(full)


def _mean_sd(xs: list[float], digits: int) -> str:
    if not xs:
        return "-"
    sd = statistics.stdev(xs) if len(xs) > 1 else 0.0
    return f"{statistics.fmean(xs):.{digits}f} ± {sd:.{digits}f}"


def _steps(curves: list[list[tuple[int, float]]], threshold: float) -> str:
    from demokit.study.metrics import steps_to_threshold

    hits = [t for t in (steps_to_threshold(c, threshold) for c in curves) if t is not None]
    return f"{_mean_sd([float(h) for h in hits], 0)} ({len(hits)}/{len(curves)})"


def legacy_table(name: str, path: Path) -> str:
    """The v1 studies' table (no per-episode CSVs): saturation and steps to 50%/80% from study.json."""
    from demokit.manifest_types import StudyManifest
    from demokit.study.metrics import saturation

    study = StudyManifest.read(path)
    lines = [
        f"### {name}",
        "",
        f"{study.metric}, 50 unseen evaluation seeds per checkpoint; mean ± sd over the seeds whose runs are "
        "evaluated at every checkpoint (how many; the checkpoints column also shows runs still in progress).",
        "",
        "| condition | seeds | checkpoints | saturation | steps to 50% | steps to 80% |",
        "|---|---|---|---|---|---|",
    ]
    for cond in study.curves:
        every = study.seed_curves(cond)
        full = max(len(c) for c in every)  # a run with fewer checkpoints is still being evaluated
        curves = [c for c in every if len(c) == full]
        sats = [x for x in (saturation(c) for c in curves) if x is not None]
        done = "/".join(str(len(c)) for c in every)
        lines.append(
            f"| {cond} | {len(curves)} | {done} | {_mean_sd(sats, 2)} | {_steps(curves, 0.5)} | "
            f"{_steps(curves, 0.8)} |"
        )
    return "\n".join(lines) + "\n"
