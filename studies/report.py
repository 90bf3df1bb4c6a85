"""The statistics of the v2 studies (studies/transfer_v2.toml, studies/source_size_v2.toml) from their
committed per-episode CSVs (studies/results/<study>/episodes/*.csv), as markdown tables for STUDY.md and a
JSON of every number (studies/results/<study>/report.json, report.md, report_curves_*.png).

Per run, on the trained checkpoints (step 0 left out): the checkpoint chosen on the validation seeds
(best success_once, ties to the earliest) scored on the test seeds, the final checkpoint, the mean of the
last three and the area under the curve over the target steps divided by their range, for success_once and
success_at_end. Per condition: means over seeds with 95% percentile-bootstrap intervals (10,000 resamples
of the seeds, seeded). Comparisons (transfer vs scratch at each size; source sizes against each other):
difference of means with its stratified bootstrap interval, Hedges' g, Welch's t-test and an exact
permutation test, Holm-corrected within each family and outcome. Also pooled Wilson intervals per
checkpoint, Kaplan-Meier steps to the threshold (runs that never reach it are censored at the last step),
the Brown-Forsythe and Levene tests of equal spread across sizes with their simulated power, forgetting
(the source's own PickCube score against the fine-tuned run's), zero-shot step-0 scores and the plateau
check. Only complete runs (test and validation at every checkpoint) enter the statistics; the helpers are
studies/report_data.py (CSVs to runs), stats.py (the tests), report_tables.py and report_plots.py.

    .venv/bin/python studies/report.py            # writes the results files, prints the markdown
    .venv/bin/python studies/report.py --write    # also replaces the generated block of STUDY.md
    .venv/bin/python studies/report.py --studies cpu_transfer cpu_source_size   # the v1 tables (study.json)
"""

from __future__ import annotations

import argparse
import json
import statistics
import zlib
from pathlib import Path
from typing import Any

import report_tables
from report_data import (
    CURVE,
    FORGETTING,
    METRICS,
    SOURCE,
    SUMMARIES,
    TEST,
    VAL,
    Design,
    Run,
    build_runs,
    by_condition,
    design_from_config,
    infer_design,
    is_complete,
    parse_condition,
    read_episodes,
    run_summary,
)
from stats import (
    CENTERS,
    RESAMPLES,
    bootstrap_diff_ci,
    bootstrap_mean_ci,
    bootstrap_ratio_ci,
    hedges_g,
    holm,
    km_median,
    levene,
    levene_power,
    permutation_test,
    welch,
    wilson,
)

ROOT = Path(__file__).resolve().parents[1]
STUDIES = ("transfer_v2", "source_size_v2")
BEGIN, END = "<!-- report.py: begin -->", "<!-- report.py: end -->"
PLATEAU_POINTS = 0.02  # scratch has plateaued when its last-3 mean is within 2 points of its best
# sd ratios (smallest dataset / largest) at which the variance tests' power is simulated (1: their size)
POWER_RATIOS = (1.0, 2.0, 4.0)
POWER_SIMS = 10_000


def rng_seed(*parts: object) -> int:
    """A fixed seed per quantity (the same numbers on every run, independent draws across quantities)."""
    return zlib.crc32("|".join(map(str, parts)).encode())


def describe(values: list[float], seed: int) -> dict[str, Any]:
    """Mean, sd and 95% bootstrap interval over seeds."""
    if not values:
        return {"n": 0, "values": [], "mean": None, "sd": None, "ci": None}
    sd = statistics.stdev(values) if len(values) > 1 else 0.0
    return {
        "n": len(values),
        "values": values,
        "mean": statistics.fmean(values),
        "sd": sd,
        "ci": bootstrap_mean_ci(values, seed),
    }


def outcome_values(summaries: list[dict[str, Any]], metric: str, summary: str) -> list[float]:
    return [s[metric][summary] for s in summaries]


def condition_stats(study: str, cond: str, summaries: list[dict[str, Any]], n_runs: int) -> dict[str, Any]:
    """Every outcome (metric x summary) of one condition over its complete runs."""
    out: dict[str, Any] = {**parse_condition(cond), "complete_runs": len(summaries), "runs": n_runs}
    out["seeds"] = [s["seed"] for s in summaries]
    for m in METRICS:
        out[m] = {
            s: describe(outcome_values(summaries, m, s), rng_seed(study, cond, m, s)) for s in SUMMARIES
        }
    return out


