"""``demokit eval``: a trained policy in the ManiSkill simulator, observed and controlled the way its training
data was (layout, control mode and seeds all read from the run's manifests and layout.json)."""

from __future__ import annotations

import dataclasses
import json
import shutil
import time
from pathlib import Path
from typing import Any

from demokit.atomic import atomic_dir, atomic_file
from demokit.envmodes import check_modes
from demokit.errors import BadInput
from demokit.evaluation.observation import layout_for_env
from demokit.evaluation.rollout import EvalSpec, run_episodes
from demokit.evaluation.rollout_files import merge_chunks, write_rrd
from demokit.evaluation.stats import rate
from demokit.execution import LOCAL, ExecutorSpec, executor_for
from demokit.lengths import length_summary
from demokit.manifest import Manifest, process_command
from demokit.manifest_types import EvaluationManifest, ExportManifest, reserved_seeds, typed
from demokit.names import MANIFEST_FILE
from demokit.outguard import guard_outputs
from demokit.portable import write_manifest
from demokit.seeds import EVAL_SEED_BASE, eval_seeds
from demokit.sim import check_env_id, env_spec
from demokit.training.checkpoint import Checkpoint, resolve_checkpoint
from demokit.training.dataset import nearest_value

REPORT_FILE = "report.json"
# Measured on cpu-preset PushCube policies over the same 100 seeds (BENCHMARKS.md, "cpu preset"): DDPM
# strided to 8 steps scores what DDPM with 100 does (87% vs. 85% success_once; 25 steps 90%, 16 steps 84%) at
# an eighth of the policy time; DDIM loses (100 steps 78%, 16 steps 49-59%, 8 steps 39%). With 4 actions
# executed per chunk (commit 4b41c87), 4 steps scored 92-94% against 8 steps' 88-91% on three checkpoints, and
# keep 100 episodes within a minute.
DEFAULT_SAMPLER = "ddpm"
DEFAULT_INFERENCE_STEPS = 4
DEFAULT_ENVS = 8


@dataclasses.dataclass
class EvalConfig:
    policy: Path
    env_id: str
    episodes: int = 10
    seed: int | None = None  # first eval seed (default EVAL_SEED_BASE); training seeds are always skipped
    envs: int = 1  # envs stepping in lockstep, one worker process each (DEFAULT_ENVS from the CLI)
    max_episode_steps: int | None = None
    record: Path | None = None
    video: bool = False
    rrd: Path | None = None
    device: str = "cpu"
    sampler: str = DEFAULT_SAMPLER
    inference_steps: int | None = DEFAULT_INFERENCE_STEPS
    action_steps: int | None = (
        None  # actions executed per predicted chunk (None: the policy's n_action_steps)
    )
    precision: str = "float32"  # "float64": per-seed results exactly independent of envs, slower policy
    force: bool = False
    executor: ExecutorSpec = LOCAL  # the envs as local worker processes or as Ray actors
    command: str = dataclasses.field(default_factory=process_command)  # recorded in its manifest


