#!/usr/bin/env bash
# The shifted-camera tables of docs/results.md: the shipped model on the paper's protocol (300 cases, seed 4242)
# with the simulated camera moved, its image a D435's and its depth noisy, the models seeing the frame re-drawn
# from the training camera (--input-view canonical, the default) or the camera's own frame (camera); then the
# shifted domain (every case's camera, lens, light and noise drawn beyond the training ranges).
# Outputs under runs/shift/ (git-ignored, resumable); about 2 minutes a row on 2 idle cores.
set -euo pipefail
cd "$(dirname "$0")/.."
OGRG=${OGRG:-.venv/bin/ogrg}
export HF_HUB_OFFLINE=1
mkdir -p runs/shift
P="$OGRG eval --protocol paper --cases 300 --seed 4242"
for rig in sim rigs/shifts/d435-noise.toml rigs/shifts/high.toml rigs/shifts/tilt15.toml rigs/shifts/tilt30.toml \
           rigs/sim-tilted.toml rigs/sim-tilted-30.toml; do
  for view in canonical camera; do
    [ "$rig" = sim ] && [ $view = camera ] && continue  # the training camera: both views are the same frame
    name=$(basename "$rig" .toml)-$view
    [ -f "runs/shift/$name.json" ] || $P --rig "$rig" --input-view $view --json "runs/shift/$name.json"
  done
done
for view in canonical camera; do
  [ -f "runs/shift/domain-shifted-$view.json" ] || $P --domain shifted --input-view $view --json "runs/shift/domain-shifted-$view.json"
done
# The depth median of the canonical view was chosen on validation cases (seed 2000) of the D435-noise rig.
