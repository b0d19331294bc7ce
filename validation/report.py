"""The comparison report: one self-contained HTML page (figures inlined) and a Markdown summary."""

from __future__ import annotations

import base64
import html
import json
import math
import re
from pathlib import Path

import numpy as np

from demcross.snapshots import SNAPSHOT_DIR, read_particles_vtu, snapshot_name

from .compare import (POST_MARGIN, POST_OUTSIDE_LIMIT, PRE_TOLERANCE, QUANTITIES, Group, Run, compare_scenario,
                      group_runs)

PAPER = {"particles": 3334, "bonds": 10350, "porosity": 0.35, "diameter_mm": "2-10"}
PICTURE_STEPS = (10, 50, 75, 100)
# Exact engines lie on top of each other: widths and dashes keep every curve visible in the overlay.
STYLES = {
    "reference": dict(color="black", lw=3.0, ls="-", alpha=0.45),
    "liggghts": dict(color="tab:blue", lw=1.6, ls="--"),
    "yade": dict(color="tab:green", lw=1.2, ls=":"),
    "esys": dict(color="tab:red", lw=1.6, ls="-"),
    "reference~esys": dict(color="tab:orange", lw=1.2, ls="--"),
}

NULL_RESULT = (
    "With the paper's stated numbers the platens travel a*t^2/2 = 5 micrometres in the 0.1 s of the test, "
    "while a bond breaks only at 1 mm of extension or compression, so no bond can break and the platen "
    "forces stay of order 1e-6 N. The stated parameters therefore cannot be those behind the paper's figures "
    "14-17; the `paper` preset changes only what docs/calibration.md lists to follow the paper's narrative."
)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_curves(groups: dict[str, Group], split: int | None, target: Path, title: str) -> Path:
    """Figures 16 and 17: intact bonds and both platen forces, every engine, ensemble bands."""
    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    for ax, q in zip(axes, ("bonds_intact", "top_force_N", "bottom_force_N")):
        for engine, g in sorted(groups.items(), key=lambda kv: kv[0] != "reference"):
            style = STYLES.get(engine, dict(lw=1.2))
            table = g.table(q)
            steps = table.index.to_numpy()
            if table.shape[1] > 1:
                ax.fill_between(steps, table.min(axis=1), table.max(axis=1), color=style.get("color"), alpha=0.2,
                                lw=0)
            base = g.base().data
            ax.plot(base["step"], base[q].astype(float), **style,
                    label=f"{engine} ({table.shape[1]} run{'s' if table.shape[1] > 1 else ''})")
        if split is not None:
            ax.axvline(split, color="grey", ls=":", lw=1)
        ax.set(xlabel="step", ylabel=QUANTITIES[q])
        ax.grid(alpha=0.3)
    axes[0].set_title("intact bonds (paper fig. 16)")
    axes[1].set_title("F1, top platen (paper fig. 17)")
    axes[2].set_title("F2, bottom platen (paper fig. 17)")
    axes[0].legend(fontsize=8)
    fig.suptitle(title + ("" if split is None else f"  (dotted: first break, step {split}; bands: min-max over realisations)"))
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
    fig.savefig(target, dpi=110)
    plt.close(fig)
    return target


def render_snapshot(vtu: Path, target: Path, colour_by: str = "broken_bonds", clim=None) -> Path:
    """Spheres as glyphs, rendered off-screen (no display needed)."""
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
    plotter = pv.Plotter(off_screen=True, window_size=(420, 420))
    plotter.add_mesh(glyphs, scalars="value", cmap="inferno_r", clim=clim, show_scalar_bar=False)
    plotter.view_isometric()
    plotter.background_color = "white"
    target.parent.mkdir(parents=True, exist_ok=True)
    plotter.screenshot(str(target))
    plotter.close()
    return target


def _img(path: Path, width: int | None = None) -> str:
    data = base64.b64encode(Path(path).read_bytes()).decode()
    w = f' width="{width}"' if width else ""
    return f'<img src="data:image/png;base64,{data}"{w}>'


def _table(rows: list[list], header: list[str]) -> str:
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in row) + "</tr>" for row in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _fmt(x) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    if isinstance(x, float):
        return f"{x:.3g}"
    return html.escape(str(x))


