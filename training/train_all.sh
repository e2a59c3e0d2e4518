#!/bin/bash
# Regenerates everything in models/ from ../shared/data on one CPU thread (issue 3).
# Budgets (minutes of wall-clock training) can be overridden:
#   CORE_MIN=25 TOPO_MIN=4 PRESET_MIN=1.5 CURVE_MIN=0.75 training/train_all.sh
# SKIP_CORE=1 reuses runs/core.pt. Timings: models/README.md.
set -euo pipefail
cd "$(dirname "$0")"
T="/usr/bin/python3 ./upe-train --seed 0 --threads 1"
D="${UPE_DATA:-../../shared/data}"
M=../models
CORE_MIN="${CORE_MIN:-25}"; TOPO_MIN="${TOPO_MIN:-4}"; PRESET_MIN="${PRESET_MIN:-1.5}"; CURVE_MIN="${CURVE_MIN:-0.75}"
F32_MODULES="${F32_MODULES:-}"   # f32 copies of these modules too (size budget: models/README.md)
mkdir -p runs "$M"
if [ "${SKIP_CORE:-0}" != 1 ]; then
  $T core --minutes-budget "$CORE_MIN" --out runs/core.pt 2> runs/core.log
fi
$T export --core runs/core.pt --out "$M/core.upew"
$T export --core runs/core.pt --out "$M/core_bf16.upew" --dtype bf16
declare -A DIRS=(
  [cmu_mb]="$D/cmu_mocap/mb_friendly_2010"
  [cmu_max]="$D/cmu_mocap/max_friendly"
  [daz]="$D/cmu_mocap/daz_friendly_acrnn $D/cmu_mocap/daz_friendly_salsa_beemsoft $D/cmu_mocap/daz_friendly_eunhoj"
  [m21]="$D/cmu_mocap/m21_reduced_60fps"
  [fair]="$D/fair_animated_drawings/fair1"
  [asf]="$D/cmu_mocap/asf_amc $D/cmu_mocap/asf_amc_usc_mocapplayer"
)
for s in cmu_mb cmu_max daz m21 fair asf; do
  # shellcheck disable=SC2086
  $T topology --core "$M/core.upew" --bvh ${DIRS[$s]} --train-minutes "$TOPO_MIN" --out "runs/$s.pt" \
     --json "runs/$s.train.json" 2> "runs/$s.log"
  $T export --core "$M/core_bf16.upew" --topology "runs/$s.pt" --out "$M/${s}_bf16.upew" --dtype bf16
  if [[ " $F32_MODULES " == *" $s "* ]]; then
    $T export --core "$M/core.upew" --topology "runs/$s.pt" --out "$M/$s.upew"
  fi
done
for p in body thumb_index five_fingers; do
  $T preset --name "$p" --core "$M/core.upew" --train-minutes "$PRESET_MIN" --out "$M/preset_$p.upew" \
     --dtypes bf16 --json "runs/preset_$p.json" 2> "runs/preset_$p.log"
done
$T eval --core "$M/core.upew" --topology runs/cmu_mb.pt runs/cmu_max.pt runs/daz.pt runs/m21.pt runs/fair.pt runs/asf.pt \
   --json "$M/eval.json"
# shellcheck disable=SC2086
$T curve --core "$M/core.upew" --bvh ${DIRS[daz]} --minutes 0.25 0.5 1 2 5 10 --train-minutes "$CURVE_MIN" \
   --png "$M/ik_minutes_curve.png" --json "$M/ik_minutes_curve.json" 2> runs/curve.log
