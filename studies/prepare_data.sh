#!/usr/bin/env bash
# The data of the CPU studies (studies/cpu_transfer.toml, studies/cpu_source_size.toml) and of
# bench/bench_cpu_preset.py: the embedded ManiSkill demos (demos/maniskill) of PickCube-v1 and PushCube-v1 replayed to
# pd_ee_delta_pos with state observations, nested splits n25/n50/n100 x seeds 0-4, and LeRobot exports padded to
# the Pick+Push union layout with union stats (so a PickCube checkpoint fine-tunes on PushCube), plus the 50/50
# mixtures (PickCube n100 base, PushCube target) for the mixed transfer mode. Re-runnable: existing outputs are
# kept. Usage: bash studies/prepare_data.sh [DEMO_DIR]   (default demos/maniskill)
set -euo pipefail
cd "$(dirname "$0")"
DK=${DEMOKIT:-../.venv/bin/demokit}
FIX=${1:-../demos/maniskill}
DATA=data
TASKS=(PickCube-v1 PushCube-v1)
mkdir -p "$DATA"
for env in "${TASKS[@]}"; do
  src="$FIX/$env/motionplanning/trajectory.h5"
  [ -f "$src" ] || { echo "prepare_data: $src: no such fixture file" >&2; exit 2; }
  [ -d "$DATA/replay/$env" ] || "$DK" replay "$src" --control-mode pd_ee_delta_pos --obs-mode state \
      --workers 2 --out "$DATA/replay/$env"
  [ -d "$DATA/splits/$env" ] || "$DK" subsample "$DATA/replay/$env/trajectory.h5" --sizes 25,50,100 \
      --seeds 0-4 --out "$DATA/splits/$env"
done
stats_from=()
for env in "${TASKS[@]}"; do stats_from+=(--stats-from "$DATA/replay/$env/trajectory.h5"); done
for env in "${TASKS[@]}"; do
  for split in "$DATA/splits/$env"/n*-seed*; do
    out="$DATA/lerobot/$env/$(basename "$split")"
    [ -d "$out" ] || "$DK" export "$split/trajectory.h5" --format lerobot --pad-to PickCube-v1,PushCube-v1 \
        --stats union "${stats_from[@]}" --out "$out"
  done
done
# 50/50 mixtures: PickCube-v1 n100 (seed s) as base, PushCube-v1 n<size> (seed s) repeated to half the frames
# (the transfer_mix mode of studies/cpu_transfer.toml; MIX=0 skips them, as the v2 studies need none)
[ "${MIX:-1}" = "0" ] && { echo "prepare_data: exports under studies/$DATA/lerobot (MIX=0: no mixtures)"; exit 0; }
for split in "$DATA/splits/PushCube-v1"/n*-seed*; do
  name=$(basename "$split"); seed=${name##*-seed}
  out="$DATA/lerobot-mix50/PushCube-v1/$name"
  [ -d "$out" ] || "$DK" export "$DATA/splits/PickCube-v1/n100-seed$seed/trajectory.h5" "$split/trajectory.h5" \
      --format lerobot --pad-to PickCube-v1,PushCube-v1 --stats union "${stats_from[@]}" --mix 0.5 \
      --seed "$seed" --out "$out"
done
echo "prepare_data: exports under studies/$DATA/lerobot and studies/$DATA/lerobot-mix50"
