#!/bin/bash
# Regenerates everything in models/ from ../shared/data on one CPU thread (issue 3).
# Budgets (minutes of wall-clock training) can be overridden:
#   CORE_MIN=25 TOPO_MIN=4 PRESET_MIN=1.5 CURVE_STEPS=2500 CHAR_MIN=4 V2_MIN=6 \
#   DIS_STEPS="3e-4:8 2e-4:12 1e-4:8 1e-4:5" R3_MIN=5 R4_STEPS=10000 R8_CORE=2e-4:22:3 R8_STEPS=3000 \
#   DERIVED_STEPS=6000 training/train_all.sh
# SKIP_CORE=1 reuses runs/core.pt; UPE_MODELS=DIR writes the models there instead of models/;
# FROM_ROUND=3 starts at round 3 from the round-2 models already in DIR; FROM_ROUND=4 starts at round 4
# from round 3's checkpoints in runs/; FROM_ROUND=5 runs rounds 5 to 7 from the round-4 models in DIR (fair's and
# the Robot's round-4 files are in git: 56c591b:models/); FROM_ROUND=6 runs rounds 6 and 7 from the round-5 files
# (in git at the commit before round 6), R6="..." a subset of its modules; FROM_ROUND=7 rounds 7 and 8 from
# the round-6 files (in git at the commit before round 7); FROM_ROUND=8 round 8 alone from the round-7 files
# (in git at the commit before round 8). Every start ends with round 8 and the full eval.
# Round 1: core; the six BVH modules; the glTF character modules (mocap transferred onto each
# character). Round 2: the _v2 retrains of the weak modules (f/g pose augmentation).
# Round 3: the core continues with the disentanglement term L_dis, every shipped module continues
# against it (from its exported round-2 file). Round 4: r alone of the modules whose IK missed the target.
# Round 5: r of the two still short, with bone-vector inputs. Round 6: r's rotations (flipped twists).
# Round 7: the Robot's r anew, its rotations in the normalised frame. Round 8: the core continues with
# cluster-balanced L_dis; every module's f and g re-fit to it; the derived-skeleton modules of the retarget
# metric (runs/ only, not shipped) and the presets against it.
# Then eval (AE, IK, retarget) and the IK-vs-minutes curve.
# Timings: models/README.md.
set -euo pipefail
cd "$(dirname "$0")"
T="/usr/bin/python3 ./upe-train --seed 0 --threads 1"
D="${UPE_DATA:-../../shared/data}"
M="${UPE_MODELS:-../models}"
CORE_MIN="${CORE_MIN:-25}"; TOPO_MIN="${TOPO_MIN:-4}"; PRESET_MIN="${PRESET_MIN:-1.5}"; CURVE_STEPS="${CURVE_STEPS:-2500}"
CHAR_MIN="${CHAR_MIN:-4}"; V2_MIN="${V2_MIN:-6}"
DIS_STEPS="${DIS_STEPS:-3e-4:8 2e-4:12 1e-4:8 1e-4:5}"; R3_MIN="${R3_MIN:-5}"; FROM_ROUND="${FROM_ROUND:-1}"
R4_STEPS="${R4_STEPS:-10000}"
CHARACTERS="CesiumMan Quaternius_Robot Quaternius_Wizard Stamenov_girl RiggedFigure"
DERIVED="m21_split m21_apose m21_remove"; DERIVED_DAZ="daz_split daz_apose daz_remove"
SMALL="cmu_mb cmu_max fair"; V2="cmu_mb asf fair daz"; CHAR_V2="Quaternius_Robot Quaternius_Wizard"
F32_MODULES="${F32_MODULES:-}"   # f32 copies of these modules too (size budget: models/README.md)
mkdir -p runs "$M"
declare -A DIRS=(
  [cmu_mb]="$D/cmu_mocap/mb_friendly_2010"
  [cmu_max]="$D/cmu_mocap/max_friendly"
  [daz]="$D/cmu_mocap/daz_friendly_acrnn $D/cmu_mocap/daz_friendly_salsa_beemsoft $D/cmu_mocap/daz_friendly_eunhoj"
  [m21]="$D/cmu_mocap/m21_reduced_60fps"
  [fair]="$D/fair_animated_drawings/fair1"
  [asf]="$D/cmu_mocap/asf_amc $D/cmu_mocap/asf_amc_usc_mocapplayer"
)
BVH="cmu_mb cmu_max daz m21 fair asf"
export_core() {  # checkpoint
  $T export --core "$1" --out "$M/core.upew"
  $T export --core "$1" --out "$M/core_bf16.upew" --dtype bf16
}
if [ "$FROM_ROUND" -le 2 ]; then
if [ "${SKIP_CORE:-0}" != 1 ]; then
  $T core --minutes-budget "$CORE_MIN" --out runs/core.pt 2> runs/core.log
