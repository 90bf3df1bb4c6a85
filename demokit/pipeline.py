"""The main job, end to end, as a workspace: each step is one library call and can be re-run alone.

For PickCube-v1 and PushCube-v1: the shared fixtures plus freshly generated scripted demos (seeds disjoint
from the fixtures'), replayed to ``pd_ee_delta_pos`` with state observations, merged, cut into nested splits,
exported to LeRobot and zarr padded to one union layout with union stats, audited, carded and recorded for
Rerun, then a diffusion policy per task (the cpu preset; a few steps of the small one in the tiny profile)
and its evaluation in the simulator on unseen seeds.

A step whose outputs exist is skipped ("up to date"); ``--force`` redoes every step. Sizes come from a
profile (``tiny`` for tests, ``small`` by default, ``full`` for the reference grid), overridable per flag or in
``demokit.toml``'s ``[defaults.pipeline]`` table.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from demokit.errors import BadInput
from demokit.workspace import (
    LAYOUT_FILE,
    TRAJECTORY_STEM,
    WORKSPACE_FILE,
    Workspace,
    init_workspace,
    load_workspace,
)

TASKS = ("PickCube-v1", "PushCube-v1")
CONTROL_MODE = "pd_ee_delta_pos"
OBS_MODE = "state"
GENERATED = "scripted"  # demos/<env>/scripted
MERGED = "merged"  # demos/<env>/merged: replayed fixtures + generated demos

PROFILES: dict[str, dict[str, Any]] = {
    # replay: fixture episodes replayed per task (None: all); generate: scripted demos per task
    # train_steps None: the preset's own (cpu: 2,000); eval_max_steps: the peer baselines' 100-step limit
    "tiny": {
        "replay": 4,
        "generate": 2,
        "sizes": [3],
        "seeds": [0],
        "preset": "small",
        "train_steps": 2,
        "eval_episodes": 1,
        "eval_max_steps": None,
    },
    "small": {
        "replay": 100,
        "generate": 10,
        "sizes": [25, 100],
        "seeds": [0],
        "preset": "cpu",
        "train_steps": None,
        "eval_episodes": 50,
        "eval_max_steps": 100,
    },
    "full": {
        "replay": None,
        "generate": 40,
        "sizes": [25, 50, 100],
        "seeds": [0, 1, 2, 3, 4],
        "preset": "cpu",
        "train_steps": None,
        "eval_episodes": 100,
        "eval_max_steps": 100,
    },
}


@dataclasses.dataclass
class PipelineConfig:
    workspace: Path
    fixtures: Path
    profile: str = "small"
    force: bool = False
    workers: int = 2
    overrides: dict[str, Any] = dataclasses.field(default_factory=dict)

    def value(self, key: str, ws: Workspace | None = None) -> Any:
        if key in self.overrides and self.overrides[key] is not None:
            return self.overrides[key]
        if ws is not None and key in ws.defaults.get("pipeline", {}):
            return ws.defaults["pipeline"][key]
        return PROFILES[self.profile][key]


@dataclasses.dataclass(frozen=True)
class Table:
    """Rows a step wants shown (the command prints them)."""

    title: str
    headers: tuple[str, ...]
    rows: list


@dataclasses.dataclass
class StepResult:
    name: str
    seconds: float
    made: list[str]
    note: str = ""
    table: Table | None = None


def _exists(folder: Path) -> bool:
    return (folder / f"{TRAJECTORY_STEM}.h5").is_file() or (folder / "manifest.json").is_file()


def _open_workspace(cfg: PipelineConfig) -> Workspace:
    root = Path(cfg.workspace)
    if (root / WORKSPACE_FILE).is_file() and not cfg.force:
        return load_workspace(root)
    sources = []
    for env in TASKS:
        p = cfg.fixtures / env / "motionplanning" / f"{TRAJECTORY_STEM}.h5"
        if not p.is_file():
            raise BadInput(f"{p}: fixture missing (--fixtures must hold <env>/motionplanning/trajectory.h5)")
        sources.append(str(p))
    ws = init_workspace(root, list(TASKS), sources, force=True)
    ws.defaults.update({"control_mode": CONTROL_MODE, "obs_mode": OBS_MODE})
    ws.save()
    return ws


# --- steps --------------------------------------------------------------------------------------------
def step_inspect(ws: Workspace, cfg: PipelineConfig) -> StepResult:
    from demokit.summary import trajectory_info
    from demokit.validation import validate

    made, notes = [], []
    for env_id, paths in ws.sources.items():
        for p in paths:
            problems = validate(p)
            if problems:
                raise BadInput(f"{len(problems)} validation problems; first: {problems[0].line()}")
            info = trajectory_info(p)
            notes.append(
                f"{env_id}: {info['episodes']} episodes, {info['episodes_over_step_limit']} over the "
                f"{info['max_episode_steps']}-step limit, duplicate seeds {', '.join(info['duplicate_seeds']) or 'none'}"
            )
            made.append(p)
    return StepResult("info + validate", 0.0, made, "; ".join(notes))


def step_layout(ws: Workspace, cfg: PipelineConfig) -> StepResult:
    from demokit.layout import layout_for

    layout = layout_for(list(ws.layout.get("pad_to", ws.tasks)), ws.layout.get("align", "fields"))
    path = layout.write(ws.root / LAYOUT_FILE)
    sizes = ", ".join(f"{g} {n}" for g, n in layout.sizes.items())
    table = Table(
        f"union layout ({layout.align}): {sizes}", ("group", "indices", "field", "tasks"), layout.table()
    )
    return StepResult("layout", 0.0, [str(path)], sizes, table)


def step_generate(ws: Workspace, cfg: PipelineConfig) -> StepResult:
    from demokit.experts.generate import generate

    n = int(cfg.value("generate", ws))
    made, notes = [], []
    for env_id in ws.tasks:
        out = ws.demo_dir(env_id, GENERATED)
        if n <= 0:
            continue
        if _exists(out) and not cfg.force:
            notes.append(f"{env_id}: up to date")
        else:
            r = generate(
                env_id,
                "scripted",
                n,
                out=out,
                workers=cfg.workers,
                control_mode=CONTROL_MODE,
                obs_mode=OBS_MODE,
                force=True,
            )
            notes.append(r.line())
        made.append(str(out))
    return StepResult("generate", 0.0, made, "; ".join(notes))


def step_replay(ws: Workspace, cfg: PipelineConfig) -> StepResult:
    from demokit.replay.core import replay_file
    from demokit.replay.paths import default_out

    count = cfg.value("replay", ws)
    made, notes = [], []
    for env_id, paths in ws.sources.items():
        for p in paths:
            out = default_out(ws, p, OBS_MODE, CONTROL_MODE)
            if _exists(out) and not cfg.force:
                notes.append(f"{env_id}: up to date")
            else:
                r = replay_file(p, out, CONTROL_MODE, OBS_MODE, workers=cfg.workers, force=True, count=count)
                notes.append(f"{env_id}: {r.line()}")
            made.append(str(out))
    return StepResult("replay", 0.0, made, "; ".join(notes))


def _merge_inputs(ws: Workspace, env_id: str) -> list[Path]:
    from demokit.replay.paths import default_out

    inputs = [default_out(ws, p, OBS_MODE, CONTROL_MODE) for p in ws.sources.get(env_id, [])]
    inputs.append(ws.demo_dir(env_id, GENERATED))
    return [d / f"{TRAJECTORY_STEM}.h5" for d in inputs if (d / f"{TRAJECTORY_STEM}.h5").is_file()]


def step_merge(ws: Workspace, cfg: PipelineConfig) -> StepResult:
    from demokit.splits.merge import merge

    made, notes = [], []
    for env_id in ws.tasks:
        out = ws.demo_dir(env_id, MERGED)
        if _exists(out) and not cfg.force:
            notes.append(f"{env_id}: up to date")
        else:
            r = merge(_merge_inputs(ws, env_id), out, force=True)
            notes.append(f"{env_id}: {r.line()}")
        made.append(str(out))
    return StepResult("merge", 0.0, made, "; ".join(notes))


def step_subsample(ws: Workspace, cfg: PipelineConfig) -> StepResult:
    from demokit.splits.subsample import subsample

    sizes, seeds = list(cfg.value("sizes", ws)), list(cfg.value("seeds", ws))
    made, notes = [], []
    for env_id in ws.tasks:
        out = ws.split_root(env_id, MERGED)
        if out.is_dir() and any(out.iterdir()) and not cfg.force:
            notes.append(f"{env_id}: up to date")
        else:
            results = subsample(ws.demo_dir(env_id, MERGED), sizes, seeds, out, force=True)
            notes.append(f"{env_id}: {len(results)} subsets")
        made.append(str(out))
    return StepResult("subsample", 0.0, made, f"sizes {sizes} x seeds {seeds}; " + "; ".join(notes))


def _exports(ws: Workspace) -> list[Path]:
    root = ws.dir("exports")
    return sorted(p.parent for p in root.glob("*/*/*/*/manifest.json"))


def step_export(ws: Workspace, cfg: PipelineConfig) -> StepResult:
    from demokit.export import export_workspace

    existing = _exports(ws)
    if existing and not cfg.force:
        return StepResult("export", 0.0, [str(ws.dir("exports"))], f"up to date ({len(existing)} exports)")
    results = export_workspace(ws, formats=["lerobot", "zarr"], force=True, workers=1)
    return StepResult(
        "export", 0.0, [str(ws.dir("exports"))], f"{len(results)} exports (LeRobot + zarr), union stats"
    )


def _audit_targets(ws: Workspace) -> list[Path]:
    """What the main job audits and records: each task's merged demos and each LeRobot export."""
    return [ws.demo_dir(env, MERGED) for env in ws.tasks] + [
        e for e in _exports(ws) if e.parts[-4] == "lerobot"
    ]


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
    from demokit.cards import default_card_path, write_card

    made = [str(write_card(e, default_card_path(e), force=True)) for e in _exports(ws)]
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


