#!/usr/bin/env bash
# The learning bench (config/learn.yaml): one DAG run per lever setting on the same synthetic data,
# then benchmarks/bench_generalization.py collects one row per category and method.
#   benchmarks/learn_bench.sh [RUNS_DIR] [OUT_CSV]     (from the repository root; ~1 h on 2 cores)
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
# 2. the shipped defaults on the same data: the toy model on whole frames at 60x80
mkdir -p "$RUNS/default/results"
cp -r "$RUNS/levers/resources" "$RUNS/default/"
cp -r "$RUNS/levers/results/stores" "$RUNS/levers/results/oracle_clouds" "$RUNS/default/results/"
"${SMK[@]}" --directory "$RUNS/default" "${MODELS[@]}" \
    --config "model={height: 60, width: 80, trunk: resnet_variant, base_width: 8, hc_channels: 32, vp_channels: [32, 64, 64], depth_channels: [16, 8], pcl_width: 64, n_support: 256, pcl_points_train: [200, 800], pcl_points_test: 800}" \
             "train={steps: 1000, batch_size: 8, augment_warmup: 300, checkpoint_every: 250, plateau_window: 100, object_crop: false, background_other: 0.0, background_texture: 0.0, background_flat: 0.0}"
python_bench --workdir "$RUNS/default" --setting default
