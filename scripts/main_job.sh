#!/usr/bin/env bash
# Set up (system packages + .venv, re-runnable) and run the main job end to end on small defaults,
# as a workspace in ./workspace (override with WORKSPACE=DIR; extra arguments go to `demokit pipeline`).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export HF_HUB_OFFLINE=1 HF_DATASETS_OFFLINE=1 PYTHONUNBUFFERED=1
export DEMOKIT_PROGRESS=${DEMOKIT_PROGRESS-1}  # progress lines in logs too (a bar on a terminal)
# Recorded demos: the repository's embedded ManiSkill demos (demos/maniskill); `--source scripted` generates
# every demo with demokit's scripted experts instead, `--fixtures DIR` reads another folder of that layout.
exec .venv/bin/demokit pipeline --workspace "${WORKSPACE:-workspace}" "$@"
