# Workflow profile used when none is named (Snakemake reads profiles/default/
# automatically): run on this machine.  The sweep's shards are single-threaded
# jobs, so `cores` is also the number of shards evaluated at once.
cores: 2
printshellcmds: true
show-failed-logs: true
rerun-incomplete: true
