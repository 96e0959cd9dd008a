# Section 5: every method of a category on its test sets, then the paper's tables and figures.


rule evaluate:
    input:
        unpack(evaluation_inputs),
        folder_testset=folder_testset,
    output:
        "results/eval/{category}.json",
    params:
        evaluate=config["evaluate"],
        modality=modality,
        seed=config["seed"],
    log:
        "logs/evaluate/{category}.log",
    benchmark:
        "benchmarks/evaluate/{category}.tsv"
    threads: 2
    resources:
        mem_mb=6000,
    conda:
        "../envs/vpdr.yaml"
    message:
        "Evaluating every method on the {wildcards.category} test sets"
    script:
        "../scripts/evaluate.py"


rule tables:
    input:
        expand("results/eval/{category}.json", category=CATEGORIES),
    output:
        posest=report("results/tables/posest.csv", caption="../report/posest.rst", category="Tables"),
        ablation=report("results/tables/ablation.csv", caption="../report/ablation.rst", category="Tables"),
        completion=report(
            "results/tables/completion.csv", caption="../report/completion.rst", category="Tables"
        ),
        depth=report("results/tables/depth.csv", caption="../report/depth.rst", category="Tables"),
        depth_png=report(
            "results/figures/depth_rms.png", caption="../report/depth_rms.rst", category="Figures"
        ),
    log:
        "logs/tables/tables.log",
    benchmark:
        "benchmarks/tables/tables.tsv"
    conda:
        "../envs/vpdr.yaml"
    script:
        "../scripts/tables.py"


rule figures:
    input:
        unpack(figure_inputs),
    output:
        viewpoints=report(
            "results/figures/viewpoints.png", caption="../report/viewpoints.rst", category="Figures"
        ),
        depth_maps=report(
            "results/figures/depth_maps.png", caption="../report/depth_maps.rst", category="Figures"
        ),
        completion=report(
            "results/figures/completion.png", caption="../report/completion_clouds.rst", category="Figures"
        ),
    params:
        categories=CATEGORIES,
        modalities={c: category_config(c)["modality"] for c in CATEGORIES},
        evaluate=config["evaluate"],
        figures=config.get("figures", {}),
        seed=config["seed"],
    log:
        "logs/figures/figures.log",
    benchmark:
        "benchmarks/figures/figures.tsv"
    threads: 2
    resources:
        mem_mb=4000,
    conda:
        "../envs/vpdr.yaml"
    message:
        "Drawing the qualitative figures (viewpoints, depth maps, completed clouds)"
    script:
        "../scripts/figures.py"
