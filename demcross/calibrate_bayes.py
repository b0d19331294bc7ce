"""`method = "grainlearning"` of `demcross calibrate`: Bayesian calibration with GrainLearning's iterative
Bayesian filter (issue 15), the candidates run as the other methods run theirs (calibrate.Runner: one
Snakemake batch per GrainLearning iteration).

Stages.
  1. The scaling stage, where it applies (the law's stiffness varied: `law.bond_stiffness`, or
     `law.bond_normal_stiffness` of the parallel bond; a modulus target; a numeric dt and no held confining
     stress in every experiment): one run at the geometric middle of every bound, then k rescaled exactly onto
     the modulus targets (the law's scaling, calibrate.py). k is then not a parameter of the filter: every
     sample of the filter runs at that k and is replaced by its exact image at the k that meets the modulus
     targets (no run; a k beyond its bounds is clipped to them, its modulus misfit stays and the filter sees
     it; the parallel bond's strengths, which the scaling multiplies, go with it). The posterior of k (and of
     those strengths) is that of the samples' rescaled images.
  2. GrainLearning's iterative Bayesian filter (grainlearning.IterativeBayesianFilter: sequential Monte Carlo
     weights whose uncertainty is tuned to an effective sample size, new samples from a Gaussian mixture
     trained on the weighted ensemble) on the other parameters, in log10 of each parameter within its bounds
     (the bounds span decades; a Halton sequence uniform in the value would leave the lower decade empty).
     Observations: every target of every experiment (and every target of several runs), each given to
     GrainLearning as value / target against an observation of 1, so the likelihood is relative to each
     target (SMC with `scale_cov_with_max = False`: covariance sigma x 1). Given as values, a 69 GPa modulus
     beside a Poisson's ratio of 0.26 made a covariance sigma x target^2 of condition 1e23, which scipy
     refuses as not positive definite (measured: the granite example stopped with LinAlgError). A failed
     sample is given FAILED_FACTOR x the target: likelihood 0.
  Parameters whose bounds are equal are held at that value.

Budget. The candidates left after the stage, C = (budget - runs used) // runs per candidate, are split into
I = max(2, min(MAX_ITERATIONS, C // max(SAMPLES_PREFERRED, n_min))) iterations of N = C // I samples,
n_min = samples_floor(parameters) (the minimum budget gives C >= 2 n_min).
The search stops after the first iteration in which a candidate meets the calibration (calibrate.meets:
the tolerance and every limit), when GrainLearning's
uncertainty coefficient falls below its tolerance (`sigma_tol`: the ensemble has collapsed), when the budget
is spent, when every sample of an iteration failed, or when GrainLearning cannot train its proposal.

Posterior. The last iteration's samples with GrainLearning's posterior weights: per parameter the weighted
mean, standard deviation and quantiles (QUANTILES), in the parameter's own unit.

GrainLearning 2.0.5 declares numpy < 2 (a Poetry caret, `^1.23.2`, never lifted on its main branch up to
2026-01); its code uses nothing numpy 2 removed, and its own unit and integration tests pass on numpy 2.4.6
(docs/calibration-grainlearning.md). It is installed without its declared dependencies
(`pip install --no-deps grainlearning==2.0.5`), and its real ones (scipy, scikit-learn, matplotlib) come
with the `calibrate` extra.
"""

from __future__ import annotations

import contextlib
import io
import math
import warnings
from importlib import metadata

import numpy as np

from .calibrate import (MODULUS_TARGETS, Candidate, Plan, Runner, clip, failed_experiments, geometric_mean,
                        log_ratio_targets, meets, rescales_exactly, samples_floor, worst_misfit)
from .errors import InputError

GRAINLEARNING = "grainlearning==2.0.5"  # the version checked on numpy 2 (install it with --no-deps)
ESS_TARGET = 0.3  # GrainLearning's default target effective sample size (a fraction of the ensemble) ...
MIN_EFFECTIVE_SAMPLES = 1.2  # ... but more than one sample's worth: the proposal is trained on the weighted
# samples, and with 3 samples (0.3 x 3 = 0.9) one sample took all the weight and left the mixture nothing to
# learn (its normalisation divided by a zero range: measured). 1.2 = the default's 0.3 of 4 samples.
GMM_COMPONENTS = 2  # Gaussian mixture components of the proposal (GrainLearning's examples use 1-2)
MAX_ITERATIONS = 4
SAMPLES_PREFERRED = 6  # GrainLearning's uncertainty coefficient only shrinks from one iteration to the next, so
# a small ensemble collapses onto one sample: with 3 samples per iteration it did within 3 iterations (measured)
QUANTILES = (0.05, 0.5, 0.95)
FAILED_FACTOR = 1e3  # a failed sample's observations, in targets: a relative misfit the likelihood gives 0


