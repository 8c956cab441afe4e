#!/usr/bin/env bash
# Issues #18 and #19: fine-tune the shipped `tiny` grounder and MGN on objects that look like their names and on
# instructions said in many ways: 3000 new randomized scenes (seed 22: camera, lens, light and noise from the
# training ranges, and every object factor: meshes, colour jitter, scale, object and table textures) whose
# instructions are paraphrased (`--paraphrases`), mixed with the randomized primitive scenes of the MGN's second
# round (seed 21) and the clean grasp scenes (seed 3), so the paper-protocol figures hold.
# Resumable: collect skips written scenes, train --resume continues; outputs under runs/ (git-ignored).
# About 1.5 hours on 2 idle cores (collection 50 min, the grounder 30 min, the MGN 5 min, validation 10 min).
# Validation only (seed 2000, never the test seed 4242); the shipped weights change only by hand, after it.
set -euo pipefail
cd "$(dirname "$0")/.."
OGRG=${OGRG:-.venv/bin/ogrg}
export HF_HUB_OFFLINE=1 TRANSFORMERS_OFFLINE=1 OMP_WAIT_POLICY=PASSIVE
STEPS=${STEPS:-3000}
WORLD_SCENES=${WORLD_SCENES:-3000}  # run once as WORLD_SCENES=700 RAND_SCENES=0 GRASP_SCENES=400 STEPS=1500
RAND_SCENES=${RAND_SCENES:-2000}    # 0 leaves out the randomized primitive scenes
GRASP_SCENES=${GRASP_SCENES:-700}   # the clean grasp scenes (seed 3)
W=ogrg_robot/weights

$OGRG collect --out runs/data/train-world-v3 --scenes "$WORLD_SCENES" --seed 22 --grasps-per-scene 3 \
  --protocol-share 0.5 --instructions-per-kind 2 --domain training --objects all --paraphrases --workers 2
rand=()
if [ "$RAND_SCENES" -gt 0 ]; then
  $OGRG collect --out runs/data/train-rand-21 --scenes "$RAND_SCENES" --seed 21 --grasps-per-scene 3 \
    --protocol-share 0.5 --instructions-per-kind 2 --domain training --workers 2
  rand=(--data runs/data/train-rand-21)
fi
$OGRG collect --out runs/data/train-grasps-v2 --scenes "$GRASP_SCENES" --seed 3 --grasps-per-scene 4 \
  --protocol-share 0.5 --workers 2

mkdir -p runs/export runs/val
resume=$([ -f runs/train/v3-rga/checkpoint/trainer_state.json ] && echo --resume || true)
$OGRG train --task rga --data runs/data/train-world-v3 "${rand[@]}" --data runs/data/train-grasps-v2 \
  --preset tiny --out runs/train/v3-rga --init $W/ogrg-tiny-rga.safetensors $resume --steps "$STEPS" \
  --batch-size 8 --lr 2.5e-4 --image-size 160 --threads 2 --freeze-text
$OGRG model export runs/train/v3-rga runs/export/v3-rga.safetensors --mask-threshold 0.4

resume=$([ -f runs/train/v3-mgn/checkpoint/trainer_state.json ] && echo --resume || true)
$OGRG train --task mgn --data runs/data/train-world-v3 --data runs/data/train-grasps-v2 --preset tiny \
  --out runs/train/v3-mgn --init $W/mgn-tiny.safetensors $resume --steps 1200 --batch-size 32 --lr 2.5e-4 \
  --threads 2 --export runs/export/v3-mgn.safetensors

V="$OGRG eval --checkpoint runs/export/v3-rga.safetensors --mgn-checkpoint runs/export/v3-mgn.safetensors --workers 2"
[ -f runs/val/v3-shifted.json ] || $V --protocol paper --cases 300 --seed 2000 --domain shifted --json runs/val/v3-shifted.json
[ -f runs/val/v3-clean.json ] || $V --protocol paper --cases 300 --seed 2000 --json runs/val/v3-clean.json
[ -f runs/val/v3-phrasings-dev.json ] || $V --protocol phrasings --json runs/val/v3-phrasings-dev.json
# The shipped models on the same shifted validation cases: 83.95 % grasp success, 91.30 % grounded (experiments.md).
