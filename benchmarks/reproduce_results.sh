#!/usr/bin/env bash
# Reproduces the tables in docs/results.md (and the figures in docs/experiments.md) and the shipped `tiny`
# checkpoints on a CPU machine.
# Every step resumes where it stopped (collect skips written scenes; train --resume continues).
# Takes about 7 hours on 2 idle cores (stage 4 of the grounding alone is 1.8, stages 5 and 6 about 1 each); outputs go under runs/ (git-ignored).
set -euo pipefail
cd "$(dirname "$0")/.."
OGRG=${OGRG:-.venv/bin/ogrg}
PY=${PY:-.venv/bin/python}
export HF_HUB_OFFLINE=1

# 1. Data (every scene is a pure function of its seed and index).
#    train:         1200 random scenes, 4 instructions and 3 executed grasp attempts each (grounding stage 1, MGN)
#    train-spatial: 5000 scenes, half laid out as the grasp protocol (three identical instances), 8 instructions
#                   each, spatial ones mostly naming a repeated object (grounding stages 2-3)
#    train-spatial-2: 5000 more drawn the same way with another seed (stage 4, with train-spatial)
#    train-grasps:  700 scenes, half protocol-style, 4 executed grasp attempts each (MGN)
#    test-spatial:  300 held-out scenes drawn like train-spatial (grounding table); test: 150 random ones
$OGRG collect --out runs/data/train --scenes 1200 --seed 0 --grasps-per-scene 3 --repeated-target-share 0 --workers 2
$OGRG collect --out runs/data/train-spatial --scenes 5000 --seed 2 --grasps-per-scene 0 --protocol-share 0.5 \
  --instructions-per-kind 2 --workers 2
$OGRG collect --out runs/data/train-spatial-2 --scenes 5000 --seed 5 --grasps-per-scene 0 --protocol-share 0.5 \
  --instructions-per-kind 2 --workers 2
$OGRG collect --out runs/data/train-grasps --scenes 700 --seed 3 --grasps-per-scene 4 --protocol-share 0.5 --workers 2
$OGRG collect --out runs/data/test-spatial --scenes 300 --seed 4 --grasps-per-scene 0 --protocol-share 0.5
#    test-spatial-families: the same seed on tables of texture families that training never draws (#22)
$OGRG collect --out runs/data/test-spatial-families --scenes 300 --seed 4 --grasps-per-scene 0 --protocol-share 0.5 \
  --backgrounds heldout-families
#    val-spatial:   200 more scenes drawn like test-spatial, for choices made after training (mask threshold, stage)
$OGRG collect --out runs/data/val-spatial --scenes 200 --seed 9 --grasps-per-scene 0 --protocol-share 0.5
$OGRG collect --out runs/data/test --scenes 150 --seed 1 --grasps-per-scene 0

