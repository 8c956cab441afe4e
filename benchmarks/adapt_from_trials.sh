#!/usr/bin/env bash
# Issue #20's demonstration (NOT run yet; hours on two cores): learn from your own trials in a shifted setting.
# Setting: the camera of rigs/sim-tilted-30.toml (tilted 30 degrees), where the shipped model does worst.
#   1. 200 trials there with the shipped model (random scenes, one generated instruction each), recorded;
#   2. labelled from ground truth (`ogrg trials label ID --from-truth`), exported (`ogrg trials export`);
#   3. for N in 0 50 100 200: fine-tune the RGA and the MGN on the first N trials with clean simulated scenes mixed
#      in (--mix-sim, --mix-ratio 0.5), then `ogrg eval` 300 fresh cases of the tilted setting and of the clean one.
# Results: runs/adapt/results.tsv (setting, N, grounding, grasp success), for docs/results.md.
set -euo pipefail
export HF_HUB_OFFLINE=1 TRANSFORMERS_OFFLINE=1
OGRG=${OGRG:-.venv/bin/ogrg}; PY=${PY:-.venv/bin/python}
RIG=rigs/sim-tilted-30.toml; TRIALS=${TRIALS:-200}; CASES=${CASES:-300}; SIM=${SIM:-runs/collect/train}
out=runs/adapt; data="$out/data"; mkdir -p "$out"
W=ogrg_robot/weights
# 1. trials (a different seed range from eval's 4242 cases: fresh scenes)
# one generated instruction per random scene (the generator `ogrg collect` uses), then `ogrg trial` on it
for s in $(seq 1 "$TRIALS"); do
  ins=$($PY -c "
import numpy as np, sys
from ogrg_robot import language
from ogrg_robot.rig import open_rig, sim_config
from ogrg_robot.sim import scenes
rng = np.random.default_rng([20, $s])
rig = open_rig(sim_config(), scene=scenes.random_scene(np.random.default_rng($s), n_objects=5))
i = language.generate(rig.truth.objects(), rng)
print(i.text if i else 'pass the object')")
  $OGRG trial --rig "$RIG" --sim --scene random --seed "$s" -i "$ins" --yes --no-input --quiet --data-dir "$data" || true
done
# 2. label and export
for id in $($OGRG trials list --rig "$RIG" -n 100000 --data-dir "$data" | awk 'NR>1 {print $1}'); do
  $OGRG trials label "$id" --from-truth --data-dir "$data" >/dev/null || true
done
$OGRG trials export "$out/export" --data-dir "$data"
# 3. fine-tune on the first N and evaluate
printf 'setting\tN\tgrounding\tgrasp_success\n' > "$out/results.tsv"
for N in 0 50 100 200; do
  ck="$out/n$N"; mkdir -p "$ck/data"
  if [ "$N" -eq 0 ]; then cp $W/ogrg-tiny-rga.* $W/mgn-tiny.* "$ck/"; rga=$ck/ogrg-tiny-rga.safetensors; mgn=$ck/mgn-tiny.safetensors
  else
    ls "$out/export"/scene_*.npz | head -n "$N" | xargs -I{} ln -sf "$(pwd)/{}" "$ck/data/"
    $OGRG train --task rga --data "$ck/data" --init $W/ogrg-tiny-rga.safetensors --freeze-text --mix-sim "$SIM" \
      --mix-ratio 0.5 --epochs 3 --out "$ck/run-rga" --export "$ck/rga.safetensors"
    $OGRG train --task mgn --data "$ck/data" --init $W/mgn-tiny.safetensors --mix-sim "$SIM" --mix-ratio 0.5 \
      --epochs 3 --out "$ck/run-mgn" --export "$ck/mgn.safetensors"
    rga=$ck/rga.safetensors; mgn=$ck/mgn.safetensors
  fi
  for setting in tilted clean; do
    extra=(); [ "$setting" = tilted ] && extra=(--rig "$RIG")
    $OGRG eval --protocol paper --cases "$CASES" --seed 4242 "${extra[@]}" --checkpoint "$rga" \
      --mgn-checkpoint "$mgn" --json > "$ck/eval-$setting.json"
    $PY -c "import json; r = json.load(open('$ck/eval-$setting.json')); print('$setting\t$N\t%.2f\t%.2f' % (r['overall_grounding'], r['overall_grasp_success']))" >> "$out/results.tsv"
  done
done
cat "$out/results.tsv"
