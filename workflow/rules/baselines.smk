# The paper's baselines, each a target trained on the same data: VPNet on sequences aligned by
# 3D registration of their clouds ("VPNet + aligned") or on ground-truth poses ("fully
# supervised"), and BerHu-Net for depth (metric RGBD categories).


rule align_sequences:
    input:
        unpack(alignment_inputs),
    output:
        "results/alignment/{category}.json",
    params:
        align=config["align"],
        modality=modality,
    log:
        "logs/align_sequences/{category}.log",
    benchmark:
        "benchmarks/align_sequences/{category}.tsv"
    threads: 1
    conda:
        "../envs/vpdr.yaml"
    message:
        "Aligning the {wildcards.category} sequences by 3D registration (Sedaghat & Brox style)"
    script:
        "../scripts/align_sequences.py"


rule train_vpnet:
    input:
        unpack(vpnet_inputs),
    output:
        "results/models/{category}/vpnet_{supervision}/model.pt",
    params:
        model=config["model"],
        baselines=config["baselines"],
        views=training_views(),
        seed=config["seed"],
    log:
        "logs/train_vpnet/{category}/{supervision}.log",
    benchmark:
        "benchmarks/train_vpnet/{category}/{supervision}.tsv"
    threads: 2
    resources:
        mem_mb=6000,
        runtime=240,
    conda:
        "../envs/vpdr.yaml"
    message:
        "Training VPNet ({wildcards.supervision}) on {wildcards.category}"
    script:
        "../scripts/train_vpnet.py"


rule train_berhu:
    input:
        unpack(training_inputs),
    output:
        "results/models/{category}/berhu/model.pt",
    params:
        model=config["model"],
        baselines=config["baselines"],
        views=training_views(),
        seed=config["seed"],
    log:
        "logs/train_berhu/{category}.log",
    benchmark:
        "benchmarks/train_berhu/{category}.tsv"
    threads: 2
    resources:
        mem_mb=6000,
        runtime=240,
    conda:
        "../envs/vpdr.yaml"
    message:
        "Training BerHu-Net on {wildcards.category}"
    script:
        "../scripts/train_berhu.py"
