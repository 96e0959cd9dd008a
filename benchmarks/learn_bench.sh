#!/usr/bin/env bash
# The learning bench (config/learn.yaml): one DAG run per lever setting on the same synthetic data,
# then benchmarks/bench_generalization.py collects one row per category and method.
#   benchmarks/learn_bench.sh [RUNS_DIR] [OUT_CSV]     (from the repository root; ~4 h on 2 cores)
set -euo pipefail
ROOT=$(pwd)
RUNS=${1:-runs/learn}
OUT=${2:-benchmarks/results/generalization.csv}
SMK=(.venv/bin/snakemake -j2 -s "$ROOT/Snakefile" --configfile "$ROOT/config.yaml" "$ROOT/config/learn.yaml")
DATA=(resources/synth/car/testset)
for i in 30 31 32 33; do DATA+=("resources/synth/car/sequences/seq0$i"); done
MODELS=(results/models/car/vpdr/stage1.pt results/models/car/vpnet_supervised/model.pt)

# 1. the levers on (config/learn.yaml as it is): data, oracle stores, their fused clouds, models
"${SMK[@]}" --directory "$RUNS/levers" "${DATA[@]}" "${MODELS[@]}"
python_bench() { .venv/bin/python benchmarks/bench_generalization.py --categories car --out "$OUT" --append "$@"; }
python_bench --workdir "$RUNS/levers" --setting levers
# 2. the shipped defaults on the same data and schedule: the toy model on whole frames at 60x80
mkdir -p "$RUNS/default/results"
cp -r "$RUNS/levers/resources" "$RUNS/default/"
cp -r "$RUNS/levers/results/stores" "$RUNS/levers/results/oracle_clouds" "$RUNS/default/results/"
cat > "$RUNS/default.yaml" <<'YAML'
model: {height: 60, width: 80, trunk: resnet_variant, base_width: 8, hc_channels: 32, vp_channels: [32, 64, 64]}
train: {object_crop: false, background_other: 0.0, background_texture: 0.0, background_flat: 0.0}
YAML
"${SMK[@]}" "$ROOT/$RUNS/default.yaml" --directory "$RUNS/default" "${MODELS[@]}"
python_bench --workdir "$RUNS/default" --setting default
# 3. VpDR-Net with the levers, trained twice as long (same data)
mkdir -p "$RUNS/levers_2000_steps/results"
cp -r "$RUNS/levers/resources" "$RUNS/levers_2000_steps/"
cp -r "$RUNS/levers/results/stores" "$RUNS/levers/results/oracle_clouds" "$RUNS/levers_2000_steps/results/"
echo "train: {steps: 2000, augment_warmup: 600, checkpoint_every: 500}" > "$RUNS/levers_2000_steps.yaml"
"${SMK[@]}" "$ROOT/$RUNS/levers_2000_steps.yaml" --directory "$RUNS/levers_2000_steps" results/models/car/vpdr/stage1.pt
python_bench --workdir "$RUNS/levers_2000_steps" --setting levers_2000_steps
# 4. why single images fail: the same unseen instances and views with training-like cameras
.venv/bin/python benchmarks/bench_camera_gap.py --workdir "$RUNS/levers" --methods vpdr vpnet_supervised \
    --setting levers --out "${OUT%.csv}_camera_gap.csv" --append
# 5. the levers with a frozen ImageNet trunk (batch-norm statistics kept), same data
mkdir -p "$RUNS/frozen_trunk/results"
cp -r "$RUNS/levers/resources" "$RUNS/frozen_trunk/"
cp -r "$RUNS/levers/results/stores" "$RUNS/levers/results/oracle_clouds" "$RUNS/frozen_trunk/results/"
cat > "$RUNS/frozen_trunk.yaml" <<'YAML'
train: {trunk_lr_scale: 0.0, freeze_trunk_bn: true}
baselines: {trunk_lr_scale: 0.0, freeze_trunk_bn: true}
YAML
"${SMK[@]}" "$ROOT/$RUNS/frozen_trunk.yaml" --directory "$RUNS/frozen_trunk" "${MODELS[@]}"
python_bench --workdir "$RUNS/frozen_trunk" --setting frozen_trunk
.venv/bin/python benchmarks/bench_camera_gap.py --workdir "$RUNS/frozen_trunk" --methods vpdr vpnet_supervised \
    --setting frozen_trunk --out "${OUT%.csv}_camera_gap.csv" --append
# 6. walk-around videos filmed from 0.95-2.3 object sizes (synth.radius; the single images' cameras
#    are 1.4-2.2 sizes away): new sequences, the same single-image set
mkdir -p "$RUNS/far_videos/resources/synth/car"
cp -r "$RUNS/levers/resources/synth/car/testset" "$RUNS/far_videos/resources/synth/car/"
echo "synth: {radius: [0.95, 2.3]}" > "$RUNS/far_videos.yaml"
"${SMK[@]}" "$ROOT/$RUNS/far_videos.yaml" --directory "$RUNS/far_videos" "${DATA[@]}" \
    results/models/car/vpnet_supervised/model.pt
python_bench --workdir "$RUNS/far_videos" --setting far_videos --n-train 30 --metric 0
.venv/bin/python benchmarks/bench_camera_gap.py --workdir "$RUNS/far_videos" --methods vpnet_supervised \
    --setting far_videos --out "${OUT%.csv}_camera_gap.csv" --append
# 7. farther views of the training objects: object crops re-rendered from their depth as a camera
#    moved back 1-2x along the ray to the object (train.dolly_probability), same data
copy_data() { mkdir -p "$RUNS/$1/results"; cp -r "$RUNS/levers/resources" "$RUNS/$1/"
              cp -r "$RUNS/levers/results/stores" "$RUNS/levers/results/oracle_clouds" "$RUNS/$1/results/"; }
copy_data dolly
echo "train: {dolly_probability: 0.5, dolly_range: [1.0, 2.0]}" > "$RUNS/dolly.yaml"
"${SMK[@]}" "$ROOT/$RUNS/dolly.yaml" --directory "$RUNS/dolly" results/models/car/vpnet_supervised/model.pt
python_bench --workdir "$RUNS/dolly" --setting dolly --n-train 30 --metric 0
#    and VpDR-Net with it for 2000 steps (as step 3)
copy_data dolly_2000_steps
"${SMK[@]}" "$ROOT/$RUNS/dolly.yaml" "$ROOT/$RUNS/levers_2000_steps.yaml" --directory "$RUNS/dolly_2000_steps" \
    results/models/car/vpdr/stage1.pt
python_bench --workdir "$RUNS/dolly_2000_steps" --setting dolly_2000_steps
# 8. the spread from the training seed alone: levers and dolly again with seed 1 (same data; mtime
#    triggers, or the new seed would render the data again)
echo "seed: 1" > "$RUNS/seed1.yaml"
for s in levers dolly; do
    copy_data "${s}_seed1"
    extra=("$ROOT/$RUNS/seed1.yaml"); [ "$s" = dolly ] && extra+=("$ROOT/$RUNS/dolly.yaml")
    "${SMK[@]}" "${extra[@]}" --rerun-triggers mtime --directory "$RUNS/${s}_seed1" \
        results/models/car/vpnet_supervised/model.pt
    python_bench --workdir "$RUNS/${s}_seed1" --setting "${s}_seed1" --n-train 30 --metric 0
done
# 9. no cue fixed within a video but the object: ambient light only (no sun, no shadows) and every
#    training background replaced; new data, VpDR-Net for 2000 steps (README "The learning bench")
cat > "$RUNS/no_scene_cues.yaml" <<'YAML'
synth: {ambient: 1.0, shadows: false}
train: {steps: 2000, augment_warmup: 600, checkpoint_every: 500, background_other: 0.5, background_texture: 0.3, background_flat: 0.2}
YAML
"${SMK[@]}" "$ROOT/$RUNS/no_scene_cues.yaml" --directory "$RUNS/no_scene_cues" "${DATA[@]}" \
    results/models/car/vpdr/stage1.pt
python_bench --workdir "$RUNS/no_scene_cues" --setting no_scene_cues_2000_steps
# 10. what makes one frame emerge across instances, on frozen features (bench_relative_probe.py,
#     minutes per row): the levers on the no-scene-cues data, then plain paint: the same videos with
#     the car bodies' large colour patches and blobs (marks unique to an instance) smoothed away,
#     fine speckles kept (synth.texture_scales, which also smooths the room), with VPNet and VpDR-Net
PROBE=(.venv/bin/python benchmarks/bench_relative_probe.py --out "${OUT%generalization.csv}relative_probe.csv" --append)
P9=("${PROBE[@]}" --workdir "$RUNS/no_scene_cues" --cache "$RUNS/no_scene_cues/probe_features.pt")
"${P9[@]}" --setting no_scene_cues
"${P9[@]}" --setting no_scene_cues_wd0.1 --modes relative --weight-decay 0.1
"${P9[@]}" --setting no_scene_cues_adversary0.1 --modes relative --adversary 0.1
for s in 0 1; do "${P9[@]}" --setting "no_scene_cues_laplace_seed$s" --modes relative --loss laplace --seeds $s; done
"${P9[@]}" --setting no_scene_cues_chordal_seed1 --modes relative --seeds 1
"${P9[@]}" --setting no_scene_cues_geodesic --modes relative --loss geodesic
"${P9[@]}" --setting no_scene_cues_laplace_8pairs --modes relative --loss laplace --pairs 8 --steps 2000
"${P9[@]}" --setting no_scene_cues_laplace_8pairs_sgd --modes relative --loss laplace --pairs 8 --steps 2000 \
    --optimizer sgd
