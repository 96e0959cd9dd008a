# Config validation, sequence lists and input functions shared by all rules.
import functools
import os
from pathlib import Path

from snakemake.exceptions import WorkflowError
from snakemake.utils import validate

from vpdr.init_config import category_sequences, folder_config_error
from vpdr.workflow import config_errors

# Jobs inherit this environment. Snakemake sets OMP_NUM_THREADS to a job's `threads:`; a passive
# OpenMP wait policy keeps idle torch/Open3D threads from spinning, which made training up to 10x
# slower on a loaded 2-core machine (measured in the issue-4 work).
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

CONFIG_SCHEMA = workflow.source_path("../schemas/config.schema.yaml")

try:
    validate(config, schema="../schemas/config.schema.yaml")
except WorkflowError:
    # Name the offending key (Snakemake's message shows the whole config instead).
    errors = config_errors(config, CONFIG_SCHEMA)
    if any(e.startswith("(top level):") and "required property" in e for e in errors):
        # e.g. --directory RUN with a partial --configfile: RUN has no config.yaml to complete it
        errors.append(
            "a config file of your own must be complete (`vpdr init-config DATA_ROOT --out FILE` "
            f"writes one); the default config is config.yaml in the working directory {os.getcwd()}"
        )
    raise WorkflowError(
        "invalid config (see workflow/schemas/config.schema.yaml):\n  " + "\n  ".join(errors)
    ) from None

# Before any job: every category of a user's folder config has its folder (a category merged in
# from the toy config.yaml under --configfile has none; the message says both ways out).
_folder_error = folder_config_error(config)
if _folder_error:
    raise WorkflowError(_folder_error)


wildcard_constraints:
    category="[a-z][a-z0-9_]*",
    sequence="[A-Za-z0-9][A-Za-z0-9_.-]*",
    variant="vpdr|noprob|nodepth|noaug|chamfer",
    supervision="aligned|supervised",


SYNTH = "resources/synth"
CATEGORIES = list(config["categories"])


def category_config(category):
    return config["categories"][category]


def synth_sequences(category):
    """Synthetic sequence names: train sequences then held-out ones."""
    c = category_config(category)
    n = c["n_train_sequences"] + c["n_heldout_sequences"]
    return [f"seq{i:03d}" for i in range(n)]


def folder_sequences(category):
    """Sequences of a user's data folder: <root>/<category>/<sequence>/ (not testset/)."""
    return category_sequences(config["data"]["root"], category)


def sequences(category):
    if config["data"]["source"] == "synthetic":
        return synth_sequences(category)
    return folder_sequences(category)


def train_sequences(category):
    return sequences(category)[: category_config(category)["n_train_sequences"]]


def heldout_sequences(category):
    return sequences(category)[category_config(category)["n_train_sequences"] :]


def sequence_index(wildcards):
    """Index of a synthetic sequence, from its name seqNNN (no list rebuilt per job)."""
    return int(wildcards.sequence.removeprefix("seq"))


INGESTED = "resources/ingested"


def user_sequence_dir(wildcards):
    """The user's own folder of a sequence: <data.root>/<category>/<sequence>."""
    return str(Path(config["data"]["root"]) / wildcards.category / wildcards.sequence)


@functools.cache
def sequence_layout(category, sequence):
    """Layout of a user's sequence folder: data.layout, or detected per sequence.

    An undetectable folder counts as needing ingest: the ingest job then records the reason (naming
    the folder and the layouts it knows) for the quality report, and the other sequences go on.
    """
    layout = config["data"].get("layout", "auto")
    if layout != "auto":
        return layout
    from vpdr.ingest import detect_layout

    try:
        return detect_layout(Path(config["data"]["root"]) / category / sequence)
    except ValueError:
        return "unknown"


def needs_ingest(wildcards):
    return config["data"]["source"] == "folder" and sequence_layout(
        wildcards.category, wildcards.sequence) != "project"


