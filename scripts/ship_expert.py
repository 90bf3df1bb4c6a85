"""Ship a trained PPO expert: copy a `demokit expert train` folder into demokit/experts/trained/<ENV_ID>/ and
score it over seeds that neither training, its curve nor its final evaluation used.

    .venv/bin/python scripts/ship_expert.py EXPERT_FOLDER [--episodes 100] [--force]

The copy keeps every file as training wrote it and adds unseen_eval.csv (one row per seed); its manifest gains
the unseen seeds and their success rates with 95% Wilson intervals (the figures every card of data the expert
generates states).
"""

from __future__ import annotations

import argparse
import csv
import shutil
from pathlib import Path

from demokit.atomic import atomic_dir
from demokit.evaluation.stats import wilson_interval
from demokit.experts.ppo import (
    CURVE_CSV,
    CURVE_PNG,
    FINAL_EVAL_CSV,
    MODEL_FILE,
    evaluate_policy,
    load_model,
    read_expert_folder,
)
from demokit.experts.ppo_env import make_cpu_env
from demokit.experts.shipped import TRAINED_DIR
from demokit.hashing import sha256_file
from demokit.manifest import Manifest
from demokit.manifest_types import ExpertManifest
from demokit.names import LAYOUT_FILE, MANIFEST_FILE
from demokit.portable import write_manifest
from demokit.seeds import EVAL_SEED_BASE, take_seeds

UNSEEN_CSV = "unseen_eval.csv"


def unseen_rows(folder: Path, episodes: int) -> tuple[list[int], list[dict]]:
    model_path, layout, _ = read_expert_folder(folder)
    body = ExpertManifest.from_manifest(Manifest.read(folder / MANIFEST_FILE))
    seeds = take_seeds(EVAL_SEED_BASE, episodes, body.reserved_seeds())
    env = make_cpu_env(body.env_id, layout, body.control_mode, body.max_episode_steps)
    try:
        return seeds, evaluate_policy(load_model(model_path), env, seeds)
    finally:
        env.close()


def _rate(results: dict, key: str) -> str:
    """``83% [74, 89]``: a rate with its 95% interval, in points."""
    lo, hi = results[f"{key}_ci95"]
    return f"{results[key]:.0%} [{lo * 100:.0f}, {hi * 100:.0f}]"


def ship(folder: Path, episodes: int, force: bool) -> Path:
    import torch

    torch.set_num_threads(1)
    m = Manifest.read(folder / MANIFEST_FILE)
    seeds, rows = unseen_rows(folder, episodes)
    dest = TRAINED_DIR / m.parameters["env_id"]
    with atomic_dir(dest, force=force, inputs=[folder]) as tmp:
        for name in (MODEL_FILE, LAYOUT_FILE, CURVE_CSV, CURVE_PNG, FINAL_EVAL_CSV):
            shutil.copyfile(folder / name, tmp / name)
        with open(tmp / UNSEEN_CSV, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        n = len(rows)
        for key, field in (("unseen_success", "success"), ("unseen_success_at_end", "success_at_end")):
            k = sum(r[field] for r in rows)
            m.results[key] = round(k / n, 4)
            m.results[f"{key}_ci95"] = [round(x, 4) for x in wilson_interval(k, n)]
        m.results["unseen_eval_episodes"] = n
        m.seeds["unseen_eval"] = seeds
        m.outputs.append({"path": UNSEEN_CSV, "sha256": sha256_file(tmp / UNSEEN_CSV), "role": "output"})
        write_manifest(m, tmp / MANIFEST_FILE)
    print(
        f"shipped {dest.relative_to(TRAINED_DIR.parents[2])}: success {_rate(m.results, 'unseen_success')}, "
        f"at end {_rate(m.results, 'unseen_success_at_end')} over {n} unseen seeds ({seeds[0]}..{seeds[-1]})"
    )
    return dest


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder", type=Path)
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--force", action="store_true")
    args = ap.parse_args()
    ship(args.folder, args.episodes, args.force)


if __name__ == "__main__":
    main()
