"""Training a PPO expert (``demokit expert train``): checks, training with a learning curve, the expert folder.

``train_ppo(ExpertTrainConfig(...))`` trains on the fixed reset seeds, evaluates on the curve seeds every
``eval_every`` timesteps, keeps the best (or final) weights, evaluates those on the final seeds and writes
the expert folder (see ``demokit.experts.ppo``).
"""

from __future__ import annotations

import csv
import dataclasses
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from demokit.atomic import atomic_dir, check_writable
from demokit.envmodes import check_modes
from demokit.errors import BadInput
from demokit.experts.ppo import (
    CURVE_CSV,
    CURVE_PNG,
    FINAL_EVAL_CSV,
    KEEP_CHOICES,
    MODEL_FILE,
    ModelStart,
    PPOConfig,
    evaluate_policy,
    expert_layout,
    make_model,
    summarize_rows,
    write_curve,
)
from demokit.experts.ppo_env import (
    DEFAULT_CONTROL_MODE,
    REWARD_MODE,
    check_sim_backend,
    make_cpu_env,
    make_train_vec_env,
    padded_size,
)
from demokit.hashing import sha256_file
from demokit.layout import Layout
from demokit.manifest import Manifest, manifest_beside, process_command
from demokit.manifest_types import ExpertManifest
from demokit.names import LAYOUT_FILE, MANIFEST_FILE
from demokit.outguard import releases_claims
from demokit.portable import write_manifest
from demokit.progress import progress
from demokit.seeds import eval_seeds
from demokit.sim import check_env_id, env_spec


@dataclasses.dataclass(frozen=True)
class ExpertTrainConfig:
    """One training run: the task, the PPO run, its evaluation schedule, what is kept and where."""

    env_id: str
    out: Path | str
    timesteps: int = 500_000
    control_mode: str = DEFAULT_CONTROL_MODE
    init_from: Path | str | None = None  # an expert folder (or its model.zip) to start from
    freeze: int = 0  # layers of init_from's network kept frozen
    seed: int = 0
    n_envs: int = 2
    sim_backend: str = "physx_cpu"
    eval_every: int = 25_000  # timesteps between curve points
    eval_episodes: int = 20  # curve seeds
    final_eval_episodes: int = 100  # final seeds (they include the curve's)
    max_episode_steps: int | None = None
    ppo: PPOConfig = dataclasses.field(default_factory=PPOConfig)
    snapshot: Path | str | None = None  # also save the model there at every curve point
    keep: str = "best"  # "best": the best curve point's weights; "final": those at the end
    force: bool = False
    command: str = dataclasses.field(default_factory=process_command)  # recorded in its manifest


@dataclasses.dataclass(frozen=True)
class _Seeds:
    train: list[int]  # one reset seed per training env
    curve: list[int]
    final: list[int]


@dataclasses.dataclass
class _Trained:
    """What training produced (the model holds the kept weights)."""

    model: Any
    act_dim: int
    transferred: list[str]
    frozen: list[str]
    curve: list[dict[str, Any]]
    kept: dict[str, Any]  # the kept curve point
    final_rows: list[dict[str, Any]]
    train_wall_s: float
    wall_s: float


# --- the learning curve -----------------------------------------------------------------------
def _better(row: dict[str, Any], incumbent: dict[str, Any] | None) -> bool:
    if incumbent is None:
        return True
    return (row["eval_success"], row["eval_return"]) > (incumbent["eval_success"], incumbent["eval_return"])


@dataclasses.dataclass
class _Curve:
    """The curve points, and (keep_best) the weights of the best one so far (the earliest wins ties)."""

    evaluate: Callable[[], dict[str, float]]
    log: Callable[[str], None]
    snapshot: Path | None
    keep_best: bool
    start: float = dataclasses.field(default_factory=time.time)
    rows: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    best_row: dict[str, Any] | None = None
    best_state: dict[str, Any] | None = None

    def record(self, model: Any) -> None:
        """Evaluate the model now and add the curve point."""
        buf = model.ep_info_buffer
        train_ret = float(np.mean([e["r"] for e in buf])) if buf else float("nan")
        ev = self.evaluate()
        row = {
            "timesteps": int(model.num_timesteps),
            "wall_s": round(time.time() - self.start, 1),
            "train_return": round(train_ret, 4),
            "eval_return": round(ev["return"], 4),
            "eval_success": round(ev["success"], 4),
            "eval_success_at_end": round(ev["success_at_end"], 4),
        }
        self.rows.append(row)
        if self.keep_best and _better(row, self.best_row):
            self.best_row = row
            self.best_state = {k: v.detach().clone() for k, v in model.policy.state_dict().items()}
        if self.snapshot is not None:
            model.save(str(self.snapshot))
        self.log(
            f"[ppo] {row['timesteps']} steps  {row['wall_s']:.0f}s  train return {train_ret:.2f}  "
            f"eval return {ev['return']:.2f}  success {ev['success']:.0%} (at end {ev['success_at_end']:.0%})"
        )

    def keep(self, model: Any) -> dict[str, Any]:
        """Load the kept weights into ``model`` (the best point's, with keep_best); the kept point."""
        if self.best_row is None or self.best_row is self.rows[-1]:
            return self.rows[-1]
        model.policy.load_state_dict(self.best_state)
        kept = self.best_row
        self.log(
            f"[ppo] keeping the best curve point: {kept['timesteps']} timesteps ({kept['eval_success']:.0%})"
        )
        return kept