# 2. Grounding: the shipped model and the no-depth ablation with the same budget, side by side at one
#    thread each. Stage 1: 3000 steps on `train`; stage 2: resumed to 9000 on `train-spatial` (both without
#    position features, the `-nopos` ablation); stage 3: the `tiny` model (position features, zero-initialised)
#    started from stage 2 and trained 4500 steps at 5e-4 on `train-spatial`; stage 4: resumed to 17500 steps on
#    both spatial sets (10000 scenes). The shipped runs went 800 -> 3000 -> 3030 -> 9000, 2000 -> 4500 and
#    4610 -> 17500 steps (the last restarted from its 4500-step checkpoint, so train_log.jsonl lists steps 4510-4610
#    twice); each resume re-draws the polynomial decay for the new total.
for depth in "" "-nodepth"; do
  (
    $OGRG train --task rga --data runs/data/train --preset tiny$depth-nopos --out runs/train/tiny$depth-rga \
      --steps 3000 --batch-size 8 --lr 1e-3 --image-size 160 --threads 1 --freeze-text \
      --export runs/export/tiny$depth-rga-3k.safetensors
    $OGRG train --task rga --data runs/data/train-spatial --preset tiny$depth-nopos --out runs/train/tiny$depth-rga \
      --steps 9000 --batch-size 8 --lr 1e-3 --image-size 160 --threads 1 --freeze-text --resume \
      --export runs/export/tiny$depth-rga.safetensors
    $OGRG train --task rga --data runs/data/train-spatial --preset tiny$depth --out runs/train/tiny$depth-pos-rga \
      --init runs/export/tiny$depth-rga.safetensors --steps 4500 --batch-size 8 --lr 5e-4 --image-size 160 \
      --threads 1 --freeze-text --export runs/export/tiny$depth-pos-rga.safetensors
    $OGRG train --task rga --data runs/data/train-spatial --data runs/data/train-spatial-2 --preset tiny$depth \
      --out runs/train/tiny$depth-pos-rga --resume --steps 17500 --batch-size 8 --lr 5e-4 --image-size 160 \
      --threads 1 --freeze-text --export runs/export/tiny$depth-pos-rga-17k.safetensors
    # stage 5: 8000 steps more at half stage 4's rate, with the auxiliary loss on Rel instructions' reference object
    $OGRG train --task rga --data runs/data/train-spatial --data runs/data/train-spatial-2 --preset tiny$depth \
      --out runs/train/tiny$depth-ref-rga --init runs/export/tiny$depth-pos-rga-17k.safetensors --steps 8000 \
      --batch-size 8 --lr 2.5e-4 --image-size 160 --threads 1 --freeze-text --reference-loss 0.5 \
      --export runs/export/tiny$depth-ref-rga-8k.safetensors
  ) &
done
wait

# 3. The MGN on every executed grasp attempt (single-pixel, single-rotation labels). The shipped MGN was trained on
#    `train` and `train-grasps` as collected before the start_case fix; collected again now, their grasp attempts
#    (and the frames of scenes after one) differ, as `train-v2` / `train-grasps-v2` below do. About 3.5 epochs:
#    3000 steps (14 epochs) overfit and grasped less (73.6% with oracle masks against 89.3%).
$OGRG train --task mgn --data runs/data/train --data runs/data/train-grasps --preset tiny --out runs/train/tiny-mgn-3 \
  --steps 700 --batch-size 32 --lr 1e-3 --threads 2 --export runs/export/tiny-mgn.safetensors
# (the overfit one: the same with --steps 3000 --out runs/train/tiny-mgn-2 --export runs/export/tiny-mgn-2.safetensors,
#  then `eval --protocol paper --cases 300 --grounder oracle --grasp mgn --mgn-checkpoint runs/export/tiny-mgn-2.safetensors`)

#    Tried, not shipped: the same MGN on grasp attempts re-collected after the start_case fix (same seeds), 700 and
#    1500 steps, then the validation check of step 5 with --mgn-checkpoint runs/export/tiny-mgn-{5,6}.safetensors.
$OGRG collect --out runs/data/train-v2 --scenes 1200 --seed 0 --grasps-per-scene 3 --repeated-target-share 0 --workers 2
$OGRG collect --out runs/data/train-grasps-v2 --scenes 700 --seed 3 --grasps-per-scene 4 --protocol-share 0.5 --workers 2
for steps in 700 1500; do
  run=$([ $steps = 700 ] && echo 5 || echo 6)
  $OGRG train --task mgn --data runs/data/train-v2 --data runs/data/train-grasps-v2 --preset tiny \
    --out runs/train/tiny-mgn-$run --steps $steps --batch-size 32 --lr 1e-3 --threads 2 \
    --export runs/export/tiny-mgn-$run.safetensors
done

# 4. RGS on the simulated OCID-VLG-layout fixture, fine-tuned from the grounding model.
$OGRG rgs fixture --out runs/rgs-fixture --scenes 150 --attempts-per-target 4
$OGRG rgs train --data runs/rgs-fixture --preset tiny --init runs/export/tiny-rga-3k.safetensors --image-size 160 \
  --steps 1500 --batch-size 8 --workers 0 --out runs/train/tiny-rgs
