#!/usr/bin/env bash
# Build the six reference datasets from the embedded demos (demos/maniskill) and write their data cards to data_cards/:
# PickCube-v1 and PushCube-v1, replayed to pd_ee_delta_pos (state observations), nested splits of
# 25/50/100 episodes with split seed 0, exported to LeRobot v3.0 padded to the two tasks' union layout
# (union normalization stats over both tasks' splits of the same size), audited, then carded.
#
# Usage: scripts/build_reference_cards.sh [WORKSPACE]   (default build/reference; WORKERS=2 by default)
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
DK="$ROOT/.venv/bin/demokit"
WS=${1:-$ROOT/build/reference}
WORKERS=${WORKERS:-2}
ENVS=(PickCube-v1 PushCube-v1)
SIZES=(25 50 100)
export HF_HUB_OFFLINE=1

[ -f "$WS/demokit.toml" ] || "$DK" init "$WS" --env PickCube-v1 --env PushCube-v1
cd "$WS"
for env in "${ENVS[@]}"; do
  src="$ROOT/demos/maniskill/$env/motionplanning/trajectory.h5"
  [ -f "demos/$env/replayed/manifest.json" ] ||
    "$DK" replay "$src" -c pd_ee_delta_pos -o state --workers "$WORKERS" --out "demos/$env/replayed"
  [ -f "splits/$env/replayed/n100-seed0/manifest.json" ] ||
    "$DK" subsample "demos/$env/replayed" --sizes 25,50,100 --seed 0 --out "splits/$env/replayed"
done
for env in "${ENVS[@]}"; do
  for other in "${ENVS[@]}"; do [ "$other" != "$env" ] && break; done
  for n in "${SIZES[@]}"; do
    split="splits/$env/replayed/n$n-seed0"
    out="exports/lerobot/$env/n$n-seed0"
    [ -f "$out/manifest.json" ] ||
      "$DK" export "$split/trajectory.h5" --format lerobot --pad-to PickCube-v1,PushCube-v1 --stats union \
        --stats-from "splits/$other/replayed/n$n-seed0/trajectory.h5" --out "$out"
    "$DK" audit "$out" --force > /dev/null
    "$DK" card "$out" --out "$ROOT/data_cards/$env-n$n-seed0.md" --force
  done
done
ls -l "$ROOT/data_cards"
