#!/usr/bin/env bash
# Run (or resume) the v2 studies (studies/transfer_v2.toml, then studies/source_size_v2.toml) and copy their
# small results (metrics, per-run curves, per-episode CSVs, evaluation reports, plot, study.json; no
# checkpoints) to studies/results/<name>/ after every finished run. Resumable: re-run it after an
# interruption and it goes on where it stopped; on a machine without the checkpoints it restores the
# committed evaluation reports first and trains only the runs they lack.
# DEMOKIT_STUDY_RESULTS names another results folder (e.g. a checkout's, when running from a frozen worktree).
#   bash studies/prepare_data.sh && bash studies/run_v2_studies.sh
# The two studies share one set of stages and evaluations (the same keys name the same trainings), so the
# source-size study trains only what the transfer study lacks.
set -euo pipefail
cd "$(dirname "$0")/.."
DK=${DEMOKIT:-.venv/bin/demokit}
export HF_HUB_OFFLINE=1 HF_DATASETS_OFFLINE=1
# Study folders (checkpoints: several GB) live outside the work tree: studies/runs links to
# $DEMOKIT_STUDY_RUNS (default ../demokit-study-runs-v2), so a fresh checkout on the same machine resumes.
runs=${DEMOKIT_STUDY_RUNS:-$(cd .. && pwd)/demokit-study-runs-v2}
mkdir -p "$runs/transfer_v2" "$runs/source_size_v2"
[ -e studies/runs ] || ln -s "$runs" studies/runs
for d in stages evals source_evals; do
  mkdir -p "$runs/transfer_v2/$d"
  [ -e "$runs/source_size_v2/$d" ] || ln -s "../transfer_v2/$d" "$runs/source_size_v2/$d"
done
results=${DEMOKIT_STUDY_RESULTS:-studies/results}
for name in transfer_v2 source_size_v2; do
  "$DK" study --config "studies/$name.toml" --out "studies/runs/$name" --results "$results/$name"
done
