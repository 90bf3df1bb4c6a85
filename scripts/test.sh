#!/usr/bin/env bash
# Set up (system packages + .venv, re-runnable) and run demokit's checks: ruff, vulture, then the default pytest run
# (real simulator, real LeRobot loader, a few real training steps). Extra arguments go to pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export HF_HUB_OFFLINE=1 HF_DATASETS_OFFLINE=1 PYTHONUNBUFFERED=1
echo "[test] ruff check"
.venv/bin/ruff check .
echo "[test] vulture (unused code; scripts/vulture_whitelist.py: names an interface needs)"
.venv/bin/vulture demokit scripts/vulture_whitelist.py --min-confidence 80
echo "[test] pytest"
.venv/bin/pytest -q "$@"
