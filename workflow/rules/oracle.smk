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


rule oracle_cloud:
    # The oracle store's own fused cloud (the reconstruction's recipe on its depth, in its gauge):
    # what training on oracle stores uses where it would use results/clouds/ (object crops, stage 2,
    # alignment), whose clouds live in the reconstructions' frames.
    input:
        store="results/stores/oracle/{category}/{sequence}.zarr",
    output:
        "results/oracle_clouds/{category}/{sequence}.ply",
    params:
        fuse=config["fuse"],
    log:
        "logs/oracle_cloud/{category}/{sequence}.log",
    benchmark:
        "benchmarks/oracle_cloud/{category}/{sequence}.tsv"
    threads: 1
    conda:
        "../envs/vpdr.yaml"
    message:
        "Fusing the oracle store's point cloud of {wildcards.category}/{wildcards.sequence}"
    script:
        "../scripts/fuse_cloud.py"
