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
#   "slurm":       the cluster's account, partition and limits (demcross.cluster), as data
#
# The layout and the realisations are those of runs.smk's `run` rule (demcross/pipeline.py):
# runs/{scenario}/{label}/r{real} with the experiment as the scenario and the candidate's tag as the label,
# realisation 0 as written, 1..N-1 with every centre displaced by `perturbation` m (seeded by the
# realisation). Unlike there, a candidate refused as invalid input (exit 2: a combination of parameters
# the scenario's checks refuse) is a failed candidate, not a stopped pipeline: a search meets such points.

import demcross.pipeline as layout
from demcross.cluster import job_resources, slurm_resources

DEMCROSS = config["demcross"]
PERTURBATION = float(config.get("perturbation", 1e-9))
EXPERIMENTS = config["experiments"]
CANDIDATES = config["candidates"]
RUNS = layout.check_run_table(config["runs"])
REALISATIONS = int(config["realisations"])
SLURM = slurm_resources(config)

wildcard_constraints:
    **layout.WILDCARDS

localrules: all


def candidate_overrides(wildcards) -> list[str]:
    sets = list(CANDIDATES[wildcards.label][wildcards.scenario]) + ["output.snapshots=[]"]
    return sets + layout.realisation_overrides(int(wildcards.real), PERTURBATION)


def resources_of(wildcards) -> dict[str, int]:
    return job_resources(config, EXPERIMENTS[wildcards.scenario], RUNS[wildcards.label]["engine"],
                         candidate_overrides(wildcards))


rule all:
    input:
        [layout.run_json(e, tag, real) for tag, per_experiment in CANDIDATES.items()
         for e in per_experiment for real in range(REALISATIONS)],


rule candidate:
    output:
        layout.RUN_JSON,
    params:
        arguments=lambda w: layout.run_arguments(EXPERIMENTS[w.scenario], RUNS[w.label]["engine"],
                                                 layout.run_dir(w.scenario, w.label, w.real), candidate_overrides(w)),
        stderr=lambda w: layout.shell_words(layout.run_dir(w.scenario, w.label, w.real) + ".stderr"),
        stand_in=lambda w: layout.stand_in_command(layout.run_dir(w.scenario, w.label, w.real),
                                                   layout.run_dir(w.scenario, w.label, w.real) + ".stderr"),
    threads: lambda w: resources_of(w)["cores"]
    resources:
        engine_runs=1,
        mem_mb=lambda w: resources_of(w)["mem_mb"],
        runtime=lambda w: resources_of(w)["runtime"],
        **SLURM,
    shell:
        # exit 3: the run folder holds the failure; exit 2: nothing was run, a stand-in says why
        "{DEMCROSS} run {params.arguments} 2> {params.stderr} || {{ rc=$?; test $rc -eq 3 || {{ test $rc -eq 2 && "
        "{params.stand_in}; }}; }}"
