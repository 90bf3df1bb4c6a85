"""PPO experts: the network and its checkpoints, and rollout as an Expert (``--expert ppo:CKPT``).

Training (``demokit expert train``) is in ``demokit.experts.ppo_train``.

An expert folder holds the SB3 checkpoint (``model.zip``), the padded-observation layout (``layout.json``,
tail alignment over the tasks the weights have seen), the learning curve (``curve.csv``, ``curve.png``), the
final evaluation per seed (``final_eval.csv``) and the manifest (kind ``expert``).
"""

from __future__ import annotations

import csv
import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np

from demokit.errors import BadInput
from demokit.experts.base import Expert
from demokit.experts.ppo_env import (
    DEFAULT_CONTROL_MODE,
    pad_index,
    padded_size,
)
from demokit.experts.shipped import expert_location, shipped_experts
from demokit.hashing import sha256_file
from demokit.layout import Layout, layout_for
from demokit.names import LAYOUT_FILE, MANIFEST_FILE
from demokit.sim import flat_state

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
        raise BadInput(f"`freeze`: {k} is not in 0..{len(layers)} (this network has {len(layers)} layers)")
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
        raise BadInput("`init_from`: the checkpoint's network differs from this run's (other net_arch?)")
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
                f"`init_from`: parameter {key} has shape {tuple(value.shape)}, expected "
                f"{tuple(dst_sd[key].shape)} (different action size?)"
            )
        else:
            out[key] = value.clone()
    return out


KEEP_CHOICES = ("best", "final")


# --- evaluation -------------------------------------------------------------------------------
def evaluate_policy(model, env: Any, seeds: list[int], deterministic: bool = True) -> list[dict[str, Any]]:
    """Roll the policy out once per seed in ``env`` (from ``make_cpu_env``, left open), full episodes;
    per-seed return, length, success_once and success_at_end."""
    rows = []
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
    return rows


def summarize_rows(rows: list[dict[str, Any]]) -> dict[str, float]:
    return {
        "return": float(np.mean([r["return"] for r in rows])),
        "success": float(np.mean([r["success"] for r in rows])),
        "success_at_end": float(np.mean([r["success_at_end"] for r in rows])),
    }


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
        shipped = ", ".join(shipped_experts()) or "none"
        raise BadInput(f"{p}: no such PPO checkpoint (shipped experts, by env id: {shipped})")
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


@dataclasses.dataclass(frozen=True)
class ModelStart:
    """How a PPO model starts: its seed, hyperparameters and device, and optionally another expert's
    weights (``init_from``, a folder or model.zip) with its first ``freeze`` layers frozen."""

    seed: int = 0
    config: PPOConfig = dataclasses.field(default_factory=PPOConfig)
    device: str = "cpu"
    init_from: Path | str | None = None
    freeze: int = 0


def make_model(vec, layout: Layout, start: ModelStart = ModelStart()):
    """A PPO model on ``vec``, started as ``start`` says.

    Returns (model, transferred parameter names, frozen parameter names).
    """
    from stable_baselines3 import PPO

    model = PPO(
        "MlpPolicy", vec, seed=start.seed, device=start.device, verbose=0, **start.config.sb3_kwargs()
    )
    loaded: list[str] = []
    if start.init_from is not None:
        src_path, src_layout, _ = read_expert_folder(start.init_from)
        src_model = load_model(src_path)
        want = int(vec.action_space.shape[-1])
        if src_model.action_space.shape[-1] != want:
            raise BadInput(
                f"`init_from`: checkpoint acts in {src_model.action_space.shape[-1]} dims, this env in {want}"
            )
        model.policy.load_state_dict(transfer_state_dict(src_model.policy, src_layout, model.policy, layout))
        loaded = list(model.policy.state_dict())
    if start.freeze and start.init_from is None:
        raise BadInput("`freeze` needs `init_from` (freezing random weights transfers nothing)")
    frozen = freeze_layers(model.policy, start.freeze)
    return model, loaded, frozen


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
        self.manifest = manifest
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

    def input_files(self) -> list[tuple[Path, str]]:
        return [(self.model_path, "expert checkpoint")]

    def provenance(self) -> dict[str, Any] | None:
        return self.manifest

    def describe(self) -> dict[str, Any]:

        return {
            **super().describe(),
            "checkpoint": str(self.model_path),
            "checkpoint_sha256": sha256_file(self.model_path),
            "trained_on": self.trained_on,
        }


def load_ppo_expert(arg: str | None, env_id: str) -> Expert:
    """``--expert ppo:PATH`` (PATH: an expert folder or its model.zip, or the env id of a shipped expert;
    ``PATH#stochastic`` samples actions)."""
    if not arg:
        raise BadInput(
            "`expert` ppo needs a checkpoint: ppo:PATH (a `demokit expert train` folder or its model.zip)"
        )
    path, _, flag = arg.partition("#")
    if flag not in ("", "stochastic", "deterministic"):
        raise BadInput(f"`expert` ppo:{arg}: unknown option #{flag} (use #stochastic)")
    model_path, layout, manifest = read_expert_folder(expert_location(path))
    if env_id not in layout.env_ids:
        raise BadInput(f"`expert` ppo:{path}: trained for {', '.join(layout.env_ids)}, not {env_id}")
    return PPOExpert(model_path, layout, manifest, env_id, deterministic=flag != "stochastic")