def sequence_dir(wildcards):
    """Input folder of a sequence: synthetic, the user's own (project layout, used in place), or
    the user's capture converted by the ingest rule."""
    if config["data"]["source"] == "synthetic":
        return f"{SYNTH}/{wildcards.category}/sequences/{wildcards.sequence}"
    if needs_ingest(wildcards):
        return f"{INGESTED}/{wildcards.category}/sequences/{wildcards.sequence}"
    return user_sequence_dir(wildcards)


def ingest_layout(wildcards):
    layout = sequence_layout(wildcards.category, wildcards.sequence)
    return None if layout == "unknown" else layout


def ground_truth_dir(wildcards):
    return f"{SYNTH}/{wildcards.category}/ground_truth/{wildcards.sequence}"


def synth_config(wildcards):
    """The synth: section with the category's own overrides."""
    return {**config["synth"], **category_config(wildcards.category).get("synth", {})}


def n_test_images(wildcards):
    return category_config(wildcards.category)["n_test_images"]


def modality(wildcards):
    return category_config(wildcards.category)["modality"]


def oracle_stores(category):
    return [f"results/stores/oracle/{category}/{s}.zarr" for s in sequences(category)]


def has_ground_truth():
    return config["data"]["source"] == "synthetic"


def reconstruct_inputs(wildcards):
    return {"frames": f"results/frames/{wildcards.category}/{wildcards.sequence}",
            "sequence": sequence_dir(wildcards)}


def assess_inputs(wildcards):
    """The store, and ground truth to measure it against: the generator's, or the reference poses
    that came with a user's capture (ingested; for the quality report only, never for training)."""
    inputs = {"store": f"results/stores/recon/{wildcards.category}/{wildcards.sequence}.zarr"}
    if has_ground_truth():
        inputs["ground_truth"] = ground_truth_dir(wildcards)
    elif needs_ingest(wildcards):
        inputs["ground_truth"] = f"{INGESTED}/{wildcards.category}/ground_truth/{wildcards.sequence}"
    return inputs


def fuse_inputs(wildcards):
    # the cloud's accuracy needs the generator's mesh: synthetic ground truth only
    inputs = {"store": f"results/stores/recon/{wildcards.category}/{wildcards.sequence}.zarr"}
    if has_ground_truth():
        inputs["ground_truth"] = ground_truth_dir(wildcards)
    return inputs


def quality_files():
    return [f"results/reconstruction/{c}/{s}.json" for c in CATEGORIES for s in sequences(c)]


# --- training ---------------------------------------------------------------------------------
# Ablations of the paper (table 3, table A) as overrides of config sections.
VARIANTS = {
    "vpdr": {},
    "noprob": {"train": {"prob": False}},
    "nodepth": {"model": {"depth_branch": False}},
    "noaug": {"augment": {"enabled": False}},
    "chamfer": {"train": {"pcl_loss": "chamfer"}},
}


def _variant_section(wildcards, section):
    return {**config[section], **VARIANTS[wildcards.variant].get(section, {})}


def variant_model(wildcards):
    return _variant_section(wildcards, "model")


def variant_train(wildcards):
    return _variant_section(wildcards, "train")


def variant_augment(wildcards):
    return _variant_section(wildcards, "augment")


def store_path(category, sequence):
    return f"results/stores/{config['training_stores']}/{category}/{sequence}.zarr"


# train: keys that say how training frames become network inputs (vpdr.train.stage1.VIEW_FIELDS,
# repeated here so that building the DAG does not import torch); the baselines train on these views.
VIEW_KEYS = ("object_crop", "crop_margin", "crop_scale_jitter", "crop_centre_jitter", "background_other",
             "background_texture", "background_flat", "mask_threshold", "dolly_probability", "dolly_range")


def training_views():
    """The train: section's view options (params of the baselines' rules: changing the schedule
    does not retrain them)."""
    return {k: config["train"][k] for k in VIEW_KEYS if k in config["train"]}


def views_need_clouds():
    """Object crops and background replacement locate the object with the fused clouds."""
    t = config["train"]
    return bool(t.get("object_crop", False)) or sum(
        t.get(k, 0.0) for k in ("background_other", "background_texture", "background_flat")) > 0


