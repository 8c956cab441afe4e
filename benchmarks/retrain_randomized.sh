#!/usr/bin/env bash
# Issue #18: fine-tune the shipped `tiny` grounder and MGN on the randomized world (every scene's camera pose,
# lens, light and noise drawn from the training ranges of ogrg_robot/sim/randomize.py, frames stored as the
# canonical view), mixed with clean scenes the shipped models were trained on, so the clean figures hold.
# Resumable: collect skips written scenes, train --resume continues; outputs under runs/ (git-ignored).
# About 1.5 hours on 2 idle cores (collection 45 min, the grounder 30 min, the MGN 5 min).
# Then: benchmarks/shifted_camera.sh and benchmarks/shift_table.py for the tables of docs/results.md.
set -euo pipefail
cd "$(dirname "$0")/.."
OGRG=${OGRG:-.venv/bin/ogrg}
export HF_HUB_OFFLINE=1
STEPS=${STEPS:-3000}

# Data: 3000 randomized scenes (seed 20), the first 1500 scenes of the shipped grounder's `train-spatial`
# (seed 2) and the MGN's grasp scenes (seed 3; as re-collected after the start_case fix).
$OGRG collect --out runs/data/train-rand --scenes 3000 --seed 20 --grasps-per-scene 3 --protocol-share 0.5 \
  --instructions-per-kind 2 --domain training --workers 2
$OGRG collect --out runs/data/train-spatial --scenes 1500 --seed 2 --grasps-per-scene 0 --protocol-share 0.5 \
  --instructions-per-kind 2 --workers 2
$OGRG collect --out runs/data/train-grasps-v2 --scenes 700 --seed 3 --grasps-per-scene 4 --protocol-share 0.5 --workers 2

# The grounder: from the shipped weights, at stage 5's rate (half stage 4's), with its image size and frozen text.
mkdir -p runs/export
resume=$([ -f runs/train/rand-rga/checkpoint/trainer_state.json ] && echo --resume || true)
$OGRG train --task rga --data runs/data/train-rand --data runs/data/train-spatial --preset tiny \
  --out runs/train/rand-rga --init ogrg_robot/weights/ogrg-tiny-rga.safetensors $resume --steps "$STEPS" \
  --batch-size 8 --lr 2.5e-4 --image-size 160 --threads 2 --freeze-text
$OGRG model export runs/train/rand-rga runs/export/rand-rga.safetensors --mask-threshold 0.4

# The MGN: from the shipped one, on the randomized scenes' grasp attempts and the clean ones. 1200 steps
# (400 grasped 81.6% of the shifted validation cases below, 1200 83.6%, with the same grounder).
resume=$([ -f runs/train/rand-mgn-1200/checkpoint/trainer_state.json ] && echo --resume || true)
$OGRG train --task mgn --data runs/data/train-rand --data runs/data/train-grasps-v2 --preset tiny \
  --out runs/train/rand-mgn-1200 --init ogrg_robot/weights/mgn-tiny.safetensors $resume --steps 1200 --batch-size 32 \
  --lr 5e-4 --threads 2 --export runs/export/rand-mgn-1200.safetensors

# Validation (seed 2000, never the test seed 4242): the shifted domain and the clean protocol, 300 cases each.
mkdir -p runs/val
V="$OGRG eval --protocol paper --cases 300 --seed 2000 --checkpoint runs/export/rand-rga.safetensors"
[ -f runs/val/rand-shifted.json ] || \
  $V --mgn-checkpoint runs/export/rand-mgn.safetensors --domain shifted --json runs/val/rand-shifted.json
[ -f runs/val/rand-mgn1200-shifted.json ] || \
  $V --mgn-checkpoint runs/export/rand-mgn-1200.safetensors --domain shifted --json runs/val/rand-mgn1200-shifted.json
[ -f runs/val/rand-clean.json ] || \
  $V --mgn-checkpoint runs/export/rand-mgn.safetensors --json runs/val/rand-clean.json
# Shipped (the commit after cfce53f):
#   cp runs/export/rand-rga.safetensors ogrg_robot/weights/ogrg-tiny-rga.safetensors
#   cp runs/export/rand-rga.json ogrg_robot/weights/ogrg-tiny-rga.json
#   cp runs/export/rand-mgn-1200.safetensors ogrg_robot/weights/mgn-tiny.safetensors
#   cp runs/export/rand-mgn-1200.json ogrg_robot/weights/mgn-tiny.json
