#!/usr/bin/env bash
# Stand-in for qdel: end the given jobs' process groups (submit.sh started each with setsid).
spool="${VPDR_SPOOL:-.snakemake/generic-spool}"
for id in "$@"; do
    [[ -f "$spool/$id.pid" ]] && kill -- "-$(cat "$spool/$id.pid")" 2>/dev/null
done
exit 0
