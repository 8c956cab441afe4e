#!/usr/bin/env bash
# The shifted-camera tables of docs/results.md, on the paper's protocol (300 cases, seed 4242), one row per
# camera condition: a rig file of rigs/shifts/ (one factor moved: tilt, height, yaw, a D435's image, depth
# noise), one factor of the shifted domain drawn per case beyond the training ranges (--domain shifted
# --vary FACTOR), or the whole shifted domain.
#   MODEL=v1 (default): the weights shipped before the randomized world (those of commit 3a84db7, taken from
#     git), with the canonical view (the default) and with the camera's own frame (--input-view camera).
#   MODEL=shipped: the weights in ogrg_robot/weights now, with the canonical view.
# OUT: the outputs' folder name under runs/shift (default MODEL), e.g. to keep one commit's rows apart.
# Outputs under runs/shift/OUT/ (git-ignored, resumable); about 2-3 minutes a row on 2 idle cores.
# Then: python benchmarks/shift_table.py
set -euo pipefail
cd "$(dirname "$0")/.."
OGRG=${OGRG:-.venv/bin/ogrg}
MODEL=${MODEL:-v1}
CASES=${CASES:-300}
export HF_HUB_OFFLINE=1
out=runs/shift/${OUT:-$MODEL}
mkdir -p "$out"
# EVAL_FLAGS: e.g. "--backend onnx" (the same masks, tests/test_inference_equivalence.py; faster on 2 cores).
P="$OGRG eval --protocol paper --cases $CASES --seed 4242 ${EVAL_FLAGS:-}"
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

ROWS=(  # name | eval arguments
  "sim|"
  "d435-noise|--rig rigs/shifts/d435-noise.toml"
  "d435-noise-4mm|--rig rigs/shifts/d435-noise-4mm.toml"
  "high|--rig rigs/shifts/high.toml"
  "yaw10|--rig rigs/shifts/yaw10.toml"
  "tilt15|--rig rigs/shifts/tilt15.toml"
  "tilt30|--rig rigs/shifts/tilt30.toml"
  "sim-tilted|--rig rigs/sim-tilted.toml"
  "sim-tilted-30|--rig rigs/sim-tilted-30.toml"
  "shifted-pose|--domain shifted --vary pose"
  "shifted-intrinsics|--domain shifted --vary intrinsics"
  "shifted-lighting|--domain shifted --vary lighting"
  "shifted-depth_noise|--domain shifted --vary depth_noise"
  "shifted-rgb_noise|--domain shifted --vary rgb_noise"
  "shifted-clutter|--domain shifted --vary clutter"
  "domain-shifted|--domain shifted"
)
ONLY=${ONLY:-}  # e.g. ONLY="sim tilt30 domain-shifted": just those rows
views=${VIEWS:-$views}  # e.g. VIEWS=canonical
for view in $views; do
  for row in "${ROWS[@]}"; do
    name=${row%%|*}; args=${row#*|}
    [ -n "$ONLY" ] && [[ " $ONLY " != *" $name "* ]] && continue
    [ $view = camera ] && { [ $name = sim ] || [[ $name == shifted-* ]]; } && continue  # the same frame / not run
    # shellcheck disable=SC2086  # the arguments split on purpose
    [ -f "$out/$name-$view.json" ] || $P --input-view $view $args --json "$out/$name-$view.json"
  done
done
# The depth median of the canonical view was chosen on validation cases (seed 2000) of the D435-noise rig.