def eval_plan(ckpt: Checkpoint, cfg: EvalConfig) -> dict[str, Any]:
    """Control mode, layout, seeds and step limit for this evaluation, each with where it came from."""
    check_env_id(cfg.env_id, "`env_id`")
    if cfg.episodes < 1:
        raise BadInput(f"`episodes` {cfg.episodes}: need at least one episode")
    if ckpt.layout is None or ckpt.manifest is None:
        raise BadInput(
            f"{ckpt.pretrained}: neither a demokit training run around this checkpoint nor a demokit export at "
            "its dataset root (manifest.json and layout.json), so the observation layout and control mode are unknown"
        )
    layout = layout_for_env(ckpt.layout, cfg.env_id)
    control_mode = nearest_value(ckpt.manifest, "control_mode")
    if not control_mode:
        raise BadInput(f"{ckpt.run_dir}: the training manifests record no control mode; cannot evaluate")
    check_modes(cfg.env_id, control_mode, "state", source="the policy's training data are in that mode")
    reserved = reserved_seeds(ckpt.manifest)
    seeds = eval_seeds(cfg.episodes, reserved, start=cfg.seed)
    if cfg.max_episode_steps is not None:
        if cfg.max_episode_steps < 1:
            raise BadInput(f"`max_episode_steps` {cfg.max_episode_steps}: must be at least 1")
        max_steps, why = cfg.max_episode_steps, "--max-episode-steps"
    else:
        longest = nearest_value(ckpt.manifest, "max_episode_length") or _longest_episode(ckpt.manifest)
        if longest:
            max_steps, why = int(longest), f"the longest training demo ({int(longest)} steps)"
        else:
            max_steps = int(env_spec(cfg.env_id)["max_episode_steps"])
            why = "the env's default limit (the training manifests record no demo length)"
    return {
        "layout": layout,
        "control_mode": control_mode,
        "seeds": seeds,
        "reserved_seeds": len(reserved),
        "max_steps": max_steps,
        "max_steps_source": why,
    }


def _longest_episode(m: Manifest | None) -> int | None:
    """The longest episode of an export's episode table (a checkpoint trained outside demokit train)."""
    t = typed(m) if m is not None else None
    table = t.episode_table if isinstance(t, ExportManifest) else []
    lengths = [int(e["length"]) for e in table if isinstance(e, dict) and "length" in e]
    return max(lengths) if lengths else None


def evaluate_policy(cfg: EvalConfig, on_episode=None, start=None) -> dict[str, Any]:
    """Run the evaluation and return its report (also written with --record). ``start``: where the envs and
    the policy come from (``rollout.ColdStart``, the default, or a ``warm.WarmEvaluator``)."""
    ckpt = resolve_checkpoint(cfg.policy)
    plan = eval_plan(ckpt, cfg)
    if cfg.video and cfg.record is None:
        raise BadInput("`video` saves the videos beside the recorded rollouts: add `record` DIR")
    if cfg.envs < 1:
        raise BadInput(f"`envs` {cfg.envs}: need at least one env")
    guard_outputs([cfg.record, cfg.rrd], [cfg.policy], cfg.force)
    seeds: list[int] = plan["seeds"]
    t0 = time.perf_counter()
    k = max(1, min(cfg.envs, len(seeds)))
    if cfg.record is not None:  # the envs record there (Ray actors too): every node must see it
        executor_for(cfg.executor).check_storage([Path(cfg.record).parent])
    with _record_area(cfg) as rec_tmp:
        spec = EvalSpec(
            pretrained=str(ckpt.pretrained),
            layout=plan["layout"].to_dict(),
            env_id=cfg.env_id,
            control_mode=plan["control_mode"],
            max_steps=plan["max_steps"],
            envs=k,
            sampler=cfg.sampler,
            inference_steps=cfg.inference_steps,
            action_steps=cfg.action_steps,
            precision=cfg.precision,
            device=cfg.device,
            record_dir=str(rec_tmp.resolve()) if rec_tmp else None,  # absolute: Ray actors run elsewhere
            video=cfg.video,
            keep_arrays=cfg.rrd is not None,
            executor=cfg.executor,
        )
        results = run_episodes(spec, seeds, on_episode, start)
        report = _report(ckpt, cfg, plan, results, time.perf_counter() - t0, k)
        if rec_tmp is not None:
            chunk_dirs = [rec_tmp / f"chunk-{i}" for i in range(k)]
            merge_chunks(chunk_dirs, seeds, rec_tmp, [seeds[i::k] for i in range(k)])
            for d in chunk_dirs:
                shutil.rmtree(d)
            write_manifest(_manifest(ckpt, cfg, plan, report), rec_tmp / MANIFEST_FILE)
            (rec_tmp / REPORT_FILE).write_text(json.dumps(report, indent=2) + "\n")
    if cfg.rrd is not None:
        with atomic_file(cfg.rrd, force=cfg.force) as tmp:
            write_rrd(tmp, cfg.env_id, results, fps=float(nearest_value(ckpt.manifest, "fps") or 20.0))
    for r in results:
        r.pop("arrays", None)
    return report