fi
export_core runs/core.pt
# --ik-frame local: rounds 1-6 trained r with local rotations, as shipped; a new module's default is global (round 7)
for s in $BVH; do
  # shellcheck disable=SC2086
  $T topology --core "$M/core.upew" --ik-frame local --bvh ${DIRS[$s]} --train-minutes "$TOPO_MIN" --out "runs/$s.pt" \
     --json "runs/$s.train.json" 2> "runs/$s.log"
  $T export --core "$M/core_bf16.upew" --topology "runs/$s.pt" --out "$M/${s}_bf16.upew" --dtype bf16
  if [[ " $F32_MODULES " == *" $s "* ]]; then
    $T export --core "$M/core.upew" --topology "runs/$s.pt" --out "$M/$s.upew"
  fi
done
for c in $CHARACTERS; do
  $T topology --core "$M/core.upew" --ik-frame local --character "$c" --train-minutes "$CHAR_MIN" --out "runs/$c.pt" \
     --json "runs/$c.train.json" 2> "runs/$c.log"
  $T export --core "$M/core_bf16.upew" --topology "runs/$c.pt" --out "$M/${c}_bf16.upew" --dtype bf16
done
for c in $CHAR_V2; do  # the weak characters: 4 more minutes with the f/g pose augmentation
  $T topology --core "$M/core.upew" --character "$c" --init "runs/$c.pt" --fg-aug 0.5 --train-minutes "$CHAR_MIN" \
     --out "runs/${c}_v2.pt" --json "runs/${c}_v2.train.json" 2> "runs/${c}_v2.log"
  $T export --core "$M/core_bf16.upew" --topology "runs/${c}_v2.pt" --out "$M/${c}_bf16.upew" --dtype bf16
done
for s in $V2; do
  # shellcheck disable=SC2086
  $T topology --core "$M/core.upew" --bvh ${DIRS[$s]} --init "runs/$s.pt" --fg-aug 0.5 --train-minutes "$V2_MIN" \
     --out "runs/${s}_v2.pt" --json "runs/${s}_v2.train.json" 2> "runs/${s}_v2.log"
  $T export --core "$M/core_bf16.upew" --topology "runs/${s}_v2.pt" --out "$M/${s}_bf16.upew" --dtype bf16
done
fi  # rounds 1 and 2

if [ "$FROM_ROUND" -le 3 ]; then
# Round 3: L_dis (train.py) in four continuations of the round-2 core (from its export), then every shipped module
# continues for R3_MIN against the new core (f, g and the AE loop re-fit to it; r trains on).
prev="$M/core.upew" k=0
for step in $DIS_STEPS; do  # lr:minutes, each continuing the previous
  k=$((k + 1))
  $T core --init "$prev" --lambda-dis 1 --lr "${step%%:*}" --minutes-budget "${step##*:}" --out "runs/core_dis$k.pt" \
     2> "runs/core_dis$k.log"
  prev="runs/core_dis$k.pt"
done
export_core "$prev"
fg_aug() {  # the round-2 modules keep their f/g augmentation
  if [[ " $V2 $CHAR_V2 " == *" $1 "* ]]; then echo 0.5; else echo 0; fi
}
topology_r3() {  # name, then the data arguments
  local s=$1
  shift
  # shellcheck disable=SC2068
  $T topology --core "$M/core.upew" $@ --init "$M/${s}_bf16.upew" --fg-aug "$(fg_aug "$s")" --lr 3e-4 --train-minutes "$R3_MIN" \
     --out "runs/${s}_r3.pt" --json "runs/${s}_r3.train.json" 2> "runs/${s}_r3.log"
  $T export --core "$M/core_bf16.upew" --topology "runs/${s}_r3.pt" --out "$M/${s}_bf16.upew" --dtype bf16
}
# The conventions with under 40 s of their own motion ($SMALL) also train on the Daz training takes
# transferred onto their skeleton (topology --extra-motion; their test takes stay their own).
# Not asf: its takes are five subjects and the transfer goes onto the first one's proportions,
# so its IK on the held-out subject got worse with it (2.09 -> 2.62 cm, models/README.md).
for s in $BVH; do
  extra=""
  [[ " $SMALL " == *" $s "* ]] && extra="--extra-motion ${DIRS[daz]}"
  # shellcheck disable=SC2086
  topology_r3 "$s" --bvh ${DIRS[$s]} $extra