"${P9[@]}" --setting no_scene_cues_laplace_8pairs_upright --modes relative --loss laplace --pairs 8 --steps 2000 \
    --upright 1.0
"${PROBE[@]}" --workdir "$RUNS/no_scene_cues" --setting no_scene_cues_laplace_8pairs_global_pool --modes relative \
    --loss laplace --pairs 8 --steps 2000 --grid 1
"${PROBE[@]}" --workdir "$RUNS/no_scene_cues" --setting no_scene_cues_laplace_8pairs_block10 --modes relative \
    --loss laplace --pairs 8 --steps 2000 --blocks 10
cat > "$RUNS/plain_paint.yaml" <<'YAML'
synth: {ambient: 1.0, shadows: false, texture_scales: [0.1, 0.1, 40.0]}
train: {steps: 2000, augment_warmup: 600, checkpoint_every: 500, background_other: 0.5, background_texture: 0.3, background_flat: 0.2}
YAML
"${SMK[@]}" "$ROOT/$RUNS/plain_paint.yaml" --directory "$RUNS/plain_paint" "${DATA[@]}" "${MODELS[@]}"
python_bench --workdir "$RUNS/plain_paint" --setting plain_paint_no_scene_cues
P10=("${PROBE[@]}" --workdir "$RUNS/plain_paint" --cache "$RUNS/plain_paint/probe_features.pt")
"${P10[@]}" --setting plain_paint
"${P10[@]}" --setting plain_paint_laplace --modes relative --loss laplace
# 11. VpDR-Net with the probe's head: Phi_vp pooled to a 3x3 grid (model.vp_pool), frozen trunk,
#     on a copy of the no-scene-cues data of step 9
mkdir -p "$RUNS/grid_frozen/results"
cp -r "$RUNS/no_scene_cues/resources" "$RUNS/grid_frozen/"
cp -r "$RUNS/no_scene_cues/results/stores" "$RUNS/no_scene_cues/results/oracle_clouds" "$RUNS/grid_frozen/results/"
printf 'model: {vp_pool: 3}\ntrain: {trunk_lr_scale: 0.0, freeze_trunk_bn: true}\n' > "$RUNS/grid_frozen.yaml"
"${SMK[@]}" "$ROOT/$RUNS/no_scene_cues.yaml" "$ROOT/$RUNS/grid_frozen.yaml" \
    --rerun-triggers mtime --directory "$RUNS/grid_frozen" results/models/car/vpdr/stage1.pt
python_bench --workdir "$RUNS/grid_frozen" --setting no_scene_cues_grid_head_frozen_2000_steps --methods vpdr
#     (the recorded run was stopped at step 880 on the plateau: its loss CSV is what the README reads),
#     then the same with Adam, 1000 steps
printf 'model: {vp_pool: 3}\ntrain: {trunk_lr_scale: 0.0, freeze_trunk_bn: true, optimizer: adam, lr: 0.001, steps: 1000, augment_warmup: 300, checkpoint_every: 250}\n' \
    > "$RUNS/grid_frozen_adam.yaml"
rm -f "$RUNS/grid_frozen/results/models/car/vpdr/stage1.pt"
"${SMK[@]}" "$ROOT/$RUNS/no_scene_cues.yaml" "$ROOT/$RUNS/grid_frozen_adam.yaml" \
    --rerun-triggers mtime --directory "$RUNS/grid_frozen" results/models/car/vpdr/stage1.pt
python_bench --workdir "$RUNS/grid_frozen" --setting no_scene_cues_grid_head_frozen_adam_1000_steps --methods vpdr
# 12. which part of stage 1 stops it fitting its pairs: stage 1 itself (bench_stage1_levers.py) on the
#     no-scene-cues data of step 9, from Adam + grid head + frozen trunk (BASE), with groups of its
#     pieces turned off, then each data piece alone on top of "data_off"
LEVERS=(.venv/bin/python benchmarks/bench_stage1_levers.py --workdir "$RUNS/no_scene_cues" --steps 2000
        --configfile config.yaml config/learn.yaml "$RUNS/no_scene_cues.yaml"
        --out "${OUT%generalization.csv}stage1_levers.csv" --append --set)
BASE=(train.optimizer=adam train.lr=0.001 train.trunk_lr_scale=0 train.freeze_trunk_bn=true model.vp_pool=3
      train.checkpoint_every=100000)
NOBG=(train.background_other=0 train.background_texture=0 train.background_flat=0)
NOJIT=(train.colour_jitter=0 train.crop_scale_jitter=0 train.crop_centre_jitter=0)
NOLOSS=(model.depth_branch=false train.w_T=0 train.grad_clip=0 train.weight_decay=0 train.decay_last=0)
"${LEVERS[@]}" "${BASE[@]}" augment.enabled=false "${NOBG[@]}" "${NOJIT[@]}" "${NOLOSS[@]}" --setting stripped
"${LEVERS[@]}" "${BASE[@]}" augment.enabled=false "${NOBG[@]}" "${NOJIT[@]}" --setting data_off
"${LEVERS[@]}" "${BASE[@]}" "${NOLOSS[@]}" --setting losses_off
"${LEVERS[@]}" "${BASE[@]}" "${NOBG[@]}" "${NOJIT[@]}" --setting plus_warp
"${LEVERS[@]}" "${BASE[@]}" augment.enabled=false "${NOJIT[@]}" --setting plus_background_painted_out
"${LEVERS[@]}" "${BASE[@]}" augment.enabled=false "${NOBG[@]}" --setting plus_jitters
#     (the README's lead, stopped at step 1300: its loss CSV is what was read)
"${LEVERS[@]}" "${BASE[@]}" augment.depth_source=sensor "${NOBG[@]}" --setting plus_jitters_warp_store_depth
"${PROBE[@]}" --workdir "$RUNS/no_scene_cues" --cache "$RUNS/no_scene_cues/probe_features_flat.pt" \
    --setting no_scene_cues_laplace_8pairs_flat_background --modes relative --loss laplace --pairs 8 --steps 2000 \
    --background flat
#     the data_off checkpoint and VPNet trained on the same views with the same optimizer and frozen trunk
#     (the recorded VPNet rows of no_scene_cues_stage1_fit and stage1_fit were made while VPNet's head
#     pooled globally; it now pools to model.vp_pool cells, so this step gives step 13's grid rows)
cat > "$RUNS/stage1_fit.yaml" <<'YAML'
train: {optimizer: adam, lr: 0.001, trunk_lr_scale: 0.0, freeze_trunk_bn: true, colour_jitter: 0.0, crop_scale_jitter: 0.0, crop_centre_jitter: 0.0, background_other: 0.0, background_texture: 0.0, background_flat: 0.0}
model: {vp_pool: 3}
augment: {enabled: false}
baselines: {steps: 2000, optimizer: adam, lr: 0.001, trunk_lr_scale: 0.0, freeze_trunk_bn: true, colour_jitter: 0.0}
YAML
"${SMK[@]}" "$ROOT/$RUNS/no_scene_cues.yaml" "$ROOT/$RUNS/stage1_fit.yaml" \
    --rerun-triggers mtime --directory "$RUNS/no_scene_cues" results/models/car/vpnet_supervised/model.pt results/models/car/vpnet_aligned/model.pt
python_bench --workdir "$RUNS/no_scene_cues" --setting no_scene_cues_stage1_fit \
    --vpdr-checkpoint "$RUNS/no_scene_cues/levers/data_off/stage1.pt"
python_bench --workdir "$RUNS/no_scene_cues" --setting no_scene_cues_stage1_fit_jitters --methods vpdr \
    --vpdr-checkpoint "$RUNS/no_scene_cues/levers/plus_jitters/stage1.pt"
#     the same settings on config/learn.yaml's own data (sun and shadows), 2000 steps
printf 'train: {steps: 2000, checkpoint_every: 500}\n' > "$RUNS/stage1_fit_2000.yaml"
"${SMK[@]}" "$ROOT/$RUNS/stage1_fit.yaml" "$ROOT/$RUNS/stage1_fit_2000.yaml" --directory "$RUNS/learn_fit" "${DATA[@]}" \
    "${MODELS[@]}" results/models/car/vpnet_aligned/model.pt
