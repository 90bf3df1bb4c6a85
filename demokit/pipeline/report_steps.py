"""The main job's steps after the data steps: audit, cards, recordings, training and evaluation."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from demokit.errors import BadInput
from demokit.pipeline.config import MERGED, PipelineConfig, StepResult
from demokit.pipeline.data_steps import exports
from demokit.pipeline.train_data import source_kind, train_export, train_exports
from demokit.workspace import Workspace


def _audit_targets(ws: Workspace) -> list[Path]:
    """What the main job audits and records: each task's merged demos, each LeRobot export and each task's
    training export."""
    lerobot = [e for e in exports(ws) if e.parts[-4] == "lerobot"]
    return [ws.demo_dir(env, MERGED) for env in ws.tasks] + lerobot + train_exports(ws)


def step_audit(ws: Workspace, cfg: PipelineConfig) -> StepResult:
    from demokit.audit import dataset_name, write_report
    from demokit.audit.report import audit_dataset

    made, errors = [], 0
    for path in _audit_targets(ws):
        out = ws.audit_path(dataset_name(path, ws.root))
        if not (out.is_file() and not cfg.force):
            report = audit_dataset(path)
            errors += sum(1 for f in report.findings if f.severity == "error")
            write_report(report, out, force=True)
        made.append(str(out))
    return StepResult("audit", 0.0, made, f"{len(made)} reports; {errors} new error-level findings")


def step_cards(ws: Workspace, cfg: PipelineConfig) -> StepResult:
    """Re-render every export's card (export wrote one already) now that the audit reports exist."""
    from demokit.cards.card_file import default_card_path, write_card

    made = [str(write_card(e, default_card_path(e), force=True)) for e in exports(ws) + train_exports(ws)]
    return StepResult("cards", 0.0, made, f"{len(made)} data cards (with audit summaries where audited)")


def step_viz(ws: Workspace, cfg: PipelineConfig) -> StepResult:
    from demokit.audit import dataset_name
    from demokit.viz import write_recording

    made = []
    for path in _audit_targets(ws):
        out = ws.recording_path(dataset_name(path, ws.root))
        if not (out.is_file() and not cfg.force):
            write_recording(path, out, force=True)
        made.append(str(out))
    return StepResult("viz", 0.0, made, f"{len(made)} Rerun recordings")


def step_train(ws: Workspace, cfg: PipelineConfig) -> StepResult:
    """A diffusion policy per task on its largest split of one demonstrator's demos (``train_data``)."""
    from demokit.training.trainer import TrainConfig, train_policy

    made, notes = [], []
    for env_id in ws.tasks:
        run = ws.dir("runs") / f"train-{env_id}"
        made.append(str(run))
        if (run / "manifest.json").is_file() and not cfg.force:
            notes.append(f"{env_id}: up to date")
            continue
        steps = task_steps(cfg.value("train_steps", ws), env_id)
        dataset = train_export(ws, cfg, env_id)
        if not (dataset / "manifest.json").is_file():
            raise BadInput(f"{dataset}: no training export yet: run the train-data step first (`only` train-data)")
        r = train_policy(
            TrainConfig(
                dataset=dataset,
                out=run,
                preset=str(cfg.value("preset", ws)),
                steps=steps,
                device="cpu",
                force=True,
            )
        )
        loss = f", loss {r.final_loss:.3f}" if r.final_loss is not None else ""
        notes.append(
            f"{env_id}: {r.steps} steps on its {source_kind(ws, env_id)} in {r.seconds / 60:.1f} min{loss}"
        )
    return StepResult("train", 0.0, made, "; ".join(notes))


def task_steps(value: Any, env_id: str) -> int | None:
    """Training steps of one task: ``value`` is a count for every task, a table of counts by task, or None
    (the preset's own)."""
    if isinstance(value, dict):
        value = value.get(env_id)
    return int(value) if value is not None else None


def step_eval(ws: Workspace, cfg: PipelineConfig) -> StepResult:
    """Each task's policy in the simulator on unseen seeds: success rates with 95% intervals."""
    from demokit.evaluation.evaluate import DEFAULT_ENVS, EvalConfig, evaluate_policy

    made, notes = [], []
    n = int(cfg.value("eval_episodes", ws))
    limit = cfg.value("eval_max_steps", ws)
    for env_id in ws.tasks:
        out = ws.dir("runs") / f"eval-{env_id}"
        made.append(str(out))
        if not (out / "report.json").is_file() or cfg.force:
            evaluate_policy(
                EvalConfig(
                    policy=ws.dir("runs") / f"train-{env_id}",
                    env_id=env_id,
                    episodes=n,
                    max_episode_steps=int(limit) if limit is not None else None,
                    envs=DEFAULT_ENVS,
                    record=out,
                    force=True,
                )
            )
        notes.append(success_text(env_id, out / "report.json"))
    return StepResult("eval", 0.0, made, "\n".join(notes))


def success_text(env_id: str, report_file: Path) -> str:
    """``PushCube-v1: success_once 84% [76, 90], at end 70% [..] (100 episodes)`` from an eval report."""
    import json

    rep = json.loads(report_file.read_text())

    def pct(r: dict[str, Any]) -> str:
        return f"{100 * r['rate']:.0f}% [{100 * r['ci95'][0]:.0f}, {100 * r['ci95'][1]:.0f}]"

    return (
        f"{env_id}: success_once {pct(rep['success_once'])}, at end {pct(rep['success_at_end'])} "
        f"({rep['episodes']} episodes)"
    )