done
# daz (57 joints) gets the fewest steps per minute: 4 more minutes at a lower learning rate.
# shellcheck disable=SC2086
$T topology --core "$M/core.upew" --bvh ${DIRS[daz]} --init runs/daz_r3.pt --fg-aug 0.5 --lr 1e-4 --train-minutes 4 \
   --out runs/daz_r3b.pt --json runs/daz_r3b.train.json 2> runs/daz_r3b.log
$T export --core "$M/core_bf16.upew" --topology runs/daz_r3b.pt --out "$M/daz_bf16.upew" --dtype bf16
$T export --core "$M/core.upew" --topology runs/m21_r3.pt --out "$M/m21.upew"  # the f32 golden module
for c in $CHARACTERS; do
  topology_r3 "$c" --character "$c"
done
fi  # round 3

# Round 4: r alone (--parts ik: f and g, hence the anchor side and the retarget metric, stay as they are)
# continues from round 3 for a fixed R4_STEPS (16-28 steps/s here: 6-10 min each) with the worst-joint
# term (--lambda-worst 0.1: Acc@5 counts a frame by its worst joint, and round 3's misses were end
# effectors: feet, eyes, thumbs). asf and cmu_mb are tested on a subject they never train on, whose bones
# point up to 11-13 degrees away from the training subjects': their bone offsets are also turned
# (--offset-aug-deg 8). R4_MORE modules get more passes of R4_STEPS at lr 1e-4 (runs/<s>_r4b.pt, _r4c.pt).
# Same data arguments as round 3.
R4="daz cmu_max fair asf cmu_mb Quaternius_Wizard Quaternius_Robot"; UNSEEN="asf cmu_mb"
declare -A R4_MORE=([asf]="b c d e f" [fair]="b c" [Quaternius_Wizard]="b c d")
data_args() {  # a module's training data, as in round 3 (+ bone-direction turns for the unseen subjects)
  local s=$1 data
  if [[ " $BVH " == *" $s "* ]]; then
    data="--bvh ${DIRS[$s]}"
    [[ " $SMALL " == *" $s "* ]] && data="$data --extra-motion ${DIRS[daz]}"
  else
    data="--character $s"
  fi
  [[ " $UNSEEN " == *" $s "* ]] && data="$data --offset-aug-deg 8"
  echo "$data"
}
if [ "$FROM_ROUND" -le 4 ]; then
for s in $R4; do
  init="runs/${s}_r3.pt"
  [ "$s" = daz ] && init=runs/daz_r3b.pt
  lr=3e-4 out="runs/${s}_r4"
  for pass in "" ${R4_MORE[$s]:-}; do
    [ -n "$pass" ] && init="$out.pt" lr=1e-4 out="runs/${s}_r4$pass"
    # shellcheck disable=SC2046
    $T topology --core "$M/core.upew" $(data_args "$s") --init "$init" --parts ik --lambda-worst 0.1 --lr "$lr" \
       --steps "$R4_STEPS" --out "$out.pt" --json "$out.train.json" 2> "$out.log"
  done
  $T export --core "$M/core_bf16.upew" --topology "$out.pt" --out "$M/${s}_bf16.upew" --dtype bf16
done
fi  # round 4

# Round 5: the two modules still short of the IK target after round 4 (fair, the Robot) continue r from
# their round-4 files with its first layer trained on bone vectors (--ik-input bones, folded into the
# file's joint input at export: the format and the runtime are unchanged). The Robot, a glTF character
# with one fixed skeleton, drops the bone-length augmentation (--offset-aug 0) and perturbs a fifth of
# each batch's poses instead of half: its r was underfit on its own training frames. Passes are lr:steps,
# each from the previous (runs/<s>_r5_<k>.pt).
R5="fair Quaternius_Robot"
declare -A R5_PASSES=([fair]="1e-4:8000 1e-4:8000 1e-4:8000"
  [Quaternius_Robot]="3e-4:5000 3e-4:16000 2e-4:8000 2e-4:16000 1e-4:16000 1e-4:16000 1e-4:16000 1e-4:16000 1e-4:16000 1e-4:16000 1e-4:16000 1e-4:16000")
