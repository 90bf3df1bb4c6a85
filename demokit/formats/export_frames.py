"""One episode as export frames: the Layout-packed arrays every export format writes.

Time padding (the one decision, shared by LeRobot and zarr exports): ManiSkill stores T+1 observations for T
actions. An export holds **T frames per episode**: frame t = (observation before action t, action t, the
reward/done/success that action t produced). The terminal observation (index T) has no action to pair
with and is dropped; ``next.done`` is True on the last frame. Windows that reach past an episode's ends are
the loaders' job: LeRobot repeats the edge frame and sets ``*_is_pad``; Diffusion Policy's sampler repeats
edge frames. Both therefore see well-formed episodes, also ones shorter than the policy horizon.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from demokit.episode import Episode, iter_leaves
from demokit.errors import BadInput
from demokit.layout import ENV_STATE, STATE, Layout

ACTION = "action"
REWARD = "next.reward"
DONE = "next.done"
SUCCESS = "next.success"
IMAGE_PREFIX = "observation.images."
DEPTH_PREFIX = "observation.depth."  # LeRobot exports: a camera's depth, int16 millimetres (parquet)

TIME_PADDING = {
    "frames_per_episode": "T (one per action; ManiSkill has T+1 observations)",
    "terminal_observation": "dropped (it has no action to pair with)",
    "done": "next.done is True on the last frame of each episode",
    "window_padding": "left to the loader: LeRobot repeats edge frames and sets *_is_pad; "
    "Diffusion Policy's SequenceSampler repeats edge frames",
}

# Short instructions per task (ManiSkill tasks carry none); overridable with --task.
TASK_TEXT: dict[str, str] = {
    "PickCube-v1": "pick up the cube and move it to the goal",
    "PushCube-v1": "push the cube to the goal region",
    "PullCube-v1": "pull the cube to the goal region",
    "StackCube-v1": "stack the red cube on top of the green cube",
    "PegInsertionSide-v1": "insert the peg into the hole in the box",
    "PlugCharger-v1": "plug the charger into the receptacle",
    "PushT-v1": "push the T-shaped block onto the target",
    "LiftPegUpright-v1": "lift the peg and stand it upright",
    "PokeCube-v1": "use the peg to poke the cube to the goal",
    "RollBall-v1": "roll the ball to the goal region",
    "PickSingleYCB-v1": "pick up the object and move it to the goal",
    "TurnFaucet-v1": "turn the faucet handle",
}


def task_text(env_id: str, overrides: dict[str, str] | None = None) -> str:
    """The instruction for ``env_id``: an override, the table entry, or the env id itself."""
    if overrides:
        if env_id in overrides:
            return overrides[env_id]
        if "*" in overrides:
            return overrides["*"]
    return TASK_TEXT.get(env_id, env_id)


def parse_task_option(values: tuple[str, ...] | list[str] | str | None) -> dict[str, str]:
    """``--task TEXT`` (every task) or ``--task ENV=TEXT`` (one task), repeatable."""
    if not values:
        return {}
    if isinstance(values, str):
        values = [values]
    out: dict[str, str] = {}
    for v in values:
        env, sep, text = v.partition("=")
        if sep and env.endswith(tuple(f"-v{i}" for i in range(10))):
            out[env.strip()] = text.strip()
        else:
            out["*"] = v
    return out


@dataclasses.dataclass
class Frames:
    """T frames of one episode, packed to a Layout (float32 state groups, pads exactly 0)."""

    env_id: str
    task: str
    arrays: dict[str, np.ndarray]  # STATE, ENV_STATE, ACTION, REWARD, DONE, SUCCESS (T, ...)
    images: dict[str, np.ndarray]  # camera stream -> (T, H, W, 3) uint8 rgb, (T, H, W, 1) int16 depth
    reward_source: str

    @property
    def length(self) -> int:
        return int(self.arrays[ACTION].shape[0])


def _leaf(x: Any) -> np.ndarray:
    return np.asarray(x)


def flat_task_state(ep: Episode, layout: Layout, env_id: str, where: str) -> np.ndarray:
    """(T+1, D_task) flat state from a state, state_dict or rgb+state observation."""
    obs = ep.obs
    want = layout.tasks[env_id].size
    if obs is None:
        raise BadInput(
            f"{where}: has no observations (obs_mode none); run `demokit replay --obs-mode state` first"
        )
    if isinstance(obs, np.ndarray):
        flat = obs
    elif "state" in obs and not isinstance(obs["state"], dict):
        flat = _leaf(obs["state"])
    else:
        leaves = {name: _leaf(v) for name, v in iter_leaves(obs)}
        parts, missing = [], []
        for f in layout.tasks[env_id].fields:
            if f.name not in leaves:
                missing.append(f.name)
                continue
            a = leaves[f.name]
            parts.append(a.reshape(a.shape[0], -1).astype(np.float32))
        if missing:
            raise BadInput(
                f"{where}: observations lack task state {', '.join(missing)} that the layout's {env_id} "
                "fields name; export with the layout these files hold (no `layout_file`), or replay them with "
                "`demokit replay --obs-mode state` (or rgb+state for cameras)"
            )
        flat = np.concatenate(parts, axis=1)
    flat = np.asarray(flat)
    if flat.ndim != 2 or flat.shape[1] != want:
        raise BadInput(f"{where}: state has shape {flat.shape}, the {env_id} layout expects (T+1, {want})")
    return flat


DEPTH_SUFFIX = "_depth"  # a camera's depth stream: ``<cam>_depth`` (zarr data/<cam>_depth, LeRobot observation.depth.<cam>)


def is_depth(stream: str) -> bool:
    return stream.endswith(DEPTH_SUFFIX)


def camera_names(contents: Any) -> dict[str, tuple[int, ...]]:
    """Camera streams of ``formats.maniskill.obs_fields.ObsContents``: ``<cam>`` (rgb) and ``<cam>_depth``."""
    out = dict(contents.rgb)
    out.update({cam + DEPTH_SUFFIX: shape for cam, shape in contents.depth.items()})
    return out


def camera_images(ep: Episode) -> dict[str, np.ndarray]:
    """Camera stream -> (T+1, H, W, C): rgb as uint8 (C=3) and ``<cam>_depth`` as int16 millimetres
    (C=1), as ManiSkill stores them (``rgb``/``rgbd``), or made from a ``sensor_data`` file's raw
    ``Color``/``Position`` textures with ManiSkill's own transforms (``mani_skill.render.shaders``)."""
    if not isinstance(ep.obs, dict) or "sensor_data" not in ep.obs:
        return {}
    rgb, depth = {}, {}
    for cam, data in ep.obs["sensor_data"].items():
        if not isinstance(data, dict):
            continue
        if "rgb" in data:
            rgb[cam] = np.asarray(data["rgb"], dtype=np.uint8)
        elif "Color" in data:
            rgb[cam] = (np.asarray(data["Color"])[..., :3] * 255).astype(np.uint8)
        if "depth" in data:
            depth[cam + DEPTH_SUFFIX] = np.asarray(data["depth"], dtype=np.int16)
        elif "Position" in data:
            depth[cam + DEPTH_SUFFIX] = -(np.asarray(data["Position"])[..., 2:3] * 1000).astype(np.int16)
    return {**rgb, **depth}


