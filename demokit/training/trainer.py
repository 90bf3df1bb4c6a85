"""``demokit train``: LeRobot's own trainer (``lerobot.scripts.lerobot_train``) on a demokit export.

demokit only decides the options (offline, explicit dataset root, environment state normalized, no hub push,
no wandb, a preset), runs LeRobot's trainer in a child process and writes the run folder around LeRobot's
output: manifest (kind "training", parent: the dataset's manifest), layout.json, command.txt, train.log.
"""

from __future__ import annotations

import dataclasses
import os
import re
import shlex
import shutil
import subprocess
import sys
from collections import deque
from pathlib import Path
from typing import Any

from demokit import children, envvars
from demokit.atomic import atomic_dir, check_writable
from demokit.errors import BadInput, DemokitError, Unavailable
from demokit.manifest import Manifest, process_command, stack_versions
from demokit.manifest_types import TrainingManifest
from demokit.names import LAYOUT_FILE, MANIFEST_FILE
from demokit.portable import write_manifest
from demokit.progress import bar
from demokit.registry import check_dataset
from demokit.seeds import MAX_SEED
from demokit.training.checkpoint import (
    COMMAND_FILE,
    LEROBOT_DIR,
    LOG_FILE,
    checkpoint_dirs,
    resolve_checkpoint,
)
from demokit.training.compat import check_init_compatible
from demokit.training.dataset import DatasetFacts, check_finite_dataset, read_dataset
from demokit.training.frames import DATA_PATH_MARK, DATA_PATHS, MEMORY
from demokit.training.lerobot_entry import NONFINITE_EXIT, NONFINITE_MARK
from demokit.training.presets import (
    ARCHITECTURE_KEYS,
    EMA_APPLIED,
    EMA_NOTE,
    NORMALIZATION_MAPPING,
    cli_value,
    default_preset,
    preset,
)

POLICIES = ("diffusion",)
DEVICES = ("cpu", "cuda")


@dataclasses.dataclass
class TrainConfig:
    dataset: Path
    out: Path
    policy: str = "diffusion"
    preset: str | None = None  # default: cpu without CUDA, paper with it
    steps: int | None = None
    batch_size: int | None = None
    device: str = "cpu"
    init_from: Path | None = None
    seed: int = 0
    save_every: int | None = None  # checkpoint every N steps (periodic eval); default: only the last
    num_workers: int | None = None
    extra_args: tuple[str, ...] = ()  # more lerobot-train options, appended last (they win)
    jobs: int = 1  # trainings running at once on this machine (a study's jobs): they share the cores
    data_path: str = MEMORY  # training items: "memory" (demokit.training.frames) or "lerobot" (LeRobot's own)
    force: bool = False
    command: str = dataclasses.field(default_factory=process_command)  # recorded in its manifest

    @property
    def preset_name(self) -> str:
        return self.preset or default_preset()

    @property
    def run_steps(self) -> int:
        """The steps this run takes: ``steps``, else its preset's."""
        return self.steps if self.steps is not None else preset(self.preset_name).steps


@dataclasses.dataclass
class TrainResult:
    run_dir: Path
    steps: int
    checkpoints: list[int]
    seconds: float
    final_loss: float | None


