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
    n_train_sequences: 2
    n_heldout_sequences: 1
    n_test_images: 16
    synth:
      max_step_deg: 0   # SfM copes with 12-15 degree steps: keep n_frames
  chair:              # LDOS stand-in: RGBD scans -> RGBD tracking
    modality: rgbd
    n_train_sequences: 2
    n_heldout_sequences: 1
    n_test_images: 16   # (synth.max_step_deg keeps RGBD steps <= 5 degrees: more frames)

training_stores: recon   # train on reconstructions ('oracle': the generator's ground truth)
ablations: [noprob, nodepth, noaug, chamfer]

synth:
  n_frames: [24, 30]
  test_instances: 4

frames:
  max_frames: 80   # keep every frame of the toy sequences (RGBD tracking wants <= 5 degree steps)

model:              # a small VpDR-Net (the paper's ResNet-50 is config/paper.yaml)
  base_width: 8
  hc_channels: 32
  vp_channels: [32, 64, 64]
  depth_channels: [16, 8]
  pcl_width: 64
  n_support: 256
  pcl_points_train: [200, 800]
  pcl_points_test: 800

train:
  steps: 300
  steps_stage2: 100
  batch_size: 4
  augment_warmup: 150
  checkpoint_every: 100
  plateau_window: 25
  decay_last: 0.2     # the last 20% of the steps at a tenth of the learning rate

baselines:
  steps: 200
  plateau_window: 25

evaluate:
  frames_per_sequence: 20
  mc_passes: 10