$OGRG rgs eval --checkpoint runs/train/tiny-rgs/ogrg-rgs.safetensors --data runs/rgs-fixture --workers 0 \
  --name "tiny, fine-tuned from RGA (simulated fixture)" --json runs/eval-rgs-tiny.json

# 5. Choices made on the validation scenes, then ship (what `ogrg trial` loads by default).
#    The mask threshold, for the stage-4 model (0.4 scored best), then stage 5 at that threshold (it scored
#    lower than stage 4, so stage 4 ships), both with the two views then shipped; then the four flipped views
#    against those two (flips scored best). The exports store the threshold with the weights.
V="$OGRG eval --protocol grounding --scenes runs/data/val-spatial"
for t in 0.3 0.4 0.5; do
  $V --relations network --checkpoint runs/export/tiny-pos-rga-17k.safetensors --mask-threshold $t --views mirror --region-rule mass \
    --json runs/eval-val-tiny-pos-rga-17k-t$t.json
done
$V --relations network --checkpoint runs/export/tiny-ref-rga-8k.safetensors --mask-threshold 0.4 --views mirror --region-rule mass \
  --json runs/eval-val-tiny-ref-rga-8k.json
$V --relations network --checkpoint runs/export/tiny-pos-rga-17k.safetensors --mask-threshold 0.4 --views flips --region-rule mass \
  --json runs/eval-val-tiny-pos-rga-17k-flips.json
#    The region rule with those views: mean (the surest region, scored best) against mass.
$V --relations network --checkpoint runs/export/tiny-pos-rga-17k.safetensors --mask-threshold 0.4 --region-rule mean \
  --json runs/eval-val-tiny-pos-rga-17k-mean.json
#    Rel instructions: the geometric relations (scored best, shipped) against the network's own, then the same
#    on 600 validation cases of the grasp protocol.
$V --checkpoint runs/export/tiny-pos-rga-17k.safetensors --mask-threshold 0.4 --json runs/eval-val-shipped-rel-geometric.json
$OGRG eval --protocol paper --cases 600 --seed 2000 --grounder model --grasp mgn --json runs/eval-val-paper-geometric.json
#    Stage 6, tried and stopped by hand at about half its steps (no figure in docs/results.md; docs/experiments.md
#    quotes the stopped runs): flipped training samples
#    from the shipped weights, beside a control run without them; export the last checkpoints and compare them
#    on the validation scenes as above (--relations network).
for run in aug ctl; do
  extra=$([ $run = aug ] && echo --flip-augment || true)
  $OGRG train --task rga --data runs/data/train-spatial --data runs/data/train-spatial-2 --preset tiny \
    --out runs/train/tiny-$run-rga --init runs/export/tiny-pos-rga-17k.safetensors --steps 9000 --batch-size 8 \
    --lr 2.5e-4 --image-size 160 --threads 1 --freeze-text $extra &
done
wait
#    The MGN's pick on validation grasp cases with perfect masks: checked (the default) against argmax.
$OGRG eval --protocol paper --cases 360 --seed 2000 --grounder oracle --grasp mgn --workers 2 --json runs/eval-val-oracle-checked.json
$OGRG eval --protocol paper --cases 360 --seed 2000 --grounder oracle --grasp mgn --mgn-pick argmax --workers 2 \
  --json runs/eval-val-oracle-argmax.json
for run in 5 6; do  # the MGNs retrained on re-collected attempts (tried, not shipped)
  for pick in checked argmax; do
    $OGRG eval --protocol paper --cases 360 --seed 2000 --grounder oracle --grasp mgn --mgn-pick $pick --workers 2 \
      --mgn-checkpoint runs/export/tiny-mgn-$run.safetensors --json runs/eval-val-oracle-mgn$run-$pick.json
  done