def _sampler_text(ckpt: Checkpoint, cfg: EvalConfig) -> str:
    if ckpt.config.get("type") != "diffusion":
        return "the policy's own"
    steps = cfg.inference_steps or ckpt.config.get("num_inference_steps")
    executed = cfg.action_steps or ckpt.config.get("n_action_steps")
    return (
        f"{cfg.sampler.upper()}, {steps} denoising steps, {executed} actions executed per predicted chunk, "
        "noise seeded per episode from its seed"
    )


class _NoRecord:
    def __enter__(self):
        return None

    def __exit__(self, *exc):
        return False


def _record_area(cfg: EvalConfig):
    return atomic_dir(cfg.record, force=cfg.force) if cfg.record is not None else _NoRecord()


def _report(
    ckpt: Checkpoint, cfg: EvalConfig, plan, results: list[dict[str, Any]], seconds: float, envs: int
):
    n = len(results)
    lengths = [r["episode_length"] for r in results]
    return {
        "policy": str(ckpt.pretrained),
        "checkpoint_step": ckpt.step,
        "run": str(ckpt.run_dir) if ckpt.run_dir else None,
        "env_id": cfg.env_id,
        "control_mode": plan["control_mode"],
        "control_mode_source": "the training data's manifests",
        "layout_tasks": plan["layout"].env_ids,
        "episodes": n,
        "seeds": plan["seeds"],
        "seed_policy": f"from {cfg.seed if cfg.seed is not None else EVAL_SEED_BASE} upward, skipping "
        f"{plan['reserved_seeds']} seeds recorded in the training manifests",
        "max_episode_steps": plan["max_steps"],
        "max_episode_steps_source": plan["max_steps_source"],
        "sampler": _sampler_text(ckpt, cfg),
        "precision": cfg.precision,
        "envs": envs,
        "success_once": rate(sum(r["success_once"] for r in results), n),
        "success_at_end": rate(sum(r["success_at_end"] for r in results), n),
        "episode_length": {
            **length_summary(lengths).pick("mean", "min", "max"),
            "meaning": "steps to first success (max_episode_steps when never successful)",
        },
        "per_seed": [{k: v for k, v in r.items() if k != "arrays"} for r in results],
        "seconds": round(seconds, 2),
    }


def _manifest(ckpt: Checkpoint, cfg: EvalConfig, plan, report: dict[str, Any]) -> Manifest:
    m = Manifest.of(
        EvaluationManifest(
            env_id=cfg.env_id,
            control_mode=plan["control_mode"],
            obs_mode="state",
            sim_backend="physx_cpu",
            max_episode_steps=plan["max_steps"],
            max_episode_steps_source=plan["max_steps_source"],
            episodes=cfg.episodes,
            device=cfg.device,
            sampler=report["sampler"],
            precision=cfg.precision,
            envs=report["envs"],
            policy=str(ckpt.pretrained),
            recorded="every rollout, failures included (ManiSkill RecordEpisode)",
            episode_seeds=plan["seeds"],
            **{k: report[k] for k in ("success_once", "success_at_end", "episode_length")},
        ),
        command=cfg.command,
    )
    m.add_input(ckpt.pretrained / "model.safetensors", role="policy")
    m.add_parent(ckpt.manifest)
    return m


def report_rows(report: dict[str, Any]) -> list[tuple[Any, ...]]:
    """Per-seed table rows."""
    return [
        (
            r["seed"],
            "yes" if r["success_once"] else "no",
            "yes" if r["success_at_end"] else "no",
            r["first_success_step"] if r["first_success_step"] is not None else "-",
            f"{r['return']:.2f}",
        )
        for r in report["per_seed"]
    ]
