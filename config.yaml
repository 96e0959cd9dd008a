# vpdr toy demo: the default config (minutes on 2 CPU cores; what CI runs).
# Every key is documented in workflow/schemas/config.schema.yaml. Larger presets:
#   snakemake -j2 --configfile config/bench.yaml ...   (synthetic, every table, a few hours on CPU)
#   snakemake -j1 --configfile config/paper.yaml ...   (the paper's settings, GPU)
seed: 0

data:
  source: synthetic   # or 'folder' with root: /path/to/<category>/<sequence>/
  root: null

categories:
  car:                # FreiburgCars stand-in: RGB walk-around videos -> COLMAP
    modality: rgb
    n_train_sequences: 3
    n_heldout_sequences: 1
    n_test_images: 16
    synth:
      max_step_deg: 0   # SfM copes with 12-15 degree steps: keep n_frames
  chair:              # LDOS stand-in: RGBD scans -> RGBD tracking
    modality: rgbd
    n_train_sequences: 3
    n_heldout_sequences: 1
    n_test_images: 16   # (synth.max_step_deg keeps RGBD steps <= 5 degrees: more frames)

training_stores: recon   # train on reconstructions ('oracle': the generator's ground truth)
ablations: [noprob, nodepth, noaug, chamfer]

synth:
  n_frames: [24, 30]
  test_instances: 4

frames:
  max_frames: 30

train:
  steps: 150
  steps_stage2: 60
  augment_warmup: 75
  checkpoint_every: 50

baselines:
  steps: 100

evaluate:
  frames_per_sequence: 20
  mc_passes: 10
