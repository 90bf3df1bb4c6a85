"""Write ``episodes/*.csv`` beside this file: a synthetic v2 study in the exact format of
demokit.study.episode_csv (the columns, the row order of demokit.study.evals.run_evals, total_step counting
the 1,000 source steps), small enough to check report.py's numbers by hand (tests/study/test_report.py).

Two conditions (scratch PushCube n25; transfer from PickCube n25), seeds 0-2, checkpoints 100-400 (400
target steps, every 100), 4 test and 2 validation episodes per checkpoint; transfer runs also have step 0
(the source zero-shot, test and val), the source's own PickCube score and the last checkpoint's (forgetting).
SPEC gives successes out of the episodes: episodes 0..k-1 succeed (success_once), the first k_end of them
also at the end. Run: .venv/bin/python tests/data/study_v2_fixture/make_fixture.py
"""

from __future__ import annotations

import csv
from pathlib import Path

from demokit.study.episode_csv import EPISODE_COLUMNS

HERE = Path(__file__).parent
STEPS = (100, 200, 300, 400)
SOURCE_STEPS = 1000
N_TEST, N_VAL = 4, 2
SCRATCH, TRANSFER = "scratch PushCube-v1 n25", "transfer PickCube-v1 n25->PushCube-v1 n25"
# per seed: test (once, end), val (once, end) at each curve step (transfer: step 0 first), then for
# transfer the source on PickCube (once, end) and the last checkpoint there (forgetting)
SPEC = {
    SCRATCH: {
        0: {"test": ([1, 2, 3, 4], [0, 1, 2, 3]), "val": ([0, 1, 1, 2], [0, 0, 1, 1])},
        1: {"test": ([0, 2, 2, 3], [0, 1, 2, 2]), "val": ([1, 2, 2, 1], [0, 1, 1, 1])},
        2: {"test": ([1, 1, 3, 3], [1, 1, 2, 3]), "val": ([0, 0, 2, 2], [0, 0, 1, 2])},
    },
    TRANSFER: {
        0: {"test": ([2, 3, 4, 4, 4], [1, 2, 3, 4, 3]), "val": ([1, 2, 2, 2, 2], [0, 1, 2, 1, 2]),
            "source": (4, 3), "forgetting": (2, 1)},
        1: {"test": ([1, 3, 3, 4, 3], [0, 2, 3, 3, 3]), "val": ([2, 1, 2, 2, 2], [0, 1, 1, 2, 2]),
            "source": (3, 2), "forgetting": (3, 2)},
        2: {"test": ([2, 2, 4, 3, 4], [1, 2, 3, 3, 4]), "val": ([1, 1, 2, 1, 1], [1, 1, 1, 1, 1]),
            "source": (4, 4), "forgetting": (1, 1)},
    },
}  # fmt: skip


def _episodes(base: dict, phase: str, env: str, split: str, step: int, total: int, k: int, k_end: int):
    n, first = (N_TEST, 1_000_000) if split == "test" else (N_VAL, 2_000_000)
    return [
        {**base, "phase": phase, "env_id": env, "split": split, "step": step, "total_step": total,
         "eval_seed": first + i, "success_once": int(i < k), "success_at_end": int(i < k_end),
         "episode_length": 20 + i if i < k else 100}
        for i in range(n)
    ]  # fmt: skip


def run_rows(cond: str, seed: int) -> list[dict]:
    spec, transfer = SPEC[cond][seed], cond == TRANSFER
    key = f"PushCube-v1-n25-{STEPS[-1]}st-ev100-seed{seed}"
    key = f"PickCube-v1-n25-{SOURCE_STEPS}st__{key}" if transfer else key
    base, pre = {"condition": cond, "seed": seed, "run": key}, SOURCE_STEPS if transfer else 0
    steps = (0, *STEPS) if transfer else STEPS  # step 0: the source zero-shot on PushCube
    rows = []
    for j, step in enumerate(steps):
        for split in ("test", "val"):
            once, end = spec[split][0][j], spec[split][1][j]
            rows += _episodes(base, "curve", "PushCube-v1", split, step, pre + step, once, end)
    if transfer:
        rows += _episodes(base, "source", "PickCube-v1", "test", 0, pre, *spec["source"])
        rows += _episodes(base, "forgetting", "PickCube-v1", "test", STEPS[-1], pre + STEPS[-1],
                          *spec["forgetting"])  # fmt: skip
    return rows


def main() -> None:
    out = HERE / "episodes"
    out.mkdir(exist_ok=True)
    for cond in SPEC:
        for seed in SPEC[cond]:
            rows = run_rows(cond, seed)
            with (out / f"{rows[0]['run']}.csv").open("w", newline="") as fh:
                w = csv.DictWriter(fh, fieldnames=list(EPISODE_COLUMNS), lineterminator="\n")
                w.writeheader()
                w.writerows(rows)


if __name__ == "__main__":
    main()