def _make_callback(curve: _Curve, eval_every: int, total_updates: int):
    """The SB3 callback that adds a curve point every ``eval_every`` timesteps and drives the progress bar."""
    from stable_baselines3.common.callbacks import BaseCallback

    class CurveCallback(BaseCallback):
        def _on_training_start(self) -> None:
            self.next_eval = eval_every
            self.bar = progress(range(total_updates), total=total_updates, desc="ppo", unit="rollout")
            next(self.bar, None)

        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            next(self.bar, None)
            if self.num_timesteps >= self.next_eval:
                self.next_eval += eval_every
                curve.record(self.model)

    return CurveCallback()


# --- training ---------------------------------------------------------------------------------
def _check(cfg: ExpertTrainConfig) -> None:
    """Refuse bad parameters before anything is built."""

    check_env_id(cfg.env_id, "`env_id`")
    check_modes(cfg.env_id, cfg.control_mode)
    check_writable(Path(cfg.out), cfg.force, [cfg.init_from])
    check_sim_backend(cfg.sim_backend)
    ppo = cfg.ppo
    for name, v, lo in (
        ("`timesteps`", cfg.timesteps, 1),
        ("`n_envs`", cfg.n_envs, 1),
        ("`seed`", cfg.seed, 0),
        ("`eval_every`", cfg.eval_every, 1),
        ("`eval_episodes`", cfg.eval_episodes, 1),
        ("`final_eval_episodes`", cfg.final_eval_episodes, 1),
        ("`n_steps`", ppo.n_steps, 1),
        ("`batch_size`", ppo.batch_size, 2),  # SB3 asserts on a batch of 1 (normalized advantages)
    ):
        if v < lo:
            raise BadInput(f"{name}: {v} must be at least {lo}")
    if ppo.n_steps * cfg.n_envs < 2:
        raise BadInput(f"`n_steps` {ppo.n_steps} x `n_envs` {cfg.n_envs}: a rollout needs at least 2 steps")
    if ppo.batch_size > ppo.n_steps * cfg.n_envs:
        raise BadInput(f"batch size {ppo.batch_size} exceeds a rollout ({ppo.n_steps} x {cfg.n_envs} envs)")
    if cfg.keep not in KEEP_CHOICES:
        raise BadInput(f"`keep`: {cfg.keep!r} is not one of {', '.join(KEEP_CHOICES)}")
    if cfg.freeze and cfg.init_from is None:
        raise BadInput("`freeze` needs `init_from` (freezing random weights transfers nothing)")
    if not 0 <= cfg.freeze <= len(ppo.net_arch) + 1:
        raise BadInput(f"`freeze`: {cfg.freeze} is not in 0..{len(ppo.net_arch) + 1} (hidden layers + heads)")


def _seeds(cfg: ExpertTrainConfig) -> _Seeds:
    """Training reset seeds, then evaluation seeds apart from them (the curve's are the final's first)."""

    train = [cfg.seed + i for i in range(cfg.n_envs)]
    final = eval_seeds(cfg.final_eval_episodes, train)
    return _Seeds(train, final[: cfg.eval_episodes], final)