python_bench --workdir "$RUNS/learn_fit" --setting stage1_fit
# 13. does the network's frame follow something fixed within each video (bench_frame_cues.py)? The
#     checkpoints above, then the sun's shading divided out (model.normalize_intensity) on learn.yaml's
#     data; the warp with the stores' depth to the end, scored; VPNet with the grid head, then fine-tuned
CUES=(.venv/bin/python benchmarks/bench_frame_cues.py --out "${OUT%generalization.csv}frame_cues.csv" --append)
"${CUES[@]}" --workdir "$RUNS/learn_fit" --setting learn_stage1_fit \
    --checkpoint "$RUNS/learn_fit/results/models/car/vpdr/stage1.pt"
for s in data_off plus_jitters; do
    "${CUES[@]}" --workdir "$RUNS/no_scene_cues" --setting "no_scene_cues_$s" \
        --checkpoint "$RUNS/no_scene_cues/levers/$s/stage1.pt"
done
for c in rgb intensity_normalized; do
    "${PROBE[@]}" --workdir "$RUNS/learn_fit" --cache "$RUNS/learn_fit/probe_features_$c.pt" --colour "$c" \
        --setting "learn_laplace_8pairs_$c" --loss laplace --pairs 8 --steps 2000
done
LEARN_LEVERS=(.venv/bin/python benchmarks/bench_stage1_levers.py --workdir "$RUNS/learn_fit" --steps 2000
              --configfile config.yaml config/learn.yaml --out "${OUT%generalization.csv}stage1_levers.csv" --append --set)
"${LEARN_LEVERS[@]}" "${BASE[@]}" augment.enabled=false "${NOBG[@]}" "${NOJIT[@]}" model.normalize_intensity=true \
    --setting learn_data_off_normalize_intensity
"${CUES[@]}" --workdir "$RUNS/learn_fit" --setting learn_data_off_normalize_intensity \
    --checkpoint "$RUNS/learn_fit/levers/learn_data_off_normalize_intensity/stage1.pt"
python_bench --workdir "$RUNS/learn_fit" --setting stage1_fit_normalize_intensity --methods vpdr \
    --vpdr-checkpoint "$RUNS/learn_fit/levers/learn_data_off_normalize_intensity/stage1.pt"
python_bench --workdir "$RUNS/no_scene_cues" --setting no_scene_cues_stage1_fit_jitters_warp_store_depth --methods vpdr \
    --vpdr-checkpoint "$RUNS/no_scene_cues/levers/plus_jitters_warp_store_depth/stage1.pt"
"${SMK[@]}" "$ROOT/$RUNS/no_scene_cues.yaml" "$ROOT/$RUNS/stage1_fit.yaml" --forcerun train_vpnet \
    --rerun-triggers mtime --directory "$RUNS/no_scene_cues" results/models/car/vpnet_supervised/model.pt results/models/car/vpnet_aligned/model.pt
python_bench --workdir "$RUNS/no_scene_cues" --setting no_scene_cues_stage1_fit_vpnet_grid \
    --methods vpnet_supervised vpnet_aligned
printf 'baselines: {trunk_lr_scale: 0.1}\n' > "$RUNS/vpnet_finetune.yaml"
"${SMK[@]}" "$ROOT/$RUNS/no_scene_cues.yaml" "$ROOT/$RUNS/stage1_fit.yaml" \
    "$ROOT/$RUNS/vpnet_finetune.yaml" --forcerun train_vpnet --rerun-triggers mtime --directory "$RUNS/no_scene_cues" \
    results/models/car/vpnet_supervised/model.pt
python_bench --workdir "$RUNS/no_scene_cues" --setting no_scene_cues_stage1_fit_vpnet_grid_finetuned \
    --methods vpnet_supervised
# 14. the paper's ablations on the settings that fit (step 12): "full" = data_off + jitters + the warp
#     with the stores' depth (plus_jitters_warp_store_depth), NoAug = plus_jitters, NoDepth, NoProb;
#     a second seed of full and NoAug
FULL=("${BASE[@]}" augment.depth_source=sensor "${NOBG[@]}")
"${LEVERS[@]}" "${FULL[@]}" model.depth_branch=false --setting full_nodepth
"${LEVERS[@]}" "${FULL[@]}" train.prob=false --setting full_noprob
"${LEVERS[@]}" "${FULL[@]}" --seed 1 --setting full_seed1
"${LEVERS[@]}" "${BASE[@]}" augment.enabled=false "${NOBG[@]}" --seed 1 --setting plus_jitters_seed1
for s in full_nodepth full_noprob full_seed1 plus_jitters_seed1; do
    python_bench --workdir "$RUNS/no_scene_cues" --setting "no_scene_cues_ablation_$s" --methods vpdr \
        --vpdr-checkpoint "$RUNS/no_scene_cues/levers/$s/stage1.pt"
done
# 15. a third seed (2) of every ablation, seed 1 of full with twice the steps, VPNet with VpDR-Net's crop
#     and colour jitters, and how far each checkpoint's answers range within a video (bench_frame_cues)
"${LEVERS[@]}" "${FULL[@]}" --seed 2 --setting full_seed2
"${LEVERS[@]}" "${BASE[@]}" augment.enabled=false "${NOBG[@]}" --seed 2 --setting plus_jitters_seed2
"${LEVERS[@]}" "${FULL[@]}" model.depth_branch=false --seed 2 --setting full_nodepth_seed2
"${LEVERS[@]}" "${FULL[@]}" train.prob=false --seed 2 --setting full_noprob_seed2
"${LEVERS[@]}" "${FULL[@]}" --steps 4000 --seed 1 --setting full_seed1_4000_steps   # the later --steps wins
for s in full_seed2 plus_jitters_seed2 full_nodepth_seed2 full_noprob_seed2 full_seed1_4000_steps; do
    python_bench --workdir "$RUNS/no_scene_cues" --setting "no_scene_cues_ablation_$s" --methods vpdr \
        --vpdr-checkpoint "$RUNS/no_scene_cues/levers/$s/stage1.pt"
done
#     Phi_vp pooled globally (model.vp_pool: 1) in the NoAug setting, seed 0 (plus_jitters with 1 cell)
"${LEVERS[@]}" "${BASE[@]/model.vp_pool=3/model.vp_pool=1}" augment.enabled=false "${NOBG[@]}" --setting plus_jitters_vp_pool1
python_bench --workdir "$RUNS/no_scene_cues" --setting no_scene_cues_stage1_fit_jitters_vp_pool1 --methods vpdr \
    --vpdr-checkpoint "$RUNS/no_scene_cues/levers/plus_jitters_vp_pool1/stage1.pt"
printf 'train: {colour_jitter: 0.1, crop_scale_jitter: 0.1, crop_centre_jitter: 0.05}\nbaselines: {colour_jitter: 0.1}\n' \
    > "$RUNS/vpnet_jitters.yaml"
"${SMK[@]}" "$ROOT/$RUNS/no_scene_cues.yaml" "$ROOT/$RUNS/stage1_fit.yaml" "$ROOT/$RUNS/vpnet_jitters.yaml" \
    --forcerun train_vpnet --rerun-triggers mtime --directory "$RUNS/no_scene_cues" results/models/car/vpnet_supervised/model.pt
python_bench --workdir "$RUNS/no_scene_cues" --setting no_scene_cues_stage1_fit_vpnet_grid_jitters \
    --methods vpnet_supervised
for s in plus_jitters_warp_store_depth full_seed1 plus_jitters_seed1 plus_jitters_seed2 full_nodepth full_noprob \
         full_seed2 full_nodepth_seed2 full_noprob_seed2 full_seed1_4000_steps; do
    "${CUES[@]}" --workdir "$RUNS/no_scene_cues" --setting "no_scene_cues_$s" \
        --checkpoint "$RUNS/no_scene_cues/levers/$s/stage1.pt"
done
# 16. restarts (train.restarts: 3 runs of 1000 steps, the one whose training batches fit best goes on
#     to 2000): full with seeds 0-2, each restart's seeds derived from the run's
for s in 0 1 2; do
    "${LEVERS[@]}" "${FULL[@]}" train.restarts=3 train.restart_steps=1000 --seed $s --setting "full_restarts3_seed$s"
    python_bench --workdir "$RUNS/no_scene_cues" --setting "no_scene_cues_ablation_full_restarts3_seed$s" \
        --methods vpdr --vpdr-checkpoint "$RUNS/no_scene_cues/levers/full_restarts3_seed$s/stage1.pt"
    "${CUES[@]}" --workdir "$RUNS/no_scene_cues" --setting "no_scene_cues_full_restarts3_seed$s" \
        --checkpoint "$RUNS/no_scene_cues/levers/full_restarts3_seed$s/stage1.pt"
done
# 17. chairs (RGBD walk-arounds, metric poses) on the no-scene-cues data: 30 training and 4 held-out
#     sequences, oracle stores; VpDR-Net's full setting with restarts (as step 16, seeds 0 and 1) and VPNet
#     supervised with the grid head and frozen trunk (stage1_fit.yaml)
cat > "$RUNS/chairs.yaml" <<'YAML'
categories:
  chair: {modality: rgbd, n_train_sequences: 30, n_heldout_sequences: 4, n_test_images: 100, synth: {max_step_deg: 0}}
