# One batch of `demcross calibrate` candidates: one demcross run per (experiment, candidate, realisation).
#
#   snakemake -s workflows/calibrate_candidates.smk --directory DIR --cores 2 --configfile DIR/pipeline.json
#
# demcross.calibrate writes DIR/pipeline.json before each batch (the pattern of demcross/reproduce.py):
#   "experiments": {name: scenario source (a preset or an absolute TOML path)}
#   "candidates":  {tag: {experiment name: [--set overrides]}}  (the tag is a hash of the overrides, so a
#                  finished run is only ever reused for the same candidate)
#   "runs":        {tag: {"engine": E, "emulates": null, "overrides": {}}}, the run table of runs.smk, which
#                  demcross.reproduce reads to give a job lost without a run.json a stand-in one
#   "presets":     the experiment names (the folders under runs/), "realisations": N
#
# The layout and the realisations are those of runs.smk's `run` rule: runs/{experiment}/{tag}/r{real},
# realisation 0 as written, 1..N-1 with every centre displaced by `perturbation` m (seeded by the
# realisation). Unlike there, a candidate refused as invalid input (exit 2: a combination of parameters
# the scenario's checks refuse) is a failed candidate, not a stopped pipeline: a search meets such points.

import shlex

from demcross.cluster import run_resources

DEMCROSS = config["demcross"]
PERTURBATION = float(config.get("perturbation", 1e-9))
EXPERIMENTS = config["experiments"]
CANDIDATES = config["candidates"]
RUNS = config["runs"]
REALISATIONS = int(config["realisations"])

wildcard_constraints:
    experiment="[^/]+",
    tag="[^/]+",
    real="[0-9]+",

localrules: all


def candidate_overrides(wildcards) -> list[str]:
    sets = list(CANDIDATES[wildcards.tag][wildcards.experiment]) + ["output.snapshots=[]"]
    real = int(wildcards.real)
    if real > 0:
        sets += [f"specimen.perturbation={PERTURBATION}", f"specimen.seed={real}"]
    return sets


def resources_of(wildcards) -> dict[str, int]:
    return run_resources(EXPERIMENTS[wildcards.experiment], RUNS[wildcards.tag]["engine"],
                         candidate_overrides(wildcards))


rule all:
    input:
        [f"runs/{e}/{tag}/r{real}/run.json" for tag, per_experiment in CANDIDATES.items()
         for e in per_experiment for real in range(REALISATIONS)],


rule candidate:
    output:
        "runs/{experiment}/{tag}/r{real}/run.json",
    params:
        run_dir=lambda w: f"runs/{w.experiment}/{w.tag}/r{w.real}",
        scenario=lambda w: shlex.quote(EXPERIMENTS[w.experiment]),
        overrides=lambda w: " ".join(f"--set {shlex.quote(s)}" for s in candidate_overrides(w)),
        engine=lambda w: RUNS[w.tag]["engine"],
    threads: lambda w: resources_of(w)["cores"]
    resources:
        engine_runs=1,
        mem_mb=lambda w: resources_of(w)["mem_mb"],
        runtime=lambda w: resources_of(w)["runtime"],
    shell:
        # exit 3: the run folder holds the failure; exit 2: nothing was run, a stand-in says why
        "{DEMCROSS} run {params.scenario} --engine {params.engine} --out {params.run_dir} --force --quiet "
        "{params.overrides} 2> {params.run_dir}.stderr || {{ rc=$?; test $rc -eq 3 || {{ test $rc -eq 2 && "
        "printf '{{\"status\": \"invalid-input\", \"exit_code\": 2}}\\n' > {output}; }}; }}"
