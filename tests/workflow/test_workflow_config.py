"""The config schema: every preset validates; a wrong key or type stops the run naming the key."""

import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from vpdr.workflow import config_errors

REPO = Path(__file__).resolve().parents[2]
SCHEMA = REPO / "workflow" / "schemas" / "config.schema.yaml"
SNAKEMAKE = str(Path(sys.executable).with_name("snakemake"))


def load(name):
    return yaml.safe_load((REPO / name).read_text())


@pytest.mark.parametrize("name", ["config.yaml", "config/bench.yaml", "config/paper.yaml", "config/learn.yaml"])
def test_presets_validate(name):
    if not (REPO / name).exists():
        pytest.fail(f"{name} missing")
    cfg = load("config.yaml")
    cfg.update(load(name))  # --configfile overlays the default
    assert config_errors(cfg, SCHEMA) == []


def test_nested_typo_and_wrong_type_are_named():
    cfg = load("config.yaml")
    cfg["categories"]["car"]["modalty"] = "rgb"
    cfg["seed"] = "zero"
    errs = config_errors(cfg, SCHEMA)
    assert any(e.startswith("categories.car:") and "'modalty'" in e for e in errs)
    assert any(e.startswith("seed:") and "integer" in e for e in errs)


def test_snakemake_refuses_a_bad_key_before_any_job(tmp_path):
    bad = tmp_path / "bad.yaml"
    cfg = load("config.yaml")
    cfg["categories"]["chair"]["n_train_sequence"] = 2
    bad.write_text(yaml.safe_dump(cfg))
    r = subprocess.run([SNAKEMAKE, "-n", "--quiet", "all", "--configfile", str(bad)], cwd=REPO,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode != 0
    assert "categories.chair" in r.stderr + r.stdout
    assert "'n_train_sequence' was unexpected" in r.stderr + r.stdout


def test_committed_schema_is_generated_from_the_stage_dataclasses():
    """workflow/schemas/config.schema.yaml == `python -m vpdr.workflow schema` (no drift)."""
    from vpdr.workflow import schema_yaml

    assert SCHEMA.read_text() == schema_yaml(REPO / "workflow" / "schemas" / "config.base.yaml"), (
        "config schema is stale: run `python -m vpdr.workflow schema`")


def test_every_stage_option_has_type_default_and_description():
    schema = yaml.safe_load(SCHEMA.read_text())
    from vpdr.workflow import RUNTIME_FIELDS, STAGE_SECTIONS, stage_class

    for section in STAGE_SECTIONS:
        props = schema["$defs"][section]["properties"]
        fields = {f.name for f in dataclasses.fields(stage_class(section))} - RUNTIME_FIELDS
        assert set(props) == fields, section
        for key, p in props.items():
            assert "default" in p and len(p["description"]) > 3, f"{section}.{key}"


def test_the_workflows_view_keys_are_the_trainers():
    """common.smk repeats vpdr.train.stage1.VIEW_FIELDS (planning the DAG must not import torch):
    a view option added to one and not the other would train the baselines on other views."""
    import ast
    import re

    from vpdr.train.stage1 import VIEW_FIELDS

    text = (REPO / "workflow" / "rules" / "common.smk").read_text()
    keys = ast.literal_eval(re.search(r"^VIEW_KEYS = (\(.*?\))", text, re.S | re.M).group(1))
    assert tuple(keys) == tuple(VIEW_FIELDS)