def comparison_pairs(conds: dict[str, dict[str, Any]]) -> list[tuple[str, str, str]]:
    """(family, a, b): every transfer condition against scratch at the same target size ("transfer vs
    scratch"), and transfer conditions of one target size against each other by source size ("source
    size", the smaller source as b)."""
    pairs = []
    for a, ca in conds.items():
        if ca["mode"] == "scratch":
            continue
        for b, cb in conds.items():
            same = (cb["target"], cb["size"]) == (ca["target"], ca["size"])
            if same and cb["mode"] == "scratch":
                pairs.append(("transfer vs scratch", a, b))
            elif same and cb["mode"] == ca["mode"] and (cb["source_size"] or 0) < (ca["source_size"] or 0):
                pairs.append(("source size", a, b))
    order = {name: i for i, name in enumerate(conds)}
    return sorted(pairs, key=lambda p: (p[0] != "transfer vs scratch", order[p[1]], order[p[2]]))


def compare(a: list[float], b: list[float], seed: int) -> dict[str, Any]:
    """Difference of means (a - b) with its stratified bootstrap interval, Hedges' g, Welch, permutation."""
    diff = statistics.fmean(a) - statistics.fmean(b)
    return {
        "n_a": len(a),
        "n_b": len(b),
        "diff": diff,
        "diff_ci": bootstrap_diff_ci(a, b, seed),
        "hedges_g": hedges_g(a, b),
        "welch": welch(a, b),
        "permutation": permutation_test(a, b, seed),
    }


