"""PPO experts: training with stable-baselines3 (``demokit expert train``) and rollout (``--expert ppo:CKPT``).

An expert folder holds the SB3 checkpoint (``model.zip``), the padded-observation layout (``layout.json``,
tail alignment over the tasks the weights have seen), the learning curve (``curve.csv``, ``curve.png``), the
final evaluation per seed (``final_eval.csv``) and the manifest (kind ``expert``).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from demokit.errors import BadInput
from demokit.experts.base import Expert
from demokit.experts.ppo_env import (
    DEFAULT_CONTROL_MODE,
    REWARD_MODE,
    make_cpu_env,
    make_train_vec_env,
    pad_index,
    padded_size,
)
from demokit.layout import Layout, layout_for
from demokit.outguard import releases_claims
from demokit.sim import flat_state
from demokit.workspace import LAYOUT_FILE, MANIFEST_FILE

MODEL_FILE = "model.zip"
CURVE_CSV = "curve.csv"
CURVE_PNG = "curve.png"
FINAL_EVAL_CSV = "final_eval.csv"
CURVE_FIELDS = ("timesteps", "wall_s", "train_return", "eval_return", "eval_success", "eval_success_at_end")


@dataclasses.dataclass
class PPOConfig:
    """PPO hyperparameters (start: the probe on PushCube that reached 50% success after 250k steps)."""

    n_steps: int = 1024  # per env, per rollout
    batch_size: int = 512
    n_epochs: int = 8
    gamma: float = 0.8
    gae_lambda: float = 0.9
    learning_rate: float = 3e-4
    target_kl: float = 0.1
    clip_range: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    log_std_init: float = -0.5  # ManiSkill's PPO baseline; SB3's 0.0 saturates delta-pos actions
    net_arch: tuple[int, ...] = (256, 256)

    def sb3_kwargs(self) -> dict[str, Any]:
        import torch

        d = dataclasses.asdict(self)
        arch = list(d.pop("net_arch"))
        policy_kwargs = {
            "net_arch": {"pi": arch, "vf": list(arch)},
            "log_std_init": d.pop("log_std_init"),
            "activation_fn": torch.nn.Tanh,
        }
        return {**d, "policy_kwargs": policy_kwargs}


# --- layers ------------------------------------------------------------------------------------
def policy_layers(policy) -> list[list[Any]]:
    """The policy's layers in depth order: [actor linear, critic linear] per hidden layer, then the heads."""
    import torch

    def linears(seq):
        return [m for m in seq if isinstance(m, torch.nn.Linear)]

    pi, vf = linears(policy.mlp_extractor.policy_net), linears(policy.mlp_extractor.value_net)
    return [list(p) for p in zip(pi, vf, strict=True)] + [[policy.action_net, policy.value_net]]


def freeze_layers(policy, k: int) -> list[str]:
    """Freeze the first ``k`` layers (actor and critic); returns the names of the frozen parameters."""
    layers = policy_layers(policy)
    if not 0 <= k <= len(layers):
        raise BadInput(
            f"--freeze-layers: {k} is not in 0..{len(layers)} (this network has {len(layers)} layers)"
        )
    frozen_ids = set()
    for layer in layers[:k]:
        for module in layer:
            for p in module.parameters():
                p.requires_grad_(False)
                frozen_ids.add(id(p))
    return [n for n, p in policy.named_parameters() if id(p) in frozen_ids]


def _first_layer_keys(policy) -> list[str]:
    names = {id(m): n for n, m in policy.named_modules()}
    return [f"{names[id(m)]}.weight" for m in policy_layers(policy)[0]]


