# CI smoke pipeline: every installed engine on the `smoke` preset, then an agreement check that fails
# the pipeline when an engine is flagged.
#
#   snakemake -s workflows/smoke.smk --directory OUT --cores 2 --config demcross="demcross" engines=reference,yade

include: "runs.smk"

LABELS = list(RUNS)
REALISATIONS = int(config.get("realisations", 3))

# The report is made where the pipeline runs, not as a cluster job.
localrules: all, check


rule all:
    input:
        "report.html",


rule check:
    input:
        expand("runs/smoke/{label}/r{real}/run.json", label=LABELS, real=range(REALISATIONS)),
    output:
        "report.html",
        "summary.md",
    params:
        runs=lambda w, input: " ".join(str(p).removesuffix("/run.json") for p in input),
    shell:
        "{DEMCROSS} compare {params.runs} --out . --title 'demcross smoke check' --check"
