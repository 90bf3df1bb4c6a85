"""``demokit audit PATH``: automatic quality checks; human report, ``--json``, ``--strict``, ``--replay``."""

from __future__ import annotations

from pathlib import Path

import click

from demokit.cli_util import force_option, json_option, out_file_option, print_json, print_table, summary
from demokit.errors import EXIT_FINDINGS, EXIT_OK

_MOST_PER_CHECK = 6


def _print_human(report) -> None:
    rows = []
    for check in report.checks:
        found = report.of(check)
        for f in found[:_MOST_PER_CHECK]:
            eps = ", ".join(map(str, f.episodes[:6])) + (" …" if len(f.episodes) > 6 else "")
            rows.append((f.severity, check, eps, f.frames, f.message))
        if len(found) > _MOST_PER_CHECK:
            more = len(found) - _MOST_PER_CHECK
            rows.append(("", check, f"… {more} more", "", "(all of them with --json)"))
    title = f"demokit audit: {report.env_id} ({report.episodes} episodes, {report.path})"
    if rows:
        print_table(rows, ["severity", "check", "episodes", "frames", "explanation"], title=title)
    else:
        click.echo(f"{title}: no findings")
    if report.demonstrator is not None:
        click.echo(
            f"demonstrator: {report.demonstrator.brief()} (what merge and export compare between sources)"
        )


@click.command("audit")
@click.argument("path", type=click.Path())
@json_option
@click.option("--strict", is_flag=True, help="Exit 1 when an error-level finding exists.")
@click.option(
    "--replay",
    is_flag=True,
    help="Report drift from stored states: a demokit replay's output from its replay_ledger.json, anything "
    "else by re-simulating the actions.",
)
@click.option("--episodes", "spec", default=None, help="Episode ids to check, e.g. '0-9,12' (default: all).")
@out_file_option(help="Write the JSON report here (default inside a workspace: audits/<dataset>.json).")
@force_option
def command(
    path: str, as_json: bool, strict: bool, replay: bool, spec: str | None, out: str | None, force: bool
) -> int:
    """Check the dataset PATH (ManiSkill .h5, LeRobot or zarr export) for common defects."""
    from demokit.atomic import check_writable
    from demokit.audit import audit_dataset, write_report
    from demokit.resolve.audit import report_path
    from demokit.viz.episode_spec import parse_episodes

    ids = parse_episodes(spec) if spec else None
    target = Path(out) if out else report_path(path)
    write = target is not None and bool(out or force or not target.exists())
    if write:
        check_writable(target, force, [path])  # before the audit: a refused output costs no work
    report = audit_dataset(path, replay=replay, ids=ids)
    written = write_report(report, target, force=force) if write else None
    if target is not None and not write:
        click.echo(f"demokit: note: {target} exists; pass --force to replace it", err=True)
    if as_json:
        print_json(report.to_dict())
    else:
        _print_human(report)
    c = report.counts()
    where = f"; report: {written}" if written else ""
    summary(
        f"audit: {report.episodes} episodes, {c['error']} errors, {c['warning']} warnings, {c['info']} info{where}"
    )
    return EXIT_FINDINGS if strict and report.has_errors else EXIT_OK
