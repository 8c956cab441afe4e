#!/usr/bin/env bash
# Issue #18, round 2: the shipped MGN (round 1: benchmarks/retrain_randomized.sh) trained further on 2,000 more
# randomized scenes (seed 21, the same training ranges) and the clean grasp scenes, then validated (seed 2000,
# never the test seed 4242) in the shifted domain and clean. The grounder is left as shipped.
# Resumable (collect skips written scenes, train --resume continues); outputs under runs/ (git-ignored).
# About 50 minutes on 2 idle cores (collection 35 min, training 10 min, validation 12 min).
set -euo pipefail
cd "$(dirname "$0")/.."
OGRG=${OGRG:-.venv/bin/ogrg}
export HF_HUB_OFFLINE=1 TRANSFORMERS_OFFLINE=1
STEPS=${STEPS:-2400}

$OGRG collect --out runs/data/train-rand-21 --scenes 2000 --seed 21 --grasps-per-scene 3 --protocol-share 0.5 \
  --instructions-per-kind 2 --domain training --workers 2
$OGRG collect --out runs/data/train-grasps-v2 --scenes 700 --seed 3 --grasps-per-scene 4 --protocol-share 0.5 --workers 2

mkdir -p runs/export runs/val
out=runs/train/mgn-round2-$STEPS
resume=$([ -f $out/checkpoint/trainer_state.json ] && echo --resume || true)
$OGRG train --task mgn --data runs/data/train-rand-21 --data runs/data/train-grasps-v2 --preset tiny \
  --out $out --init ogrg_robot/weights/mgn-tiny.safetensors $resume --steps "$STEPS" --batch-size 32 \
  --lr 2.5e-4 --threads 2 --export runs/export/mgn-round2-$STEPS.safetensors

V="$OGRG eval --protocol paper --cases 300 --seed 2000 --mgn-checkpoint runs/export/mgn-round2-$STEPS.safetensors"
[ -f runs/val/round2-$STEPS-shifted.json ] || $V --domain shifted --json runs/val/round2-$STEPS-shifted.json
[ -f runs/val/round2-$STEPS-clean.json ] || $V --json runs/val/round2-$STEPS-clean.json
# The shipped pair on the same validation cases: 83.95% grasp / 91.30% grounded shifted (299 cases; 2 workers).
[ -f runs/val/shipped-clean.json ] || $OGRG eval --protocol paper --cases 300 --seed 2000 --json runs/val/shipped-clean.json
