"""Study configs (TOML): a grid of train/eval runs over tasks, split sizes, seeds, scratch vs. transfer and
continual-fine-tuning chains.

```toml
[study]
name = "cpu_small"
preset = "small"          # training preset (demokit train --preset)
device = "cpu"
steps = 20                # gradient steps of every evaluated stage (the last stage of a chain)
source_steps = 20         # gradient steps of every earlier stage
eval_every = 10           # checkpoint + evaluate every N steps
eval_episodes = 2
max_episode_steps = 50    # optional; default: the longest training demo
success_threshold = 0.5   # for "steps to threshold"
metric = "success_once"   # or success_at_end
seeds = [0, 1]            # training seeds; {seed} in the dataset template too
eval_envs = 8             # eval envs in lockstep (demokit eval --envs)
inference_steps = 4       # denoising steps at evaluation (demokit eval --inference-steps; DDPM strided)
jobs = 2                  # runs trained/evaluated at once (each in its own processes)
test_seed = 1000000       # first test seed (eval_episodes of them; training seeds are always skipped)
val_episodes = 25         # optional: validation episodes per checkpoint (choose the checkpoint on these)
val_seed = 2000000        # first validation seed (disjoint from the test seeds)
eval_step0 = true         # transfer: also score the source checkpoint on the target task (zero-shot, step 0)
source_eval = true        # score each source on its own task, and each transfer run's last checkpoint there

[datasets]
template = "exports/lerobot/{task}/n{size}-seed{seed}"   # relative to this file (or to `root`)
mix_template = "exports/lerobot-mix50/{task}/n{size}-seed{seed}"   # transfer_mix: source data + target

[grid]
targets = ["PushCube-v1"]
target_sizes = [25, 50, 100]
sources = ["PickCube-v1"]
source_sizes = [100]      # or ["target"]: a source of the target's own size (one per size and seed)
modes = ["scratch", "transfer", "transfer_mix"]   # transfer_mix: fine-tune on [datasets] mix_template
source_checkpoint = ""    # optional: a trained source checkpoint to fine-tune instead of a source stage

[[chains]]                # optional: A then B then C, each stage from the previous checkpoint
tasks = ["PickCube-v1", "PushCube-v1"]
sizes = [100, 25]
```
"""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path
from typing import Any

from demokit.errors import BadInput
from demokit.seeds import EVAL_SEED_BASE, MAX_SEED
from demokit.study.config_schema import check_study_shape
from demokit.table_check import SAME_AS_TARGET
from demokit.training.presets import PRESETS
from demokit.training.trainer import DEVICES

MODES = ("scratch", "transfer", "transfer_mix")
METRICS = ("success_once", "success_at_end")
VAL_SEED_BASE = 2_000_000  # validation seeds: far from the test seeds (EVAL_SEED_BASE upward)


@dataclasses.dataclass(frozen=True)
class Stage:
    task: str
    size: int
    steps: int
    mix: bool = False  # trained on the mixture export (mix_template) instead of the task's own split


@dataclasses.dataclass(frozen=True)
class Condition:
    """One line of the plot: a chain of stages (scratch = one stage); ``init`` an external checkpoint."""

    name: str
    stages: tuple[Stage, ...]
    init: str | None = None

    @property
    def target(self) -> Stage:
        return self.stages[-1]


@dataclasses.dataclass
class StudyConfig:
    path: Path
    name: str
    preset: str
    device: str
    steps: int
    source_steps: int
    eval_every: int
    eval_episodes: int
    max_episode_steps: int | None
    success_threshold: float
    metric: str
    seeds: list[int]
    eval_envs: int
    inference_steps: int | None
    jobs: int
    batch_size: int | None
    test_seed: int
    val_episodes: int
    val_seed: int
    eval_step0: bool
    source_eval: bool
    template: str
    mix_template: str | None
    root: Path
    conditions: list[Condition]
    raw: dict[str, Any]

    def dataset(self, task: str, size: int, seed: int, mix: bool = False) -> Path:
        template = self.mix_template if mix else self.template
        if template is None:
            raise BadInput(f"{self.path}: mode transfer_mix needs [datasets] mix_template")
        try:
            rel = template.format(task=task, size=size, seed=seed)
        except (KeyError, IndexError) as e:
            raise BadInput(
                f"{self.path}: [datasets] template has an unknown field {e} (use task, size, seed)"
            ) from e
        p = Path(rel)
        return p if p.is_absolute() else self.root / p


