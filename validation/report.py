"""The comparison report: one self-contained HTML page (figures inlined) and a Markdown summary.

The numbers come from one `Comparison` (validation/compare.py), computed once. This module turns it
into figures and tables, and two jinja2 templates (validation/templates/) lay them out: every table is
built once here, as rows of plain text, and each template writes it in its own markup.
"""

from __future__ import annotations

import base64
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from demcross import atomic
from demcross.response import PROPERTIES
from demcross.snapshots import read_particles_vtu

from .compare import (FAILURE_QUANTITIES, POST_MARGIN, POST_OUTSIDE_LIMIT, PRE_TOLERANCE, QUANTITIES, Comparison,
                      ScenarioResult)
from .milestones import FAILURE_NUMBERS

PAPER = {"particles": 3334, "bonds": 10350, "porosity": 0.35, "diameter_mm": "2-10"}
TEMPLATES = Path(__file__).parent / "templates"

# Curve styles by an engine's place in the comparison (the reference first). Exact engines lie on top of
# each other: each later curve is thinner and dashed differently, so every one stays visible.
PALETTE = ("black", "tab:blue", "tab:green", "tab:red", "tab:orange", "tab:purple", "tab:brown", "tab:pink",
           "tab:olive", "tab:cyan")
DASHES = ("-", "--", ":", "-.")

# The specimen pictures: bonds broken per sphere, on one colour scale for every picture.
PICTURE_QUANTITY = "broken_bonds"
PICTURE_LABEL = "bonds broken per sphere [count]"
PICTURE_RANGE = (0, 6)
PICTURE_CMAP = "inferno_r"
LATERAL_MARKERS = 12  # triangles along a lateral-stress curve


def curve_style(index: int) -> dict:
    style = dict(color=PALETTE[index % len(PALETTE)], ls=DASHES[index % len(DASHES)],
                 lw=max(3.0 - 0.6 * index, 1.0))
    if index == 0:
        style["alpha"] = 0.45
    return style


# ----------------------------------------------------------------------------- tables


@dataclass
class Cell:
    text: str
    css: str | None = None  # a class of the HTML page's style sheet
    pre: bool = False  # preformatted (an engine's error output)


@dataclass
class Table:
    header: list[str]
    rows: list[list[Cell]]
    caption: str = ""


def fmt(x) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    if isinstance(x, (float, np.floating)):
        return f"{x:.3g}"
    return str(x)


def table(header, rows, caption: str = "") -> Table:
    return Table(list(header), [[c if isinstance(c, Cell) else Cell(fmt(c)) for c in row] for row in rows], caption)


def specimen_table(s: dict) -> Table:
    return table(["", "demcross", "paper"], [
        ["spheres", s["particles"], PAPER["particles"]],
        ["bonds at the start", s["bonds"], PAPER["bonds"]],
        ["porosity", f"{s['porosity']:.3f} (against the {s['porosity_reference']})", PAPER["porosity"]],
        ["diameters [mm]", f"{2e3 * s['radius_m']['min']:.2f}-{2e3 * s['radius_m']['max']:.2f} "
                           f"(median {2e3 * s['radius_m']['median']:.2f})", PAPER["diameter_mm"]],
        ["mean coordination (bonds per sphere)", f"{s['mean_coordination']:.2f}", "—"],
    ])


def failed_table(failed: list[dict]) -> Table:
    return table(["scenario", "engine", "status", "error", "run"],
                 [[f["scenario"], f["engine"], f["status"], Cell(str(f.get("error") or "")[:600], pre=True), f["path"]]
                  for f in failed])


def agreement_table(s: ScenarioResult) -> Table:
    rows = []
    for e in s.engines:
        post = [fmt(e.post[q]["outside_fraction"]) if e.post.get(q) else "—" for q in QUANTITIES]
        rows.append([e.label, e.oracle if e.oracle != e.label else "(itself)", *[e.pre[q] for q in QUANTITIES],
                     *post, e.law_deviation.get("top_force_N")])
    header = (["engine", "compared with"] + [f"pre: {q}" for q in QUANTITIES]
              + [f"post: outside band, {q}" for q in QUANTITIES] + ["law deviation: top force vs reference"])
    return table(header, rows)


# each macro property's label and unit, from its declaration (demcross.response.Response)
MACRO_LABELS = {name: info.label if info.unit == "1" else f"{info.label} [{info.unit}]"
                for name, info in PROPERTIES.items()}