def _train_dataset(ws: Workspace, cfg: PipelineConfig, env_id: str) -> Path:
    sizes, seeds = list(cfg.value("sizes", ws)), list(cfg.value("seeds", ws))
    from demokit.workspace import split_dirname

    name = f"{MERGED}/{split_dirname(max(sizes), seeds[0])}"
    return ws.export_dir("lerobot", env_id, name)


def step_train(ws: Workspace, cfg: PipelineConfig) -> StepResult:
    """A diffusion policy per task on its largest split (the profile's preset)."""
    from demokit.training.trainer import TrainConfig, train_policy

    made, notes = [], []
    for env_id in TASKS:
        run = ws.dir("runs") / f"train-{env_id}"
        made.append(str(run))
        if (run / "manifest.json").is_file() and not cfg.force:
            notes.append(f"{env_id}: up to date")
            continue
        steps = cfg.value("train_steps", ws)
        r = train_policy(
            TrainConfig(
                dataset=_train_dataset(ws, cfg, env_id),
                out=run,
                preset=str(cfg.value("preset", ws)),
                steps=int(steps) if steps is not None else None,
                device="cpu",
                force=True,
            )
        )
        loss = f", loss {r.final_loss:.3f}" if r.final_loss is not None else ""
        notes.append(f"{env_id}: {r.steps} steps in {r.seconds / 60:.1f} min{loss}")
    return StepResult("train", 0.0, made, "; ".join(notes))


