# Run the same pipelines on a SLURM cluster, unchanged:
#   pip install snakemake-executor-plugin-slurm
#   snakemake -s workflows/reproduce.smk --directory results/reproduce --profile workflows/profiles/slurm \
#       --config demcross="demcross" engines=reference,liggghts,yade,esys
# Each demcross run is one job; set your account and partition here.
executor: slurm
jobs: 100
rerun-incomplete: true
keep-going: true
default-resources:
  slurm_account: "CHANGE_ME"
  slurm_partition: "CHANGE_ME"
  runtime: 30
  mem_mb: 4000
  cpus_per_task: 1