def lerobot_args(
    cfg: TrainConfig, data: DatasetFacts, output_dir: Path, pretrained: Path | None
) -> list[str]:
    """The lerobot-train options for this run (everything explicit, nothing left to LeRobot's defaults
    that matters for a ManiSkill export)."""
    p, steps = preset(cfg.preset_name), cfg.run_steps
    args = [
        f"--dataset.repo_id={data.repo_id}",
        f"--dataset.root={data.root}",
        "--dataset.video_backend=pyav",
        f"--output_dir={output_dir}",
        f"--steps={steps}",
        f"--batch_size={cfg.batch_size or p.batch_size}",
        f"--num_workers={p.num_workers if cfg.num_workers is None else cfg.num_workers}",
        f"--save_freq={cfg.save_every or steps}",
        f"--log_freq={max(1, min(200, (cfg.save_every or steps)))}",
        "--eval_freq=0",
        f"--seed={cfg.seed}",
        "--wandb.enable=false",
        f"--policy.device={cfg.device}",
        "--policy.push_to_hub=false",
    ]
    policy_opts = p.values()["policy"]  # a copy: the preset itself stays as it is
    warmup = p.warmup_steps(steps)
    if warmup is not None:
        policy_opts["scheduler_warmup_steps"] = warmup
    if pretrained is None:
        args.insert(0, f"--policy.type={cfg.policy}")
        policy_opts["normalization_mapping"] = NORMALIZATION_MAPPING
    else:
        args.insert(0, f"--policy.path={pretrained}")
        policy_opts = {k: v for k, v in policy_opts.items() if k not in ARCHITECTURE_KEYS}
        policy_opts.pop("n_action_steps", None)
        policy_opts.pop("num_inference_steps", None)
    args += [f"--policy.{k}={cli_value(v)}" for k, v in policy_opts.items()]
    return _override(args, list(cfg.extra_args))


def _override(args: list[str], extra: list[str]) -> list[str]:
    """``args`` with ``extra`` appended; an option given in both keeps only the extra value."""
    bad = [a for a in extra if not a.startswith("--")]
    if bad:
        raise BadInput(f"extra LeRobot option {bad[0]!r}: give options as --name=value")
    given = {a.split("=", 1)[0] for a in extra}
    return [a for a in args if a.split("=", 1)[0] not in given] + extra


def _check_device(device: str) -> None:
    if device not in DEVICES:
        raise BadInput(f"`device` {device}: choose one of {', '.join(DEVICES)}")
    if device == "cuda":
        import torch

        if not torch.cuda.is_available():
            raise Unavailable("`device` cuda: torch finds no CUDA GPU on this machine; use `device` cpu")


THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")


MAX_DEFAULT_THREADS = 4  # the cpu preset's small U-Net gains nothing measurable beyond a few threads


def cpu_threads(jobs: int = 1) -> int:
    """Torch CPU threads for LeRobot's trainer: DEMOKIT_TORCH_THREADS, else this machine's cores shared by
    ``jobs`` trainings running at once. Measured on 2 cores (BENCHMARKS.md, "Training speed"): alone, 2
    threads train 1.3x faster than 1; beside another busy process, 2 threads spin and run several times
    slower, so a study running 2 jobs gives each 1."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    default = max(1, min(MAX_DEFAULT_THREADS, cores // max(1, jobs)))
    return envvars.torch_threads(default)


@dataclasses.dataclass
class _Child:
    """What the trainer's child process gave: exit code, last lines, last logged loss, time, item path."""

    rc: int
    tail: deque[str]
    loss: float | None
    seconds: float
    data_path: tuple[str, str]  # (path taken, note), from the child's DATA_PATH_MARK line


def child_env(threads: int, ema: float, data_path: str) -> dict[str, str]:
    """The environment of the trainer's child: offline, its threads, demokit's EMA power and item path."""
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "HF_DATASETS_OFFLINE": "1", "WANDB_MODE": "disabled"}
    env.update(dict.fromkeys(THREAD_VARS, str(threads)))
    return env | envvars.TrainerChannel(threads=threads, ema_power=ema, data_path=data_path).to_env()


