#!/usr/bin/env bash
# Stand-in for qstat: print running / success / failed for the job id given by submit.sh.
set -euo pipefail
id="$1"
spool="${VPDR_SPOOL:-.snakemake/generic-spool}"
if [[ -f "$spool/$id.rc" ]]; then
    if [[ "$(cat "$spool/$id.rc")" == 0 ]]; then echo success; else echo failed; fi
elif [[ -f "$spool/$id.pid" ]] && kill -0 "$(cat "$spool/$id.pid")" 2>/dev/null; then
    echo running
elif [[ -f "$spool/$id.pid" ]]; then
    # The wrapper is gone but wrote no exit status: it was killed.
    sleep 1; [[ -f "$spool/$id.rc" ]] && exec "$0" "$id"; echo failed
else
    echo failed
fi
