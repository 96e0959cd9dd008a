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


@pytest.mark.parametrize("name", ["config.yaml", "config/bench.yaml", "config/paper.yaml"])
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
    r = subprocess.run([SNAKEMAKE, "-n", "-q", "--configfile", str(bad)], cwd=REPO,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode != 0
    assert "categories.chair" in r.stderr + r.stdout
    assert "'n_train_sequence' was unexpected" in r.stderr + r.stdout


def _schema_section(name):
    schema = yaml.safe_load(SCHEMA.read_text())
    node = schema["properties"][name]
    if "$ref" in node:
        node = schema["$defs"][node["$ref"].split("/")[-1]]
    return node


@pytest.mark.parametrize("section,cls_path", [("synth", "vpdr.synth:SynthConfig")])
def test_schema_documents_every_stage_option(section, cls_path):
    """Each config section lists exactly the fields of its stage dataclass, with descriptions."""
    mod, cls = cls_path.split(":")
    klass = getattr(__import__(mod, fromlist=[cls]), cls)
    node = _schema_section(section)
    props = node.get("properties", {})
    assert set(props) == {f.name for f in dataclasses.fields(klass)}
    for key, p in props.items():
        assert "description" in p and "default" in p, f"{section}.{key} lacks description/default"