PEAK_NOT_REACHED = "peak not reached"


def _null_text(v, runs: int) -> str:
    if v.peak_not_reached == runs:
        return f"null: {PEAK_NOT_REACHED}"
    return "null"


def _spread_text(v) -> str:
    width = v.high - v.low
    relative = f" ({fmt(100 * width / abs(v.mean))} % of the mean)" if v.mean else ""
    return f"{fmt(width)}{relative}, {fmt(v.low)} to {fmt(v.high)}"


def macro_table(s: ScenarioResult) -> Table:
    """Each macro property the load case produces, per engine: ensemble mean, min-max spread, and the
    mean's difference from the engine's oracle."""
    rows = []
    for p in s.macro_properties:
        for e in s.engines:
            v = e.macro[p]
            counted = sum(x is not None for x in v.values)
            realisations = f"{counted} of {e.runs}" if counted < e.runs else str(e.runs)
            if v.peak_not_reached and counted:
                realisations += f" ({v.peak_not_reached} {PEAK_NOT_REACHED})"
            if v.mean is None:
                value, spread = Cell(_null_text(v, e.runs), "unsupported"), "—"
            else:
                value, spread = v.mean, _spread_text(v) if counted > 1 else "—"
            if e.oracle == e.label:
                diff, rel = "(itself)", "—"
            else:
                diff, rel = v.difference, (fmt(100 * v.relative_difference) + " %"
                                           if v.relative_difference is not None else "—")
            law = (fmt(100 * v.law_deviation) + " %") if v.law_deviation is not None else "—"
            rows.append([MACRO_LABELS.get(p, p), e.label, e.oracle if e.oracle != e.label else "(itself)",
                         realisations, value, spread, diff, rel, law])
    return table(["property", "engine", "compared with", "realisations", "mean", "spread: max − min, min to max",
                  "mean − oracle's mean", "relative", f"law deviation: vs {s.reference}"], rows)


def pairwise_table(s: ScenarioResult, quantity: str = "top_force_N") -> Table:
    pair = s.pairwise[quantity]
    return table([""] + s.labels, [[a] + [pair[a][b] for b in s.labels] for a in s.labels])


def timings_table(s: ScenarioResult) -> Table:
    rows = [[e.label, e.runs, e.timings_s["setup"], e.timings_s["solve"], e.timings_s["total"], e.version]
            for e in sorted(s.engines, key=lambda e: e.label)]
    return table(["engine", "runs", "set-up [s]", "solve [s]", "total [s]", "version"], rows)


def milestone_table(s: ScenarioResult) -> tuple[Table, list] | None:
    """The scenario against the paper's narrative, per engine (validation/milestones.py)."""
    from .milestones import MILESTONES

    measured = sorted((e for e in s.engines if e.milestones), key=lambda e: e.label)
    if not measured:
        return None
    rows = []
    for e in measured:
        cells = [Cell(e.label)]
        for m in MILESTONES:
            r = e.milestones["milestones"][m.name]
            cells.append(Cell(f"{fmt(r['step'])} {'ok' if r['ok'] else 'MISS'}", "exact" if r["ok"] else "unsupported"))
        pen = e.milestones.get("max_penetration_ratio")
        cells.append(Cell(fmt(pen) if pen is not None else "not reported"))
        rows.append(cells)
    windows = {name: r["window"] for name, r in measured[-1].milestones["milestones"].items()}
    header = ["engine"] + [f"{m.name} (step {windows[m.name][0]}-{windows[m.name][1]})" for m in MILESTONES]
    header.append("deepest platen penetration / radius")
    notes = [{"name": m.name, "narrative": m.narrative,
              "rule": f"first step with {'both platen forces' if m.quantity == 'platen_force' else 'broken bonds'} "
                      f"at {m.threshold:.0%} of {'the peak' if m.quantity == 'platen_force' else 'the initial bonds'}"}
             for m in MILESTONES]
    return table(header, rows), notes


# ----------------------------------------------------------------------------- failure: events and fragments

MODE_COLOURS = {"tension": "tab:red", "compression": "tab:blue", "shear": "tab:green"}


def failure_engines(s: ScenarioResult) -> list:
    return sorted((e for e in s.engines if e.failure is not None), key=lambda e: e.label)