def episode_frames(
    ep: Episode, env_id: str, layout: Layout, task: str, where: str, with_images: bool = True
) -> Frames:
    """Pack one episode into T export frames (see the module docstring for the time-padding rule)."""
    T = ep.num_steps
    if T == 0:
        raise BadInput(f"{where}: episode {ep.episode_id} has no steps")
    flat = flat_task_state(ep, layout, env_id, f"{where} episode {ep.episode_id}")
    if flat.shape[0] != T + 1:
        raise BadInput(
            f"{where}: episode {ep.episode_id} has {flat.shape[0]} observations for {T} actions "
            "(expected T+1)"
        )
    groups = layout.pack(env_id, flat[:T])
    actions = layout.pad_action(ep.actions)
    for name, arr in ((STATE, groups[STATE]), (ENV_STATE, groups[ENV_STATE]), (ACTION, actions)):
        if not np.isfinite(arr).all():
            raise BadInput(f"{where}: episode {ep.episode_id} has NaN or Inf in {name}")
    success = (
        np.asarray(ep.success, dtype=bool).reshape(T) if ep.success is not None else np.zeros(T, dtype=bool)
    )
    if ep.rewards is not None:
        rewards, reward_source = np.asarray(ep.rewards, dtype=np.float32).reshape(T), "source rewards"
        if not np.isfinite(rewards).all():
            raise BadInput(f"{where}: episode {ep.episode_id} has NaN or Inf in rewards")
    else:
        rewards, reward_source = success.astype(np.float32), "sparse (1.0 where success, source has none)"
    done = np.zeros(T, dtype=bool)
    done[-1] = True
    arrays = {
        STATE: groups[STATE],
        ENV_STATE: groups[ENV_STATE],
        ACTION: actions,
        REWARD: rewards,
        DONE: done,
        SUCCESS: success,
    }
    images = {k: v[:T] for k, v in camera_images(ep).items()} if with_images else {}
    return Frames(env_id, task, arrays, images, reward_source)
