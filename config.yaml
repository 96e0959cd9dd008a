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
  chair:              # LDOS stand-in: RGBD scans -> RGBD tracking
    modality: rgbd
    n_train_sequences: 3
    n_heldout_sequences: 1
    n_test_images: 16

synth: {}
