# Larger synthetic run for meaningful accuracy tables: every table, a few hours on 2 CPU cores.
#   snakemake -j2 --configfile config/bench.yaml results/tables/posest.csv
# Overlays config.yaml (keys given here replace the toy values).
categories:
  car:
    modality: rgb
    n_train_sequences: 16
    n_heldout_sequences: 4
    n_test_images: 100
  chair:
    modality: rgbd
    n_train_sequences: 16
    n_heldout_sequences: 4
    n_test_images: 100

synth:
  n_frames: [36, 48]
  test_instances: 20

frames:
  max_frames: 48

train:
  steps: 4000
  steps_stage2: 1000
  augment_warmup: 1000
  checkpoint_every: 250
  batch_size: 8

baselines:
  steps: 3000

evaluate:
  frames_per_sequence: 50
  mc_passes: 70