def training_inputs(wildcards):
    """The training sequences' stores, for reconstructions their quality verdicts, and their fused
    clouds when the training views need them."""
    c = wildcards.category
    inputs = {"stores": [store_path(c, s) for s in train_sequences(c)]}
    if config["training_stores"] == "recon":
        inputs["quality"] = [f"results/reconstruction/{c}/{s}.json" for s in train_sequences(c)]
    if views_need_clouds():
        inputs["clouds"] = train_clouds(c)
    return inputs


def train_clouds(category):
    """The training sequences' fused clouds, in the training stores' frames (oracle stores have their
    own gauge: their clouds are fused from them)."""
    root = "results/clouds" if config["training_stores"] == "recon" else "results/oracle_clouds"
    return [f"{root}/{category}/{s}.ply" for s in train_sequences(category)]


def stage2_inputs(wildcards):
    stage1 = "vpdr" if wildcards.variant == "chamfer" else wildcards.variant
    return {**training_inputs(wildcards), "clouds": train_clouds(wildcards.category),
            "stage1": f"results/models/{wildcards.category}/{stage1}/stage1.pt"}


def alignment_inputs(wildcards):
    return {**training_inputs(wildcards), "clouds": train_clouds(wildcards.category)}


def vpnet_inputs(wildcards):
    inputs = training_inputs(wildcards)
    if wildcards.supervision == "aligned":
        inputs["alignment"] = f"results/alignment/{wildcards.category}.json"
    else:
        if not has_ground_truth():
            raise WorkflowError("VPNet fully supervised needs ground-truth poses (synthetic data only)")
        inputs["ground_truth"] = [f"{SYNTH}/{wildcards.category}/ground_truth/{s}"
                                  for s in train_sequences(wildcards.category)]
    return inputs


def evaluation_inputs(wildcards):
    c = wildcards.category
    m = f"results/models/{c}"
    inputs = {**training_inputs(wildcards), "clouds": train_clouds(c), "vpdr": f"{m}/vpdr/stage2.pt",
              "vpnet_aligned": f"{m}/vpnet_aligned/model.pt"}
    for a in config["ablations"]:
        inputs[a] = f"{m}/{a}/stage2.pt" if a == "chamfer" else f"{m}/{a}/stage1.pt"
    if has_ground_truth():
        inputs["vpnet_supervised"] = f"{m}/vpnet_supervised/model.pt"
        inputs["testset"] = f"{SYNTH}/{c}/testset"
        inputs["heldout_sequences"] = [f"{SYNTH}/{c}/sequences/{s}" for s in heldout_sequences(c)]
        inputs["heldout_ground_truth"] = [f"{SYNTH}/{c}/ground_truth/{s}" for s in heldout_sequences(c)]
    if category_config(c)["modality"] == "rgbd":
        inputs["berhu"] = f"{m}/berhu/model.pt"
    return inputs


def folder_testset(wildcards):
    """A user's single-image test set folder (categories.<c>.testset; data.source folder), or none.
    A relative path is relative to the working directory."""
    path = category_config(wildcards.category).get("testset")
    return path if config["data"]["source"] == "folder" and path else []


TABLES = ["results/tables/posest.csv", "results/tables/ablation.csv", "results/tables/completion.csv",
          "results/tables/depth.csv", "results/figures/depth_rms.png"]


def figure_inputs(wildcards):
    """Per category, the VpDR-Net checkpoint and test sets of `evaluate`, named <input>__<category>."""
    from types import SimpleNamespace

    inputs = {}
    for c in CATEGORIES:
        ev = evaluation_inputs(SimpleNamespace(category=c))
        for k in ("vpdr", "testset", "heldout_sequences", "heldout_ground_truth"):
            if k in ev:
                inputs[f"{k}__{c}"] = ev[k]
    return inputs


FIGURES = ["results/figures/viewpoints.png", "results/figures/depth_maps.png",
           "results/figures/completion.png"]


def all_targets():
    return ["results/reconstruction/quality.csv", *TABLES, *FIGURES]