def narrative_table(s: ScenarioResult) -> Table:
    """The paper's narrative as numbers (validation/milestones.py FAILURE_NUMBERS), per engine: the
    unperturbed run, and the min-max over its realisations."""
    rows = []
    for e in failure_engines(s):
        cells = [e.label, e.runs]
        for k in FAILURE_NUMBERS:
            v = e.failure.narrative[k]
            base = v.values[0]
            if v.mean is None:
                cells.append(Cell("never" if k != "fragments_at_step_100" else "no row at step 100", "unsupported"))
            elif e.runs > 1:
                cells.append(f"{fmt(base)} ({fmt(v.low)} to {fmt(v.high)})")
            else:
                cells.append(fmt(base))
        rows.append(cells)
    return table(["engine", "realisations", *FAILURE_NUMBERS.values()], rows,
                 "the unperturbed run, and in brackets the min to max over the realisations")


def events_table(s: ScenarioResult) -> Table:
    """Each engine's events against its oracle's (unperturbed runs): where they part, how many agree before,
    how far apart the midpoints are; and after the split, the failure quantities' outside-band fractions."""
    rows = []
    for e in failure_engines(s):
        f, a = e.failure, e.failure.agreement
        modes = ", ".join(f"{m} {n}" for m, n in f.by_mode.items() if n) or "none"
        post = [fmt(f.post[q]["outside_fraction"]) if f.post.get(q) else "—" for q in FAILURE_QUANTITIES]
        if a is None:
            rows.append([e.label, "(itself)", f"{f.events} ({modes})", "—", "—", "—", *post])
            continue
        split = "never: every event identical" if a["split_step"] is None else f"step {a['split_step']}"
        rows.append([e.label, e.oracle, f"{f.events} ({modes})", split, a["identical_events"],
                     fmt(a["max_position_difference_m"]), *post])
    return table(["engine", "compared with", "breaks", "events part at", "identical events before",
                  "largest midpoint difference before [m]", *[f"post: outside band, {q}" for q in FAILURE_QUANTITIES]],
                 rows)


def plot_failure_curves(s: ScenarioResult, styles: dict[str, dict], target: Path) -> Path:
    """Cumulative breaks by mode, the fragment count and the largest fragment's mass fraction against the
    step, every engine with its ensemble band (as the force curves)."""
    plt = _plt()
    engines = failure_engines(s)
    modes = [q for q in ("breaks_tension", "breaks_compression", "breaks_shear")
             if any(max(e.failure.curves[q].high or [0]) > 0 for e in engines)] or ["breaks_tension"]
    panels = modes + ["fragments", "largest_fragment_mass_fraction"]
    fig, axes = plt.subplots(1, len(panels), figsize=(3.6 * len(panels), 3.8))
    for ax, q in zip(axes, panels):
        for e in engines:
            style, curve = styles[e.label], e.failure.curves[q]
            if curve.realisations > 1:
                ax.fill_between(curve.step, curve.low, curve.high, color=style["color"], alpha=0.2, lw=0)
            ax.plot(curve.base_step, curve.base, **style, label=e.label)
        if s.split_step is not None:
            ax.axvline(s.split_step, color="grey", ls=":", lw=1)
        if q == "fragments":
            ax.set_yscale("log")
        ax.set(xlabel="step", title=FAILURE_QUANTITIES[q])
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"{s.name}: break events and fragments (bands: min-max over realisations)")
    fig.tight_layout()
    target.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(target, dpi=110)
    plt.close(fig)
    return target


