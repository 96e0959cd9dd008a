$schema: "https://json-schema.org/draft/2020-12/schema"
description: >
  vpdr configuration (config.yaml and the presets in config/). Every key is listed here with its
  type and default; an unknown key or a wrong type stops the run before any job starts.
type: object
additionalProperties: false
required: [data, seed, categories]
properties:
  replace_workflow_config:
    type: boolean
    description: "This config is complete on its own: given with --configfile, it replaces the workflow's config.yaml (the toy demo in the repository; a run folder's own with --directory) instead of being merged into it key by key, as snakemake --replace-workflow-config does. Read by the Snakefile before config.yaml; `vpdr init-config` sets it."
    default: false
  seed:
    type: integer
    description: Seed of every random draw (data generation, training, evaluation).
    default: 0
  training_stores:
    type: string
    enum: [recon, oracle]
    description: "Stores the networks train on: 'recon' (reconstructed, the paper's setting) or 'oracle' (the generator's ground truth in a random per-sequence gauge; synthetic data only)."
    default: recon
  ablations:
    type: array
    items:
      type: string
      enum: [noprob, nodepth, noaug, chamfer]
    uniqueItems: true
    description: "VpDR-Net ablations to train and evaluate (tables 3 and A): noprob, nodepth, noaug, chamfer."
    default: [noprob, nodepth, noaug, chamfer]
  data:
    type: object
    additionalProperties: false
    description: Where the input sequences come from.
    properties:
      source:
        type: string
        enum: [synthetic, folder]
        description: "'synthetic' renders the toy categories; 'folder' reads <root>/<category>/<sequence>/."
        default: synthetic
      root:
        type: [string, "null"]
        description: Folder of the user's sequences (source 'folder' only).
        default: null
      layout:
        type: string
        enum: [auto, project, image_folder, 7scenes, middlebury, nerfstudio, co3d]
        description: "Layout of each sequence folder under root (source 'folder' only): 'auto' detects it per sequence; 'project' is used in place, any other is converted by the ingest rule into resources/ingested/ (reference poses, when the capture has them, go to its ground_truth/ folder for the quality report only)."
        default: auto
    required: [source]
  categories:
    type: object
    description: One entry per object category, keyed by its name (e.g. car, chair).
    minProperties: 1
    propertyNames:
      pattern: "^[a-z][a-z0-9_]*$"
    additionalProperties:
      type: object
      additionalProperties: false
      required: [modality, n_train_sequences, n_heldout_sequences, n_test_images]
      properties:
        modality:
          type: string
          enum: [rgb, rgbd]
          description: "rgb: COLMAP SfM + multi-view depth (scale unknown); rgbd: RGBD tracking + sensor depth (metres)."
        n_train_sequences:
          type: integer
          minimum: 1
          description: Sequences used for training (the first ones, in name order).
        n_heldout_sequences:
          type: integer
          minimum: 0
          description: Sequences kept out of training for the held-out-sequence test set (LDOS/FrC protocol).
        n_test_images:
          type: integer
          minimum: 0
          description: Single images of unseen instances in the Pascal3D-style test set (synthetic data only).
        testset:
          type: [string, "null"]
          description: "Folder of the category's single-image test set of the user's own (data.source 'folder'; `vpdr init-config` records <data.root>/<category>/testset/, which is never a sequence). null: none."
          default: null
        synth:
          type: object
          description: "Overrides of the synth: section for this category (e.g. more frames for RGBD tracking)."
          default: {}
$defs: {}
