# Any batch system with a submit command (PBS/Torque qsub, LSF bsub, SGE, HTCondor ...) through
# snakemake-executor-plugin-cluster-generic. As shipped, submit.sh is a stand-in that runs every
# job script as a separate background process on this machine (used by tests/workflow/test_cluster.py
# to prove the jobs are independent); replace its last lines by your qsub/bsub call.
#   snakemake --profile workflow/profiles/generic
executor: cluster-generic
# Paths are resolved against this folder by Snakemake. Each gets the job script as last argument.
cluster-generic-submit-cmd: submit.sh
cluster-generic-status-cmd: status.sh
cluster-generic-cancel-cmd: cancel.sh
jobs: 2                   # local stand-in: 2 cores; on a real cluster: hundreds
latency-wait: 30
max-status-checks-per-second: 5
rerun-incomplete: true
keep-going: false
default-resources:
  mem_mb: 4000
  runtime: 60
