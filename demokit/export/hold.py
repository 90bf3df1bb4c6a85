"""``export --hold N``: each episode ends with N frames of its final state and the action that holds still.

Demos end at their first success, so a policy never sees what to do once the task is done (PickCube
policies carry the cube off the goal). A held episode appends N frames whose observation is the episode's
final one (ManiSkill's terminal observation, which export otherwise drops) and whose action holds still in
the control mode: under a delta controller (``*delta*``, ``*vel*``) the arm's dimensions are 0, under an
absolute one the last target is repeated; the gripper keeps its last command either way. The frames are
not simulated: they repeat the final observation as it was recorded. Rewards and success repeat the last
frame's; ``next.done`` moves to the last held frame. ``--stats own`` covers the held frames (it describes
the file); union statistics are computed over the inputs as they are, so exports of one layout keep
sharing them.
"""

from __future__ import annotations

import numpy as np

from demokit.action_spec import action_spec
from demokit.episode import Episode
from demokit.errors import BadInput
from demokit.formats.export_frames import ACTION, DONE, Frames, camera_images, flat_task_state
from demokit.layout import Layout

HOLD_RULE = (
    "N frames appended to each episode: its final (terminal) observation repeated, with the action that "
    "holds still (delta controllers: 0 on the arm; absolute: the last target; the gripper as last "
    "commanded); not simulated; success and reward as the last frame; union statistics over the unheld inputs"
)


def check_hold(hold: int) -> int:
    if hold < 0:
        raise BadInput(f"`hold` {hold}: give 0 (none) or a number of frames")
    return int(hold)


def hold_action(env_id: str, control_mode: str, last: np.ndarray) -> np.ndarray:
    """The action that keeps the robot where the last action left it (in the env's own action size)."""
    spec = action_spec(env_id, control_mode)
    action = np.asarray(last, dtype=np.float32).copy()
    if spec.is_delta:
        action[spec.arm_dims()] = 0.0
    return action


def with_hold(
    frames: Frames, ep: Episode, layout: Layout, control_mode: str, hold: int, where: str
) -> Frames:
    """``frames`` with ``hold`` held frames appended (``frames`` itself when ``hold`` is 0)."""
    if hold == 0:
        return frames
    T, env_id = frames.length, frames.env_id
    last_obs = flat_task_state(ep, layout, env_id, where)[T : T + 1]
    groups = layout.pack(env_id, last_obs)
    act = hold_action(env_id, control_mode, np.asarray(ep.actions)[-1])
    held = {ACTION: np.repeat(layout.pad_action(act[None, :]), hold, axis=0)}
    held.update({k: np.repeat(v, hold, axis=0) for k, v in groups.items()})
    arrays = {}
    for key, arr in frames.arrays.items():
        tail = held.get(key)
        if tail is None:
            tail = np.repeat(arr[-1:], hold, axis=0)
        arrays[key] = np.concatenate([arr, tail.astype(arr.dtype)], axis=0)
    arrays[DONE] = np.zeros(T + hold, dtype=bool)
    arrays[DONE][-1] = True
    images = {}
    if frames.images:
        final = camera_images(ep)
        images = {
            k: np.concatenate([v, np.repeat(final[k][T : T + 1], hold, axis=0)])
            for k, v in frames.images.items()
        }
    return Frames(frames.env_id, frames.task, arrays, images, frames.reward_source)
