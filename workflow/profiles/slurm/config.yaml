# SLURM through snakemake-executor-plugin-slurm (pinned in environment.lock).
#   snakemake --profile workflow/profiles/slurm
# Each job is an sbatch job; the rules' `threads:` become --cpus-per-task and their `resources:`
# (mem_mb, runtime in minutes, gpu) become --mem, --time and --gpus. Set the account/partition
# below (or with --default-resources slurm_account=... slurm_partition=...).
executor: slurm
jobs: 200                 # jobs queued/running at once (one per sequence up to training)
latency-wait: 60          # shared file systems show outputs late
rerun-incomplete: true
keep-going: true
retries: 1                # a preempted/killed job is resubmitted once (training resumes from its checkpoint)
default-resources:
  # slurm_account: "my_account"     # uncomment and set for your site
  # slurm_partition: "my_partition"
  mem_mb: 4000
  runtime: 60                       # minutes
# Training needs a GPU (the plugin's generic `gpu` resource -> --gpus=N; add gpu_model: for a type).
set-resources:
  train_stage1:
    gpu: 1
    mem_mb: 16000
    runtime: 240
  train_stage2:
    gpu: 1
    mem_mb: 16000
    runtime: 120
  train_vpnet:
    gpu: 1
    mem_mb: 16000
    runtime: 240
  train_berhu:
    gpu: 1
    mem_mb: 16000
    runtime: 240
  evaluate:
    gpu: 1
    mem_mb: 16000
    runtime: 120
set-threads:
  reconstruct: 4
  train_stage1: 8
  train_stage2: 8
  train_vpnet: 8
  train_berhu: 8
  evaluate: 8
