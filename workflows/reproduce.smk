# The paper reproduction: `paper-literal` and `paper` on every installed engine and the reference,
# each as an ensemble of realisations, then one report.
#
#   snakemake -s workflows/reproduce.smk --directory results/reproduce --cores 2 \
#       --config demcross="demcross" engines=reference,yade presets=paper-literal,paper realisations=5
#
# `demcross reproduce` runs exactly this. A rerun reuses finished runs; an interrupted one resumes
# (--rerun-incomplete); `--profile workflows/profiles/slurm` sends the same runs to a SLURM cluster.

include: "runs.smk"

ENGINES = config["engines"].split(",")
PRESETS = config.get("presets", "paper-literal,paper").split(",")
REALISATIONS = int(config.get("realisations", 5))
MISSING = config.get("missing") or ""  # snakemake reads an empty value as None


rule all:
    input:
        "report.html",


rule report:
    input:
        expand("runs/{scenario}/{engine}/r{real}/run.json", scenario=PRESETS, engine=ENGINES,
               real=range(REALISATIONS)),
    output:
        "report.html",
        "summary.md",
    params:
        runs=lambda w, input: " ".join(str(p).removesuffix("/run.json") for p in input),
        missing=" ".join(f"--missing {m}" for m in MISSING.split(",") if m),
    shell:
        "{DEMCROSS} compare {params.runs} --out . --title 'demcross: reproduction of Nowicki cube crush' "
        "--specimen paper-literal {params.missing}"
