# vpdr: learn a 3D object category (viewpoint, depth, point cloud) from videos alone.
# Thin on purpose: config, includes and the default target. Rules live in workflow/rules/.
from snakemake.utils import min_version

min_version("9.0")


# config.yaml of the working directory: the toy demo here, a run folder's own with --directory.
# A complete config of the user's (`vpdr init-config` writes one) with `replace_workflow_config:
# true` replaces it instead of being merged into it key by key, as `--replace-workflow-config` would.
if not config.get("replace_workflow_config", False):

    configfile: "config.yaml"


include: "workflow/rules/common.smk"
include: "workflow/rules/synth.smk"
include: "workflow/rules/oracle.smk"
include: "workflow/rules/reconstruct.smk"
include: "workflow/rules/train.smk"
include: "workflow/rules/baselines.smk"
include: "workflow/rules/evaluate.smk"


rule all:
    input:
        all_targets(),
    default_target: True