def step_eval(ws: Workspace, cfg: PipelineConfig) -> StepResult:
    """Each task's policy in the simulator on unseen seeds: success rates with 95% intervals."""
    from demokit.evaluation.evaluate import EvalConfig, evaluate_policy

    made, notes = [], []
    n = int(cfg.value("eval_episodes", ws))
    limit = cfg.value("eval_max_steps", ws)
    for env_id in TASKS:
        out = ws.dir("runs") / f"eval-{env_id}"
        made.append(str(out))
        if not (out / "report.json").is_file() or cfg.force:
            evaluate_policy(
                EvalConfig(
                    policy=ws.dir("runs") / f"train-{env_id}",
                    env_id=env_id,
                    episodes=n,
                    max_episode_steps=int(limit) if limit is not None else None,
                    envs=8,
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


STEPS: list[tuple[str, Callable[[Workspace, PipelineConfig], StepResult]]] = [
    ("inspect", step_inspect),
    ("layout", step_layout),
    ("generate", step_generate),
    ("replay", step_replay),
    ("merge", step_merge),
    ("subsample", step_subsample),
    ("export", step_export),
    ("audit", step_audit),
    ("cards", step_cards),
    ("viz", step_viz),
    ("train", step_train),
    ("eval", step_eval),
]


def run_pipeline(
    cfg: PipelineConfig,
    only: list[str] | None = None,
    on_step: Callable[[str], None] = lambda name: None,
    on_result: Callable[[StepResult], None] = lambda result: None,
) -> list[StepResult]:
    """Run the steps in order; ``on_step`` is told each step's name as it starts, ``on_result`` its result."""
    if cfg.profile not in PROFILES:
        raise BadInput(f"unknown profile {cfg.profile!r}: choose one of {', '.join(PROFILES)}")
    ws = _open_workspace(cfg)
    results = []
    for name, fn in STEPS:
        if only and name not in only:
            continue
        on_step(name)
        t0 = time.perf_counter()
        r = fn(ws, cfg)
        r.seconds = time.perf_counter() - t0
        results.append(r)
        on_result(r)
    return results
