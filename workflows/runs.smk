# The rule every pipeline shares: one demcross run per (scenario, engine, realisation).
#
# Realisation 0 is the scenario as written; realisations 1..N-1 displace every centre by
# `perturbation` metres (seeded by the realisation number), which is what the ensemble bands in the
# comparison are made of. Only realisation 0 saves snapshots.
#
# A run whose engine fails (exit 3) still counts as done: its run directory holds the status and the
# engine's log, and the report lists it. Invalid input (exit 2) stops the pipeline.

# An engine named `reference~NAME` is the reference emulating engine NAME's law (the overrides come
# from that adapter's `reference_emulation`): the like-for-like oracle NAME is compared with.

import shlex

from demcross.adapters import get_adapter

DEMCROSS = config["demcross"]
PERTURBATION = float(config.get("perturbation", 1e-9))


def engine_of(wildcards):
    return wildcards.engine.split("~")[0]


def run_overrides(wildcards):
    sets = []
    if "~" in wildcards.engine:
        emulated = get_adapter(wildcards.engine.split("~")[1]).reference_emulation
        sets += [f"{k}={v}" for k, v in emulated.items()]
    real = int(wildcards.real)
    if real > 0:
        sets += [f"specimen.perturbation={PERTURBATION}", f"specimen.seed={real}", "output.snapshots=[]"]
    return " ".join(f"--set {shlex.quote(s)}" for s in sets)


rule run:
    output:
        "runs/{scenario}/{engine}/r{real}/run.json",
    params:
        run_dir=lambda w: f"runs/{w.scenario}/{w.engine}/r{w.real}",
        overrides=run_overrides,
        engine=engine_of,
    resources:
        engine_runs=1,
    shell:
        "{DEMCROSS} run {wildcards.scenario} --engine {params.engine} --out {params.run_dir} --force --quiet "
        "{params.overrides} || test $? -eq 3"
