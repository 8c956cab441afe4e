#!/usr/bin/env bash
# Issue #18 (tried, not kept; docs/experiments.md): the MGN shown a 0.30 m window around the mask
# (MGNConfig.crop_m, ogrg_robot/model/crop.py) instead of the whole frame, fine-tuned from the shipped MGN on
# randomized and clean grasp scenes, then validated (seed 2000, never the test seed 4242) in the shifted domain.
# Resumable (collect skips written scenes, train --resume continues); outputs under runs/ (git-ignored).
# About 45 minutes on 2 idle cores (collection 35 min, training 6 min, validation 3 + 10 min).
set -euo pipefail
cd "$(dirname "$0")/.."
OGRG=${OGRG:-.venv/bin/ogrg}
export HF_HUB_OFFLINE=1 TRANSFORMERS_OFFLINE=1
INIT=${INIT:-ogrg_robot/weights/mgn-tiny.safetensors}  # the shipped whole-frame MGN

$OGRG collect --out runs/data/train-rand-21 --scenes 2000 --seed 21 --grasps-per-scene 3 --protocol-share 0.5 \
  --instructions-per-kind 2 --domain training --workers 2
# The first 400 scenes of train-grasps-v2 (other scripts collect 700 there; this MGN was trained on 400).
$OGRG collect --out runs/data/train-grasps-400 --scenes 400 --seed 3 --grasps-per-scene 4 --protocol-share 0.5 \
  --workers 2

out=runs/train/mgn-window-30
resume=$([ -f $out/checkpoint/trainer_state.json ] && echo --resume || true)
$OGRG train --task mgn --data runs/data/train-rand-21 --data runs/data/train-grasps-400 --preset tiny \
  --out $out --init "$INIT" --mgn-window 0.30 $resume --steps 1800 --batch-size 32 --lr 5e-4 --threads 2 \
  --checkpoint-every 1200 --export runs/export/mgn-window-30.safetensors

mkdir -p runs/val
V="$OGRG eval --protocol paper --seed 2000 --domain shifted --backend onnx --workers 2"
V="$V --mgn-checkpoint runs/export/mgn-window-30.safetensors"
[ -f runs/val/mgn-window-30-shifted.json ] || $V --cases 300 --json runs/val/mgn-window-30-shifted.json
[ -f runs/val/mgn-window-30-shifted-1600.json ] || $V --cases 1600 --json runs/val/mgn-window-30-shifted-1600.json