def transfer_state_dict(src_policy, src_layout: Layout, dst_policy, dst_layout: Layout) -> dict[str, Any]:
    """The source policy's weights for the destination network: input columns moved to the union layout.

    For a task the source knows, every source input dim lands on the same padded index in the union
    layout; first-layer columns for dims the source never saw are zero, so its outputs are unchanged.
    """
    import torch

    src_sd = src_policy.state_dict()
    dst_sd = dst_policy.state_dict()
    if set(src_sd) != set(dst_sd):
        raise BadInput("--init-from: the checkpoint's network differs from this run's (other net_arch?)")
    out = {}
    first = set(_first_layer_keys(dst_policy))
    for key, value in src_sd.items():
        if key in first:
            mapped = torch.zeros_like(dst_sd[key])
            for env_id in src_layout.env_ids:
                s_idx = torch.as_tensor(pad_index(src_layout, env_id))
                d_idx = torch.as_tensor(pad_index(dst_layout, env_id))
                mapped[:, d_idx] = value[:, s_idx]
            out[key] = mapped
        elif value.shape != dst_sd[key].shape:
            raise BadInput(
                f"--init-from: parameter {key} has shape {tuple(value.shape)}, expected "
                f"{tuple(dst_sd[key].shape)} (different action size?)"
            )
        else:
            out[key] = value.clone()
    return out


# --- evaluation -------------------------------------------------------------------------------
def evaluate_policy(
    model,
    env_id: str,
    layout: Layout,
    control_mode: str,
    seeds: list[int],
    deterministic: bool = True,
    env: Any = None,
) -> list[dict[str, Any]]:
    """Roll the policy out once per seed (full episodes); per-seed return, success_once, success_at_end.

    ``env`` (from ``make_cpu_env``) is reused when given, and then left open.
    """
    own = env is None
    env = make_cpu_env(env_id, layout, control_mode) if own else env
    rows = []
    try:
        for seed in seeds:
            obs, _ = env.reset(seed=int(seed))
            ret, done, info = 0.0, False, {}
            while not done:
                action, _ = model.predict(obs, deterministic=deterministic)
                obs, rew, terminated, truncated, info = env.step(action)
                ret += float(rew)
                done = bool(terminated or truncated)
            ep = info.get("episode", {})
            rows.append(
                {
                    "seed": int(seed),
                    "return": round(ret, 6),
                    "length": int(ep.get("episode_len", 0)),
                    "success": bool(ep.get("success_once", False)),
                    "success_at_end": bool(ep.get("success_at_end", False)),
                }
            )
    finally:
        if own:
            env.close()
    return rows


def _summarize(rows: list[dict[str, Any]]) -> dict[str, float]:
    return {
        "return": float(np.mean([r["return"] for r in rows])),
        "success": float(np.mean([r["success"] for r in rows])),
        "success_at_end": float(np.mean([r["success_at_end"] for r in rows])),
    }


def _make_callback(
    model_eval: Callable[[], dict[str, float]],
    eval_every: int,
    curve: list[dict[str, Any]],
    start: float,
    total_updates: int,
    log: Callable[[str], None],
    snapshot: Path | None = None,
    best: dict[str, Any] | None = None,
):
    """The curve callback; with ``best`` (a dict), it also keeps there the policy weights of the best curve
    point so far (highest eval success, then return; the earliest wins ties) and that point's row."""
    from stable_baselines3.common.callbacks import BaseCallback

    from demokit.progress import progress

    class Curve(BaseCallback):
        """Evaluates on the fixed curve seeds every ``eval_every`` timesteps; drives the progress bar."""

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
                self.record()

        def record(self) -> None:
            buf = self.model.ep_info_buffer
            train_ret = float(np.mean([e["r"] for e in buf])) if buf else float("nan")
            ev = model_eval()
            row = {
                "timesteps": int(self.num_timesteps),
                "wall_s": round(time.time() - start, 1),
                "train_return": round(train_ret, 4),
                "eval_return": round(ev["return"], 4),
                "eval_success": round(ev["success"], 4),
                "eval_success_at_end": round(ev["success_at_end"], 4),
            }
            curve.append(row)
            if best is not None and _better(row, best.get("row")):
                state = self.model.policy.state_dict()
                best.update(row=row, state={k: v.detach().clone() for k, v in state.items()})
            if snapshot is not None:
                self.model.save(str(snapshot))
            log(
                f"[ppo] {row['timesteps']} steps  {row['wall_s']:.0f}s  train return {train_ret:.2f}  "
                f"eval return {ev['return']:.2f}  success {ev['success']:.0%} (at end {ev['success_at_end']:.0%})"
            )

    return Curve()


