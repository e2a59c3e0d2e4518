#!/bin/bash
# Regenerates everything in models/ from ../shared/data on one CPU thread (issue 3).
# Budgets (minutes of wall-clock training) can be overridden:
#   CORE_MIN=25 TOPO_MIN=4 PRESET_MIN=1.5 CURVE_MIN=0.75 DERIVED_MIN=4 CHAR_MIN=4 V2_MIN=6 training/train_all.sh
# SKIP_CORE=1 reuses runs/core.pt; UPE_MODELS=DIR writes the models there instead of models/.
# Steps: core; the six BVH modules; the glTF character modules (mocap transferred onto each
# character); the derived-skeleton modules of the retarget metric (runs/ only, not shipped);
# the _v2 retrains of the weak BVH modules (from runs/<s>.pt, f/g pose augmentation); presets;
# eval (AE, IK, retarget); the IK-vs-minutes curve. Timings: models/README.md.
set -euo pipefail
cd "$(dirname "$0")"
T="/usr/bin/python3 ./upe-train --seed 0 --threads 1"
D="${UPE_DATA:-../../shared/data}"
M="${UPE_MODELS:-../models}"
CORE_MIN="${CORE_MIN:-25}"; TOPO_MIN="${TOPO_MIN:-4}"; PRESET_MIN="${PRESET_MIN:-1.5}"; CURVE_MIN="${CURVE_MIN:-0.75}"
DERIVED_MIN="${DERIVED_MIN:-4}"; CHAR_MIN="${CHAR_MIN:-4}"; V2_MIN="${V2_MIN:-6}"
CHARACTERS="CesiumMan Quaternius_Robot Quaternius_Wizard Stamenov_girl RiggedFigure"
DERIVED="m21_split m21_apose m21_remove"; DERIVED_DAZ="daz_split daz_apose daz_remove"
V2="cmu_mb asf fair daz"; CHAR_V2="Quaternius_Robot Quaternius_Wizard"; DERIVED_V2="daz_split daz_apose"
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
for c in $CHARACTERS; do
  $T topology --core "$M/core.upew" --character "$c" --train-minutes "$CHAR_MIN" --out "runs/$c.pt" \
     --json "runs/$c.train.json" 2> "runs/$c.log"
  $T export --core "$M/core_bf16.upew" --topology "runs/$c.pt" --out "$M/${c}_bf16.upew" --dtype bf16
done
for c in $CHAR_V2; do  # the weak characters: 4 more minutes with the f/g pose augmentation
  $T topology --core "$M/core.upew" --character "$c" --init "runs/$c.pt" --fg-aug 0.5 --train-minutes "$CHAR_MIN" \
     --out "runs/${c}_v2.pt" --json "runs/${c}_v2.train.json" 2> "runs/${c}_v2.log"
  $T export --core "$M/core_bf16.upew" --topology "runs/${c}_v2.pt" --out "$M/${c}_bf16.upew" --dtype bf16
done
for s in $DERIVED $DERIVED_DAZ; do
  # shellcheck disable=SC2086
  $T topology --core "$M/core.upew" --bvh ${DIRS[${s%%_*}]} --derive "$s" --train-minutes "$DERIVED_MIN" \
     --out "runs/$s.pt" --json "runs/$s.train.json" 2> "runs/$s.log"
done
for s in $DERIVED_V2; do  # 3.5 more minutes for the two daz targets above 1.5 cm
  # shellcheck disable=SC2086
  $T topology --core "$M/core.upew" --bvh ${DIRS[daz]} --derive "$s" --init "runs/$s.pt" --train-minutes 3.5 \
     --out "runs/${s}_v2.pt" --json "runs/${s}_v2.train.json" 2> "runs/${s}_v2.log"
done
for s in $V2; do
  # shellcheck disable=SC2086
  $T topology --core "$M/core.upew" --bvh ${DIRS[$s]} --init "runs/$s.pt" --fg-aug 0.5 --train-minutes "$V2_MIN" \
     --out "runs/${s}_v2.pt" --json "runs/${s}_v2.train.json" 2> "runs/${s}_v2.log"
  $T export --core "$M/core_bf16.upew" --topology "runs/${s}_v2.pt" --out "$M/${s}_bf16.upew" --dtype bf16
done
for p in body thumb_index five_fingers; do
  $T preset --name "$p" --core "$M/core.upew" --train-minutes "$PRESET_MIN" --out "$M/preset_$p.upew" \
     --dtypes bf16 --json "runs/preset_$p.json" 2> "runs/preset_$p.log"
done
# shellcheck disable=SC2046
$T eval --core "$M/core.upew" --topology runs/cmu_max.pt runs/m21.pt $(for s in $V2; do echo "runs/${s}_v2.pt"; done) \
   runs/CesiumMan.pt runs/RiggedFigure.pt runs/Stamenov_girl.pt $(for c in $CHAR_V2; do echo "runs/${c}_v2.pt"; done) \
   --retarget runs/m21.pt $(for s in $DERIVED; do echo "runs/$s.pt"; done) \
   --retarget runs/daz.pt $(for s in $DERIVED_DAZ; do echo "runs/$s.pt"; done) \
   --retarget runs/daz_v2.pt runs/daz_split_v2.pt runs/daz_apose_v2.pt runs/daz_remove.pt --json "$M/eval.json"
# shellcheck disable=SC2086
$T curve --core "$M/core.upew" --bvh ${DIRS[daz]} --minutes 0.25 0.5 1 2 5 10 --train-minutes "$CURVE_MIN" \
   --png "$M/ik_minutes_curve.png" --json "$M/ik_minutes_curve.json" 2> runs/curve.log
