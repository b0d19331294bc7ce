# Run the same pipelines on a SLURM cluster, unchanged: each demcross run is one job.
#   demcross reproduce --profile slurm --slurm-account ACCOUNT --slurm-partition PARTITION
# (or DEMCROSS_SLURM_ACCOUNT / DEMCROSS_SLURM_PARTITION in the environment). Nothing here is specific
# to a cluster: the account, partition and limits come from those options, and each run's cores,
# memory and time limit from the run itself (demcross.cluster.run_resources). By hand:
#   snakemake -s workflows/reproduce.smk --directory OUT --profile workflows/profiles/slurm \
#       --configfile OUT/pipeline.json --default-resources slurm_account=ACCOUNT slurm_partition=PARTITION
executor: slurm
jobs: 100
rerun-incomplete: true
keep-going: true
# sacct is queried every 10 s, the first time 20 s after a submission (the plugin's default is 40 s).
seconds-between-status-checks: 10
slurm-init-seconds-before-status-checks: 20
