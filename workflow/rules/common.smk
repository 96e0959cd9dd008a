# Config validation, sequence lists and input functions shared by all rules.
import os
from pathlib import Path

from snakemake.exceptions import WorkflowError
from snakemake.utils import validate

from vpdr.workflow import config_errors

CONFIG_SCHEMA = workflow.source_path("../schemas/config.schema.yaml")

try:
    validate(config, schema="../schemas/config.schema.yaml")
except WorkflowError:
    # Name the offending key (Snakemake's message shows the whole config instead).
    raise WorkflowError(
        "invalid config (see workflow/schemas/config.schema.yaml):\n  "
        + "\n  ".join(config_errors(config, CONFIG_SCHEMA))
    ) from None


wildcard_constraints:
    category="[a-z][a-z0-9_]*",
    sequence="[A-Za-z0-9][A-Za-z0-9_.-]*",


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
    """Sequences of a user's data folder: <root>/<category>/<sequence>/."""
    root = Path(config["data"]["root"]) / category
    if not root.is_dir():
        raise WorkflowError(f"data.root: no folder {root} for category {category!r}")
    return sorted(p.name for p in root.iterdir() if p.is_dir() and not p.name.startswith("."))


def sequences(category):
    if config["data"]["source"] == "synthetic":
        return synth_sequences(category)
    return folder_sequences(category)


def train_sequences(category):
    return sequences(category)[: category_config(category)["n_train_sequences"]]


def heldout_sequences(category):
    return sequences(category)[category_config(category)["n_train_sequences"] :]


def sequence_index(wildcards):
    return synth_sequences(wildcards.category).index(wildcards.sequence)


def sequence_dir(wildcards):
    """Input folder of a sequence (synthetic or the user's)."""
    if config["data"]["source"] == "synthetic":
        return f"{SYNTH}/{wildcards.category}/sequences/{wildcards.sequence}"
    return str(Path(config["data"]["root"]) / wildcards.category / wildcards.sequence)


def ground_truth_dir(wildcards):
    return f"{SYNTH}/{wildcards.category}/ground_truth/{wildcards.sequence}"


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
    inputs = {"store": f"results/stores/recon/{wildcards.category}/{wildcards.sequence}.zarr"}
    if has_ground_truth():
        inputs["ground_truth"] = ground_truth_dir(wildcards)
    return inputs


def fuse_inputs(wildcards):
    return assess_inputs(wildcards)


def quality_files():
    return [f"results/reconstruction/{c}/{s}.json" for c in CATEGORIES for s in sequences(c)]


def all_targets():
    targets = ["results/reconstruction/quality.csv"]
    for c in CATEGORIES:
        targets += oracle_stores(c)
        if config["data"]["source"] == "synthetic":
            targets.append(f"{SYNTH}/{c}/testset")
    return targets