done
$OGRG model export runs/train/tiny-pos-rga ogrg_robot/weights/ogrg-tiny-rga.safetensors --mask-threshold 0.4
$OGRG model export runs/train/tiny-nodepth-pos-rga runs/export/tiny-nodepth-pos-rga-17k-t04.safetensors --mask-threshold 0.4
cp runs/export/tiny-mgn.safetensors ogrg_robot/weights/mgn-tiny.safetensors
cp runs/export/tiny-mgn.json ogrg_robot/weights/mgn-tiny.json
cp runs/train/tiny-rgs/ogrg-rgs.safetensors ogrg_robot/weights/ogrg-tiny-rgs.safetensors
cp runs/train/tiny-rgs/ogrg-rgs.json ogrg_robot/weights/ogrg-tiny-rgs.json

# 6. Evaluation: grounding oIoU per kind, and grasp success on the paper's protocol.
G="$OGRG eval --protocol grounding --scenes runs/data/test-spatial"
# the shipped model (geometric relations, four flipped views, threshold 0.4, the surest region), each step changed
$G --json runs/eval-grounding-shipped-geometric.json
$OGRG eval --protocol grounding --scenes runs/data/test-spatial-families --json runs/eval-grounding-families.json
$G --region-rule mass --json runs/eval-grounding-geo-mass.json
$G --views mirror --json runs/eval-grounding-geo-mirror.json
$G --views none --json runs/eval-grounding-geo-none.json
$G --all-regions --json runs/eval-grounding-geo-all.json
# the rows below use the network's own relations; docs/results.md has the first of them,
# docs/experiments.md the others, measured on an earlier collection of test-spatial, which the same command no longer writes
$G --relations network --json runs/eval-grounding-shipped-mean.json
$G --relations network --region-rule mass --json runs/eval-grounding-shipped-flips.json   # the region holding the most probability
$G --relations network --views mirror --json runs/eval-grounding-shipped-mirror.json   # two views
$G --relations network --views none --json runs/eval-grounding-shipped-nomirror.json
$G --relations network --all-regions --json runs/eval-grounding-shipped-all-flips.json
# the stage-4 weights at threshold 0.5 with one view
$G --relations network --checkpoint runs/export/tiny-pos-rga-17k.safetensors --views none --region-rule mass \
  --json runs/eval-grounding-tiny-pos-rga-17k.json
# the no-depth ablation with the same data, steps and inference; stage 5, tried and not shipped
$G --relations network --checkpoint runs/export/tiny-nodepth-pos-rga-17k-t04.safetensors --json runs/eval-grounding-nodepth-flips.json
$G --relations network --checkpoint runs/export/tiny-ref-rga-8k.safetensors --mask-threshold 0.4 --views mirror --region-rule mass \
  --json runs/eval-grounding-ref-8k.json
# earlier stages as they were measured when they shipped (every region, one view, threshold 0.5)
for run in tiny-pos-rga tiny-nodepth-pos-rga tiny-rga tiny-nodepth-rga; do
  $G --relations network --checkpoint runs/export/$run.safetensors --all-regions --views none --json runs/eval-grounding-$run-all.json
done
P="$OGRG eval --protocol paper --grasp mgn --workers 2"
$P --cases 1600 --grounder model --json runs/eval-paper-shipped-geometric.json   # the shipped model
$P --cases 1600 --grounder model --relations network --json runs/eval-paper-shipped-checked.json
$P --cases 1600 --grounder model --relations network --region-rule mass --json runs/eval-paper-shipped-mass.json
$P --cases 1600 --grounder model --relations network --region-rule mass --mgn-pick argmax --json runs/eval-paper-shipped-argmax-flips.json
# two views, region by mass, the argmax pick
$P --cases 1600 --grounder model --relations network --views mirror --region-rule mass --mgn-pick argmax --json runs/eval-paper-shipped-w2.json
# the MGN pick and the views on other cases (validation seed 2000, region by mass as measured then): checked against
# argmax, flips against mirror; then the shipped inference (region by mean)
$P --cases 600 --seed 2000 --grounder model --relations network --region-rule mass --json runs/eval-val-paper-checked.json
$P --cases 600 --seed 2000 --grounder model --relations network --region-rule mass --views mirror --json runs/eval-val-paper-checked-mirror.json
$P --cases 600 --seed 2000 --grounder model --relations network --region-rule mass --views mirror --mgn-pick argmax \
  --json runs/eval-val-paper-argmax-mirror.json
