# Larger synthetic run for meaningful accuracy tables: every table, a few hours on 2 CPU cores.
#   snakemake -j2 --configfile config/bench.yaml results/tables/posest.csv
# Overlays config.yaml (keys given here replace the toy values).
# Sized from measurements on 2 cores (2026-12-15): 40 sequences reconstructed in ~30 min wall;
# a training step at batch 8 takes 0.24 s (stage 1 with augmentation, benchmarks/bench_train.py),
# a VPNet step at batch 16 ~0.5 s. The earlier sizes (16+4 sequences, 4000 stage-1 steps, 3000
# baseline steps) added up to ~6 h; these to ~3.5 h: 30 sequences (~25 min), 8 stage-1 runs
# (4 variants x 2 categories, ~12 min each), 5 baselines (~13 min each), stage 2 and evaluation.
categories:
  car:
    modality: rgb
    n_train_sequences: 12
    n_heldout_sequences: 3
    n_test_images: 100
  chair:
    modality: rgbd
    n_train_sequences: 12
    n_heldout_sequences: 3
    n_test_images: 100

model:
  # Phi_pcl's support points. The toy's 256 caps VIoU (30^3 grid) far below what the retrieval
  # baseline's 3e4-point clouds reach: a *perfect* 256-point subsample of a GT cloud scores VIoU
  # 0.13-0.15, 1000 points 0.40-0.44, 10000 points 0.92 (bench GT clouds, 2026-12-15).
  # The 2026-12-15 bench run still had 256 (mVIoU 0.010 / 0.017 vs retrieval 0.065 / 0.063).
  n_support: 2000

synth:
  n_frames: [36, 48]
  test_instances: 20

frames:
  max_frames: 48

train:
  steps: 2500
  steps_stage2: 600
  augment_warmup: 600
  checkpoint_every: 250
  batch_size: 8

baselines:
  steps: 1500

evaluate:
  frames_per_sequence: 50
  mc_passes: 70