def _get(d: dict[str, Any], key: str, typ: type, default: Any, where: str) -> Any:
    v = d.get(key, default)
    if v is None:
        return None
    if typ is float and isinstance(v, int):
        v = float(v)
    if not isinstance(v, typ) or (typ is int and isinstance(v, bool)):
        raise BadInput(f"{where}.{key}: expected {typ.__name__}, got {v!r}")
    return v


def _size_tag(size: int) -> str:
    return f"n{size}"


def _source_sizes(grid: dict[str, Any], target_size: int, path: Path) -> list[int]:
    sizes = list(grid.get("source_sizes", []))
    bad = [s for s in sizes if not isinstance(s, int) and s != SAME_AS_TARGET]
    if bad:
        raise BadInput(f"{path}: [grid].source_sizes {bad}: give sizes or {SAME_AS_TARGET!r}")
    return [target_size if s == SAME_AS_TARGET else int(s) for s in sizes]


def _conditions(
    grid: dict[str, Any], chains: list[dict[str, Any]], steps: int, source_steps: int, path: Path
):
    out: list[Condition] = []
    targets = list(grid.get("targets", []))
    modes = list(grid.get("modes", ["scratch"]))
    bad = [m for m in modes if m not in MODES]
    if bad:
        raise BadInput(f"{path}: [grid].modes {bad}: choose from {', '.join(MODES)}")
    init = grid.get("source_checkpoint") or None
    if init and not Path(init).expanduser().is_absolute():
        init = str((path.parent / init).resolve())
    for t in targets:
        for ts in grid.get("target_sizes", []):
            last = Stage(t, int(ts), steps)
            if "scratch" in modes:
                out.append(Condition(f"scratch {t} {_size_tag(ts)}", (last,)))
            for mode in [m for m in modes if m != "scratch"]:
                mixed = dataclasses.replace(last, mix=mode == "transfer_mix")
                label = "transfer+mix50" if mixed.mix else "transfer"
                if init:
                    out.append(Condition(f"{label} ckpt->{t} {_size_tag(ts)}", (mixed,), init=str(init)))
                    continue
                for s in grid.get("sources", []):
                    for ss in _source_sizes(grid, int(ts), path):
                        first = Stage(s, int(ss), source_steps)
                        name = f"{label} {s} {_size_tag(ss)}->{t} {_size_tag(ts)}"
                        out.append(Condition(name, (first, mixed)))
    for i, ch in enumerate(chains):
        tasks, sizes = list(ch.get("tasks", [])), [int(x) for x in ch.get("sizes", [])]
        if len(tasks) < 2 or len(tasks) != len(sizes):
            raise BadInput(f"{path}: [[chains]] #{i + 1}: give tasks and sizes of equal length (at least 2)")
        stages = tuple(
            Stage(t, n, steps if j == len(tasks) - 1 else source_steps)
            for j, (t, n) in enumerate(zip(tasks, sizes, strict=True))
        )
        out.append(
            Condition(
                "chain " + "->".join(f"{t} {_size_tag(n)}" for t, n in zip(tasks, sizes, strict=True)), stages
            )
        )
    if not out:
        raise BadInput(f"{path}: the study has no runs (give [grid] targets and target_sizes, or [[chains]])")
    return out