def comparisons(study: str, conds: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """Every pair of comparison_pairs on every outcome; Holm across the pairs of one family and outcome."""
    out = []
    pairs = comparison_pairs(conds)
    for family in dict.fromkeys(f for f, _, _ in pairs):
        members = [(a, b) for f, a, b in pairs if f == family]
        for m in METRICS:
            for s in SUMMARIES:
                rows = []
                for a, b in members:
                    va, vb = conds[a][m][s]["values"], conds[b][m][s]["values"]
                    if len(va) < 2 or len(vb) < 2:
                        continue
                    res = compare(va, vb, rng_seed(study, a, b, m, s))
                    rows.append({"family": family, "a": a, "b": b, "metric": m, "summary": s, **res})
                for key in ("welch", "permutation"):
                    for row, adj in zip(rows, holm([r[key]["p"] for r in rows]), strict=True):
                        row[key]["p_holm"] = adj
                out += rows
    return out


def pooled(runs: list[Run]) -> dict[str, dict[str, list[dict[str, Any]]]]:
    """Per split and metric, per curve step: episodes pooled over the runs, rate and Wilson 95% interval."""
    out: dict[str, dict[str, list[dict[str, Any]]]] = {}
    for split in (TEST, VAL):
        steps = sorted({s for r in runs for s in r.steps(split)})
        out[split] = {}
        for m in METRICS:
            rows = []
            for s in steps:
                cells = [r.cells[(CURVE, split, s)] for r in runs if (CURVE, split, s) in r.cells]
                k, n = sum(getattr(c, m) for c in cells), sum(c.n for c in cells)
                lo, hi = wilson(k, n)
                rows.append(
                    {"step": s, "runs": len(cells), "k": k, "n": n, "rate": k / n, "lo": lo, "hi": hi}
                )
            out[split][m] = rows
    return out


def threshold(summaries: list[dict[str, Any]], design: Design) -> dict[str, Any]:
    """Steps to the threshold with censoring: how many runs reached it, the Kaplan-Meier median (None:
    beyond the last step), and each run's step ("> S" when censored at S)."""
    times = [s["threshold_step"] for s in summaries]
    reached = [s["threshold_reached"] for s in summaries]
    hits = [t for t, r in zip(times, reached, strict=True) if r]
    return {
        "threshold": design.threshold,
        "reached": len(hits),
        "runs": len(summaries),
        "km_median": km_median(times, reached) if summaries else None,
        "censored_at": design.steps[-1],
        "per_run": [t if r else f"> {t}" for t, r in zip(times, reached, strict=True)],
        "median_of_reached": statistics.median(hits) if hits else None,
    }


def variance_power(study: str, mode: str, seeds_by_size: list[int]) -> dict[str, dict[str, float]]:
    """Per centre (median: Brown-Forsythe; mean: Levene), per sd ratio in POWER_RATIOS: the simulated power
    to find p < 0.05 for normal seed-level values with these seed counts (largest dataset first) whose sds
    grow geometrically by that ratio from the largest dataset to the smallest (the claim under test)."""
    return {
        c: {str(r): levene_power(seeds_by_size, r, c, POWER_SIMS, 0.05, rng_seed(study, mode, c, r))
            for r in POWER_RATIOS}
        for c in CENTERS
    }  # fmt: skip


def variance_tests(study: str, conds: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """Per mode with at least two conditions (sizes) of two or more complete runs: Brown-Forsythe's and
    Levene's tests of equal seed-to-seed spread across them on every outcome, with their power."""
    out = []
    for mode in dict.fromkeys(c["mode"] for c in conds.values()):
        names = [n for n, c in conds.items() if c["mode"] == mode and c["complete_runs"] >= 2]
        if len(names) < 2:
            continue
        largest_first = sorted(names, key=lambda n: -(conds[n]["source_size"] or conds[n]["size"]))
        power = variance_power(study, mode, [conds[n]["complete_runs"] for n in largest_first])
        for m in METRICS:
            for s in SUMMARIES:
                groups = [conds[n][m][s]["values"] for n in names]
                out.append(
                    {"mode": mode, "conditions": names, "seeds": [len(g) for g in groups], "metric": m,
                     "summary": s, "sds": [conds[n][m][s]["sd"] for n in names],
                     "tests": {c: levene(groups, c) for c in CENTERS}, "power": power}
                )  # fmt: skip
    return out


def forgetting(study: str, cond: str, runs: list[Run]) -> dict[str, Any] | None:
    """A transfer condition's source score on its own task (phase source) against the fine-tuned run's
    last checkpoint there (phase forgetting), per metric over the runs having both; share kept = mean
    after / mean source, its interval from resampling the (source, after) pairs of the seeds."""
    both = [r for r in runs if _one(r, SOURCE) and _one(r, FORGETTING)]
    if not both:
        return None
    out: dict[str, Any] = {"runs": len(both), "seeds": [r.seed for r in both]}
    for m in METRICS:
        src = [_one(r, SOURCE).rate(m) for r in both]
        after = [_one(r, FORGETTING).rate(m) for r in both]
        seed = rng_seed(study, cond, "forgetting", m)
        mean_src = statistics.fmean(src)
        out[m] = {
            "source": describe(src, seed),
            "after": describe(after, seed + 1),
            "share_kept": statistics.fmean(after) / mean_src if mean_src > 0 else None,
            "share_kept_ci": bootstrap_ratio_ci(after, src, seed + 2),
        }
    return out


def _one(run: Run, phase: str):
    cells = [c for (ph, sp, _), c in run.cells.items() if ph == phase and sp == TEST]
    return cells[0] if len(cells) == 1 else None


def zero_shot(study: str, cond: str, runs: list[Run]) -> dict[str, Any] | None:
    """Step-0 target score of each run's source (transfer only): per split and metric, mean over seeds
    with its bootstrap interval and the episodes pooled with their Wilson interval."""
    have = [r for r in runs if (CURVE, TEST, 0) in r.cells]
    if not have:
        return None
    out: dict[str, Any] = {"runs": len(have), "seeds": [r.seed for r in have]}
    for split in (TEST, VAL):
        cells = [r.cells[(CURVE, split, 0)] for r in have if (CURVE, split, 0) in r.cells]
        out[split] = {}
        for m in METRICS:
            k, n = sum(getattr(c, m) for c in cells), sum(c.n for c in cells)
            out[split][m] = {
                **describe([c.rate(m) for c in cells], rng_seed(study, cond, "zero-shot", split, m)),
                "pooled": {"k": k, "n": n, "rate": k / n if n else None, "wilson": wilson(k, n)},
            }
    return out


def plateau(runs: list[Run], design: Design) -> dict[str, Any]:
    """The condition's mean test success_once curve over its runs (trained checkpoints): best checkpoint,
    mean of the last three, and whether the latter is within PLATEAU_POINTS of the former."""
    curve = [statistics.fmean(r.rate(CURVE, TEST, s, "success_once") for r in runs) for s in design.steps]
    best, last3 = max(curve), statistics.fmean(curve[-3:])
    return {
        "mean_curve": dict(zip(design.steps, curve, strict=True)),
        "best": best,
        "best_step": design.steps[curve.index(best)],
        "last3": last3,
        "gap": best - last3,
        "within": best - last3 <= PLATEAU_POINTS + 1e-12,
    }


def bands(study: str, cond: str, runs: list[Run]) -> dict[str, list[dict[str, Any]]]:
    """Per metric, per curve step on the test seeds: mean over the runs, its bootstrap interval, total
    steps (pretraining included) of that checkpoint; the curves the plots draw."""
    out = {}
    for m in METRICS:
        rows = []
        for s in sorted({s for r in runs for s in r.steps()}):
            vals = [r.rate(CURVE, TEST, s, m) for r in runs if (CURVE, TEST, s) in r.cells]
            totals = {r.cells[(CURVE, TEST, s)].total_step for r in runs if (CURVE, TEST, s) in r.cells}
            d = describe(vals, rng_seed(study, cond, "band", m, s))
            rows.append({"step": s, "total_step": min(totals), "n": d["n"], "mean": d["mean"], "ci": d["ci"]})
        out[m] = rows
    return out


def analyze(study: str, folder: Path, design: Design | None = None) -> dict[str, Any]:
    """Every number of one study's results folder (its episodes/*.csv)."""
    runs = build_runs(read_episodes(folder))
    design = design or infer_design(runs)
    groups = by_condition(runs)
    complete = {c: [r for r in rs if is_complete(r, design)] for c, rs in groups.items()}
    summaries = {c: [run_summary(r, design) for r in rs] for c, rs in complete.items()}
    conds = {c: condition_stats(study, c, summaries[c], len(groups[c])) for c in groups}
    done = {c: rs for c, rs in complete.items() if rs}
    return {
        "study": study,
        "settings": {
            "resamples": RESAMPLES,
            "level": 0.95,
            "plateau_points": PLATEAU_POINTS,
            "power_ratios": list(POWER_RATIOS),
            "power_sims": POWER_SIMS,
        },  # fmt: skip
        "design": {"steps": list(design.steps), "threshold": design.threshold},
        "runs": [s for c in summaries for s in summaries[c]],
        "incomplete_runs": sorted(r.key for c, rs in groups.items() for r in rs if r not in complete[c]),
        "conditions": conds,
        "comparisons": comparisons(study, conds),
        "variance": variance_tests(study, conds),
        "threshold": {c: threshold(summaries[c], design) for c in done},
        "plateau": {c: plateau(rs, design) for c, rs in done.items()},
        "zero_shot": _drop_none({c: zero_shot(study, c, rs) for c, rs in done.items()}),
        "forgetting": _drop_none({c: forgetting(study, c, rs) for c, rs in done.items()}),
        "pooled": {c: pooled(rs) for c, rs in done.items()},
        "curves": {c: bands(study, c, rs) for c, rs in done.items()},
        "seed_curves": {c: _seed_curves(rs) for c, rs in done.items()},
    }


def _drop_none(d: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in d.items() if v is not None}


def _seed_curves(runs: list[Run]) -> dict[str, dict[str, list[list[float]]]]:
    """Per seed, per metric: [step, total_step, test rate] of every curve step (for the thin plot lines)."""
    return {
        str(r.seed): {
            m: [[s, r.cells[(CURVE, TEST, s)].total_step, r.rate(CURVE, TEST, s, m)] for s in r.steps()]
            for m in METRICS
        }
        for r in runs
    }


def study_design(study: str, studies_dir: Path) -> Design | None:
    """The checkpoints and threshold of studies/<study>.toml (None without one: inferred from the data)."""
    toml = studies_dir / f"{study}.toml"
    return design_from_config(toml) if toml.is_file() else None


def study_section(study: str, results: Path, studies_dir: Path, plots: bool = True) -> tuple[str, str]:
    """(STUDY.md section, full report.md) of one study; writes report.json, report.md and the plots."""
    folder = results / study
    if not any((folder / "episodes").glob("*.csv")):
        if (folder / "study.json").is_file():
            text = report_tables.legacy_table(study, folder / "study.json")
            return text, text
        text = f"### {study}\n\nNo results yet (studies/results/{study}/episodes/*.csv are missing).\n"
        return text, text
    data = analyze(study, folder, study_design(study, studies_dir))
    if plots:
        import report_plots

        data["plots"] = report_plots.plot_study(data, folder)
    brief, full = report_tables.study_markdown(data)
    (folder / "report.json").write_text(json.dumps(data, indent=1) + "\n")
    (folder / "report.md").write_text(full)
    return brief, full


def replace_block(doc: Path, text: str) -> None:
    """Replace what lies between STUDY.md's BEGIN and END markers with ``text``."""
    body = doc.read_text()
    head, rest = body.split(BEGIN, 1)
    doc.write_text(f"{head}{BEGIN}\n{text}{END}{rest.split(END, 1)[1]}")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--write", action="store_true", help="replace the generated block of --doc")
    ap.add_argument("--studies", nargs="+", default=list(STUDIES))
    ap.add_argument("--results", type=Path, default=ROOT / "studies" / "results")
    ap.add_argument("--configs", type=Path, default=ROOT / "studies", help="folder of the studies' TOMLs")
    ap.add_argument("--doc", type=Path, default=ROOT / "STUDY.md")
    ap.add_argument("--no-plots", action="store_true")
    args = ap.parse_args(argv)
    sections = [study_section(s, args.results, args.configs, not args.no_plots)[0] for s in args.studies]
    text = "\n".join(sections)
    if args.write:
        replace_block(args.doc, text)
    else:
        print(text)


if __name__ == "__main__":
    main()
