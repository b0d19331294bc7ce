"""report.html of `demcross calibrate`: one self-contained page (figures inlined), laid out by the jinja2
template validation/templates/calibration.html.j2 as the comparison report is by report.html.j2.

This module makes the figures and the tables (as plain text cells: validation/report.py's `Table`); the
template writes them, escaping every value, so an engine's, an experiment's or a parameter's name is text in
the page. It takes the search's outcome as it stands (the plan, the candidates in order, the calibrated one,
calibration.json's content): it computes no misfit of its own.
"""

from __future__ import annotations

import io
import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .response import PROPERTIES
from .rundir import RunDir

if TYPE_CHECKING:  # the plan's types, for the signatures only (calibrate imports this module)
    from .calibrate import Candidate, Plan


def _png(fig) -> str:
    import matplotlib.pyplot as plt

    from .validation.templating import png_data_uri

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80)
    plt.close(fig)
    return png_data_uri(buf.getvalue())


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _number(x, spec: str) -> str:
    return "" if x is None else format(x, spec)


def curves_figure(plan: Plan, history: list[Candidate], worst: list[float], best: Candidate, out: Path) -> str:
    """The convergence (worst relative misfit per candidate) and each experiment's calibrated stress-strain
    curves against its targets, as a data URI."""
    import pandas as pd

    plt = _pyplot()
    fig, axes = plt.subplots(1, 1 + len(plan.experiments), figsize=(4.2 * (1 + len(plan.experiments)), 3.4))
    # a misfit of exactly 0 (a rescale onto the target) is drawn at 1e-16, round-off's floor
    axes[0].semilogy(range(len(worst)), [max(w, 1e-16) if math.isfinite(w) else float("nan") for w in worst], "o-")
    axes[0].axhline(plan.method.tolerance, color="grey", ls="--", label="tolerance")
    axes[0].set(xlabel="candidate (order)", ylabel="worst relative misfit", title="convergence")
    axes[0].legend()
    source = best if best.scaled_from is None else next((c for c in history if c.tag == best.scaled_from), best)
    for ax, e in zip(axes[1:], plan.experiments):
        for r in source.results[e.name]["runs"]:
            path = RunDir(out / r["dir"]).response_csv
            if r["status"] == "ok" and path.exists():
                t = pd.read_csv(path)
                ax.plot(t["axial_strain"], t["axial_stress_Pa"] * best.factor, lw=1)
        mean = best.results[e.name]["mean"]
        for p, target in e.targets.items():
            if p == "peak_stress_Pa" and mean.get("strain_at_peak") is not None:
                ax.plot([mean["strain_at_peak"]], [target], "k*", ms=10, label="target peak")
            elif p == "peak_stress_Pa":
                ax.axhline(target, color="k", ls=":", label="target peak")
            elif p == "tensile_strength_Pa":  # the curve is F/(D t); the strength 2 F/(pi D t)
                ax.axhline(target * math.pi / 2, color="k", ls=":", label="target tensile strength, as F/(D t)")
            elif p in PROPERTIES and PROPERTIES[p].modulus:
                eps = max((mean.get("strain_at_peak") or 0.05) * 0.5, 1e-9)
                ax.plot([0, eps], [0, target * eps], "k--", label=f"target {p}")
        ax.set(xlabel="axial strain", ylabel="axial stress (Pa)", title=f"{e.name} (calibrated)")
        ax.legend(fontsize=7)
    fig.tight_layout()
    return _png(fig)


def _verdict(v: dict) -> str:
    """'met', or how far off: the achieved value over the target (what a law cannot reach shows here)."""
    if v.get("achieved") is None or v.get("relative_misfit") is None:
        return "not given"
    if v["relative_misfit"] <= v.get("tolerance", 0.0):
        return "met"
    return f"not met: x {v['achieved'] / v['target']:.3g} of the target"


def targets_table(result: dict):
    """Each experiment's (and each target of several runs') targets and limits: the value asked for, the one
    achieved, the relative misfit, and met or by how much not."""
    from .validation.report import table

    rows = [[e, p, format(v["target"], ".5g"), _number(v["achieved"], ".5g"), _number(v["relative_misfit"], ".3g"),
             _verdict(v)] for e, per in result["targets"].items() for p, v in per.items()]
    rows += [[e, f"{p} (limit)", f"at most {v['limit']:.5g}", _number(v["achieved"], ".5g"), "", ""]
             for e, per in result["limits"].items() for p, v in per.items()]
    return table(["experiment", "target", "value", "achieved", "relative misfit", "verdict"], rows)