def _run_lerobot(args: list[str], log_path: Path, total: int, env: dict[str, str], label: str) -> _Child:
    """Run LeRobot's trainer (with demokit's EMA and finiteness guard around it); its output goes to the log,
    a progress bar follows its step counter."""
    import time

    cmd = [sys.executable, "-m", "demokit.training.lerobot_entry", *args]
    tail: deque[str] = deque(maxlen=30)
    loss, done, data_path = None, 0, ("", "")
    t0 = time.perf_counter()
    with (
        log_path.open("w") as log,
        bar(total, label, "steps") as steps_bar,
        children.popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env) as proc,
    ):  # demokit.children: the trainer (and its data loaders) end with this process, however it ends
        assert proc.stdout is not None
        for raw in proc.stdout:
            log.write(raw)
            for line in raw.split("\r"):
                tail.append(line.rstrip())
                m = re.search(r"Training:.*?\|\s*(\d+)/(\d+)", line)
                if m and int(m.group(1)) > done:
                    steps_bar.update(int(m.group(1)) - done)
                    done = int(m.group(1))
                lm = re.search(r"\bloss:([0-9.eE+-]+)", line)
                if lm:
                    loss = float(lm.group(1))
                if line.startswith(DATA_PATH_MARK):
                    path, _, note = line[len(DATA_PATH_MARK) :].strip().partition(": ")
                    data_path = (path, note.strip())
        rc = proc.wait()
    return _Child(rc, tail, loss if rc == 0 else None, time.perf_counter() - t0, data_path)


def train_policy(cfg: TrainConfig) -> TrainResult:
    """Train a policy on a LeRobot export with LeRobot's trainer and write the run folder atomically."""
    check_writable(cfg.out, cfg.force, [cfg.dataset, cfg.init_from])  # demokit.outguard, before any work
    if cfg.policy not in POLICIES:
        raise BadInput(f"`policy` {cfg.policy}: demokit trains {', '.join(POLICIES)}")
    _check_device(cfg.device)
    p, steps = preset(cfg.preset_name), cfg.run_steps
    if steps < 1:
        raise BadInput(f"`steps` {steps}: need at least one gradient step")

    if not 0 <= cfg.seed <= MAX_SEED:
        raise BadInput(f"`seed` {cfg.seed}: a training seed must be between 0 and {MAX_SEED}")
    if cfg.data_path not in DATA_PATHS:
        raise BadInput(f"`data_path` {cfg.data_path}: choose one of {', '.join(DATA_PATHS)}")
    check_dataset(cfg.dataset)  # the gate every command passes: info.json, parquet, each episode's schema
    data = read_dataset(cfg.dataset)
    check_finite_dataset(data.root)
    source = resolve_checkpoint(cfg.init_from) if cfg.init_from else None
    if source is not None:
        check_init_compatible(source, data)
    out = Path(cfg.out)
    with atomic_dir(out, force=cfg.force) as tmp:
        args = lerobot_args(cfg, data, tmp / LEROBOT_DIR, source.pretrained if source else None)
        env = child_env(cpu_threads(cfg.jobs), p.ema, cfg.data_path)
        child = _run_lerobot(args, tmp / LOG_FILE, steps, env, f"train {out.name}")
        _check_child(child, cfg, out, tmp)
        ckpts = [s for s, _ in checkpoint_dirs(tmp)]
        final_args = [a.replace(str(tmp), str(out.resolve())) for a in args]
        outcome = _Outcome(final_args, steps, ckpts, child.seconds, child.loss, child.data_path)
        _write_run_files(tmp, cfg, data, source, outcome)
        _rewrite_paths(tmp, str(tmp.resolve()), str(out.resolve()))
    return TrainResult(out, steps, ckpts, child.seconds, child.loss)


def _check_child(child: _Child, cfg: TrainConfig, out: Path, tmp: Path) -> None:
    """A non-finite loss or a failed trainer, as one line (the failed run's log kept beside ``out``)."""
    if child.rc == NONFINITE_EXIT:
        line = next((ln for ln in reversed(child.tail) if NONFINITE_MARK in ln), "non-finite loss")
        raise BadInput(f"{cfg.dataset}: training stopped: {line.removeprefix('demokit: ')}")
    if child.rc != 0:
        errors = [ln for ln in child.tail if "Error" in ln or "error" in ln] or list(child.tail)[-3:]
        kept = out.parent / f"{out.name}.failed-{LOG_FILE}"  # the temp run folder is removed
        shutil.copyfile(tmp / LOG_FILE, kept)
        raise DemokitError(
            f"lerobot-train failed (exit {child.rc}): {errors[-1].strip() if errors else 'no output'} "
            f"(full log: {kept})"
        )


