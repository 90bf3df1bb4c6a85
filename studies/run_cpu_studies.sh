#!/usr/bin/env bash
# Run (or resume) both CPU studies and copy their small results to studies/results/. Resumable: re-run it
# after an interruption and it continues where it stopped (finished trainings and evaluations are kept).
#   bash studies/prepare_data.sh && bash studies/run_cpu_studies.sh
set -euo pipefail
cd "$(dirname "$0")/.."
DK=${DEMOKIT:-.venv/bin/demokit}
export HF_HUB_OFFLINE=1 HF_DATASETS_OFFLINE=1
# The study folders (checkpoints: several GB) live outside the work tree, so a fresh checkout on the same
# machine resumes them: studies/runs is a link to $DEMOKIT_STUDY_RUNS (default ../demokit-study-runs).
runs=${DEMOKIT_STUDY_RUNS:-$(cd .. && pwd)/demokit-study-runs}
mkdir -p "$runs"
[ -e studies/runs ] || ln -s "$runs" studies/runs
"$DK" study --config studies/cpu_transfer.toml --out studies/runs/cpu_transfer \
    --results studies/results/cpu_transfer
# The source-size study shares three runs with cpu_transfer (same data, preset, steps and seed 0): reuse them.
src=studies/runs/cpu_transfer dst=studies/runs/cpu_source_size
mkdir -p "$dst/stages" "$dst/evals"
for k in PickCube-v1-n100-2000st-seed0 PushCube-v1-n25-1500st-ev300-seed0 \
         PickCube-v1-n100-2000st__PushCube-v1-n25-1500st-ev300-seed0; do
  [ -f "$src/stages/$k/manifest.json" ] || continue
  for d in stages evals; do
    [ -e "$dst/$d/$k" ] || [ ! -e "$src/$d/$k" ] || ln -s "../../cpu_transfer/$d/$k" "$dst/$d/$k"
  done
done
"$DK" study --config studies/cpu_source_size.toml --out "$dst" --results studies/results/cpu_source_size
