from __future__ import annotations

from pathlib import Path

import click

from demokit.cli_util import (
    command_line,
    executor_option,
    executor_spec,
    flagged,
    force_option,
    json_option,
    on_executor,
    print_json,
    print_table,
    summary,
)


@click.command("study")
@click.option("--config", "config", type=click.Path(dir_okay=False), required=True, help="Study TOML.")
@click.option(
    "--out",
    type=click.Path(file_okay=False),
    help="Study folder (default: runs/study-<name> of the config's workspace, else runs/ beside the config).",
)
@click.option(
    "--results",
    type=click.Path(file_okay=False),
    help="Small results folder (metrics, curves, plot, study.json, evaluation reports; no checkpoints): "
    "copied there after every run, and its evaluations restored first, so a committed study resumes anywhere.",
)
@click.option(
    "--summarize",
    is_flag=True,
    help="Only write curves, metrics and plot from the evaluations done so far (a running study too).",
)
@click.option("--dry-run", is_flag=True, help="List the runs and what is already done; train nothing.")
@executor_option
@force_option
@json_option
def command(
    config: str,
    out: str | None,
    results: str | None,
    summarize: bool,
    dry_run: bool,
    executor: str | None,
    force: bool,
    as_json: bool,
) -> None:
    """Run a grid of train/eval runs (resumable): per-run CSVs, metrics table and plot."""
    from demokit.resolve.study import study_out
    from demokit.study import StudyOptions, load_study, run_study

    if dry_run:
        return _dry_run(config, out, as_json)
    if summarize:
        return _summarize(config, out, results)
    spec = executor_spec(executor)
    log = lambda m: click.echo(flagged(m), err=True)  # noqa: E731
    folder = study_out(load_study(config), out)
    options = StudyOptions(force=force, executor=spec, results=results, command=command_line())
    r = run_study(config, folder, options, log=log)
    if as_json:
        print_json(
            {"out": str(r.out), "metrics": r.metrics, "files": {k: str(v) for k, v in r.files.items()}}
        )
    else:
        _print_metrics(r)
    line = (
        f"study: {r.runs} runs ({r.trained} stages trained, {r.skipped} reused, {r.evaluated} evaluations, "
        f"{len(r.partial_removed)} partial removed) in {r.seconds:.0f} s: {r.files['metrics_md']}, {r.files['plot']}"
    )
    summary(on_executor(line, spec))


def _dry_run(config: str, out: str | None, as_json: bool) -> None:
    """The runs and their stages, with what is trained already."""
    from demokit.resolve.study import study_out
    from demokit.study import load_study, plan_study

    cfg = load_study(config)
    plan = plan_study(cfg, study_out(cfg, out))
    if as_json:
        print_json([r.as_dict() for r in plan])
        return
    rows = [(r.condition.name, r.seed, " -> ".join(r.stages), f"{sum(r.done)}/{len(r.done)}") for r in plan]
    print_table(rows, ["condition", "seed", "stages", "trained"], title=f"study {cfg.name}: {len(plan)} runs")


def _summarize(config: str, out: str | None, results: str | None) -> None:
    """Curves, metrics and plot from the evaluations so far (a study still running, or stopped)."""
    from demokit.resolve.study import study_out
    from demokit.study import load_study
    from demokit.study.runner import copy_results
    from demokit.study.runner import summarize as write_summary

    cfg = load_study(config)
    folder = study_out(cfg, out)
    _, curves, _ = write_summary(cfg, folder, command_line())
    if results:
        copy_results(folder, Path(results), cfg)
    summary(
        f"study {cfg.name}: {sum(len(c) for c in curves.values())} runs with evaluations summarized in {folder}"
    )


def _print_metrics(r) -> None:
    from demokit.study.metrics import fmt

    rows = [
        (
            m["condition"],
            m["seeds"],
            f"{fmt(m['saturation_mean'])} ± {fmt(m['saturation_sd'])}",
            f"{fmt(m['steps_to_threshold_mean'], 0)} ± {fmt(m['steps_to_threshold_sd'], 0)}",
            m["reached_threshold"],
        )
        for m in r.metrics
    ]
    print_table(
        rows,
        ["condition", "seeds", "saturation", "steps to threshold", "reached"],
        title=f"study {r.out.name}",
    )