for t in 0.4 0.5; do  # the mask threshold on those cases (one process, two views, argmax; measured before start_case)
  $OGRG eval --protocol paper --cases 600 --seed 2000 --grounder model --grasp mgn --workers 1 --relations network --mask-threshold $t --views mirror \
    --region-rule mass --mgn-pick argmax --json runs/eval-val-paper-t$t.json
done
CASES=${CASES:-300}
$P --cases "$CASES" --grounder model --relations network --checkpoint runs/export/tiny-nodepth-pos-rga-17k-t04.safetensors \
  --json runs/eval-paper-nodepth-checked.json
$P --cases "$CASES" --grounder oracle --json runs/eval-paper-oracle-mgn-checked.json
$P --cases "$CASES" --grounder oracle --mgn-pick argmax --json runs/eval-paper-oracle-mgn.json
$OGRG eval --protocol paper --cases "$CASES" --grounder oracle --grasp geometric --workers 2 \
  --json runs/eval-paper-oracle-geometric.json
$OGRG eval --protocol mixed --cases 100 --grounder oracle --grasp geometric --workers 2 --json runs/eval-oracle-mixed.json
# RGS in the loop against RGA + MGN on the same 60 mixed scenes
$OGRG eval --protocol mixed --cases 60 --grasp rgs --workers 2 --json runs/eval-mixed-rgs-shipped.json
$OGRG eval --protocol mixed --cases 60 --grasp rgs --views mirror --workers 2 --json runs/eval-mixed-rgs-mirror.json  # why it is off
$OGRG eval --protocol mixed --cases 60 --grounder model --grasp mgn --workers 2 --json runs/eval-mixed-mgn-geometric.json
$OGRG eval --protocol mixed --cases 60 --grounder model --grasp mgn --relations network --workers 2 --json runs/eval-mixed-mgn-checked.json
$OGRG eval --protocol mixed --cases 60 --grounder model --grasp mgn --relations network --workers 2 --region-rule mass --json runs/eval-mixed-mgn-mass.json
# the randomized world (#18): the shifted-camera tables, one column per model, then the whole shifted domain at
# 1600 cases; and the grasp table at 1600 cases per cell with held-out-family tables (#22), both inferences
MODEL=v1 bash benchmarks/shifted_camera.sh
MODEL=shipped bash benchmarks/shifted_camera.sh
$PY benchmarks/shift_table.py
$OGRG eval --protocol paper --cases 1600 --seed 4242 --domain shifted --backend onnx --workers 2 \
  --json runs/eval-paper-shifted-1600.json
# the grasp step since b804d72 (results.md): the whole shifted domain at 1600 cases, then one factor at a time
CASES=1600 ONLY=domain-shifted OUT=turns MODEL=shipped EVAL_FLAGS="--backend onnx --workers 2" bash benchmarks/shifted_camera.sh
OUT=turns MODEL=shipped EVAL_FLAGS="--backend onnx --workers 2" bash benchmarks/shifted_camera.sh
$PY benchmarks/shift_table.py
bash benchmarks/paper_tables_1600.sh
# language as people speak it (#19): every phrasing set with the shipped inference; the newest held-out set with
# the paper's inference too
for set in phrasings phrasings-dev2 phrasings-dev3 phrasings-dev4 phrasings-test phrasings-test2 phrasings-test3 phrasings-test4; do
  $OGRG eval --protocol phrasings --scenes ogrg_robot/data/$set.json --workers 2 --json runs/eval-$set.json
done
$OGRG eval --protocol phrasings --scenes ogrg_robot/data/phrasings-test4.json --inference paper --backend onnx \
  --workers 2 --json runs/eval-phrasings-test4-paper.json