@dataclasses.dataclass(frozen=True)
class _Outcome:
    """What LeRobot's trainer was run with and gave: its arguments, steps, checkpoints, time and loss."""

    args: list[str]
    steps: int
    checkpoints: list[int]
    seconds: float
    loss: float | None
    data_path: tuple[str, str] = ("", "")  # (path taken, note)


def _write_run_files(run: Path, cfg: TrainConfig, data: DatasetFacts, source, outcome: _Outcome) -> None:
    """command.txt, layout.json and the training manifest of the run folder."""

    lerobot_cmd = shlex.join(["lerobot-train", *outcome.args])
    (run / COMMAND_FILE).write_text(f"{cfg.command}\n# LeRobot's trainer, as run:\n{lerobot_cmd}\n")
    if data.layout is not None:
        shutil.copyfile(data.root / LAYOUT_FILE, run / LAYOUT_FILE)
    m = _manifest(cfg, data, source, outcome, lerobot_cmd)
    write_manifest(m, run / MANIFEST_FILE)


def _manifest(cfg: TrainConfig, data: DatasetFacts, source, outcome: _Outcome, lerobot_cmd: str):
    steps, p = outcome.steps, preset(cfg.preset_name)
    params: dict[str, Any] = {
        "policy": cfg.policy,
        "preset": cfg.preset_name,
        "preset_values": p.values(),
        "steps": steps,
        "batch_size": cfg.batch_size or p.batch_size,
        "extra_lerobot_options": list(cfg.extra_args),
        "device": cfg.device,
        "torch_cpu_threads": cpu_threads(cfg.jobs),
        "data_path": cfg.data_path,
        "save_every": cfg.save_every or steps,
        "normalization_mapping": NORMALIZATION_MAPPING
        if source is None
        else source.config.get("normalization_mapping"),
        "normalization_stats": {
            "source": "the training dataset's meta/stats.json (LeRobot replaces a fine-tuned checkpoint's "
            "normalizer stats with the new dataset's)",
            "export_stats_choice": data.stats_choice,
        },
        "ema": EMA_APPLIED.format(power=p.ema) if p.ema > 0 else EMA_NOTE,
        "init_from": str(source.pretrained) if source else None,
        "lerobot_command": lerobot_cmd,
        "env_ids": data.env_ids,
        "control_mode": data.control_mode,
        "fps": data.fps,
    }
    m = Manifest.of(
        TrainingManifest(
            **params,
            training_seed=cfg.seed,
            checkpoints=outcome.checkpoints,
            final_loss=outcome.loss,
            data_path_used=outcome.data_path[0],
            data_path_note=outcome.data_path[1],
            seconds=round(outcome.seconds, 2),
            dataset=data.summary(),
            max_episode_length=data.max_episode_length,
        ),
        versions=stack_versions(),
        command=cfg.command,
    )
    m.add_input(data.root / "meta" / "info.json", role="dataset")
    if (data.root / "meta" / "stats.json").is_file():
        m.add_input(data.root / "meta" / "stats.json", role="normalization stats")
    if source is not None:
        m.add_input(source.pretrained / "model.safetensors", role="init-from checkpoint")
        m.add_parent(source.manifest)
    m.add_parent(data.manifest)
    return m


def _rewrite_paths(run: Path, old: str, new: str) -> None:
    """LeRobot writes its output_dir into train_config.json; point it at the final folder, not the temp one."""
    for f in run.glob(f"{LEROBOT_DIR}/checkpoints/*/pretrained_model/train_config.json"):
        f.write_text(f.read_text().replace(old, new))