YAML
CHAIR_DATA=(resources/synth/chair/testset)
for i in 30 31 32 33; do CHAIR_DATA+=("resources/synth/chair/sequences/seq0$i"); done
CHAIR=("${SMK[@]}" "$ROOT/$RUNS/no_scene_cues.yaml" "$ROOT/$RUNS/chairs.yaml" --directory "$RUNS/no_scene_cues_chair")
"${CHAIR[@]}" results/models/chair/vpdr/stage1.pt --until oracle_cloud
"${CHAIR[@]}" "${CHAIR_DATA[@]}"
python_chair() { .venv/bin/python benchmarks/bench_generalization.py --categories chair --out "$OUT" --append \
                     --workdir "$RUNS/no_scene_cues_chair" "$@"; }
for s in 0 1; do   # seed 1 was run later, on the data rendered again from the same configs
    .venv/bin/python benchmarks/bench_stage1_levers.py --workdir "$RUNS/no_scene_cues_chair" --category chair \
        --steps 2000 --configfile config.yaml config/learn.yaml "$RUNS/no_scene_cues.yaml" "$RUNS/chairs.yaml" \
        --out "${OUT%generalization.csv}stage1_levers.csv" --append \
        --set "${FULL[@]}" train.restarts=3 train.restart_steps=1000 --seed $s --setting "chair_full_restarts3_seed$s"
    python_chair --setting "no_scene_cues_chair_ablation_full_restarts3_seed$s" --methods vpdr \
        --vpdr-checkpoint "$RUNS/no_scene_cues_chair/levers/chair_full_restarts3_seed$s/stage1.pt"
done
"${SMK[@]}" "$ROOT/$RUNS/no_scene_cues.yaml" "$ROOT/$RUNS/chairs.yaml" "$ROOT/$RUNS/stage1_fit.yaml" \
    --rerun-triggers mtime --directory "$RUNS/no_scene_cues_chair" results/models/chair/vpnet_supervised/model.pt
python_chair --setting no_scene_cues_chair_stage1_fit_vpnet_grid --methods vpnet_supervised --n-train 30 --metric 1
# 18. VPNet on the layers VpDR-Net trains (baselines.vpnet_head: phi_vp) and VpDR-Net's full-setting
#     views (jitters on, vpnet_jitters.yaml of step 13), first with the camera Euler angles, then with
#     the viewpoint ones (baselines.vpnet_angles: viewpoint; now both the defaults), then VPNet + aligned
#     and a second seed of the supervised one; cars (step 9's data) and chairs (step 17's)
for angles in camera viewpoint; do
    printf 'baselines: {vpnet_head: phi_vp, vpnet_angles: %s}\n' "$angles" > "$RUNS/vpnet_phi_vp_$angles.yaml"
    "${SMK[@]}" "$ROOT/$RUNS/no_scene_cues.yaml" "$ROOT/$RUNS/stage1_fit.yaml" "$ROOT/$RUNS/vpnet_jitters.yaml" \
        "$ROOT/$RUNS/vpnet_phi_vp_$angles.yaml" --forcerun train_vpnet --rerun-triggers mtime \
        --directory "$RUNS/no_scene_cues" results/models/car/vpnet_supervised/model.pt
    python_bench --workdir "$RUNS/no_scene_cues" --setting "no_scene_cues_vpnet_phi_vp_$angles" --methods vpnet_supervised
    "${SMK[@]}" "$ROOT/$RUNS/no_scene_cues.yaml" "$ROOT/$RUNS/chairs.yaml" "$ROOT/$RUNS/stage1_fit.yaml" \
        "$ROOT/$RUNS/vpnet_jitters.yaml" "$ROOT/$RUNS/vpnet_phi_vp_$angles.yaml" --forcerun train_vpnet \
        --rerun-triggers mtime --directory "$RUNS/no_scene_cues_chair" results/models/chair/vpnet_supervised/model.pt
    python_chair --setting "no_scene_cues_chair_vpnet_phi_vp_$angles" --methods vpnet_supervised --n-train 30 --metric 1
done
VP=("$ROOT/$RUNS/stage1_fit.yaml" "$ROOT/$RUNS/vpnet_jitters.yaml" "$ROOT/$RUNS/vpnet_phi_vp_viewpoint.yaml")
"${SMK[@]}" "$ROOT/$RUNS/no_scene_cues.yaml" "${VP[@]}" --forcerun train_vpnet --rerun-triggers mtime \
    --directory "$RUNS/no_scene_cues" results/models/car/vpnet_aligned/model.pt
python_bench --workdir "$RUNS/no_scene_cues" --setting no_scene_cues_vpnet_phi_vp_viewpoint --methods vpnet_aligned
"${SMK[@]}" "$ROOT/$RUNS/no_scene_cues.yaml" "$ROOT/$RUNS/chairs.yaml" "${VP[@]}" --forcerun train_vpnet \
    --rerun-triggers mtime --directory "$RUNS/no_scene_cues_chair" results/models/chair/vpnet_aligned/model.pt
python_chair --setting no_scene_cues_chair_vpnet_phi_vp_viewpoint --methods vpnet_aligned --n-train 30 --metric 1
"${SMK[@]}" "$ROOT/$RUNS/no_scene_cues.yaml" "${VP[@]}" --config seed=1 --allowed-rules train_vpnet \
    --forcerun train_vpnet --rerun-triggers mtime --directory "$RUNS/no_scene_cues" results/models/car/vpnet_supervised/model.pt
python_bench --workdir "$RUNS/no_scene_cues" --setting no_scene_cues_vpnet_phi_vp_viewpoint_seed1 --methods vpnet_supervised
"${SMK[@]}" "$ROOT/$RUNS/no_scene_cues.yaml" "$ROOT/$RUNS/chairs.yaml" "${VP[@]}" --config seed=1 \
    --allowed-rules train_vpnet --forcerun train_vpnet --rerun-triggers mtime --directory "$RUNS/no_scene_cues_chair" \
    results/models/chair/vpnet_supervised/model.pt
python_chair --setting no_scene_cues_chair_vpnet_phi_vp_viewpoint_seed1 --methods vpnet_supervised --n-train 30 --metric 1
#     how far the alignment VPNet + aligned trains on is from one frame, per training video
.venv/bin/python benchmarks/bench_alignment.py --workdir "$RUNS/no_scene_cues" --categories car \
    --out "${OUT%generalization.csv}alignment_car.csv"
.venv/bin/python benchmarks/bench_alignment.py --workdir "$RUNS/no_scene_cues_chair" --categories chair \
    --out "${OUT%generalization.csv}alignment_chair.csv"
# 19. how much viewpoint the object's box alone carries (the floor of the "object box removed"
#     control: image-blind answers, the pose of the validation image whose box is nearest, and chair
#     seed 1's box-removed answer split into its angles); recorded/box_cue.csv = the two CSVs' rows
.venv/bin/python benchmarks/bench_box_cue.py --workdir "$RUNS/no_scene_cues" --categories car \
    --out "${OUT%generalization.csv}box_cue_car.csv"
.venv/bin/python benchmarks/bench_box_cue.py --workdir "$RUNS/no_scene_cues_chair" --categories chair \
    --checkpoint "vpdr=$RUNS/no_scene_cues_chair/levers/chair_full_restarts3_seed1/stage1.pt" \
    --setting no_scene_cues_chair_ablation_full_restarts3_seed1 --out "${OUT%generalization.csv}box_cue_chair.csv"
# 20. e_C (single_image_e_C, _rel) of VpDR-Net against VPNet + aligned on chairs, and chairs trained on
#     their own reconstructions: step 17's data rendered again; VPNet + aligned as in step 18; VpDR-Net's
#     full setting seed 1 as a plain 2000-step run (step 17's restart run of seed 1 chose its own seed, so
#     this is that run without the two other restarts), on the oracle stores and then through the DAG on
#     the RGBD reconstructions of the same videos (training_stores: recon; recon_full.yaml = FULL)
"${SMK[@]}" "$ROOT/$RUNS/no_scene_cues.yaml" "$ROOT/$RUNS/chairs.yaml" "${VP[@]}" --forcerun train_vpnet \
    --rerun-triggers mtime --directory "$RUNS/no_scene_cues_chair" results/models/chair/vpnet_aligned/model.pt
.venv/bin/python benchmarks/bench_stage1_levers.py --workdir "$RUNS/no_scene_cues_chair" --category chair \
    --steps 2000 --configfile config.yaml config/learn.yaml "$RUNS/no_scene_cues.yaml" "$RUNS/chairs.yaml" \
    --out "${OUT%generalization.csv}stage1_levers.csv" --append --set "${FULL[@]}" --seed 1 --setting chair_full_seed1
python_chair --setting no_scene_cues_chair_rerun_e_C --methods vpdr vpnet_aligned \
    --vpdr-checkpoint "$RUNS/no_scene_cues_chair/levers/chair_full_seed1/stage1.pt"