def grainlearning_module():
    try:
        import grainlearning
    except ImportError as exc:
        raise InputError(f"method.name = 'grainlearning': the GrainLearning package is not installed ({exc}); "
                         f"install the calibrate extra and `pip install --no-deps {GRAINLEARNING}` (it declares "
                         "numpy < 2, which it does not need: docs/calibration-grainlearning.md)") from None
    return grainlearning


def scaling_stage_applies(plan: Plan) -> bool:
    """The stage needs the law's stiffness varied, a modulus target, and runs the law's scaling maps exactly
    (a numeric dt, no held confining stress) in every experiment."""
    lo, hi = plan.parameters.get(plan.stiffness, (0.0, 0.0))
    modulus = any(p in MODULUS_TARGETS for g in plan.groups for p in g.targets)
    return (plan.stiffness in plan.parameters and lo < hi and modulus
            and all(e.scenario.time.dt != "auto" and rescales_exactly(e.scenario) for e in plan.experiments))


def iteration_plan(candidates: int, n_parameters: int) -> tuple[int, int]:
    """(iterations, samples per iteration) for the candidates the budget leaves: SAMPLES_PREFERRED samples per
    iteration at least where the budget allows, two iterations at least, MAX_ITERATIONS at most."""
    n = max(SAMPLES_PREFERRED, samples_floor(n_parameters))
    iterations = max(min(2, candidates), min(MAX_ITERATIONS, candidates // n))
    return iterations, candidates // max(iterations, 1)


def weighted_summary(values: np.ndarray, weights: np.ndarray) -> dict[str, float]:
    mean = float(np.sum(weights * values))
    std = float(math.sqrt(max(float(np.sum(weights * (values - mean) ** 2)), 0.0)))
    qs = np.quantile(values, QUANTILES, weights=weights, method="inverted_cdf")
    return {"mean": mean, "std": std, **{f"q{round(q * 100):02d}": float(v) for q, v in zip(QUANTILES, qs)}}


def search_grainlearning(plan: Plan, runner: Runner) -> tuple[list[Candidate], dict]:
    """The candidates in the order they were made, and calibration.json's `posterior` and `grainlearning`."""
    gl = grainlearning_module()
    bounds = plan.parameters
    fixed = {n: lo for n, (lo, hi) in bounds.items() if lo == hi}
    stage = scaling_stage_applies(plan)
    stiffness = plan.stiffness
    free = [n for n in bounds if n not in fixed and not (stage and n == stiffness)]
    modulus = [p for e in plan.groups for p in e.targets if p in MODULUS_TARGETS]
    observed = [(e.name, p, t) for e in plan.groups for p, t in e.targets.items()]
    history: list[Candidate] = []
    log = io.StringIO()  # GrainLearning prints its progress: kept in DIR/grainlearning.log

    def on_modulus(ran: Candidate) -> Candidate:
        """The exact image of a finished run at the k that meets the modulus targets (clipped to k's bounds)."""
        ratios = log_ratio_targets(ran, plan, modulus)
        k = clip(ran.values[stiffness] * math.exp(-sum(ratios) / len(ratios)), *bounds[stiffness])
        if abs(k / ran.values[stiffness] - 1) < 1e-9:  # already on them (a sample run at the stage's k): round-off
            return ran
        scaled = runner.rescaled(ran, k)
        if scaled.tag != ran.tag:
            history.append(scaled)
        return scaled

    base = dict(fixed)
    if stage:
        start = {**fixed, **{n: geometric_mean(*bounds[n]) for n in bounds if n not in fixed}}
        (ran,) = runner.run([Candidate(start, stage="start")])
        history.append(ran)
        failed = failed_experiments(ran, plan)
        if failed:
            raise InputError(f"experiment {failed[0]!r} fails on the {plan.engine} engine at the starting point "
                             f"{ran.values} (runs under {runner.layout.runs_of(failed[0], ran.tag)})")
        base[stiffness] = on_modulus(ran).values[stiffness]
    info = {"version": metadata.version("grainlearning"), "scaling_stage": stage, "space": "log10",
            "filtered": free, "fixed": fixed, "bounds": {n: list(b) for n, b in bounds.items()},
            "ess_target": ESS_TARGET, "iterations": [], "stop": None}
    if not free:  # the stage (or the fixed values) leaves nothing to infer
        info["stop"] = "no parameter left for the filter"
        return history, {"posterior": point_posterior(history[-1], bounds) if history else {}, "grainlearning": info}

    left = (plan.method.budget - runner.runs_used) // runner.runs_per_candidate()
    iterations, samples = iteration_plan(left, len(free))
    system = gl.DynamicSystem(
        obs_data=np.ones((len(observed), 1)), num_samples=samples,
        param_min=[math.log10(bounds[n][0]) for n in free], param_max=[math.log10(bounds[n][1]) for n in free],
        param_names=free, obs_names=[f"{e}.{p}" for e, p, _ in observed])
    ess_target = max(ESS_TARGET, MIN_EFFECTIVE_SAMPLES / samples)
    ibf = gl.IterativeBayesianFilter(gl.SMC(ess_target=ess_target, scale_cov_with_max=False),
                                     gl.GaussianMixtureModel(max_num_components=GMM_COMPONENTS, random_state=0))
    info["ess_target"] = ess_target
    ibf.initialize(system)
    posterior: dict = {}
    for it in range(iterations):
        rows = np.asarray(ibf.param_data_list[-1], dtype=float)[:samples]
        if runner.runs_used + len(rows) * runner.runs_per_candidate() > plan.method.budget:
            info["stop"] = "budget spent"
            break
        system.param_data, system.num_samples = rows, len(rows)
        batch = runner.run([Candidate({**base, **{n: float(10.0 ** x) for n, x in zip(free, row)}},
                                      stage=f"grainlearning-{it}") for row in rows])
        weighed = []  # what the filter weighs: each run, or with the stage its exact image on the modulus targets
        for c in batch:
            if all(c is not h for h in history):  # a sample on a known candidate (reused, no run) is listed once
                history.append(c)
            weighed.append(on_modulus(c) if stage and not failed_experiments(c, plan) else c)
        ok = [not failed_experiments(c, plan) for c in weighed]
        if not any(ok):
            if it == 0 and not stage:
                raise InputError(f"experiment {failed_experiments(batch[0], plan)[0]!r} fails on the {plan.engine} "
                                 f"engine at every sample of GrainLearning's first iteration (e.g. runs under "
                                 f"{runner.layout.runs_of()})")
            info["stop"] = f"every sample of iteration {it} failed"
            break
        system.set_sim_data([[[c.results[e]["mean"][p] / t] if good else [FAILED_FACTOR] for e, p, t in observed]
                             for c, good in zip(weighed, ok)])
        with quiet(log):
            ibf.run_inference(system)
        weights = np.asarray(ibf.posterior, dtype=float)
        if not np.all(np.isfinite(weights)):
            info["stop"] = f"GrainLearning's posterior of iteration {it} is not finite"
            break
        values = {n: np.array([c.values[n] for c in weighed]) for n in bounds}
        posterior = {n: weighted_summary(v, weights) for n, v in values.items()}
        info["iterations"].append({
            "iteration": it, "candidates": [c.tag for c in weighed], "weights": weights.tolist(),
            "values": {n: v.tolist() for n, v in values.items()}, "sigma": float(np.ravel(system.sigma_max)[0]),
            "ess": float(np.ravel(ibf.Bayes_filter.ess)[-1]), "runs_used": runner.runs_used,
            "best_worst_misfit": min(worst_misfit(c, plan) for c in weighed)})
        if any(meets(c, plan) for c in weighed):  # the test calibrate() judges the result by, limits included
            info["stop"] = "tolerance met"
            break
        if np.ravel(system.sigma_max)[0] <= system.sigma_tol:
            info["stop"] = "GrainLearning's uncertainty coefficient reached its tolerance (the ensemble collapsed)"
            break
        if it + 1 < iterations:
            try:
                with quiet(log):
                    ibf.run_sampling(system)
            except (ValueError, ArithmeticError, RuntimeError, np.linalg.LinAlgError) as exc:
                # e.g. one sample holds all the weight: the mixture's normalisation divides by a zero range
                info["stop"] = f"GrainLearning could not train its proposal after iteration {it}: {exc}"
                break
    else:
        info["stop"] = info["stop"] or "iterations the budget allows are done"
    (runner.out / "grainlearning.log").write_text(log.getvalue())
    return history, {"posterior": posterior, "grainlearning": info}


@contextlib.contextmanager
def quiet(log: io.StringIO):
    """GrainLearning's prints and warnings go to its log (DIR/grainlearning.log), not to the user's terminal."""
    with contextlib.redirect_stdout(log), warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            yield
        finally:
            log.writelines(f"{w.category.__name__}: {w.message}\n" for w in caught)


def point_posterior(c: Candidate, bounds: dict) -> dict:
    return {n: {"mean": c.values[n], "std": 0.0, **{f"q{round(q * 100):02d}": c.values[n] for q in QUANTILES}}
            for n in bounds}