declare -A R5_FLAGS=([fair]="" [Quaternius_Robot]="--offset-aug 0 --pose-aug 0.2")
if [ "$FROM_ROUND" -le 5 ]; then
for s in $R5; do
  init="$M/${s}_bf16.upew" k=0
  for pass in ${R5_PASSES[$s]}; do
    k=$((k + 1))
    out="runs/${s}_r5_$k"
    # shellcheck disable=SC2046,SC2086
    $T topology --core "$M/core.upew" $(data_args "$s") ${R5_FLAGS[$s]} --init "$init" --parts ik --ik-input bones \
       --lambda-worst 0.1 --lr "${pass%%:*}" --steps "${pass##*:}" --out "$out.pt" --json "$out.train.json" 2> "$out.log"
    init="$out.pt"
  done
  $T export --core "$M/core_bf16.upew" --topology "$init" --out "$M/${s}_bf16.upew" --dtype bf16
done
fi  # round 5

# Round 6: the rotations. Joint positions leave a bone's twist free, and rounds 1-5 (the raw-6D rotation
# term, weight 10) let r settle on flipped twists that the joints cannot tell apart: up to 31% of the test
# joint rotations more than 90 degrees from the captured ones (eval's rot_over90; a skinned mesh shows
# them as limbs wrung round). r of every module with flips continues from its shipped file with the
# rotation term on the matrices (--rot-loss matrix): one pass where it dominates (weight 3000, which
# turns every flipped joint back), then passes at the usual weight that bring the positions back.
# Passes are lr:steps:weight, each from the previous (runs/<s>_r6_<k>.pt). Not cmu_mb and asf: no flips
# (rot_over90 0.0% and 0.3%). R6=... FROM_ROUND=6 runs a subset (two processes side by side, models/README.md).
R6="${R6:-daz cmu_max m21 fair CesiumMan RiggedFigure Stamenov_girl Quaternius_Wizard Quaternius_Robot}"
R6_DEFAULT="3e-4:2000:3000 1e-4:8000:10 1e-4:8000:10"
declare -A R6_PASSES=([Quaternius_Robot]="$R6_DEFAULT 1e-4:8000:10 1e-4:16000:10 1e-4:16000:10 1e-4:16000:10
  1e-4:16000:10")
if [ "$FROM_ROUND" -le 6 ]; then
for s in $R6; do
  init="$M/${s}_bf16.upew" k=0 input=joints
  [[ " $R5 " == *" $s "* ]] && input=bones
  for pass in ${R6_PASSES[$s]:-$R6_DEFAULT}; do
    k=$((k + 1))
    IFS=: read -r lr steps weight <<< "$pass"
    out="runs/${s}_r6_$k"
    # shellcheck disable=SC2046,SC2086
    $T topology --core "$M/core.upew" $(data_args "$s") ${R5_FLAGS[$s]:-} --init "$init" --parts ik --ik-input "$input" \
       --lambda-worst 0.1 --rot-loss matrix --lambda-rot "$weight" --lr "$lr" --steps "$steps" --out "$out.pt" \
       --json "$out.train.json" 2> "$out.log"
    init="$out.pt"
  done
  $T export --core "$M/core_bf16.upew" --topology "$init" --out "$M/${s}_bf16.upew" --dtype bf16
  if [ "$s" = m21 ]; then  # the f32 golden module (round 3) follows
    $T export --core "$M/core.upew" --topology "$init" --out "$M/m21.upew"
  fi
done
fi  # round 6

# Round 7: the Robot, the one module still short of the IK target, gets a new r whose rotations are in
# the normalised frame (--ik-frame global; KVAL ik.frame, MODULE_CONTRACT.md section 3): a local
# rotation carries every ancestor's error down the chain, and the Robot's chains are long (3.0 m tall,
# 1.4 m forearms). f and g stay its round-3 ones (from the shipped file); r starts anew with a pass where the
# rotation term dominates (its twists right from the start), then passes at the usual weight. Passes are
# lr:steps:weight as in round 6 (runs/<s>_r7_<k>.pt). R7="" FROM_ROUND=7 skips it.
R7="${R7-Quaternius_Robot}"
R7_PASSES="1e-3:4000:1000 1e-3:16000:10 3e-4:16000:10 1e-4:16000:10"
if [ "$FROM_ROUND" -le 7 ]; then
for s in $R7; do
  init="$M/${s}_bf16.upew" k=0 frame="--ik-frame global"
  for pass in $R7_PASSES; do
    k=$((k + 1))
    IFS=: read -r lr steps weight <<< "$pass"
    out="runs/${s}_r7_$k"
    # shellcheck disable=SC2046,SC2086
    $T topology --core "$M/core.upew" $(data_args "$s") ${R5_FLAGS[$s]:-} $frame --init "$init" --parts ik \
       --ik-input bones --lambda-worst 0.1 --rot-loss matrix --lambda-rot "$weight" --lr "$lr" --steps "$steps" \
       --out "$out.pt" --json "$out.train.json" 2> "$out.log"
    init="$out.pt" frame=""
  done
  $T export --core "$M/core_bf16.upew" --topology "$init" --out "$M/${s}_bf16.upew" --dtype bf16
done
fi  # round 7
# Round 8: the disentanglement with the paper's counts (every pose cluster weighs the same, eval's
# disentanglement_balanced_cm). The core continues with L_dis, half of each batch drawn cluster-uniformly
# from 128 k-means pose clusters (--balance-clusters: the rare poses train as often as the protocol counts
# them). Then every shipped module's f and g (and the AE loop) re-fit to the new core for R8_STEPS, r kept
# as it is (--parts f,g: r never sees the core); the derived skeletons of the retarget metric and the presets
# are trained against the final core here. R8_CORE is lr:minutes:lambda_dis.
R8_CORE="${R8_CORE:-2e-4:22:3}"; R8_STEPS="${R8_STEPS:-3000}"; DERIVED_STEPS="${DERIVED_STEPS:-6000}"
IFS=: read -r lr minutes dis <<< "$R8_CORE"
$T core --init "$M/core.upew" --lambda-dis "$dis" --balance-clusters 128 --lr "$lr" --minutes-budget "$minutes" \
   --out runs/core_r8.pt 2> runs/core_r8.log
export_core runs/core_r8.pt
for s in $BVH $CHARACTERS; do
  # shellcheck disable=SC2046
  $T topology --core "$M/core.upew" $(data_args "$s") --init "$M/${s}_bf16.upew" --parts f,g --fg-aug "$(fg_aug "$s")" \
     --lr 1e-4 --steps "$R8_STEPS" --out "runs/${s}_r8.pt" --json "runs/${s}_r8.train.json" 2> "runs/${s}_r8.log"
  $T export --core "$M/core_bf16.upew" --topology "runs/${s}_r8.pt" --out "$M/${s}_bf16.upew" --dtype bf16
done
$T export --core "$M/core.upew" --topology runs/m21_r8.pt --out "$M/m21.upew"  # the f32 golden module
for s in $DERIVED $DERIVED_DAZ; do  # from scratch, r in the normalised frame (a new module's default)
  # shellcheck disable=SC2086
  $T topology --core "$M/core.upew" --bvh ${DIRS[${s%%_*}]} --derive "$s" --steps "$DERIVED_STEPS" \
     --out "runs/$s.pt" --json "runs/$s.train.json" 2> "runs/$s.log"
done
for p in body thumb_index five_fingers; do
  $T preset --name "$p" --core "$M/core.upew" --train-minutes "$PRESET_MIN" --out "$M/preset_$p.upew" \
     --dtypes bf16 --json "runs/preset_$p.json" 2> "runs/preset_$p.log"
done
# shellcheck disable=SC2046
$T eval --core "$M/core.upew" --topology $(for s in $BVH $CHARACTERS; do echo "runs/${s}_r8.pt"; done) \
   --retarget runs/m21_r8.pt $(for s in $DERIVED; do echo "runs/$s.pt"; done) \
   --retarget runs/daz_r8.pt $(for s in $DERIVED_DAZ; do echo "runs/$s.pt"; done) --json "$M/eval.json"
# shellcheck disable=SC2086
$T curve --core "$M/core.upew" --bvh ${DIRS[daz]} --minutes 0.25 0.5 1 2 5 10 --steps "$CURVE_STEPS" \
   --png "$M/ik_minutes_curve.png" --json "$M/ik_minutes_curve.json" 2> runs/curve.log
