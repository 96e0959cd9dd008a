# Procedural object categories with full ground truth (the stand-in for FreiburgCars / LDOS /
# Pascal3D). One job per sequence, so a cluster can spread them.


rule synth_sequence:
    output:
        sequence=directory(f"{SYNTH}/{{category}}/sequences/{{sequence}}"),
        ground_truth=directory(f"{SYNTH}/{{category}}/ground_truth/{{sequence}}"),
    params:
        index=sequence_index,
        synth=synth_config,
        seed=config["seed"],
    log:
        "logs/synth_sequence/{category}/{sequence}.log",
    benchmark:
        "benchmarks/synth_sequence/{category}/{sequence}.tsv"
    threads: 1
    conda:
        "../envs/vpdr.yaml"
    message:
        "Rendering synthetic {wildcards.category} sequence {wildcards.sequence}"
    script:
        "../scripts/synth_sequence.py"


rule synth_testset:
    output:
        directory(f"{SYNTH}/{{category}}/testset"),
    params:
        synth=synth_config,
        seed=config["seed"],
        n_images=n_test_images,
    log:
        "logs/synth_testset/{category}.log",
    benchmark:
        "benchmarks/synth_testset/{category}.tsv"
    threads: 1
    conda:
        "../envs/vpdr.yaml"
    message:
        "Rendering the single-image test set of {wildcards.category}"
    script:
        "../scripts/synth_testset.py"
