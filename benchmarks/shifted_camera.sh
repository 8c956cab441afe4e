#!/usr/bin/env bash
# The shifted-camera tables of docs/results.md, on the paper's protocol (300 cases, seed 4242), one row per
# camera condition: a rig file of rigs/shifts/ (one factor moved: tilt, height, yaw, a D435's image, depth
# noise), one factor of the shifted domain drawn per case beyond the training ranges (--domain shifted
# --vary FACTOR), or the whole shifted domain.
#   MODEL=v1 (default): the weights shipped before the randomized world (those of commit 3a84db7, taken from
#     git), with the canonical view (the default) and with the camera's own frame (--input-view camera).
#   MODEL=shipped: the weights in ogrg_robot/weights now, with the canonical view.
# Outputs under runs/shift/MODEL/ (git-ignored, resumable); about 2-3 minutes a row on 2 idle cores.
# Then: python benchmarks/shift_table.py
set -euo pipefail
cd "$(dirname "$0")/.."
OGRG=${OGRG:-.venv/bin/ogrg}
MODEL=${MODEL:-v1}
CASES=${CASES:-300}
export HF_HUB_OFFLINE=1
out=runs/shift/$MODEL
mkdir -p "$out"
P="$OGRG eval --protocol paper --cases $CASES --seed 4242"
case $MODEL in
  v1)
    mkdir -p runs/weights/v1
    for f in ogrg-tiny-rga.safetensors ogrg-tiny-rga.json mgn-tiny.safetensors mgn-tiny.json; do
      [ -f runs/weights/v1/$f ] || git show 3a84db7:ogrg_robot/weights/$f > runs/weights/v1/$f
    done
    P="$P --checkpoint runs/weights/v1/ogrg-tiny-rga.safetensors --mgn-checkpoint runs/weights/v1/mgn-tiny.safetensors"
    views="canonical camera" ;;
  shipped) views="canonical" ;;
  *) echo "MODEL is v1 or shipped, got '$MODEL'" >&2; exit 2 ;;
esac

run() {  # run NAME VIEW EVAL-ARGS...
  local name=$1 view=$2; shift 2
  [ -f "$out/$name-$view.json" ] || $P --input-view "$view" "$@" --json "$out/$name-$view.json"
}
for view in $views; do
  [ $view = canonical ] && run sim canonical  # the training camera: both views are the same frame
  for rig in d435-noise d435-noise-4mm high yaw10 tilt15 tilt30; do
    run $rig $view --rig rigs/shifts/$rig.toml
  done
  for rig in sim-tilted sim-tilted-30; do
    run $rig $view --rig rigs/$rig.toml
  done
  run domain-shifted $view --domain shifted
done
for factor in pose intrinsics lighting depth_noise rgb_noise clutter; do
  run shifted-$factor canonical --domain shifted --vary $factor
done
# The depth median of the canonical view was chosen on validation cases (seed 2000) of the D435-noise rig.