def _better(row: dict[str, Any], incumbent: dict[str, Any] | None) -> bool:
    if incumbent is None:
        return True
    return (row["eval_success"], row["eval_return"]) > (incumbent["eval_success"], incumbent["eval_return"])


KEEP_CHOICES = ("best", "final")


def write_curve(curve: list[dict[str, Any]], csv_path: Path, png_path: Path, title: str) -> None:
    """The learning curve as CSV and a small PNG (success rate and return against timesteps)."""
    with open(csv_path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CURVE_FIELDS)
        w.writeheader()
        w.writerows(curve)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.2), dpi=100)
    t = [r["timesteps"] for r in curve]
    ax.plot(t, [r["eval_success"] for r in curve], "o-", color="tab:green", label="eval success")
    ax.set_xlabel("timesteps")
    ax.set_ylabel("success rate")
    ax.set_ylim(-0.02, 1.02)
    ax2 = ax.twinx()
    ax2.plot(t, [r["eval_return"] for r in curve], "s--", color="tab:blue", alpha=0.6, label="eval return")
    ax2.set_ylabel("return")
    ax.set_title(title, fontsize=9)
    fig.legend(loc="lower right", fontsize=7)
    fig.tight_layout()
    fig.savefig(png_path, metadata={"Software": None})
    plt.close(fig)


# --- training ---------------------------------------------------------------------------------
def read_expert_folder(path: Path | str) -> tuple[Path, Layout, dict[str, Any]]:
    """(model.zip, layout, manifest dict) of an expert folder or of a checkpoint inside one."""
    p = Path(path)
    if not p.exists():
        raise BadInput(f"{p}: no such PPO checkpoint")
    folder, model = (p, p / MODEL_FILE) if p.is_dir() else (p.parent, p)
    if not model.is_file():
        raise BadInput(f"{p}: no {MODEL_FILE} (not a `demokit expert train` output)")
    if not (folder / LAYOUT_FILE).is_file() or not (folder / MANIFEST_FILE).is_file():
        raise BadInput(
            f"{model}: needs {LAYOUT_FILE} and {MANIFEST_FILE} beside it (a `demokit expert train` output)"
        )
    layout = Layout.read(folder / LAYOUT_FILE)
    try:
        manifest = json.loads((folder / MANIFEST_FILE).read_text())
    except ValueError as e:
        raise BadInput(f"{folder / MANIFEST_FILE}: not readable JSON ({e})") from e
    if manifest.get("kind") != "expert":
        raise BadInput(f"{folder / MANIFEST_FILE}: kind {manifest.get('kind')!r}, expected 'expert'")
    return model, layout, manifest


def load_model(model_path: Path):
    from stable_baselines3 import PPO

    try:
        return PPO.load(str(model_path), device="cpu")
    except Exception as e:  # SB3 raises many types for a damaged zip
        raise BadInput(f"{model_path}: not a loadable stable-baselines3 PPO checkpoint ({e})") from e


def expert_layout(env_id: str, init_from: Path | str | None = None) -> tuple[Layout, tuple | None]:
    """The tail layout an expert for ``env_id`` observes in: the union of the source's tasks and ``env_id``.

    Returns (layout, source) where source is (model path, source layout, source manifest) or None.
    """
    if init_from is None:
        return layout_for([env_id], "tail"), None
    src = read_expert_folder(init_from)
    return layout_for([*src[1].env_ids, env_id], "tail"), src


