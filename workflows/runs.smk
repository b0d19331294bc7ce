# The rule every pipeline shares: one demcross run per (scenario, engine, realisation).
#
# Realisation 0 is the scenario as written; realisations 1..N-1 displace every centre by
# `perturbation` metres (seeded by the realisation number), which is what the ensemble bands in the
# comparison are made of. Only realisation 0 saves snapshots.
#
# A run whose engine fails (exit 3) still counts as done: its run directory holds the status and the
# engine's log, and the report lists it. Invalid input (exit 2) stops the pipeline.

DEMCROSS = config["demcross"]
PERTURBATION = float(config.get("perturbation", 1e-9))


def run_overrides(wildcards):
    real = int(wildcards.real)
    if real == 0:
        return ""
    return (f"--set specimen.perturbation={PERTURBATION} --set specimen.seed={real} "
            "--set output.snapshots=[]")


rule run:
    output:
        "runs/{scenario}/{engine}/r{real}/run.json",
    params:
        run_dir=lambda w: f"runs/{w.scenario}/{w.engine}/r{w.real}",
        overrides=run_overrides,
    resources:
        engine_runs=1,
    shell:
        "{DEMCROSS} run {wildcards.scenario} --engine {wildcards.engine} --out {params.run_dir} --force --quiet "
        "{params.overrides} || test $? -eq 3"