def _md_table(rows, header) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _milestone_table(groups: dict[str, Group]) -> str:
    """The calibrated preset against the paper's narrative, per engine (validation/milestones.py)."""
    from .milestones import MILESTONES, evaluate_run

    rows, windows = [], {}
    for engine, g in sorted(groups.items()):
        result = evaluate_run(g.base().path)
        windows = {name: r["window"] for name, r in result["milestones"].items()}
        cells = [html.escape(engine)]
        for m in MILESTONES:
            r = result["milestones"][m.name]
            mark = "ok" if r["ok"] else "MISS"
            cells.append(f"<span class='{'exact' if r['ok'] else 'unsupported'}'>{_fmt(r['step'])} {mark}</span>")
        pen = result.get("max_penetration_ratio")
        cells.append(_fmt(pen) if pen is not None else "not reported")
        rows.append(cells)
    header = ["engine"] + [f"{m.name} (step {windows[m.name][0]}-{windows[m.name][1]})" for m in MILESTONES]
    header.append("deepest platen penetration / radius")
    notes = "".join(f"<li><b>{m.name}</b>: {html.escape(m.narrative)}; first step with "
                    f"{'both platen forces' if m.quantity == 'platen_force' else 'broken bonds'} at "
                    f"{m.threshold:.0%} of {'the peak' if m.quantity == 'platen_force' else 'the initial bonds'}</li>"
                    for m in MILESTONES)
    text_rows = [[html.unescape(re.sub("<[^>]+>", "", c)) for c in row] for row in rows]
    return ("<h3>Milestones of the paper's narrative</h3>" + _table(rows, header) + f"<ul>{notes}</ul>"
            "<p>What the preset changes against the paper's numbers, and why: docs/calibration.md.</p>",
            _md_table(text_rows, header))


