# The learning bench: does the learned category tell the viewpoint of a new image? Overlays
# config.yaml. Cars on oracle stores (the generator's cameras in a random gauge per sequence, so
# only relative poses carry information), the levers on: object-centred training views cut with
# the fused cloud, background replacement, an ImageNet EfficientNet-Lite0 trunk at 96x128.
#   benchmarks/learn_bench.sh runs/learn    (every setting, then bench_generalization.py; README
#                                            "The learning bench")
# With --directory, name config.yaml too: --configfile config.yaml config/learn.yaml.
categories:
  car:
    modality: rgb
    n_train_sequences: 30
    n_heldout_sequences: 4
    n_test_images: 100

training_stores: oracle
ablations: []

synth:
  n_frames: [30, 36]
  test_instances: 20

frames:
  max_frames: 48

model:
  height: 96
  width: 128
  trunk: efficientnet_lite0
  hc_channels: 64
  vp_channels: [64, 128, 128]

train:
  steps: 1000
  batch_size: 8
  augment_warmup: 300
  checkpoint_every: 250
  plateau_window: 100   # config.yaml's toy 25 dropped the learning rate by step 150 here
  object_crop: true
  background_other: 0.3
  background_texture: 0.2
  background_flat: 0.1

baselines:
  steps: 1000
  plateau_window: 100