cat > "$RUNS/recon_full.yaml" <<'YAML'
training_stores: recon
train: {optimizer: adam, lr: 0.001, trunk_lr_scale: 0.0, freeze_trunk_bn: true, checkpoint_every: 100000, background_other: 0.0, background_texture: 0.0, background_flat: 0.0}
model: {vp_pool: 3}
augment: {depth_source: sensor}
YAML
mkdir -p "$RUNS/chair_recon"
cp -r "$RUNS/no_scene_cues_chair/resources" "$RUNS/chair_recon/"
"${SMK[@]}" "$ROOT/$RUNS/no_scene_cues.yaml" "$ROOT/$RUNS/chairs.yaml" "$ROOT/$RUNS/recon_full.yaml" --config seed=1 \
    --rerun-triggers mtime --directory "$RUNS/chair_recon" results/models/chair/vpdr/stage1.pt
.venv/bin/python benchmarks/bench_generalization.py --categories chair --out "$OUT" --append \
    --workdir "$RUNS/chair_recon" --setting no_scene_cues_chair_recon_full_seed1 --methods vpdr
# 21. the paper's ablations on chairs, seeds 0 and 1 (step 17's data): full (plain 2000 steps; seed 1 is
#     step 20's chair_full_seed1), NoProb, NoDepth, NoAug, each scored by the bench protocol
for s in 0 1; do
    [ "$s" = 1 ] || .venv/bin/python benchmarks/bench_stage1_levers.py --workdir "$RUNS/no_scene_cues_chair" \
        --category chair --steps 2000 --configfile config.yaml config/learn.yaml "$RUNS/no_scene_cues.yaml" \
        "$RUNS/chairs.yaml" --out "${OUT%generalization.csv}stage1_levers.csv" --append \
        --set "${FULL[@]}" --seed 0 --setting chair_full_seed0
    for v in noprob nodepth noaug; do
        case $v in
            noprob) SET=("${FULL[@]}" train.prob=false); NAME=full_noprob ;;
            nodepth) SET=("${FULL[@]}" model.depth_branch=false); NAME=full_nodepth ;;
            noaug) SET=("${BASE[@]}" augment.enabled=false "${NOBG[@]}"); NAME=noaug ;;
        esac
        .venv/bin/python benchmarks/bench_stage1_levers.py --workdir "$RUNS/no_scene_cues_chair" --category chair \
            --steps 2000 --configfile config.yaml config/learn.yaml "$RUNS/no_scene_cues.yaml" "$RUNS/chairs.yaml" \
            --out "${OUT%generalization.csv}stage1_levers.csv" --append --set "${SET[@]}" --seed $s \
            --setting "chair_${NAME}_seed$s"
    done
    for n in full_seed0 full_noprob_seed$s full_nodepth_seed$s noaug_seed$s; do
        [ "$n" = full_seed0 ] && [ "$s" = 1 ] && continue
        python_chair --setting "no_scene_cues_chair_ablation_$n" --methods vpdr \
            --vpdr-checkpoint "$RUNS/no_scene_cues_chair/levers/chair_$n/stage1.pt"
    done
done
# 22. chairs on their own reconstructions again after the RGBD tracking fixes (rgbd.first_step_retry; fitness
#     over the pixels with depth in range): step 20's run folder, the 3 sequences the fixes changed
#     (bench_rgbd_start.py: seq006, seq027, seq028) reconstructed again, VpDR-Net retrained and scored
.venv/bin/python benchmarks/bench_rgbd_start.py --workdir "$RUNS/chair_recon" --category chair \
    --out "${OUT%generalization.csv}rgbd_start.csv" --pairs "${OUT%generalization.csv}rgbd_fitness.csv"
for s in seq006 seq027 seq028; do
    rm -rf "$RUNS/chair_recon/results/stores/recon/chair/$s.zarr" "$RUNS/chair_recon/results/reconstruction/chair/$s.json" \
        "$RUNS/chair_recon/results/clouds/chair/$s.ply"
done
rm -f "$RUNS/chair_recon/results/models/chair/vpdr/stage1.pt"
"${SMK[@]}" "$ROOT/$RUNS/no_scene_cues.yaml" "$ROOT/$RUNS/chairs.yaml" "$ROOT/$RUNS/recon_full.yaml" --config seed=1 \
    --rerun-triggers mtime --directory "$RUNS/chair_recon" results/models/chair/vpdr/stage1.pt
.venv/bin/python benchmarks/bench_generalization.py --categories chair --out "$OUT" --append \
    --workdir "$RUNS/chair_recon" --setting no_scene_cues_chair_recon_full_seed1_tracking_fixes --methods vpdr
# 23. cars on their own COLMAP reconstructions: step 9's car config rendered with seed 1 (other instances,
#     scenes and test images than step 9's seed 0), every training video through SfM and the gate
#     (recon_full.yaml: training_stores: recon), VpDR-Net's full setting seed 1 as a plain run and with
#     restarts (as step 16), VPNet + aligned and supervised on the same frames (step 18's VP overlays), and
#     the same videos on oracle stores with restarts (what the reconstructions change)
CAR=("${SMK[@]}" "$ROOT/$RUNS/no_scene_cues.yaml" "$ROOT/$RUNS/recon_full.yaml")
"${CAR[@]}" --config seed=1 --rerun-triggers mtime --directory "$RUNS/car_recon" "${DATA[@]}" results/models/car/vpdr/stage1.pt
"${CAR[@]}" "${VP[@]}" --config seed=1 --rerun-triggers mtime --directory "$RUNS/car_recon" \
    results/models/car/vpnet_aligned/model.pt results/models/car/vpnet_supervised/model.pt
python_bench --workdir "$RUNS/car_recon" --setting no_scene_cues_car_recon_full_seed1
.venv/bin/python benchmarks/bench_alignment.py --workdir "$RUNS/car_recon" --categories car \
    --out "${OUT%generalization.csv}alignment_car_recon.csv"
echo "train: {restarts: 3, restart_steps: 1000}" > "$RUNS/restarts3.yaml"
for stores in recon oracle; do
    mkdir -p "$RUNS/car_${stores}_restarts/results"
    cp -r "$RUNS/car_recon/resources" "$RUNS/car_${stores}_restarts/"
    [ "$stores" = oracle ] || for d in stores reconstruction clouds frames; do
        cp -r "$RUNS/car_recon/results/$d" "$RUNS/car_recon_restarts/results/"; done
    "${CAR[@]}" "$ROOT/$RUNS/restarts3.yaml" --config seed=1 training_stores=$stores --rerun-triggers mtime \
        --directory "$RUNS/car_${stores}_restarts" results/models/car/vpdr/stage1.pt
    python_bench --workdir "$RUNS/car_${stores}_restarts" --setting "no_scene_cues_car_${stores}_full_restarts3_seed1" \
        --methods vpdr
done
# 24. how many training videos, and the input size, on step 9's car data rendered again (seed 0, oracle
#     stores): VPNet supervised (step 18's VP overlays) with 30 videos at 96x128 (step 18 again), with 60
#     videos (the first 30 the same, held-out seq060-063) and with 30 videos at 144x192 (the single-image
#     crops rendered at that size too), seeds 0 and 1; then VpDR-Net's full setting with restarts (step
#     16) and VPNet + aligned on the 60 videos. Every row also scores T_G fitted on the validation images
#     (`single_image_e_R_val_fit`, the paper's Pascal3D protocol) and with no T_G (`_identity`)
printf 'categories:\n  car: {n_train_sequences: 60}\n' > "$RUNS/seq60.yaml"
printf 'model: {height: 144, width: 192}\nsynth: {test_height: 144, test_width: 192, test_focal: 360.0}\n' \
    > "$RUNS/res144.yaml"
grep -v training_stores "$RUNS/recon_full.yaml" > "$RUNS/full_oracle.yaml"
for s in 0 1; do
    for lever in res96 seq60 res144; do
        case $lever in
            res96) EXTRA=(); N=30; HELD=(30 31 32 33) ;;
            seq60) EXTRA=("$ROOT/$RUNS/seq60.yaml"); N=60; HELD=(60 61 62 63) ;;
            res144) EXTRA=("$ROOT/$RUNS/res144.yaml"); N=30; HELD=(30 31 32 33) ;;
        esac
        D=(resources/synth/car/testset); for i in "${HELD[@]}"; do D+=("resources/synth/car/sequences/seq0$i"); done
        "${SMK[@]}" "$ROOT/$RUNS/no_scene_cues.yaml" "${VP[@]}" "${EXTRA[@]}" --directory "$RUNS/car_$lever" "${D[@]}" \
            results/models/car/vpnet_supervised/model.pt --config seed=$s --rerun-triggers mtime \
            --allowed-rules $([ "$s" = 0 ] && echo synth_sequence synth_testset oracle_store oracle_cloud) train_vpnet \
            --forcerun train_vpnet
        .venv/bin/python benchmarks/bench_generalization.py --categories car --out "$OUT" --append \
            --workdir "$RUNS/car_$lever" --setting "no_scene_cues_car_${lever}_vpnet_seed$s" \
            --methods vpnet_supervised --n-train $N --metric 0
    done