def candidates_table(plan: Plan, history: list[Candidate], worst: list[float]):
    """Every candidate in the order it was run: its stage, its parameter values, its worst misfit."""
    from .validation.report import table

    rows = [[i, c.tag, c.stage, *(format(c.values.get(n, float("nan")), ".5g") for n in plan.parameters),
             format(w, ".3g")] for i, (c, w) in enumerate(zip(history, worst))]
    return table(["#", "candidate", "stage", *plan.parameters, "worst misfit"], rows)


def samples_figure(posterior: dict, info: dict) -> str | None:
    """Each filtered parameter's samples per GrainLearning iteration, sized by weight, with the posterior's
    mean and 5-95 % band; None without iterations."""
    iterations = info.get("iterations", [])
    names = [n for n in posterior if iterations and n in iterations[-1]["values"]]
    if not names:
        return None
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names), 3.2), squeeze=False)
    for ax, n in zip(axes[0], names):
        for it in iterations:
            w = np.asarray(it["weights"])
            ax.scatter(it["values"][n], [it["iteration"]] * len(w), s=10 + 300 * w / max(w.max(), 1e-300), alpha=0.6)
        s = posterior[n]
        ax.axvline(s["mean"], color="k", lw=1, label="posterior mean")
        ax.axvspan(s["q05"], s["q95"], color="grey", alpha=0.2, label="5-95 %")
        ax.set(xscale="log", xlabel=n, ylabel="iteration", title="samples (size: posterior weight)")
        bounds = info.get("bounds", {}).get(n)
        if bounds and bounds[0] < bounds[1]:
            ax.set_xlim(*bounds)
        ax.legend(fontsize=7)
    fig.tight_layout()
    return _png(fig)


def posterior_section(result: dict) -> dict | None:
    """The template's posterior part (method grainlearning): its table, the samples and the iterations;
    None for the other methods."""
    if "posterior" not in result:
        return None
    from .validation.report import table

    posterior, info = result.get("posterior") or {}, result.get("grainlearning") or {}
    heads = list(next(iter(posterior.values()), {}))  # mean, std and the quantiles (calibrate_bayes.QUANTILES)
    return {
        "version": str(info.get("version", "")), "scaling_stage": bool(info.get("scaling_stage")),
        "filtered": ", ".join(info.get("filtered", [])), "stop": str(info.get("stop")),
        "table": table(["parameter", *heads], [[n, *(format(s[h], ".5g") for h in heads)]
                                               for n, s in posterior.items()]),
        "samples_png": samples_figure(posterior, info),
        "iterations": table(["iteration", "samples", "sigma", "effective sample size", "best worst misfit", "runs used"],
                            [[i["iteration"], len(i["candidates"]), format(i["sigma"], ".3g"), format(i["ess"], ".3g"),
                              format(i["best_worst_misfit"], ".3g"), i["runs_used"]]
                             for i in info.get("iterations", [])]),
    }


def report_html(plan: Plan, history: list[Candidate], worst: list[float], best: Candidate, result: dict,
                out: Path, stiffness: str) -> str:
    """The page: `worst` is each candidate's worst misfit (in `history`'s order); `stiffness` the parameter a
    rescale sets (Plan.stiffness)."""
    from .validation.templating import environment

    rescaled = None
    if best.scaled_from:
        rescaled = {"source": best.scaled_from, "parameter": stiffness, "value": format(best.values[stiffness], ".6g"),
                    "factor": format(best.factor, ".6g")}
    context = {
        "method": plan.method.name, "engine": plan.engine, "met": result["met"],
        "tolerance": format(plan.method.tolerance, "g"), "runs": result["runs"], "budget": plan.method.budget,
        "rescaled": rescaled, "targets": targets_table(result),
        "curves_png": curves_figure(plan, history, worst, best, out),
        "candidates": candidates_table(plan, history, worst), "posterior": posterior_section(result),
    }
    return environment().get_template("calibration.html.j2").render(context)
