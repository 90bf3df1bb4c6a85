"""The main job's steps after the data steps: audit, cards, recordings, training and evaluation."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from demokit.audit import dataset_name, write_report
from demokit.audit.report import audit_dataset
from demokit.cards.card_file import default_card_path, write_card
from demokit.errors import BadInput
from demokit.evaluation.evaluate import DEFAULT_ENVS, EvalConfig, evaluate_policy
from demokit.pipeline.data_steps import exports
from demokit.pipeline.settings import MERGED, PipelineConfig, StepResult
from demokit.pipeline.train_data import source_kind, train_export, train_exports
from demokit.runs import RunEval, RunSpec
from demokit.training.trainer import TrainConfig
from demokit.viz import write_recording
from demokit.workspace import Workspace


def _audit_targets(ws: Workspace) -> list[Path]:
    """What the main job audits and records: each task's merged demos, each LeRobot export and each task's
    training export."""
    lerobot = [e for e in exports(ws) if e.parts[-4] == "lerobot"]
    return [ws.demo_dir(env, MERGED) for env in ws.tasks] + lerobot + train_exports(ws)


def step_audit(ws: Workspace, cfg: PipelineConfig) -> StepResult:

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

    made = [str(write_card(e, default_card_path(e), force=True)) for e in exports(ws) + train_exports(ws)]
    return StepResult("cards", 0.0, made, f"{len(made)} data cards (with audit summaries where audited)")


def step_viz(ws: Workspace, cfg: PipelineConfig) -> StepResult:

    made = []
    for path in _audit_targets(ws):
        out = ws.recording_path(dataset_name(path, ws.root))
        if not (out.is_file() and not cfg.force):
            write_recording(path, out, force=True)
        made.append(str(out))
    return StepResult("viz", 0.0, made, f"{len(made)} Rerun recordings")


def task_run(ws: Workspace, cfg: PipelineConfig, env_id: str) -> RunSpec:
    """A task's run: its policy trained on its training export (``runs/train-<env>``), then scored in the
    simulator on unseen seeds (``runs/eval-<env>``, its report.json)."""

    folder = ws.dir("runs") / f"train-{env_id}"
    record = ws.dir("runs") / f"eval-{env_id}"
    settings = cfg.settings(ws)
    train = TrainConfig(
        dataset=train_export(ws, cfg, env_id),
        out=folder,
        preset=settings.preset,
        steps=task_steps(settings.train_steps, env_id),
        device="cpu",
        force=True,
        command=cfg.command,
    )
    evaluation = EvalConfig(
        policy=folder,
        env_id=env_id,
        episodes=settings.eval_episodes,
        max_episode_steps=settings.eval_max_steps,
        envs=DEFAULT_ENVS,
        record=record,
        force=True,
        command=cfg.command,
    )
    return RunSpec(f"train-{env_id}", (train,), (RunEval(evaluation, record / "report.json"),))


def step_train(ws: Workspace, cfg: PipelineConfig) -> StepResult:
    """A diffusion policy per task on its largest split of one demonstrator's demos (``train_data``)."""
    made, notes = [], []
    for env_id in ws.tasks:
        run = task_run(ws, cfg, env_id)
        made.append(str(run.folder))
        if run.is_trained() and not cfg.force:
            notes.append(f"{env_id}: up to date")
            continue
        dataset = run.stages[0].dataset
        if not (dataset / "manifest.json").is_file():
            raise BadInput(
                f"{dataset}: no training export yet: run the train-data step first (`only` train-data)"
            )
        r = run.train(redo=cfg.force)[0].result
        assert r is not None  # trained: the stage was not done, or redone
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

    made, notes = [], []
    for env_id in ws.tasks:
        run = task_run(ws, cfg, env_id)
        (evaluation,) = run.evals
        made.append(str(evaluation.settings.record))
        run.evaluate(lambda evals: [evaluate_policy(e.config()) for e in evals], redo=cfg.force)
        notes.append(success_text(env_id, evaluation.out))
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