def plot_fragment_masses(s: ScenarioResult, styles: dict[str, dict], target: Path) -> Path:
    """The fragment mass distribution at the end: the mass fraction held by fragments of at most a given
    mass, each realisation (the unperturbed one thicker)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for e in failure_engines(s):
        style = styles[e.label]
        for k, masses in enumerate(e.failure.final_masses):
            m = np.sort(np.asarray(masses, dtype=float))
            if not len(m) or m.sum() <= 0:
                continue
            cumulative = np.cumsum(m) / m.sum()
            ax.step(m, cumulative, where="post", color=style["color"], ls=style["ls"],
                    lw=style["lw"] if k == 0 else 0.7, alpha=1.0 if k == 0 else 0.5,
                    label=e.label if k == 0 else None)
    ax.set(xscale="log", xlabel="fragment mass [kg]", ylabel="mass fraction in fragments of at most this mass",
           title=f"{s.name}: fragment masses at the last step", ylim=(0, 1.02))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    target.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(target, dpi=110)
    plt.close(fig)
    return target


def picture_steps(s: ScenarioResult) -> list[int]:
    """The steps of the crack pictures: the scenario's snapshot steps (the paper's images), else the last."""
    steps = sorted({step for e in s.engines for step, _ in e.snapshots})
    return steps or [s.steps]


def plot_cracks(events, steps: list[int], label: str, bounds, target: Path) -> Path:
    """The break events up to each step as points at their bonds' midpoints, coloured by mode (a crack
    picture per step, all on the same axes)."""
    import pandas as pd

    plt = _plt()
    ev = pd.read_parquet(events) if not hasattr(events, "columns") else events
    fig = plt.figure(figsize=(3.3 * len(steps), 3.6))
    for k, step in enumerate(steps):
        ax = fig.add_subplot(1, len(steps), k + 1, projection="3d")
        upto = ev[ev["step"] <= step]
        for mode, colour in MODE_COLOURS.items():
            pts = upto[upto["mode"] == mode]
            if len(pts):
                ax.scatter(pts["x"], pts["y"], pts["z"], s=3, color=colour, depthshade=False,
                           label=f"{mode} ({len(pts)})")
        (x0, y0, z0), (x1, y1, z1) = bounds
        ax.set(xlim=(x0, x1), ylim=(y0, y1), zlim=(z0, z1), title=f"{label}, step {step}: {len(upto)} breaks")
        ax.set_xticklabels([]), ax.set_yticklabels([]), ax.set_zticklabels([])
        if len(upto):
            ax.legend(fontsize=7, loc="upper left", markerscale=3)
    fig.tight_layout()
    target.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(target, dpi=100)
    plt.close(fig)
    return target


def failure_section(s: ScenarioResult, styles: dict[str, dict], figure) -> dict | None:
    """The report's failure part of one scenario: None where no engine logged breaks."""
    import pandas as pd

    engines = failure_engines(s)
    broke = [max(e.failure.curves[q].high, default=0.0) for e in engines
             for q in ("breaks_tension", "breaks_compression", "breaks_shear")]
    if not engines or not max(broke) > 0:
        return None  # no engine logged breaks, or none broke: nothing to show
    tables = {e.label: pd.read_parquet(e.failure.events_path) for e in engines}
    points = [t[["x", "y", "z"]].to_numpy(float) for t in tables.values() if len(t)]
    if points:
        allp = np.concatenate(points)
        lo, hi = allp.min(axis=0), allp.max(axis=0)
        pad = 0.05 * float(np.max(hi - lo) or 1.0)
        bounds = (tuple(lo - pad), tuple(hi + pad))
    else:
        bounds = ((0.0, 0.0, 0.0), (1.0, 1.0, 1.0))
    steps = picture_steps(s)
    return {
        "curves_png": plot_failure_curves(s, styles, figure(s.name, "failure")),
        "masses_png": plot_fragment_masses(s, styles, figure(s.name, "fragment-masses")),
        "cracks": [(e.label, plot_cracks(tables[e.label], steps, e.label, bounds, figure(s.name, e.label, "cracks")))
                   for e in engines if not e.emulates],
        "narrative": narrative_table(s), "events": events_table(s), "steps": steps,
    }


def fidelity_tables(c: Comparison) -> list[tuple[str, Table]]:
    return [(label, table(["part", "the paper's law", "level", "how"],
                          [[i["part"], i["law"], Cell(i["level"], i["level"]), i["how"]] for i in rows]))
            for label, rows in c.fidelity.items()]


