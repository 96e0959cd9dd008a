# The paper's settings (ResNet-50 trunk at 240x320, M = 10^4 support points); needs a GPU.
#   snakemake -j1 --configfile config/paper.yaml results/tables/posest.csv
# Point data.root at real captures (data.source: folder) to train on your own videos.
categories:
  car:
    modality: rgb
    n_train_sequences: 40
    n_heldout_sequences: 5
    n_test_images: 500
  chair:
    modality: rgbd
    n_train_sequences: 40
    n_heldout_sequences: 10
    n_test_images: 500

synth:
  n_frames: [60, 80]
  test_instances: 50
  test_height: 240
  test_width: 320
  test_focal: 500.0

frames:
  max_frames: 100

model:
  height: 240
  width: 320
  base_width: 64
  blocks: [3, 4, 6]
  hc_channels: 256
  vp_channels: [256, 512, 512]
  depth_channels: [128, 64]
  pcl_width: 512
  n_support: 10000
  pcl_points_train: [1000, 10000]
  pcl_points_test: 10000

train:
  steps: 60000
  steps_stage2: 20000
  batch_size: 16
  lr: 0.01
  augment_warmup: 10000
  checkpoint_every: 1000

baselines:
  steps: 40000
  batch_size: 64
  vpnet_head: linear   # the paper's VPNet: ResNet-50 fine-tuned whole, its classifier replaced

evaluate:
  frames_per_sequence: 50
  mc_passes: 70