# learning from trials (#20): 200 trials on the 55-degree rig, labelled from truth, fine-tunes at 0/50/100/200
$OGRG collect --out runs/data/train-rand-21 --scenes 2000 --seed 21 --grasps-per-scene 3 --protocol-share 0.5 \
  --instructions-per-kind 2 --domain training --workers 2
$OGRG collect --out runs/data/train-grasps-v2 --scenes 700 --seed 3 --grasps-per-scene 4 --protocol-share 0.5 --workers 2
$PY benchmarks/adapt_from_trials.py --mgn-passes 4 --mix-sim runs/data/train-rand-21 runs/data/train-grasps-v2 \
  --out runs/adapt-b
# the reduced run at the grasp step of b804d72: 100 trials, levels 0 and 100, a 600-scene randomized mix
$OGRG collect --out runs/data/train-rand-21-600 --scenes 600 --seed 21 --grasps-per-scene 3 --protocol-share 0.5 \
  --instructions-per-kind 2 --domain training --workers 2
$PY benchmarks/adapt_from_trials.py --trials 100 --levels 0 100 --mgn-passes 4 \
  --mix-sim runs/data/train-rand-21-600 runs/data/train-grasps-v2 --out runs/adapt-r
# the whole recipe at the grasp step of f8ce289 with the blocked descents labelled (806dc83), the 600-scene mix
$PY benchmarks/adapt_from_trials.py --mgn-passes 4 --mix-sim runs/data/train-rand-21-600 runs/data/train-grasps-v2 \
  --out runs/adapt-e
# the same at 4bfe335 (the grounder's fallback for a positioned instruction the network lights nothing for)
$PY benchmarks/adapt_from_trials.py --mgn-passes 4 --mix-sim runs/data/train-rand-21-600 runs/data/train-grasps-v2 \
  --out runs/adapt-g
# the same at 0540fe5: every wrong grounding corrected, the checked pick centred on the object's top (92f04e8);
# the newest table of docs/results.md, then its N = 200 fine-tunes again with seed 1 (the trials and export shared)
$PY benchmarks/adapt_from_trials.py --mgn-passes 4 --mix-sim runs/data/train-rand-21-600 runs/data/train-grasps-v2 \
  --out runs/adapt-j
if [ ! -d runs/adapt-j-s1/trials ]; then
  mkdir -p runs/adapt-j-s1/n200 && cp -r runs/adapt-j/trials runs/adapt-j-s1/ && cp -r runs/adapt-j/n200/export runs/adapt-j-s1/n200/
fi
$PY benchmarks/adapt_from_trials.py --levels 200 --seed 1 --mgn-passes 4 --mix-sim runs/data/train-rand-21-600 \
  runs/data/train-grasps-v2 --out runs/adapt-j-s1
# speed (the speed table of docs/results.md; this machine's speed varies between runs, so run them alternately to compare)
$PY benchmarks/bench_model.py --frames 60
$PY benchmarks/bench_model.py --frames 60 --views none
$PY benchmarks/bench_model.py --presets paper
OMP_WAIT_POLICY=PASSIVE $PY benchmarks/bench_model.py --backend onnx
OMP_WAIT_POLICY=PASSIVE $PY benchmarks/bench_model.py --presets paper --views none --mgn-pick argmax --frames 24 --backend onnx
# the paper preset under the paper's inference (one grounder forward a frame), on each backend
for backend in onnx torch torch-bf16; do
  OMP_WAIT_POLICY=PASSIVE $PY benchmarks/bench_model.py --presets paper --inference paper --frames 24 --backend $backend \
    --profile-top 0
done
for backend in onnx torch; do
  OMP_WAIT_POLICY=PASSIVE $PY benchmarks/bench_trial.py --grounder model --grasp mgn --trials 30 --backend $backend
done
for relations in geometric network; do
  $PY benchmarks/bench_trial.py --grounder model --grasp mgn --trials 30 --relations $relations
done
$PY benchmarks/bench_trial.py --grounder model --grasp mgn --trials 30 --views mirror
$PY benchmarks/bench_motion.py
