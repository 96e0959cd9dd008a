# Default profile: one machine. `snakemake --profile workflow/profiles/local` (the Makefile's choice).
# cores: the 2 CPU cores of the reference machine; raise it on a bigger box.
cores: 2
# A failed sequence should not stop the other sequences' jobs: the quality report / training
# inputs still fail loudly, but everything independent of the failure gets built.
keep-going: true
rerun-incomplete: true
printshellcmds: true
# Snakemake's own per-job resources: memory the rules declare is checked against this machine.
resources:
  mem_mb: 12000