def load_study(path: Path | str) -> StudyConfig:
    path = Path(path)
    try:
        raw = tomllib.loads(path.read_text())
    except OSError as e:
        raise BadInput(f"{path}: cannot read study config ({e.strerror})") from e
    except tomllib.TOMLDecodeError as e:
        raise BadInput(f"{path}: not valid TOML ({e})") from e
    check_study_shape(raw, path)
    st, ds = raw.get("study", {}), raw.get("datasets", {})
    w = "[study]"
    steps = _get(st, "steps", int, 20, w)
    metric = _get(st, "metric", str, "success_once", w)
    if metric not in METRICS:
        raise BadInput(f"{path}: [study].metric {metric!r}: choose {' or '.join(METRICS)}")
    _check_choice(path, "preset", st.get("preset", "small"), tuple(PRESETS))
    _check_choice(path, "device", st.get("device", "cpu"), DEVICES)
    eval_every = _get(st, "eval_every", int, max(1, steps // 2), w)
    if steps < 1 or eval_every < 1:
        raise BadInput(f"{path}: [study] steps and eval_every must be at least 1")
    if "template" not in ds:
        raise BadInput(
            f'{path}: [datasets] needs a template, e.g. "exports/lerobot/{{task}}/n{{size}}-seed{{seed}}"'
        )
    root = Path(ds.get("root", ".")).expanduser()
    root = root if root.is_absolute() else (path.parent / root).resolve()
    source_steps = _get(st, "source_steps", int, steps, w)
    seeds = _eval_seed_starts(st, path)
    return StudyConfig(
        path=path.resolve(),
        name=_get(st, "name", str, path.stem, w),
        preset=_get(st, "preset", str, "small", w),
        device=_get(st, "device", str, "cpu", w),
        steps=steps,
        source_steps=source_steps,
        eval_every=eval_every,
        eval_episodes=_get(st, "eval_episodes", int, 10, w),
        max_episode_steps=_get(st, "max_episode_steps", int, None, w),
        success_threshold=_get(st, "success_threshold", float, 0.5, w),
        metric=metric,
        seeds=[int(s) for s in st.get("seeds", [0])],
        eval_envs=_get(st, "eval_envs", int, _get(st, "workers", int, 1, w), w),
        inference_steps=_get(st, "inference_steps", int, None, w),
        jobs=_get(st, "jobs", int, 1, w),
        batch_size=_get(st, "batch_size", int, None, w),
        test_seed=seeds[0],
        val_episodes=_get(st, "val_episodes", int, 0, w),
        val_seed=seeds[1],
        eval_step0=_get(st, "eval_step0", bool, False, w),
        source_eval=_get(st, "source_eval", bool, False, w),
        template=str(ds["template"]),
        mix_template=_get(ds, "mix_template", str, None, "[datasets]"),
        root=root,
        conditions=_conditions(raw.get("grid", {}), raw.get("chains", []), steps, source_steps, path),
        raw=raw,
    )


def _check_choice(path: Path, key: str, value: str, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise BadInput(f"{path}: [study] {key} = {value!r}: choose one of {', '.join(choices)}")


def _eval_seed_starts(st: dict[str, Any], path: Path) -> tuple[int, int]:
    """First test and validation seeds; the two ranges must not overlap."""
    test = _get(st, "test_seed", int, EVAL_SEED_BASE, "[study]")
    val = _get(st, "val_seed", int, VAL_SEED_BASE, "[study]")
    n_test = _get(st, "eval_episodes", int, 10, "[study]")
    n_val = _get(st, "val_episodes", int, 0, "[study]")
    for name, start in (("test_seed", test), ("val_seed", val)):
        if not 0 <= start <= MAX_SEED:
            raise BadInput(f"{path}: [study].{name} {start}: reset seeds are 0 .. {MAX_SEED}")
    if n_val and test < val + 2 * n_val and val < test + 2 * n_test:
        raise BadInput(
            f"{path}: [study] test seeds from {test} and validation seeds from {val} overlap; move one"
        )
    return test, val
