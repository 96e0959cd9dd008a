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