# ----------------------------------------------------------------------------- figures


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_stress_strain(s: ScenarioResult, styles: dict[str, dict], ax) -> None:
    """The macro response, every engine overlaid like figure 17: the unperturbed run, the min-max band of
    the stress over realisations at each step (drawn at their mean strain), and that run's peak marked;
    under `confined` also the lateral stress (triangles, with its band), against the same axial strain."""
    lateral = False
    for e in s.engines:
        c = e.stress_strain
        if c is None:
            continue
        style = styles[e.label]
        if c.realisations > 1:
            ax.fill_between(c.strain, c.low, c.high, color=style["color"], alpha=0.2, lw=0)
        ax.plot(c.base_strain, c.base_stress, **style,
                label=f"{e.label} ({c.realisations} run{'s' if c.realisations > 1 else ''})"
                      + ("" if c.base_peak else f", {PEAK_NOT_REACHED}"))
        if c.base_peak:
            ax.scatter(*c.base_peak, marker="o", s=30, color=style["color"], zorder=5)
        if c.base_lateral is not None:
            lateral = True
            if c.realisations > 1:
                ax.fill_between(c.strain, c.lateral_low, c.lateral_high, color=style["color"], alpha=0.12, lw=0)
            # the engines already differ by dash pattern: the lateral curve keeps its engine's and adds triangles
            ax.plot(c.base_strain, c.base_lateral, **style, marker="v", markersize=4,
                    markevery=max(1, len(c.base_strain) // LATERAL_MARKERS), label=f"{e.label}, lateral stress")
    ax.set(xlabel="axial strain", ylabel="axial and lateral stress [Pa]" if lateral else "axial stress [Pa]",
           title=f"stress-strain, {s.case} on a {s.shape} (dot: the unperturbed run's peak"
                 + ("; triangles: lateral stress)" if lateral else ")"))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)


def plot_curves(s: ScenarioResult, styles: dict[str, dict], target: Path) -> Path:
    """Figures 16 and 17: intact bonds and both platen forces, every engine, ensemble bands; below them
    the stress-strain curves where the runs have a macro response."""
    plt = _plt()
    if any(e.stress_strain for e in s.engines):
        fig, panels = plt.subplot_mosaic([["bonds", "top", "bottom"], ["response", "response", "."]],
                                         figsize=(15, 8.4))
        plot_stress_strain(s, styles, panels["response"])
        axes = [panels["bonds"], panels["top"], panels["bottom"]]
    else:
        fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    for ax, q in zip(axes, ("bonds_intact", "top_force_N", "bottom_force_N")):
        for e in s.engines:
            style = styles[e.label]
            curve = e.curves[q]
            if curve.realisations > 1:
                ax.fill_between(curve.step, curve.low, curve.high, color=style["color"], alpha=0.2, lw=0)
            ax.plot(curve.base_step, curve.base, **style,
                    label=f"{e.label} ({curve.realisations} run{'s' if curve.realisations > 1 else ''})")
        if s.split_step is not None:
            ax.axvline(s.split_step, color="grey", ls=":", lw=1)
        ax.set(xlabel="step", ylabel=QUANTITIES[q])
        ax.grid(alpha=0.3)
    axes[0].set_title("intact bonds (paper fig. 16)")
    axes[1].set_title("F1, top platen (paper fig. 17)")
    axes[2].set_title("F2, bottom platen (paper fig. 17)")
    axes[0].legend(fontsize=8)
    fig.suptitle(s.name + ("" if s.split_step is None else
                           f"  (dotted: first break, step {s.split_step}; bands: min-max over realisations)"))
    fig.tight_layout()
    target.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(target, dpi=110)
    plt.close(fig)
    return target


def plot_radius_distribution(stats: dict, target: Path) -> Path:
    plt = _plt()
    h = stats["diameter_histogram_mm"]
    fig, ax = plt.subplots(figsize=(5, 3.2))
    ax.stairs(h["counts"], h["edges"], fill=True, alpha=0.6)
    ax.set(xlabel="diameter [mm]", ylabel="spheres", title="sphere diameters (paper: 2-10 mm)")
    fig.tight_layout()
    target.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(target, dpi=110)
    plt.close(fig)
    return target


def render_snapshot(vtu: Path, target: Path, colour_by: str = PICTURE_QUANTITY, clim=PICTURE_RANGE,
                    label: str = PICTURE_LABEL) -> Path:
    """Spheres as glyphs, rendered off-screen (no display needed), with the colour scale."""
    import pyvista as pv
    import vtk

    vtk.vtkLogger.SetStderrVerbosity(vtk.vtkLogger.VERBOSITY_OFF)
    points, data = read_particles_vtu(vtu)
    cloud = pv.PolyData(points)
    cloud["diameter"] = 2 * data["radius"]
    scalars = data.get(colour_by)
    if scalars is None:
        scalars = np.linalg.norm(data["displacement"], axis=1) if "displacement" in data else data["radius"]
    cloud["value"] = np.asarray(scalars, dtype=float)
    glyphs = cloud.glyph(geom=pv.Sphere(theta_resolution=12, phi_resolution=12), scale="diameter", orient=False)
    plotter = pv.Plotter(off_screen=True, window_size=(420, 480))
    plotter.add_mesh(glyphs, scalars="value", cmap=PICTURE_CMAP, clim=clim, show_scalar_bar=True,
                     scalar_bar_args=dict(title=label, n_labels=clim[1] - clim[0] + 1 if clim else 5, fmt="%.0f",
                                          color="black", vertical=False, position_x=0.12, position_y=0.03,
                                          width=0.76, height=0.1, title_font_size=21, label_font_size=22))
    plotter.view_isometric()
    plotter.camera.zoom(0.85)  # keeps the specimen clear of the colour scale below it
    plotter.background_color = "white"
    target.parent.mkdir(parents=True, exist_ok=True)
    plotter.screenshot(str(target))
    plotter.close()
    return target


def file_stem(*parts: str) -> str:
    """A figure's file name from names a user chose (a scenario's, an engine's): never a path."""
    return re.sub(r"[^A-Za-z0-9_.~-]+", "_", "-".join(parts)).lstrip(".") or "_"


def image(path: Path) -> str:
    """A PNG as a data URI, so that the page is one file."""
    return "data:image/png;base64," + base64.b64encode(Path(path).read_bytes()).decode()


# ----------------------------------------------------------------------------- the page


@dataclass
class ScenarioSection:
    result: ScenarioResult
    curves_png: Path
    agreement: Table
    pairwise: Table
    timings: Table
    milestones: tuple[Table, list] | None
    macro: Table | None = None
    pictures: list[dict] = field(default_factory=list)  # one row per engine: label, [(step, png)]
    failure: dict | None = None  # failure_section: figures and tables of the events and fragments


def _environment():
    import jinja2

    return jinja2.Environment(loader=jinja2.FileSystemLoader(TEMPLATES), undefined=jinja2.StrictUndefined,
                              autoescape=jinja2.select_autoescape(["html.j2"]), trim_blocks=True,
                              lstrip_blocks=True, keep_trailing_newline=True)


def _md_cell(text: str) -> str:
    return " ".join(str(text).split()).replace("|", "\\|")


def write_report(comparison: Comparison, out: Path, title: str = "demcross comparison") -> tuple[Path, Path]:
    """report.html (self-contained), summary.md and comparison.json in `out`; figures also in out/figures."""
    out = Path(out)
    figures = out / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    order = list(dict.fromkeys(e.label for s in comparison.scenarios for e in s.engines))
    used: set[str] = set()

    def figure(*parts: str) -> Path:
        stem = file_stem(*parts)
        while stem in used:  # two names that differ only in characters a file name cannot carry
            stem += "_"
        used.add(stem)
        return figures / f"{stem}.png"

    styles = {label: curve_style(i) for i, label in enumerate(order)}

    sections = []
    for s in comparison.scenarios:
        pictures = []
        for e in sorted(s.engines, key=lambda e: e.label):
            cells = [(step, render_snapshot(Path(vtu), figure(s.name, e.label, str(step))))
                     for step, vtu in e.snapshots]
            if cells:
                pictures.append({"label": e.label, "cells": cells})
        sections.append(ScenarioSection(
            result=s, curves_png=plot_curves(s, styles, figure(s.name, "curves")),
            agreement=agreement_table(s), pairwise=pairwise_table(s), timings=timings_table(s),
            milestones=milestone_table(s), macro=macro_table(s) if s.macro_properties else None,
            pictures=pictures, failure=failure_section(s, styles, figure)))

    context = dict(
        title=title, comparison=comparison, sections=sections, image=image,
        specimen=specimen_table(comparison.specimen) if comparison.specimen else None,
        diameters_png=plot_radius_distribution(comparison.specimen, figure("diameters"))
        if comparison.specimen else None,
        failed=failed_table(comparison.failed) if comparison.failed else None,
        missing=table(["engine", "why"], comparison.missing_engines.items()),
        fidelity=fidelity_tables(comparison),
        held_to_emulation=sorted({e.label for s in comparison.scenarios for e in s.engines
                                  if e.oracle != e.label and e.oracle != s.reference}),
        limits=dict(pre=PRE_TOLERANCE, post_margin=POST_MARGIN, post_outside=POST_OUTSIDE_LIMIT),
        picture=dict(label=PICTURE_LABEL, range=PICTURE_RANGE),
    )
    env = _environment()
    env.filters["md"] = _md_cell
    env.globals["fmt"] = fmt
    report = out / "report.html"
    atomic.write_text(report, env.get_template("report.html.j2").render(context))
    summary = out / "summary.md"
    atomic.write_text(summary, env.get_template("summary.md.j2").render(context))
    atomic.write_json(out / "comparison.json", comparison.as_json(), default=float)
    return report, summary
