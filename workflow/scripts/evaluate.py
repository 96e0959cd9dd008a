"""Wire: every method of one category on its test sets (vpdr.evaluate.run.evaluate_category)."""

from vpdr.config import from_dict
from vpdr.data import list_usable_stores
from vpdr.evaluate.run import EvalConfig, evaluate_category, write_json
from vpdr.log import setup_logging

sm = snakemake  # noqa: F821 (injected by Snakemake)
setup_logging(sm.log[0])
methods = ("vpdr", "noprob", "nodepth", "noaug", "chamfer", "vpnet_aligned", "vpnet_supervised", "berhu")
usable = set(map(str, list_usable_stores(sm.input.stores, sm.input.get("quality"))))
pairs = [(s, c) for s, c in zip(sm.input.stores, sm.input.clouds, strict=True) if s in usable]
cfg = from_dict(EvalConfig, sm.params.evaluate, "evaluate")
cfg.threads = sm.threads  # the rule's threads: cloud metrics of that many test images at once
result = evaluate_category(
    sm.wildcards.category, sm.params.modality, cfg,
    sm.params.seed, {m: sm.input.get(m) for m in methods if sm.input.get(m)},
    testset_dir=sm.input.get("testset"), heldout_sequences=sm.input.get("heldout_sequences", []),
    heldout_ground_truth=sm.input.get("heldout_ground_truth", []),
    train_stores=[s for s, _ in pairs], train_clouds=[c for _, c in pairs],
    folder_testset=sm.input.get("folder_testset") or None)
write_json(sm.output[0], result)
