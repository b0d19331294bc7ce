# The rule every pipeline shares: one demcross run per (scenario, run label, realisation).
#
# `config["runs"]` maps each run label (the run's folder name) to what the run is:
#     {"engine": "reference", "emulates": "esys", "overrides": {"engines.reference.emulate": "\"esys\""}}
# `demcross reproduce` and `demcross smoke` write it (demcross.reproduce.run_table) to OUT/pipeline.json;
# by hand, `--config engines=reference,esys` builds the same table. A label is only a name: nothing
# reads meaning out of it.
#
# Realisation 0 is the scenario as written; realisations 1..N-1 displace every centre by
# `perturbation` metres (seeded by the realisation number), which is what the ensemble bands in the
# comparison are made of. Only realisation 0 saves snapshots.
#
# A run whose engine fails (exit 3) still counts as done: its run directory holds the status and the
# engine's log, and the report lists it. Invalid input (exit 2) stops the pipeline. A run whose job
# dies without a run.json (cancelled, over its time limit, node lost) is one failed run too: demcross
# then writes a stand-in run.json saying so (demcross.reproduce.mark_lost_runs), and the next call
# runs it again.
#
# On a cluster (--profile slurm) each run is one job; its cores, memory and time limit come from the
# run itself (demcross.cluster.run_resources).

import shlex

from demcross.cluster import run_resources
from demcross.reproduce import run_table

DEMCROSS = config["demcross"]
PERTURBATION = float(config.get("perturbation", 1e-9))
RUNS = config.get("runs") or run_table(str(config["engines"]).split(","))

wildcard_constraints:
    label="[^/]+",
    real="[0-9]+",


def run_overrides(wildcards) -> list[str]:
    sets = [f"{k}={v}" for k, v in RUNS[wildcards.label]["overrides"].items()]
    real = int(wildcards.real)
    if real > 0:
        sets += [f"specimen.perturbation={PERTURBATION}", f"specimen.seed={real}", "output.snapshots=[]"]
    return sets


def resources_of(wildcards) -> dict[str, int]:
    return run_resources(wildcards.scenario, RUNS[wildcards.label]["engine"], run_overrides(wildcards))


rule run:
    output:
        "runs/{scenario}/{label}/r{real}/run.json",
    params:
        run_dir=lambda w: f"runs/{w.scenario}/{w.label}/r{w.real}",
        overrides=lambda w: " ".join(f"--set {shlex.quote(s)}" for s in run_overrides(w)),
        engine=lambda w: RUNS[w.label]["engine"],
    threads: lambda w: resources_of(w)["cores"]
    resources:
        engine_runs=1,
        mem_mb=lambda w: resources_of(w)["mem_mb"],
        runtime=lambda w: resources_of(w)["runtime"],
    shell:
        "{DEMCROSS} run {wildcards.scenario} --engine {params.engine} --out {params.run_dir} --force --quiet "
        "{params.overrides} || test $? -eq 3"