def make_model(
    vec,
    layout: Layout,
    seed: int = 0,
    config: PPOConfig | None = None,
    device: str = "cpu",
    init_from: Path | str | None = None,
    freeze: int = 0,
):
    """A PPO model on ``vec`` (untrained, or with ``init_from``'s weights) with the first ``freeze`` layers frozen.

    Returns (model, transferred parameter names, frozen parameter names).
    """
    from stable_baselines3 import PPO

    config = config or PPOConfig()
    model = PPO("MlpPolicy", vec, seed=seed, device=device, verbose=0, **config.sb3_kwargs())
    loaded: list[str] = []
    if init_from is not None:
        src_path, src_layout, _ = read_expert_folder(init_from)
        src_model = load_model(src_path)
        want = int(vec.action_space.shape[-1])
        if src_model.action_space.shape[-1] != want:
            raise BadInput(
                f"--init-from: checkpoint acts in {src_model.action_space.shape[-1]} dims, this env in {want}"
            )
        model.policy.load_state_dict(transfer_state_dict(src_model.policy, src_layout, model.policy, layout))
        loaded = list(model.policy.state_dict())
    if freeze and init_from is None:
        raise BadInput("--freeze-layers needs --init-from (freezing random weights transfers nothing)")
    frozen = freeze_layers(model.policy, freeze)
    return model, loaded, frozen


