# CI smoke pipeline: every installed engine on the `smoke` preset, then an agreement check that fails
# the pipeline when an engine is flagged.
#
#   snakemake -s workflows/smoke.smk --directory OUT --cores 2 --config demcross="demcross" engines=reference,yade

include: "runs.smk"

ENGINES = config["engines"].split(",")
REALISATIONS = int(config.get("realisations", 3))


rule all:
    input:
        "report.html",


rule check:
    input:
        expand("runs/smoke/{engine}/r{real}/run.json", engine=ENGINES, real=range(REALISATIONS)),
    output:
        "report.html",
        "summary.md",
    params:
        runs=lambda w, input: " ".join(str(p).removesuffix("/run.json") for p in input),
    shell:
        "{DEMCROSS} compare {params.runs} --out . --title 'demcross smoke check' --check"
