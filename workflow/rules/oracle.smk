# Oracle stores: the generator's ground truth written in the reconstruction's Zarr schema (in a
# random per-sequence gauge, like a reconstruction), so the networks can be built and checked
# independently of reconstruction quality.


rule oracle_store:
    input:
        sequence=sequence_dir,
        ground_truth=ground_truth_dir,
    output:
        directory("results/stores/oracle/{category}/{sequence}.zarr"),
    params:
        modality=modality,
        seed=config["seed"],
    log:
        "logs/oracle_store/{category}/{sequence}.log",
    benchmark:
        "benchmarks/oracle_store/{category}/{sequence}.tsv"
    threads: 1
    conda:
        "../envs/vpdr.yaml"
    message:
        "Writing the oracle store of {wildcards.category}/{wildcards.sequence}"
    script:
        "../scripts/oracle_store.py"
