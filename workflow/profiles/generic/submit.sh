#!/usr/bin/env bash
# Stand-in for qsub/sbatch: start the job script (last argument) as a detached local process and
# print a job id on stdout, as a batch system does. The job's exit status lands in the spool
# folder, where status.sh reads it. On a real cluster replace the block below by e.g.
#   qsub -terse -l mem=${MEM_MB:-4000}mb "$jobscript"
set -euo pipefail
jobscript="${!#}"
spool="${VPDR_SPOOL:-.snakemake/generic-spool}"
mkdir -p "$spool"
id="job$(date +%s%N)$$"
# setsid + nohup: the job survives this script and is not a child of Snakemake's process group.
setsid nohup bash -c 'bash "$1" >"$2/$3.out" 2>&1; echo $? >"$2/$3.rc.tmp"; mv "$2/$3.rc.tmp" "$2/$3.rc"' \
    _ "$jobscript" "$spool" "$id" </dev/null >/dev/null 2>&1 &
echo "$!" >"$spool/$id.pid"
echo "$id"
