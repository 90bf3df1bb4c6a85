"""Paths of the repository's embedded ManiSkill demos (demos/maniskill, read-only for the tests) and small
files made from them (importable from
every test folder: pytest's ``pythonpath`` holds tests/)."""

from __future__ import annotations

from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
FIXTURES = REPO / "demos" / "maniskill"
PUSH = FIXTURES / "PushCube-v1" / "motionplanning" / "trajectory.h5"
PICK = FIXTURES / "PickCube-v1" / "motionplanning" / "trajectory.h5"
FIXTURE = {"PushCube-v1": PUSH, "PickCube-v1": PICK}


def write_subset(src_path: Path, out_h5: Path, ids: list[int]) -> Path:
    """A small ManiSkill file holding some fixture episodes, written by demokit's writer."""
    from demokit.formats.maniskill.read import ManiSkillSource
    from demokit.formats.maniskill.write import ManiSkillWriter

    out_h5.parent.mkdir(parents=True, exist_ok=True)
    with (
        ManiSkillSource(src_path) as src,
        ManiSkillWriter(out_h5, src.env_info, "test", "fixture subset") as w,
    ):
        for ep in src.episodes(ids):
            w.write(ep)
    return out_h5


def other_demonstrator(src_path: Path, out_h5: Path, ids: list[int]) -> Path:
    """Fixture episodes as another demonstrator would command them: every arm action at a bound of the
    control mode, switching bounds each step (saturated and jerky); the gripper, states and observations kept
    (the actions no longer reproduce them: data for the demonstrator checks, not for a replay)."""
    import numpy as np

    from demokit.envfacts import env_facts
    from demokit.formats.maniskill.read import ManiSkillSource
    from demokit.formats.maniskill.write import ManiSkillWriter

    out_h5.parent.mkdir(parents=True, exist_ok=True)
    with (
        ManiSkillSource(src_path) as src,
        ManiSkillWriter(out_h5, src.env_info, "test", "another demonstrator") as w,
    ):
        facts = env_facts(src.env_id, src.control_mode)
        low, high = np.asarray(facts.action_low), np.asarray(facts.action_high)
        arm = [i for name, a, b in facts.action_parts if name != "gripper" for i in range(a, b)]
        for ep in src.episodes(ids):
            a = np.array(ep.actions)
            even = (np.arange(len(a)) % 2 == 0)[:, None]
            a[:, arm] = np.where(even, high[arm], low[arm])
            ep.actions = a
            w.write(ep)
    return out_h5


def patch_everywhere(monkeypatch, module, name: str, replacement) -> int:
    """``module.name`` replaced, and so is every loaded demokit module's own binding of the same object (a
    module that did ``from module import name``): a guard such as "no simulator starts" then holds whichever
    module calls it. Returns how many bindings were replaced."""
    import sys

    original, n = getattr(module, name), 0
    for mod_name, mod in list(sys.modules.items()):
        if (mod_name == module.__name__ or mod_name.startswith("demokit")) and getattr(
            mod, name, None
        ) is original:
            monkeypatch.setattr(mod, name, replacement)
            n += 1
    return n
