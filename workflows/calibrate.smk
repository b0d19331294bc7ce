# The calibration of the `paper` preset (docs/calibration.md) as a pipeline: every candidate of the
# search grid is one reference run (a job of its own: parallel, resumable, cluster-ready), then
# calibrate_paper.py reads them all back (it reuses any finished run whose overrides match), tabulates,
# chooses, and runs the chosen candidate's ensemble.
#
#   snakemake -s workflows/calibrate.smk --directory results/calibration --cores 2 --config demcross=demcross
#
# `--config stage=motion` limits it to one stage of the search.

import json
import shlex
import subprocess
import sys

from demcross.cluster import run_resources

DEMCROSS = config["demcross"]
STAGE = config.get("stage") or "all"
SCRIPT = workflow.source_path("calibrate_paper.py")
CANDIDATES = {c["tag"]: c["settings"] for c in json.loads(subprocess.run(
    [sys.executable, SCRIPT, ".", "--stage", STAGE, "--list-candidates"],
    check=True, capture_output=True, text=True).stdout)}


rule all:
    input:
        f"results-{STAGE}.csv",


rule candidate:
    output:
        "runs/{tag}/run.json",
    params:
        sets=lambda w: " ".join(f"--set {shlex.quote(s)}" for s in CANDIDATES[w.tag]),
    resources:
        # what the job asks a cluster for (--profile slurm), from the run itself
        mem_mb=lambda w: run_resources("paper-literal", "reference", CANDIDATES[w.tag])["mem_mb"],
        runtime=lambda w: run_resources("paper-literal", "reference", CANDIDATES[w.tag])["runtime"],
    shell:
        # a candidate above the stability limit is refused (exit 2): the table says so, the search goes on
        "{DEMCROSS} run paper-literal --engine reference --out runs/{wildcards.tag} --force --quiet {params.sets}"
        " || {{ test $? -eq 2 && echo '{{\"status\": \"invalid-input\"}}' > {output}; }}"


rule table:
    input:
        expand("runs/{tag}/run.json", tag=CANDIDATES),
    output:
        f"results-{STAGE}.csv",
    shell:
        # exit 1 = no candidate of this stage meets every criterion: a finding, written in the table
        "{sys.executable} {SCRIPT} . --stage {STAGE} --jobs {threads} || test $? -eq 1"
