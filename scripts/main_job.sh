#!/usr/bin/env bash
# Set up (system packages + .venv, re-runnable) and run the main job end to end on small defaults,
# as a workspace in ./workspace (override with WORKSPACE=DIR; extra arguments go to `demokit pipeline`).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export HF_HUB_OFFLINE=1 HF_DATASETS_OFFLINE=1 PYTHONUNBUFFERED=1
export DEMOKIT_PROGRESS=${DEMOKIT_PROGRESS-1}  # progress lines in logs too (a bar on a terminal)
# Recorded demos: the shared fixtures when that folder exists, else ManiSkill's demo folder ($MS_ASSET_DIR/demos
# or ~/.maniskill/demos, see `demokit fetch`), else none: the pipeline then generates every demo with demokit's
# scripted experts and says so (a machine that has only this repository).
SHARED=${DEMOKIT_SHARED:-$(cd .. && pwd)/shared}
exec .venv/bin/demokit pipeline --workspace "${WORKSPACE:-workspace}" --fixtures "$SHARED/fixtures/maniskill" "$@"
