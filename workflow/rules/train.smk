# VpDR-Net's two training stages (paper sec. 5) and its ablations: one rule per stage, so a stage
# can be rerun alone (`snakemake -R train_stage2 ...`). A killed training resumes from its last
# periodic checkpoint (results/models/.../stage*.resume.pt) when rerun.


rule train_stage1:
    input:
        unpack(training_inputs),
    output:
        "results/models/{category}/{variant}/stage1.pt",
    params:
        model=variant_model,
        train=variant_train,
        augment=variant_augment,
        seed=config["seed"],
    log:
        "logs/train_stage1/{category}/{variant}.log",
    benchmark:
        "benchmarks/train_stage1/{category}/{variant}.tsv"
    threads: 2
    resources:
        mem_mb=6000,
        runtime=240,
    conda:
        "../envs/vpdr.yaml"
    message:
        "Training Phi_vp + Phi_depth of {wildcards.category} ({wildcards.variant})"
    script:
        "../scripts/train_stage1.py"


rule train_stage2:
    input:
        unpack(stage2_inputs),
    output:
        "results/models/{category}/{variant}/stage2.pt",
    params:
        train=variant_train,
        seed=config["seed"],
    log:
        "logs/train_stage2/{category}/{variant}.log",
    benchmark:
        "benchmarks/train_stage2/{category}/{variant}.tsv"
    threads: 2
    resources:
        mem_mb=6000,
        runtime=120,
    conda:
        "../envs/vpdr.yaml"
    message:
        "Training Phi_pcl of {wildcards.category} ({wildcards.variant})"
    script:
        "../scripts/train_stage2.py"
