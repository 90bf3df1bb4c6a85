"""A study's evaluations in a child process: ``python -m demokit.study.eval_child SPEC.json``.

The spec is a JSON list of ``EvalConfig`` fields plus ``out`` (the report's file). The child scores every
entry in order with one ``WarmEvaluator`` (the env workers started once and forked, the policy code imported
and its model built once), each report written to a temporary sibling and renamed, so a killed child leaves
only finished reports. A study thread must not fork env workers itself, and the child gets a serialized
typed config, never CLI flags.
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

from demokit.atomic import atomic_file
from demokit.children import adopt
from demokit.errors import DemokitError
from demokit.evaluation import EvalConfig
from demokit.evaluation.warm import WarmEvaluator
from demokit.execution import ExecutorSpec
from demokit.pool import allow_fork


def spec_entry(cfg: Any, out: Path) -> dict[str, Any]:
    """One entry of the spec: an ``EvalConfig``'s fields (paths as text) and the report's file."""
    fields = {f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg)}
    fields["executor"] = dataclasses.asdict(fields["executor"])  # an ExecutorSpec, as its fields
    return {**{k: str(v) if isinstance(v, Path) else v for k, v in fields.items()}, "out": str(out)}


def run_spec(entries: list[dict[str, Any]], evaluator: Any = None) -> None:
    """Every entry scored in order by one warm evaluator (``evaluator``, else one made and closed here): the
    env pool started once, the policy code imported and its model built once, each checkpoint's weights
    loaded into it."""

    path_fields = {"policy", "record", "rrd"}
    warm = evaluator or WarmEvaluator()
    try:
        for entry in entries:
            fields = {k: (Path(v) if k in path_fields and v is not None else v) for k, v in entry.items()}
            fields["executor"] = ExecutorSpec(**fields.get("executor", {}))
            out = Path(fields.pop("out"))
            report = warm.evaluate(EvalConfig(**fields))
            out.parent.mkdir(parents=True, exist_ok=True)
            with atomic_file(out, force=True) as tmp:
                tmp.write_text(json.dumps(report, indent=2) + "\n")
    finally:
        if evaluator is None:
            warm.close()


def main(argv: list[str]) -> int:

    adopt()  # dies with the study process; its env workers die with it
    allow_fork()  # this process only evaluates: its env workers may be forked (no simulator is built here)
    try:
        run_spec(json.loads(Path(argv[0]).read_text()))
    except DemokitError as e:
        print(f"demokit: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
