#!/usr/bin/env bash
# The grasp table at the paper's protocol size (issue #22): 1600 cases in each of the six cells (9600 a row), the
# unseen cells on texture families training never draws (`--unseen-backgrounds families`), seed 4242, for the
# shipped inference and the paper's (`--inference paper`: the network's relations, one view, every region, the
# argmax pick).
# On ONNX Runtime (`--backend onnx`, the same masks and grasps as torch within tests/test_inference_equivalence.py):
# about 40-55 minutes per row with --workers 2 on 2 idle cores; nothing else should run beside it.
# Resumable: a row whose JSON exists is skipped (a row killed midway starts again). Outputs go under runs/tables/
# (git-ignored): <row>.json (`ogrg eval --json`) and <row>.txt (the printed table and the method).
set -euo pipefail
cd "$(dirname "$0")/.."
OGRG=${OGRG:-.venv/bin/ogrg}
OUT=runs/tables
export HF_HUB_OFFLINE=1 TRANSFORMERS_OFFLINE=1 OMP_WAIT_POLICY=PASSIVE
mkdir -p "$OUT"

row() {  # row NAME INFERENCE: one row of the table, skipped when its JSON is already there
  local name=$1 inference=$2
  if [[ -f $OUT/$name.json ]]; then
    echo "skip $name: $OUT/$name.json exists"
    return
  fi
  echo "row $name: --inference $inference, 1600 cases per cell"
  $OGRG eval --protocol paper --cases-per-setting 1600 --seed 4242 --inference "$inference" \
    --unseen-backgrounds families --backend onnx --workers 2 --json "$OUT/$name.json.tmp" | tee "$OUT/$name.txt"
  mv "$OUT/$name.json.tmp" "$OUT/$name.json"  # only a finished row counts as done
}

row paper-1600-shipped-families shipped
row paper-1600-paper-families paper