def write_report(runs: list[Run], failed: list[dict], out: Path, title: str = "demcross comparison",
                 missing_engines: dict[str, str] | None = None, specimen_stats: dict | None = None) -> tuple[Path, Path]:
    """report.html (self-contained) and summary.md in `out`; figures also kept in out/figures."""
    out = Path(out)
    figures = out / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    sections, md = [], [f"# {title}", ""]
    scenarios = group_runs(runs)

    if missing_engines:
        rows = [[html.escape(e), html.escape(why)] for e, why in missing_engines.items()]
        sections.append("<h2>Engines not installed</h2>" + _table(rows, ["engine", "why"]))
        md += ["Engines not installed: " + ", ".join(missing_engines), ""]
    if failed:
        rows = [[_fmt(f["scenario"]), _fmt(f["engine"]), _fmt(f["status"]), f"<pre>{html.escape(f['error'][:600])}</pre>",
                 _fmt(f["path"])] for f in failed]
        sections.append("<h2>Runs that failed</h2>" + _table(rows, ["scenario", "engine", "status", "error", "run"]))
        md += ["## Runs that failed", _md_table([[f["scenario"], f["engine"], f["status"]] for f in failed],
                                                ["scenario", "engine", "status"]), ""]

    if specimen_stats:
        s = specimen_stats
        rows = [
            ["spheres", s["particles"], PAPER["particles"]],
            ["bonds at the start", s["bonds"], PAPER["bonds"]],
            ["porosity", f"{s['porosity']:.3f} (against the {s['porosity_reference']})", PAPER["porosity"]],
            ["diameters [mm]", f"{2e3 * s['radius_m']['min']:.2f}-{2e3 * s['radius_m']['max']:.2f} "
                               f"(median {2e3 * s['radius_m']['median']:.2f})", PAPER["diameter_mm"]],
            ["mean coordination (bonds per sphere)", f"{s['mean_coordination']:.2f}", "—"],
        ]
        fig = plot_radius_distribution(s, figures / "diameters.png")
        sections.append("<h2>The specimen against the paper</h2>" + _table(rows, ["", "demcross", "paper"]) + _img(fig))
        md += ["## Specimen", _md_table(rows, ["", "demcross", "paper"]), ""]

    for scenario, groups in scenarios.items():
        result = compare_scenario(groups)
        split = result["split_step"]
        sec = [f"<h2>Scenario <code>{html.escape(scenario)}</code></h2>"]
        md += [f"## {scenario}", ""]
        if scenario == "paper-literal":
            sec.append(f"<p class='note'><b>The literal preset's null result.</b> {html.escape(NULL_RESULT)}</p>")
            md += [NULL_RESULT, ""]
        fig = plot_curves(groups, split, figures / f"{scenario}-curves.png", scenario)
        sec.append(_img(fig, 1100))

        if scenario == "paper":
            table_html, table_md = _milestone_table(groups)
            sec.append(table_html)
            md += ["Milestones of the paper's narrative:", "", table_md, ""]

        pics = []
        for engine, g in sorted(groups.items()):
            if "~" in engine:  # an emulating reference is an oracle, not an engine to look at
                continue
            base = g.base()
            cells = []
            for step in PICTURE_STEPS:
                vtu = base.path / SNAPSHOT_DIR / snapshot_name(step)
                if vtu.is_file():
                    png = render_snapshot(vtu, figures / f"{scenario}-{engine}-{step}.png", clim=(0, 6))
                    cells.append(f"<figure>{_img(png, 220)}<figcaption>{engine}, step {step}</figcaption></figure>")
            if cells:
                pics.append("<div class='row'>" + "".join(cells) + "</div>")
        if pics:
            sec.append("<h3>The specimen at steps 10, 50, 75, 100 (paper figs. 14-15)</h3>"
                       "<p>Colour: bonds broken per sphere (light = none, dark = 6 or more).</p>" + "".join(pics))

        # agreement
        rows = []
        for e in result["engines"]:
            row = [e, result["oracle"][e] if result["oracle"][e] != e else "(itself)"]
            for q in QUANTITIES:
                row.append(_fmt(result["pre"][q].get(e)))
            for q in QUANTITIES:
                post = result["post"][q].get(e)
                row.append(_fmt(post["outside_fraction"]) if post else "—")
            row.append(_fmt(result["law_deviation"]["top_force_N"].get(e)))
            rows.append(row)
        header = (["engine", "compared with"] + [f"pre: {q}" for q in QUANTITIES]
                  + [f"post: outside band, {q}" for q in QUANTITIES] + ["law deviation: top force vs reference"])
        split_text = f"step {split}" if split is not None else "never (nothing breaks: the whole run is compared tightly)"
        sec.append(
            f"<h3>Agreement</h3><p>Split at the first broken bond of any run: {split_text}. "
            f"<b>Pre</b>: largest difference from <code>{result['reference']}</code> before the split, relative to "
            f"the reference's largest value for forces (limit {PRE_TOLERANCE:g}), in bonds for the bond count "
            f"(limit 0). <b>Post</b>: fraction of the steps after the split where the engine's mean over its "
            f"realisations lies outside the min-max band of the realisations of the other engines held to the same "
            f"oracle, widened by {POST_MARGIN:.0%} of the range (limit {POST_OUTSIDE_LIMIT:.0%}). An engine whose law "
            f"differs from the paper's (ESyS-Particle: tension-only, binned bonds) is compared with "
            f"<code>reference~NAME</code>, the reference emulating that law; its distance from the paper's law is "
            f"the last column, explained by its fidelity table, and not flagged.</p>" + _table(rows, header))
        md += [f"Split step: {split_text}", "", _md_table(rows, header), ""]
        pair = result["pairwise"]["top_force_N"]
        prow = [[a] + [_fmt(pair[a][b]) for b in result["engines"]] for a in result["engines"]]
        sec.append("<p>Pairwise, top force before the split (relative):</p>" + _table(prow, [""] + result["engines"]))
        if result["flags"]:
            sec.append("<p class='flag'>Flagged:</p><ul>" + "".join(f"<li>{html.escape(f)}</li>" for f in result["flags"]) + "</ul>")
            md += ["Flagged:", *[f"- {f}" for f in result["flags"]], ""]
        else:
            sec.append("<p class='ok'>No engine flagged.</p>")
            md += ["No engine flagged.", ""]

        # timings
        rows = []
        for engine, g in sorted(groups.items()):
            t = [r.meta.get("timings_s", {}) for r in g.runs]
            rows.append([engine, len(g.runs), _fmt(float(np.mean([x.get("setup", np.nan) for x in t]))),
                         _fmt(float(np.mean([x.get("solve", np.nan) for x in t]))),
                         _fmt(float(np.mean([x.get("total", np.nan) for x in t]))),
                         html.escape(str(g.base().meta["engine"].get("version") or ""))])
        sec.append("<h3>Run times (mean per run, seconds)</h3>" + _table(rows, ["engine", "runs", "set-up", "solve", "total", "version"]))
        md += [_md_table([[html.unescape(str(c)) for c in r] for r in rows], ["engine", "runs", "set-up [s]", "solve [s]", "total [s]", "version"]), ""]
        sections.append("\n".join(sec))

    # fidelity tables, one per engine
    fid = ["<h2>Fidelity of each engine to the paper's law</h2>"]
    seen = {}
    for r in runs:
        seen.setdefault(r.engine, r.meta.get("fidelity", []))
    for engine, table in sorted(seen.items()):
        rows = [[html.escape(i["part"]), html.escape(i["law"]), f"<span class='{i['level']}'>{i['level']}</span>",
                 html.escape(i["how"])] for i in table]
        fid.append(f"<h3>{html.escape(engine)}</h3>" + _table(rows, ["part", "the paper's law", "level", "how"]))
    sections.append("\n".join(fid))

    page = f"""<!doctype html><html><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>
body {{ font-family: sans-serif; max-width: 1180px; margin: 2em auto; color: #222; }}
table {{ border-collapse: collapse; margin: .6em 0; font-size: 14px; }}
td, th {{ border: 1px solid #ccc; padding: 3px 7px; vertical-align: top; }}
th {{ background: #f2f2f2; }}
.row {{ display: flex; gap: 6px; }} figure {{ margin: 0; text-align: center; font-size: 13px; }}
.exact {{ color: #176117; }} .approximated {{ color: #9a6a00; }} .unsupported {{ color: #b00; font-weight: bold; }}
.flag {{ color: #b00; font-weight: bold; }} .ok {{ color: #176117; }} .note {{ background: #f7f7e8; padding: .6em; }}
pre {{ white-space: pre-wrap; margin: 0; font-size: 12px; }}
</style></head><body><h1>{html.escape(title)}</h1>
{''.join(sections)}
</body></html>"""
    report = out / "report.html"
    report.write_text(page)
    summary = out / "summary.md"
    summary.write_text("\n".join(md) + "\n")
    (out / "comparison.json").write_text(json.dumps(
        {s: compare_scenario(g) for s, g in scenarios.items()}, indent=2, default=float) + "\n")
    return report, summary