@releases_claims
def train_ppo(
    env_id: str,
    out: Path | str,
    timesteps: int = 500_000,
    control_mode: str = DEFAULT_CONTROL_MODE,
    init_from: Path | str | None = None,
    freeze: int = 0,
    seed: int = 0,
    n_envs: int = 2,
    sim_backend: str = "physx_cpu",
    eval_every: int = 25_000,
    eval_episodes: int = 20,
    final_eval_episodes: int = 100,
    max_episode_steps: int | None = None,
    config: PPOConfig | None = None,
    snapshot: Path | str | None = None,
    keep: str = "best",
    force: bool = False,
    log: Callable[[str], None] = lambda s: None,
) -> dict[str, Any]:
    """Train a PPO expert on ``env_id`` and write the expert folder ``out``; returns the manifest's results.

    ``keep``: ``best`` writes the weights of the best curve point (highest success on the fixed curve seeds,
    then return; PPO's success often dips late in a run), ``final`` those at the end of training. The final
    evaluation, on seeds that include and extend the curve's, is of the kept weights.
    ``snapshot``: also save the model there at every curve point (for long runs that may be cut short).
    """
    import torch

    from demokit.atomic import atomic_dir, check_writable
    from demokit.experts.ppo_env import check_sim_backend
    from demokit.manifest import Manifest, manifest_beside
    from demokit.seeds import eval_seeds
    from demokit.sim import check_env_id, env_spec

    out = Path(out)
    check_env_id(env_id, "--env")
    check_writable(out, force, [init_from])
    check_sim_backend(sim_backend)
    config = config or PPOConfig()
    for name, v, lo in (
        ("--timesteps", timesteps, 1),
        ("--n-envs", n_envs, 1),
        ("--seed", seed, 0),
        ("--eval-every", eval_every, 1),
        ("--eval-episodes", eval_episodes, 1),
        ("--final-eval-episodes", final_eval_episodes, 1),
        ("--n-steps", config.n_steps, 1),
        ("--batch-size", config.batch_size, 2),  # SB3 asserts on a batch of 1 (normalized advantages)
    ):
        if v < lo:
            raise BadInput(f"{name}: {v} must be at least {lo}")
    if config.n_steps * n_envs < 2:
        raise BadInput(f"--n-steps {config.n_steps} x --n-envs {n_envs}: a rollout needs at least 2 steps")
    if config.batch_size > config.n_steps * n_envs:
        raise BadInput(f"batch size {config.batch_size} exceeds a rollout ({config.n_steps} x {n_envs} envs)")
    if keep not in KEEP_CHOICES:
        raise BadInput(f"--keep: {keep!r} is not one of {', '.join(KEEP_CHOICES)}")
    if freeze and init_from is None:
        raise BadInput("--freeze-layers needs --init-from (freezing random weights transfers nothing)")
    if not 0 <= freeze <= len(config.net_arch) + 1:
        raise BadInput(
            f"--freeze-layers: {freeze} is not in 0..{len(config.net_arch) + 1} (hidden layers + heads)"
        )
    torch.set_num_threads(1)

    layout, src = expert_layout(env_id, init_from)
    horizon = max_episode_steps or env_spec(env_id)["max_episode_steps"]
    train_seeds = [seed + i for i in range(n_envs)]
    final_seeds = eval_seeds(final_eval_episodes, train_seeds)
    curve_seeds = final_seeds[:eval_episodes]

    # made first, in this process: a bad control mode is reported here, not from inside a worker
    eval_env = make_cpu_env(env_id, layout, control_mode)
    vec = None
    try:
        vec = make_train_vec_env(env_id, layout, control_mode, n_envs, sim_backend, max_episode_steps)
        act_dim = int(vec.action_space.shape[-1])
        device = "cpu" if sim_backend == "physx_cpu" else "auto"
        model, loaded, frozen = make_model(vec, layout, seed, config, device, init_from, freeze)

        curve: list[dict[str, Any]] = []
        start = time.time()
        updates = -(-timesteps // (config.n_steps * n_envs))

        def curve_eval() -> dict[str, float]:
            return _summarize(evaluate_policy(model, env_id, layout, control_mode, curve_seeds, env=eval_env))

        best: dict[str, Any] | None = {} if keep == "best" else None
        cb = _make_callback(
            curve_eval, eval_every, curve, start, updates, log, Path(snapshot) if snapshot else None, best
        )
        model.learn(total_timesteps=timesteps, callback=cb)
        train_wall = time.time() - start
        if not curve or curve[-1]["timesteps"] != model.num_timesteps:
            cb.record()
        kept = curve[-1]
        if best is not None and best["row"] is not curve[-1]:
            model.policy.load_state_dict(best["state"])
            kept = best["row"]
            log(
                f"[ppo] keeping the best curve point: {kept['timesteps']} timesteps ({kept['eval_success']:.0%})"
            )
        log(f"[ppo] final evaluation over {len(final_seeds)} seeds")
        final_rows = evaluate_policy(model, env_id, layout, control_mode, final_seeds, env=eval_env)
    finally:
        eval_env.close()
        if vec is not None:
            vec.close()

    final = _summarize(final_rows)
    wall = time.time() - start
    layout.action_dims = {e: act_dim for e in layout.env_ids}

    results = {
        "timesteps": int(model.num_timesteps),
        "train_wall_s": round(train_wall, 1),
        "wall_s": round(wall, 1),
        "env_steps_per_s": round(model.num_timesteps / train_wall, 1),
        "kept": keep,
        "kept_timesteps": int(kept["timesteps"]),
        "kept_curve_success": kept["eval_success"],
        "final_success": final["success"],
        "final_success_at_end": final["success_at_end"],
        "final_return": round(final["return"], 4),
        "final_eval_episodes": len(final_rows),
    }
    manifest = Manifest(
        kind="expert",
        parameters={
            "algorithm": "PPO (stable-baselines3)",
            "env_id": env_id,
            "control_mode": control_mode,
            "obs": "flat state padded to the layout (tail alignment)",
            "obs_dim": padded_size(layout),
            "action_dim": act_dim,
            "layout_env_ids": layout.env_ids,
            "layout": layout.to_dict(),
            "reward_mode": REWARD_MODE,
            "ignore_terminations": True,
            "max_episode_steps": horizon,
            "sim_backend": sim_backend,
            "n_envs": n_envs,
            "timesteps_requested": timesteps,
            "init_from": str(init_from) if init_from is not None else None,
            "freeze_layers": freeze,
            "frozen_parameters": frozen,
            "transferred_parameters": loaded,
            "eval_every": eval_every,
            "keep": keep,
            "ppo": dataclasses.asdict(config),
        },
        seeds={
            "train": seed,
            "train_reset_seeds": train_seeds,
            "curve_eval": curve_seeds,
            "final_eval": final_seeds,
        },
        results=results,
    )
    if src is not None:
        manifest.add_input(src[0], "init_from")
        manifest.add_parent(manifest_beside(src[0]))

    with atomic_dir(out, force=force, inputs=[init_from]) as tmp:
        model.save(str(tmp / MODEL_FILE))
        layout.write(tmp / LAYOUT_FILE)
        write_curve(curve, tmp / CURVE_CSV, tmp / CURVE_PNG, f"PPO {env_id} ({control_mode})")
        with open(tmp / FINAL_EVAL_CSV, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(final_rows[0]))
            w.writeheader()
            w.writerows(final_rows)
        for name in (MODEL_FILE, LAYOUT_FILE, CURVE_CSV, CURVE_PNG, FINAL_EVAL_CSV):
            manifest.outputs.append({"path": name, "sha256": _sha(tmp / name), "role": "output"})
        manifest.write(tmp / MANIFEST_FILE)
    return results


def _sha(path: Path) -> str:
    from demokit.hashing import sha256_file

    return sha256_file(path)


# --- rollout as an Expert -----------------------------------------------------------------------
class PPOExpert(Expert):
    """A trained PPO policy acting in its checkpoint's control mode on the padded flat state."""

    name = "ppo"
    obs_mode = None  # reads the flat state from env.unwrapped itself, whatever obs mode is recorded

    def __init__(
        self,
        model_path: Path,
        layout: Layout,
        manifest: dict[str, Any],
        env_id: str,
        deterministic: bool = True,
    ):
        self.model_path = model_path
        self.layout = layout
        self.env_id = env_id
        self.trained_on = manifest.get("parameters", {}).get("env_id")
        self.control_mode = manifest.get("parameters", {}).get("control_mode", DEFAULT_CONTROL_MODE)
        self.deterministic = deterministic
        self.model = load_model(model_path)
        self.index = pad_index(layout, env_id)
        self.size = padded_size(layout)
        if self.model.observation_space.shape[-1] != self.size:
            raise BadInput(
                f"{model_path}: network input {self.model.observation_space.shape[-1]} dims, "
                f"its layout.json {self.size}"
            )

    def padded_obs(self, env: Any) -> np.ndarray:
        flat = flat_state(env)
        if flat.shape[0] != len(self.index):
            raise BadInput(
                f"{self.env_id}: state has {flat.shape[0]} dims, the expert's layout expects {len(self.index)}"
            )
        out = np.zeros(self.size, dtype=np.float32)
        out[self.index] = flat
        return out

    def reset(self, env: Any, seed: int) -> None:
        return None

    def act(self, env: Any, obs: Any) -> np.ndarray:
        action, _ = self.model.predict(self.padded_obs(env), deterministic=self.deterministic)
        return np.asarray(action, dtype=np.float32).reshape(-1)

    def describe(self) -> dict[str, Any]:
        from demokit.hashing import sha256_file

        return {
            **super().describe(),
            "checkpoint": str(self.model_path),
            "checkpoint_sha256": sha256_file(self.model_path),
            "trained_on": self.trained_on,
        }


def load_ppo_expert(arg: str | None, env_id: str) -> Expert:
    """``--expert ppo:PATH`` (PATH: an expert folder or its model.zip; ``PATH#stochastic`` samples actions)."""
    if not arg:
        raise BadInput(
            "--expert ppo needs a checkpoint: ppo:PATH (a `demokit expert train` folder or its model.zip)"
        )
    path, _, flag = arg.partition("#")
    if flag not in ("", "stochastic", "deterministic"):
        raise BadInput(f"--expert ppo:{arg}: unknown option #{flag} (use #stochastic)")
    model_path, layout, manifest = read_expert_folder(path)
    if env_id not in layout.env_ids:
        raise BadInput(f"--expert ppo:{path}: trained for {', '.join(layout.env_ids)}, not {env_id}")
    return PPOExpert(model_path, layout, manifest, env_id, deterministic=flag != "stochastic")