done
"${SMK[@]}" "$ROOT/$RUNS/no_scene_cues.yaml" "$ROOT/$RUNS/full_oracle.yaml" "$ROOT/$RUNS/restarts3.yaml" \
    "$ROOT/$RUNS/seq60.yaml" --rerun-triggers mtime --directory "$RUNS/car_seq60" results/models/car/vpdr/stage1.pt
"${SMK[@]}" "$ROOT/$RUNS/no_scene_cues.yaml" "${VP[@]}" "$ROOT/$RUNS/seq60.yaml" --rerun-triggers mtime \
    --directory "$RUNS/car_seq60" results/models/car/vpnet_aligned/model.pt
python_bench --workdir "$RUNS/car_seq60" --setting no_scene_cues_car_seq60 --methods vpdr vpnet_aligned
.venv/bin/python benchmarks/bench_alignment.py --workdir "$RUNS/car_seq60" --categories car \
    --out "${OUT%generalization.csv}alignment_car_seq60.csv"
"${SMK[@]}" "$ROOT/$RUNS/no_scene_cues.yaml" "$ROOT/$RUNS/full_oracle.yaml" "$ROOT/$RUNS/restarts3.yaml" \
    --rerun-triggers mtime --directory "$RUNS/car_res96" results/models/car/vpdr/stage1.pt
"${SMK[@]}" "$ROOT/$RUNS/no_scene_cues.yaml" "${VP[@]}" --rerun-triggers mtime --directory "$RUNS/car_res96" \
    results/models/car/vpnet_aligned/model.pt
python_bench --workdir "$RUNS/car_res96" --setting no_scene_cues_car_res96 --methods vpdr vpnet_aligned
.venv/bin/python benchmarks/bench_alignment.py --workdir "$RUNS/car_res96" --categories car \
    --out "${OUT%generalization.csv}alignment_car_res96.csv"
# 25. stage 1 on step 24's 60 videos: three more restart seeds (run seed 1), and a curriculum of videos
#     (train.first_sequences: the first 30 videos until step 1000, then all 60; run seed 0, whose
#     restarts are step 24's 30-video ones; and run seed 1); and the 30 videos with run seed 1. VpDR-Net
#     rows only
echo "train: {first_sequences: 30, first_sequences_steps: 1000}" > "$RUNS/first30.yaml"
for run in seq60_seed1 first30 first30_seed1 res96_seed1; do
    mkdir -p "$RUNS/car_$run/results" "$RUNS/car_$run/resources/synth/car"/{sequences,ground_truth}
    cp -al "$RUNS/car_seq60/results/stores" "$RUNS/car_seq60/results/oracle_clouds" "$RUNS/car_$run/results/"
    cp -al "$RUNS/car_seq60/resources/synth/car/testset" "$RUNS/car_$run/resources/synth/car/"
    # the 30-video run sees videos seq000-033 only, so that its held-out and validation instances are
    # step 24's 30-video ones (the bench holds out every rendered video it did not train on)
    for d in "$RUNS/car_seq60/resources/synth/car/sequences"/seq0*; do
        i=${d##*/seq0}; [ "$run" = res96_seed1 ] && [ "$((10#$i))" -ge 34 ] && continue
        cp -al "$d" "$RUNS/car_$run/resources/synth/car/sequences/"
        cp -al "$RUNS/car_seq60/resources/synth/car/ground_truth/seq0$i" "$RUNS/car_$run/resources/synth/car/ground_truth/"
    done
    case $run in
        seq60_seed1) EXTRA=("$ROOT/$RUNS/seq60.yaml"); S=1 ;;
        first30) EXTRA=("$ROOT/$RUNS/seq60.yaml" "$ROOT/$RUNS/first30.yaml"); S=0 ;;
        first30_seed1) EXTRA=("$ROOT/$RUNS/seq60.yaml" "$ROOT/$RUNS/first30.yaml"); S=1 ;;
        res96_seed1) EXTRA=(); S=1 ;;
    esac
    "${SMK[@]}" "$ROOT/$RUNS/no_scene_cues.yaml" "$ROOT/$RUNS/full_oracle.yaml" "$ROOT/$RUNS/restarts3.yaml" \
        "${EXTRA[@]}" --directory "$RUNS/car_$run" results/models/car/vpdr/stage1.pt --config seed=$S \
        --rerun-triggers mtime --allowed-rules train_stage1
    python_bench --workdir "$RUNS/car_$run" --setting "no_scene_cues_car_$run" --methods vpdr
done
# 26. why stage 1's plateau: how often its answers go round twice per walk-around (bench_fold.py) for
#     the networks of steps 24-25; stage 1's first 1000 steps with the six restart seeds of run seeds 0
#     and 1, on step 24's 30 videos, as they are and with train.far_pairs 0.5 (bench_plateau.py, one
#     thread each); and cars whose front and back differ more (synth.shape_ranges: cabin rearwards, a
#     slanted windscreen, an upright rear window, a dropped bonnet; a new rendering, 30 + 4 videos, the
#     same scenes and paths): VpDR-Net with restarts, VPNet supervised and + aligned
REC=${OUT%generalization.csv}
for run in res96_seed1 seq60_seed1 first30 first30_seed1; do
    .venv/bin/python benchmarks/bench_fold.py --workdir "$RUNS/car_$run" --setting "no_scene_cues_car_$run" \
        --checkpoint "$RUNS/car_$run/results/models/car/vpdr/stage1.pt" --out "${REC}fold.csv" --append
done
SEEDS=(0 1817441348 993632895 1 1189033389 1596810411)  # vpdr.train.stage1.restart_seeds(0 and 1, 3)
FULL_CFG=("$ROOT/config.yaml" "$ROOT/config/learn.yaml" "$ROOT/$RUNS/no_scene_cues.yaml" "$ROOT/$RUNS/full_oracle.yaml")
.venv/bin/python benchmarks/bench_plateau.py --workdir "$RUNS/car_res96" --setting car_full --configfile "${FULL_CFG[@]}" \
    --seeds "${SEEDS[@]}" --threads 1 --out "${REC}plateau.csv" --append
.venv/bin/python benchmarks/bench_plateau.py --workdir "$RUNS/car_res96" --setting car_full_far_pairs50 \
    --configfile "${FULL_CFG[@]}" --set train.far_pairs=0.5 --seeds "${SEEDS[@]}" --threads 1 --out "${REC}plateau.csv" --append
cat > "$RUNS/asym.yaml" <<'YAML'
synth:
  shape_ranges: {cabin_offset: [-0.18, -0.10], windscreen_slant: [0.28, 0.38], rear_slant: [0.03, 0.12],
                 nose_drop: [0.12, 0.20]}
YAML
"${SMK[@]}" "$ROOT/$RUNS/no_scene_cues.yaml" "$ROOT/$RUNS/asym.yaml" "$ROOT/$RUNS/full_oracle.yaml" \
    "$ROOT/$RUNS/restarts3.yaml" --directory "$RUNS/car_asym" "${DATA[@]}" results/models/car/vpdr/stage1.pt
"${SMK[@]}" "$ROOT/$RUNS/no_scene_cues.yaml" "$ROOT/$RUNS/asym.yaml" "${VP[@]}" --rerun-triggers mtime \
    --directory "$RUNS/car_asym" results/models/car/vpnet_supervised/model.pt results/models/car/vpnet_aligned/model.pt
python_bench --workdir "$RUNS/car_asym" --setting no_scene_cues_car_asym --methods vpdr vpnet_aligned vpnet_supervised
.venv/bin/python benchmarks/bench_alignment.py --workdir "$RUNS/car_asym" --categories car --out "${REC}alignment_car_asym.csv"
.venv/bin/python benchmarks/bench_fold.py --workdir "$RUNS/car_asym" --setting no_scene_cues_car_asym \
    --checkpoint "$RUNS/car_asym/results/models/car/vpdr/stage1.pt" --out "${REC}fold.csv" --append
# the same cars, VpDR-Net's full setting as a plain run (no restarts) with run seed 1
mkdir -p "$RUNS/car_asym_seed1/results"
cp -al "$RUNS/car_asym/resources" "$RUNS/car_asym_seed1/"
cp -al "$RUNS/car_asym/results/stores" "$RUNS/car_asym/results/oracle_clouds" "$RUNS/car_asym_seed1/results/"
"${SMK[@]}" "$ROOT/$RUNS/no_scene_cues.yaml" "$ROOT/$RUNS/asym.yaml" "$ROOT/$RUNS/full_oracle.yaml" --config seed=1 \
    --rerun-triggers mtime --allowed-rules train_stage1 --directory "$RUNS/car_asym_seed1" results/models/car/vpdr/stage1.pt
python_bench --workdir "$RUNS/car_asym_seed1" --setting no_scene_cues_car_asym_seed1 --methods vpdr
.venv/bin/python benchmarks/bench_fold.py --workdir "$RUNS/car_asym_seed1" --setting no_scene_cues_car_asym_seed1 \
    --checkpoint "$RUNS/car_asym_seed1/results/models/car/vpdr/stage1.pt" --out "${REC}fold.csv" --append
