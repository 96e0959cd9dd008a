# Section 3.1 of the paper: every frame of every sequence gets (K, g, D) -- COLMAP through pycolmap
# for RGB videos, RGBD tracking with Open3D for RGBD sequences -- then a quality verdict per
# sequence and the dataset-wide report. One job per sequence throughout.


rule ingest:
    # A user's capture in another layout (image folder, 7-Scenes, Middlebury, nerfstudio) -> the
    # project's sequence layout; reference poses, when it has them, -> ground_truth/ (cameras.npz).
    input:
        user_sequence_dir,
    output:
        sequence=directory(f"{INGESTED}/{{category}}/sequences/{{sequence}}"),
        ground_truth=directory(f"{INGESTED}/{{category}}/ground_truth/{{sequence}}"),
    params:
        layout=ingest_layout,
        ingest=config["ingest"],
    log:
        "logs/ingest/{category}/{sequence}.log",
    benchmark:
        "benchmarks/ingest/{category}/{sequence}.tsv"
    threads: 1
    conda:
        "../envs/vpdr.yaml"
    message:
        "Ingesting {wildcards.category}/{wildcards.sequence} ({params.layout} layout)"
    script:
        "../scripts/ingest.py"


rule extract_frames:
    input:
        sequence_dir,
    output:
        directory("results/frames/{category}/{sequence}"),
    params:
        modality=modality,
        frames=config["frames"],
    log:
        "logs/extract_frames/{category}/{sequence}.log",
    benchmark:
        "benchmarks/extract_frames/{category}/{sequence}.tsv"
    threads: 1
    conda:
        "../envs/vpdr.yaml"
    message:
        "Extracting frames of {wildcards.category}/{wildcards.sequence}"
    script:
        "../scripts/extract_frames.py"


rule reconstruct:
    input:
        unpack(reconstruct_inputs),
    output:
        store=directory("results/stores/recon/{category}/{sequence}.zarr"),
        work=temp(directory("results/work/reconstruct/{category}/{sequence}")),
    params:
        modality=modality,
        sfm=config["sfm"],
        dense=config["dense"],
        rgbd=config["rgbd"],
    log:
        "logs/reconstruct/{category}/{sequence}.log",
    benchmark:
        "benchmarks/reconstruct/{category}/{sequence}.tsv"
    threads: 2
    resources:
        mem_mb=4000,
    conda:
        "../envs/vpdr.yaml"
    message:
        "Reconstructing {wildcards.category}/{wildcards.sequence} ({params.modality})"
    script:
        "../scripts/reconstruct.py"


rule assess_reconstruction:
    input:
        unpack(assess_inputs),
    output:
        "results/reconstruction/{category}/{sequence}.json",
    params:
        quality=config["quality"],
    log:
        "logs/assess_reconstruction/{category}/{sequence}.log",
    benchmark:
        "benchmarks/assess_reconstruction/{category}/{sequence}.tsv"
    threads: 1
    conda:
        "../envs/vpdr.yaml"
    script:
        "../scripts/assess_reconstruction.py"


rule quality_report:
    input:
        quality_files(),
    output:
        report(
            "results/reconstruction/quality.csv",
            caption="../report/quality.rst",
            category="Reconstruction",
        ),
    log:
        "logs/quality_report/quality_report.log",
    benchmark:
        "benchmarks/quality_report/quality_report.tsv"
    conda:
        "../envs/vpdr.yaml"
    script:
        "../scripts/quality_report.py"


rule fuse_cloud:
    input:
        unpack(fuse_inputs),
    output:
        "results/clouds/{category}/{sequence}.ply",
    params:
        fuse=config["fuse"],
    log:
        "logs/fuse_cloud/{category}/{sequence}.log",
    benchmark:
        "benchmarks/fuse_cloud/{category}/{sequence}.tsv"
    threads: 1  # 2 workers measured slower (benchmarks/bench_parallel.py): jobs run side by side instead
    conda:
        "../envs/vpdr.yaml"
    message:
        "Fusing the point cloud of {wildcards.category}/{wildcards.sequence}"
    script:
        "../scripts/fuse_cloud.py"