def _train(cfg: ExpertTrainConfig, layout: Layout, seeds: _Seeds, log: Callable[[str], None]) -> _Trained:
    """Train, keep the chosen weights and evaluate them on the final seeds."""
    # made first, in this process: a bad control mode is reported here, not from inside a worker
    eval_env = make_cpu_env(cfg.env_id, layout, cfg.control_mode)
    vec = None
    try:
        vec = make_train_vec_env(
            cfg.env_id, layout, cfg.control_mode, cfg.n_envs, cfg.sim_backend, cfg.max_episode_steps
        )
        act_dim = int(vec.action_space.shape[-1])
        device = "cpu" if cfg.sim_backend == "physx_cpu" else "auto"
        start = ModelStart(cfg.seed, cfg.ppo, device, cfg.init_from, cfg.freeze)
        model, loaded, frozen = make_model(vec, layout, start)

        def curve_eval() -> dict[str, float]:
            rows = evaluate_policy(model, eval_env, seeds.curve)
            return summarize_rows(rows)

        snapshot = Path(cfg.snapshot) if cfg.snapshot else None
        curve = _Curve(curve_eval, log, snapshot, keep_best=cfg.keep == "best")
        updates = -(-cfg.timesteps // (cfg.ppo.n_steps * cfg.n_envs))
        model.learn(total_timesteps=cfg.timesteps, callback=_make_callback(curve, cfg.eval_every, updates))
        train_wall = time.time() - curve.start
        if not curve.rows or curve.rows[-1]["timesteps"] != model.num_timesteps:
            curve.record(model)
        kept = curve.keep(model)
        log(f"[ppo] final evaluation over {len(seeds.final)} seeds")
        final_rows = evaluate_policy(model, eval_env, seeds.final)
    finally:
        eval_env.close()
        if vec is not None:
            vec.close()
    wall = time.time() - curve.start
    return _Trained(model, act_dim, loaded, frozen, curve.rows, kept, final_rows, train_wall, wall)


def _results(cfg: ExpertTrainConfig, t: _Trained) -> dict[str, Any]:
    final = summarize_rows(t.final_rows)
    return {
        "timesteps": int(t.model.num_timesteps),
        "train_wall_s": round(t.train_wall_s, 1),
        "wall_s": round(t.wall_s, 1),
        "env_steps_per_s": round(t.model.num_timesteps / t.train_wall_s, 1),
        "kept": cfg.keep,
        "kept_timesteps": int(t.kept["timesteps"]),
        "kept_curve_success": t.kept["eval_success"],
        "final_success": final["success"],
        "final_success_at_end": final["success_at_end"],
        "final_return": round(final["return"], 4),
        "final_eval_episodes": len(t.final_rows),
    }


def _parameters(cfg: ExpertTrainConfig, t: _Trained, layout: Layout, horizon: int | None) -> dict[str, Any]:
    return {
        "algorithm": "PPO (stable-baselines3)",
        "env_id": cfg.env_id,
        "control_mode": cfg.control_mode,
        "obs": "flat state padded to the layout (tail alignment)",
        "obs_dim": padded_size(layout),
        "action_dim": t.act_dim,
        "layout_env_ids": layout.env_ids,
        "layout": layout.to_dict(),
        "reward_mode": REWARD_MODE,
        "ignore_terminations": True,
        "max_episode_steps": horizon,
        "sim_backend": cfg.sim_backend,
        "n_envs": cfg.n_envs,
        "timesteps_requested": cfg.timesteps,
        "init_from": str(cfg.init_from) if cfg.init_from is not None else None,
        "freeze_layers": cfg.freeze,
        "frozen_parameters": t.frozen,
        "transferred_parameters": t.transferred,
        "eval_every": cfg.eval_every,
        "keep": cfg.keep,
        "ppo": dataclasses.asdict(cfg.ppo),
    }


def _write_folder(cfg: ExpertTrainConfig, t: _Trained, layout: Layout, manifest: Any) -> None:
    """The expert folder: model, layout, curve, final evaluation and manifest, written atomically."""

    with atomic_dir(Path(cfg.out), force=cfg.force, inputs=[cfg.init_from]) as tmp:
        t.model.save(str(tmp / MODEL_FILE))
        layout.write(tmp / LAYOUT_FILE)
        write_curve(t.curve, tmp / CURVE_CSV, tmp / CURVE_PNG, f"PPO {cfg.env_id} ({cfg.control_mode})")
        with open(tmp / FINAL_EVAL_CSV, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(t.final_rows[0]))
            w.writeheader()
            w.writerows(t.final_rows)
        for name in (MODEL_FILE, LAYOUT_FILE, CURVE_CSV, CURVE_PNG, FINAL_EVAL_CSV):
            manifest.outputs.append({"path": name, "sha256": sha256_file(tmp / name), "role": "output"})
        write_manifest(manifest, tmp / MANIFEST_FILE)


@releases_claims
def train_ppo(cfg: ExpertTrainConfig, log: Callable[[str], None] = lambda s: None) -> dict[str, Any]:
    """Train a PPO expert (see ``ExpertTrainConfig``) and write its folder ``cfg.out``; returns the manifest's results.

    ``keep="best"`` writes the weights of the best curve point (highest success on the fixed curve seeds,
    then return; PPO's success often dips late in a run), ``"final"`` those at the end of training. The
    final evaluation, on seeds that include and extend the curve's, is of the kept weights.
    """
    import torch

    _check(cfg)
    torch.set_num_threads(1)
    layout, src = expert_layout(cfg.env_id, cfg.init_from)
    horizon = cfg.max_episode_steps or env_spec(cfg.env_id)["max_episode_steps"]
    seeds = _seeds(cfg)
    trained = _train(cfg, layout, seeds, log)
    layout.action_dims = {e: trained.act_dim for e in layout.env_ids}
    results = _results(cfg, trained)
    manifest = Manifest.of(
        ExpertManifest(
            **_parameters(cfg, trained, layout, horizon),
            train=cfg.seed,
            train_reset_seeds=seeds.train,
            curve_eval=seeds.curve,
            final_eval=seeds.final,
            **results,
        ),
        command=cfg.command,
    )
    if src is not None:
        manifest.add_input(src[0], "init_from")
        manifest.add_parent(manifest_beside(src[0]))
    _write_folder(cfg, trained, layout, manifest)
    return results