# 27. the paper's ablations on the front/back-distinct cars of step 26, run seeds 0 and 1: full (a plain
#     2000-step run; seed 1 is car_asym_seed1's stage 1, scored), NoProb, NoDepth, NoAug, one thread each
#     (the recorded rows ran two at a time), each scored by the bench protocol
ASYM=(.venv/bin/python benchmarks/bench_stage1_levers.py --workdir "$RUNS/car_asym" --steps 2000 --configfile
      config.yaml config/learn.yaml "$RUNS/no_scene_cues.yaml" "$RUNS/asym.yaml" "$RUNS/full_oracle.yaml"
      --out "${REC}stage1_levers.csv" --append)
mkdir -p "$RUNS/car_asym/levers/car_asym_full_seed1"
cp "$RUNS/car_asym_seed1/results/models/car/vpdr/stage1.pt" "$RUNS/car_asym/levers/car_asym_full_seed1/"
cp "$RUNS/car_asym_seed1/results/models/car/vpdr/stage1_losses.csv" "$RUNS/car_asym/levers/car_asym_full_seed1/losses.csv"
OMP_NUM_THREADS=1 "${ASYM[@]}" --seed 1 --setting car_asym_full_seed1 --score-only
asym_ablations() {  # asym_ablations SEED: the four settings trained with run seed SEED, then scored
    local s=$1 n SET
    for n in full full_noprob full_nodepth noaug; do
        case $n in
            full) SET=() ;;
            full_noprob) SET=(train.prob=false) ;;
            full_nodepth) SET=(model.depth_branch=false) ;;
            noaug) SET=(augment.enabled=false) ;;
        esac
        [ "$n$s" = full1 ] && continue
        OMP_NUM_THREADS=1 "${ASYM[@]}" --set "${SET[@]}" --seed "$s" --setting "car_asym_${n}_seed$s"
    done
    asym_score "$s"
}
asym_score() {  # asym_score SEED: score the four runs (NoProb's AP with random confidences, as the paper)
    local s=$1 n C
    for n in full full_noprob full_nodepth noaug; do
        C=(); [ $n = full_noprob ] && C=(--vpdr-confidence random)
        python_bench --workdir "$RUNS/car_asym" --setting "no_scene_cues_car_asym_ablation_${n}_seed$s" \
            --methods vpdr --vpdr-checkpoint "$RUNS/car_asym/levers/car_asym_${n}_seed$s/stage1.pt" "${C[@]}"
    done
}
for s in 0 1; do asym_ablations $s; done
#     and the same cars trained on their own COLMAP reconstructions (as step 23; run seed 0, a plain run),
#     VPNet + aligned and supervised on the same frames (step 18's VP overlays)
A=("${SMK[@]}" "$ROOT/$RUNS/no_scene_cues.yaml" "$ROOT/$RUNS/asym.yaml" "$ROOT/$RUNS/recon_full.yaml")
mkdir -p "$RUNS/car_asym_recon"
cp -al "$RUNS/car_asym/resources" "$RUNS/car_asym_recon/"
"${A[@]}" --rerun-triggers mtime --directory "$RUNS/car_asym_recon" results/models/car/vpdr/stage1.pt
"${A[@]}" "${VP[@]}" --rerun-triggers mtime --directory "$RUNS/car_asym_recon" \
    results/models/car/vpnet_aligned/model.pt results/models/car/vpnet_supervised/model.pt
python_bench --workdir "$RUNS/car_asym_recon" --setting no_scene_cues_car_asym_recon
.venv/bin/python benchmarks/bench_alignment.py --workdir "$RUNS/car_asym_recon" --categories car \
    --out "${REC}alignment_car_asym_recon.csv"
.venv/bin/python benchmarks/bench_fold.py --workdir "$RUNS/car_asym_recon" --setting no_scene_cues_car_asym_recon \
    --checkpoint "$RUNS/car_asym_recon/results/models/car/vpdr/stage1.pt" --out "${REC}fold.csv" --append
#     and VpDR-Net on the same reconstructions with run seed 1 (a plain run, one thread)
mkdir -p "$RUNS/car_asym_recon_seed1/results"
cp -al "$RUNS/car_asym_recon/resources" "$RUNS/car_asym_recon_seed1/"
for d in stores clouds reconstruction frames; do cp -al "$RUNS/car_asym_recon/results/$d" "$RUNS/car_asym_recon_seed1/results/"; done
"${A[@]}" --config seed=1 --rerun-triggers mtime --allowed-rules train_stage1 -j1 --directory "$RUNS/car_asym_recon_seed1" \
    results/models/car/vpdr/stage1.pt
python_bench --workdir "$RUNS/car_asym_recon_seed1" --setting no_scene_cues_car_asym_recon_seed1 --methods vpdr
.venv/bin/python benchmarks/bench_fold.py --workdir "$RUNS/car_asym_recon_seed1" \
    --setting no_scene_cues_car_asym_recon_seed1 --out "${REC}fold.csv" --append \
    --checkpoint "$RUNS/car_asym_recon_seed1/results/models/car/vpdr/stage1.pt"
#     and 60 training videos of the same cars (seq000-059, the first 34 those above; held-out seq060-063),
#     VpDR-Net's full setting as a plain run, run seed 0
mkdir -p "$RUNS/car_asym_seq60/results"
cp -al "$RUNS/car_asym/resources" "$RUNS/car_asym_seq60/"
cp -al "$RUNS/car_asym/results/stores" "$RUNS/car_asym/results/oracle_clouds" "$RUNS/car_asym_seq60/results/"
rm -r "$RUNS/car_asym_seq60/resources/synth/car/validation_single"   # made for the 30-video run's instances
D60=(resources/synth/car/testset); for i in 60 61 62 63; do D60+=("resources/synth/car/sequences/seq0$i"); done
"${SMK[@]}" "$ROOT/$RUNS/no_scene_cues.yaml" "$ROOT/$RUNS/asym.yaml" "$ROOT/$RUNS/full_oracle.yaml" "$ROOT/$RUNS/seq60.yaml" \
    --directory "$RUNS/car_asym_seq60" "${D60[@]}" results/models/car/vpdr/stage1.pt --rerun-triggers mtime
python_bench --workdir "$RUNS/car_asym_seq60" --setting no_scene_cues_car_asym_seq60 --methods vpdr
.venv/bin/python benchmarks/bench_fold.py --workdir "$RUNS/car_asym_seq60" --setting no_scene_cues_car_asym_seq60 \
    --checkpoint "$RUNS/car_asym_seq60/results/models/car/vpdr/stage1.pt" --out "${REC}fold.csv" --append
# 28. the same ablations with run seeds 2, 3 and 4 (five seeds in all), and each ablation against full
#     paired by seed (bench_ablation_seeds.py: mean difference, 90% Student-t interval, one-sided p),
#     for these cars and for step 21's chairs (two seeds; chair full seed 1 is step 20's plain run,
#     scored as no_scene_cues_chair_rerun_e_C)
for s in 2 3 4; do asym_ablations $s; done
.venv/bin/python benchmarks/bench_ablation_seeds.py --rows "$OUT" --prefix no_scene_cues_car_asym_ablation_ \
    --category car --out "${REC}ablation_seeds_car_asym.csv"
.venv/bin/python benchmarks/bench_ablation_seeds.py --rows "$OUT" --prefix no_scene_cues_chair_ablation_ \
    --category chair --row full:1=no_scene_cues_chair_rerun_e_C --out "${REC}ablation_seeds_chair.csv"
#     and step 14-15's ablations on the shipped cars (full = plus_jitters_warp_store_depth, NoAug =
#     plus_jitters; seeds 0-2 of full and NoAug, 0 and 2 of NoProb and NoDepth), scored under the names below
.venv/bin/python benchmarks/bench_ablation_seeds.py --rows "$OUT" --prefix no_scene_cues_ablation_ --category car \
    --row full:0=no_scene_cues_stage1_fit_jitters_warp_store_depth noaug:0=no_scene_cues_stage1_fit_jitters \
    noaug:1=no_scene_cues_ablation_plus_jitters_seed1 noaug:2=no_scene_cues_ablation_plus_jitters_seed2 \
    full_nodepth:0=no_scene_cues_ablation_full_nodepth full_noprob:0=no_scene_cues_ablation_full_noprob \
    --out "${REC}ablation_seeds_car.csv"
# 29. run seeds 5, 6 and 7 of the same ablations (eight in all: what step 28's spread asks for), every
#     ablation run of seeds 0-4 scored again with the AP columns (the same protocol: the other columns
#     agree to 1e-5 deg, float32 sums with another thread count; recorded: the AP columns merged into
#     the earlier rows), and the paired comparison over the eight seeds, AP of the confidences included
for s in 5 6 7; do asym_ablations $s; done
for s in 0 1 2 3 4; do asym_score $s; done
.venv/bin/python benchmarks/bench_ablation_seeds.py --rows "$OUT" --prefix no_scene_cues_car_asym_ablation_ \
    --category car --out "${REC}ablation_seeds_car_asym.csv"
# 30. the confidences' rank correlation with the errors (the bench's *_rho_* columns) for the 32 runs of
#     steps 27-29, NoProb's random scores now drawn per run seed (recorded: the rho and AP columns merged into
#     the rows; the other columns agree to 3e-5 deg), compared over the eight seeds as a family of its own;
#     VPNet (+ aligned, supervised) on the 60 videos of step 27, and with run seed 1 on the 30 videos'
#     oracle stores and reconstructions (same alignment, same frames)
for s in 0 1 2 3 4 5 6 7; do asym_score $s; done
.venv/bin/python benchmarks/bench_ablation_seeds.py --rows "$OUT" --prefix no_scene_cues_car_asym_ablation_ \
    --category car --out "${REC}ablation_seeds_car_asym.csv"
.venv/bin/python benchmarks/bench_ablation_seeds.py --rows "$OUT" --prefix no_scene_cues_car_asym_ablation_ \
    --category car --metrics rank --out "${REC}ablation_seeds_car_asym_rank.csv"
VPT=(results/models/car/vpnet_aligned/model.pt results/models/car/vpnet_supervised/model.pt)
"${SMK[@]}" "$ROOT/$RUNS/no_scene_cues.yaml" "$ROOT/$RUNS/asym.yaml" "$ROOT/$RUNS/seq60.yaml" "${VP[@]}" \
    --rerun-triggers mtime --directory "$RUNS/car_asym_seq60" "${VPT[@]}"
python_bench --workdir "$RUNS/car_asym_seq60" --setting no_scene_cues_car_asym_seq60 --methods vpnet_aligned vpnet_supervised
.venv/bin/python benchmarks/bench_alignment.py --workdir "$RUNS/car_asym_seq60" --categories car \
    --out "${REC}alignment_car_asym_seq60.csv"
for src in car_asym car_asym_recon; do
    mkdir -p "$RUNS/${src}_vpnet_seed1/results"
    cp -al "$RUNS/$src/resources" "$RUNS/${src}_vpnet_seed1/"
    for d in stores oracle_clouds clouds reconstruction frames alignment; do
        [ -e "$RUNS/$src/results/$d" ] && cp -al "$RUNS/$src/results/$d" "$RUNS/${src}_vpnet_seed1/results/"
    done
    O=(); [ $src = car_asym_recon ] && O=("$ROOT/$RUNS/recon_full.yaml")
    "${SMK[@]}" "$ROOT/$RUNS/no_scene_cues.yaml" "$ROOT/$RUNS/asym.yaml" "${O[@]}" "${VP[@]}" --config seed=1 \
        --allowed-rules train_vpnet --rerun-triggers mtime --directory "$RUNS/${src}_vpnet_seed1" -- "${VPT[@]}"
    python_bench --workdir "$RUNS/${src}_vpnet_seed1" --setting "no_scene_cues_${src}_vpnet_seed1" \
        --methods vpnet_aligned vpnet_supervised --n-train 30 --metric 0
done
# 31. step 21's chair ablations trained again (run seeds 0 and 1, one thread each, two at a time, on step
#     17's data rendered again from the same configs) and scored with the confidence columns (AP, rho;
#     NoProb by random scores); the runs do not reproduce step 21's (another float path), so they are
#     recorded as runs of their own, and compared over their two seeds
chair_rerun() {   # chair_rerun VARIANT SEED OVERRIDES...: one plain 2000-step stage 1 on one thread, then scored
    local v=$1 s=$2; shift 2
    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_stage1_levers.py --workdir "$RUNS/no_scene_cues_chair" \
        --category chair --steps 2000 --configfile config.yaml config/learn.yaml "$RUNS/no_scene_cues.yaml" \
        "$RUNS/chairs.yaml" --out "${REC}stage1_levers.csv" --append --set "$@" --seed "$s" \
        --setting "chair_rerun_${v}_seed$s"
    python_chair --setting "no_scene_cues_chair_rerun_ablation_${v}_seed$s" --methods vpdr \
        --vpdr-checkpoint "$RUNS/no_scene_cues_chair/levers/chair_rerun_${v}_seed$s/stage1.pt"
}
for s in 0 1; do
    for v in full full_noprob full_nodepth noaug; do
        case $v in
            full) SET=("${FULL[@]}") ;;
            full_noprob) SET=("${FULL[@]}" train.prob=false) ;;
            full_nodepth) SET=("${FULL[@]}" model.depth_branch=false) ;;
            noaug) SET=("${BASE[@]}" augment.enabled=false "${NOBG[@]}") ;;
        esac
        chair_rerun $v $s "${SET[@]}"
    done
done
.venv/bin/python benchmarks/bench_ablation_seeds.py --rows "$OUT" --prefix no_scene_cues_chair_rerun_ablation_ \
    --category chair --out "${REC}ablation_seeds_chair_rerun.csv"
.venv/bin/python benchmarks/bench_ablation_seeds.py --rows "$OUT" --prefix no_scene_cues_chair_rerun_ablation_ \
    --category chair --metrics rank --out "${REC}ablation_seeds_chair_rerun_rank.csv"
# 32. VPNet + aligned with run seeds 2, 3 and 4 on the front / back-distinct cars' 30 oracle-store videos
#     (step 30's setup: the same stores, alignment and frames), and VpDR-Net's eight plain runs (step 29's
#     full ablation rows) against VPNet + aligned's five (unpaired, Welch)
for s in 2 3 4; do
    mkdir -p "$RUNS/car_asym_vpnet_seed$s/results"
    cp -al "$RUNS/car_asym/resources" "$RUNS/car_asym_vpnet_seed$s/"
    for d in stores oracle_clouds alignment; do cp -al "$RUNS/car_asym/results/$d" "$RUNS/car_asym_vpnet_seed$s/results/"; done
    "${SMK[@]}" "$ROOT/$RUNS/no_scene_cues.yaml" "$ROOT/$RUNS/asym.yaml" "${VP[@]}" --config seed=$s \
        --allowed-rules train_vpnet --rerun-triggers mtime --directory "$RUNS/car_asym_vpnet_seed$s" -- "${VPT[0]}"
    python_bench --workdir "$RUNS/car_asym_vpnet_seed$s" --setting "no_scene_cues_car_asym_vpnet_seed$s" \
        --methods vpnet_aligned --n-train 30 --metric 0
done
.venv/bin/python benchmarks/bench_method_seeds.py --rows "$OUT" --category car \
    --vpdr no_scene_cues_car_asym_ablation_full_seed{0,1,2,3,4,5,6,7} \
    --baseline no_scene_cues_car_asym no_scene_cues_car_asym_vpnet_seed{1,2,3,4} --out "${REC}method_seeds_car_asym.csv"
#     chairs (step 31's data): VPNet + aligned (step 18's settings, one alignment for every seed) with run
#     seeds 0-4, VpDR-Net's full setting as plain runs with seeds 2-5 beside step 31's 0 and 1, and the two
#     compared over their runs: all six, and the five that fit (seed 3's training frames stay at 36 deg)
for s in 0 1 2 3 4; do
    mkdir -p "$RUNS/no_scene_cues_chair_vpnet_seed$s/results"
    cp -al "$RUNS/no_scene_cues_chair/resources" "$RUNS/no_scene_cues_chair_vpnet_seed$s/"
    for d in stores oracle_clouds; do
        cp -al "$RUNS/no_scene_cues_chair/results/$d" "$RUNS/no_scene_cues_chair_vpnet_seed$s/results/"
    done
    [ $s -gt 0 ] && cp -al "$RUNS/no_scene_cues_chair_vpnet_seed0/results/alignment" "$RUNS/no_scene_cues_chair_vpnet_seed$s/results/"
    "${SMK[@]}" "$ROOT/$RUNS/no_scene_cues.yaml" "$ROOT/$RUNS/chairs.yaml" "${VP[@]}" --config seed=$s \
        --allowed-rules align_sequences train_vpnet --rerun-triggers mtime \
        --directory "$RUNS/no_scene_cues_chair_vpnet_seed$s" -- results/models/chair/vpnet_aligned/model.pt
    .venv/bin/python benchmarks/bench_generalization.py --categories chair --out "$OUT" --append \
        --workdir "$RUNS/no_scene_cues_chair_vpnet_seed$s" --setting "no_scene_cues_chair_rerun_vpnet_seed$s" \
        --methods vpnet_aligned --n-train 30 --metric 1
done
for s in 2 3 4 5; do chair_rerun full $s "${FULL[@]}"; done
V=no_scene_cues_chair_rerun_ablation_full_seed
B=no_scene_cues_chair_rerun_vpnet_seed
.venv/bin/python benchmarks/bench_method_seeds.py --rows "$OUT" --category chair --vpdr "$V"{0,1,2,3,4,5} \
    --baseline "$B"{0,1,2,3,4} --out "${REC}method_seeds_chair_rerun.csv"
.venv/bin/python benchmarks/bench_method_seeds.py --rows "$OUT" --category chair --vpdr "$V"{0,1,2,4,5} \
    --baseline "$B"{0,1,2,3,4} --out "${REC}method_seeds_chair_rerun_fit.csv"
