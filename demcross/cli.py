"""The `demcross` command line. Every user error exits 2 with one message, never a traceback."""

from __future__ import annotations

import json
import math
import os
import sys
from pathlib import Path

import click

from .errors import EXIT_INTERRUPTED, EXIT_INVALID_INPUT, DemcrossError, InputError, os_error_text
from .outdir import OutputFolder
from .rundir import RunDir
from .runs import edited_inputs, meta_value, read_run, read_run_dataset, read_run_meta


def _fail(exc: DemcrossError):
    click.echo(f"error: {exc}", err=True)
    sys.exit(exc.exit_code)


class _Group(click.Group):
    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except DemcrossError as exc:
            _fail(exc)
        except KeyboardInterrupt:
            click.echo("interrupted", err=True)
            sys.exit(EXIT_INTERRUPTED)
        except BrokenPipeError:  # `demcross show run | head`: the reader left; nothing to say
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            sys.exit(141)
        except OSError as exc:  # the OS refused a path the user gave (disk full, read-only, permissions)
            click.echo(f"error: {os_error_text(exc)}", err=True)
            sys.exit(EXIT_INVALID_INPUT)
        except MemoryError:
            click.echo("error: out of memory: the specimen or the run is too large for this machine "
                       "(demcross run estimates this beforehand unless --no-limits)", err=True)
            sys.exit(EXIT_INVALID_INPUT)


def positive_hours(ctx, param, value):
    if value is not None and not (math.isfinite(value) and value > 0):
        raise click.BadParameter(f"{value!r}: must be a finite number of hours > 0")
    return value


@click.group(cls=_Group)
@click.version_option(package_name="demcross")
def main():
    """Run the bonded cube crush of Nowicki's paper on several DEM engines and compare them."""


scenario_arg = click.argument("scenario")
set_opt = click.option("--set", "overrides", multiple=True, metavar="KEY.PATH=VALUE",
                       help="override any scenario field, e.g. --set time.steps=200 (value is TOML)")


@main.command()
@scenario_arg
@click.option("--engine", default="reference", show_default=True, help="reference, liggghts, yade, esys or lammps")
@click.option("--out", type=click.Path(path_type=Path), required=True, help="run directory to create")
@set_opt
@click.option("--ranks", type=int, default=None, help="MPI ranks (engines that take them)")
@click.option("--threads", type=int, default=None, help="threads (engines that take them)")
@click.option("--timeout", type=float, default=None, help="kill the engine after this many seconds")
@click.option("--force", is_flag=True, help="replace an existing run directory")
@click.option("--allow-unstable", is_flag=True, help="run a dt above the stability limit (stability studies)")
@click.option("--max-hours", type=float, default=None, callback=positive_hours,
              help="refuse a run estimated to take longer (default 24)")
@click.option("--no-limits", is_flag=True, help="run even what the size/memory/time estimate refuses")
@click.option("--quiet", is_flag=True)
def run(scenario, engine, out, overrides, ranks, threads, timeout, force, allow_unstable, max_hours, no_limits,
        quiet):
    """Run SCENARIO (a TOML file or a preset name) on one engine into a new run directory."""
    from .runner import RunRequest, execute
    from .scenario import load_scenario

    sc = load_scenario(scenario, list(overrides))
    path = execute(RunRequest(
        scenario=sc, engine=engine, out=out, force=force, ranks=ranks, threads=threads, timeout_s=timeout,
        allow_unstable=allow_unstable, scenario_source=scenario, overrides=list(overrides), quiet=quiet,
        limits=_limits(max_hours, no_limits),
    ))
    if not quiet:
        click.echo(_summary_text(path))


def _limits(max_hours, no_limits):
    from .budget import DEFAULT_MAX_HOURS, Limits

    return Limits(max_hours=DEFAULT_MAX_HOURS if max_hours is None else max_hours, enforce=not no_limits)


@main.command()
@click.argument("run_dir", type=click.Path(path_type=Path))
@click.option("--out", type=click.Path(path_type=Path), required=True, help="new run directory")
@click.option("--force", is_flag=True)
@click.option("--accept-edits", is_flag=True,
              help="run inputs/ edited since the run, as a new run (recorded as such in run.json)")
@click.option("--no-limits", is_flag=True, help="run even what the size/memory/time estimate refuses")
@click.option("--quiet", is_flag=True)
def rerun(run_dir, out, force, accept_edits, no_limits, quiet):
    """Repeat a run exactly from its run.json and its own specimen files."""
    from .runner import execute, rerun_request

    meta, _ = read_run(run_dir, need_dataset=False)
    edited = edited_inputs(run_dir, meta)
    if edited and not accept_edits:
        raise InputError(
            f"{run_dir}: {', '.join(edited)} changed since the run (its sha256 differs from the one in "
            "run.json): a rerun repeats a run exactly; pass --accept-edits to run the edited inputs as a new run"
        )
    req = rerun_request(run_dir, out, force)
    req.quiet = quiet
    req.limits = _limits(None, no_limits)
    if edited:
        req.scenario_source = f"{req.scenario_source}, with edited inputs accepted (--accept-edits): {', '.join(edited)}"
    path = execute(req)
    if not quiet:
        click.echo(_summary_text(path))


@main.command()
@scenario_arg
@set_opt
@click.option("--json", "as_json", is_flag=True)
@click.option("--no-limits", is_flag=True, help="build even a specimen too large for this machine's memory")
def stability(scenario, overrides, as_json, no_limits):
    """The stable time step of SCENARIO's specimen: eigenvalue limit and simple estimates."""
    from . import budget
    from .scenario import load_scenario
    from .specimen import build_specimen
    from .runner import resolve_dt

    sc = load_scenario(scenario, list(overrides))
    budget.check(sc, None, _limits(None, no_limits))
    sp = build_specimen(sc)
    _, step = resolve_dt(sc, sp, allow_unstable=True, solve=True)
    auto = sc.model_copy(update={"time": sc.time.model_copy(update={"dt": "auto"})})  # scenarios are frozen
    _, auto_step = resolve_dt(auto, sp, allow_unstable=True)
    limit = {**step.as_dict(), "dt_auto": auto_step.dt,
             "dt_auto_predicted_error": auto_step.predicted_error}
    if as_json:
        click.echo(json.dumps(limit, indent=2))
        return
    how = (f"safety {sc.time.safety}" if sc.time.safety is not None else
           f"accuracy {sc.time.accuracy:g}, predicted error {auto_step.predicted_error:.2g}")
    click.echo(
        f"stability limit 2/omega_max   {limit['dt_limit']:.5g} s  (largest eigenvalue of M^-1 K, sparse solver; "
        f"platen springs on {limit['spheres_in_platen_reach']:.0f} of {sp.n} spheres)\n"
        f"Gershgorin bound              {limit['dt_gershgorin']:.5g} s  (never above the limit)\n"
        f"single-spring estimate        {limit['dt_single_spring']:.5g} s  (min 2*sqrt(m/sum k) per sphere)\n"
        f"dt = \"auto\"                  {limit['dt_auto']:.5g} s  ({how})"
    )


@main.command()
def schema():
    """Print the scenario's JSON Schema."""
    from .scenario import json_schema

    click.echo(json.dumps(json_schema(), indent=2))


@main.command()
def presets():
    """List the scenarios shipped with demcross."""
    from .scenario import load_scenario, preset_names

    for name in preset_names():
        click.echo(f"{name:16s} {load_scenario(name).description}")


@main.command()
@scenario_arg
@set_opt
@click.option("--out", type=click.Path(path_type=Path), default=None, help="folder for CSV + VTU export")
@click.option("--json", "as_json", is_flag=True)
@click.option("--no-limits", is_flag=True, help="build even a specimen too large for this machine's memory")
def specimen(scenario, overrides, out, as_json, no_limits):
    """Build SCENARIO's specimen, print its statistics, optionally export it (CSV, VTU)."""
    from . import budget
    from .scenario import load_scenario
    from .specimen import build_specimen

    sc = load_scenario(scenario, list(overrides))
    budget.check(sc, None, _limits(None, no_limits))
    if out is not None:
        out = OutputFolder.of(out, "specimen").claim()
    sp = build_specimen(sc)
    stats = sp.statistics()
    if out is not None:
        try:
            sp.write_csv(out)
            sp.write_vtu(out / "specimen.vtu")
        except OSError as exc:
            raise InputError(f"--out {str(out)!r}: could not write the specimen: {os_error_text(exc)}") from None
        stats["written"] = [str(out / n) for n in ("particles.csv", "bonds.csv", "specimen.vtu")]
    if as_json:
        click.echo(json.dumps(stats, indent=2))
        return
    r = stats["radius_m"]
    click.echo(
        f"particles          {stats['particles']}\n"
        f"bonds              {stats['bonds']}\n"
        f"mean coordination  {stats['mean_coordination']:.3f}\n"
        f"porosity           {stats['porosity']:.4f} (against the {stats['porosity_reference']})\n"
        f"radius (mm)        min {r['min']*1e3:.3f}  mean {r['mean']*1e3:.3f}  median {r['median']*1e3:.3f}"
        f"  max {r['max']*1e3:.3f}\n"
        f"diameters (mm)     {stats['diameter_histogram_mm']}\n"
        f"hash               {stats['hash']}"
    )
    for w in stats.get("written", []):
        click.echo(f"wrote {w}")


def _fmt(value, spec: str = "") -> str:
    """A run.json value for the summary: numbers formatted, anything missing or odd shown as '?'."""
    if isinstance(value, bool) or value is None:
        return "?" if value is None else str(value)
    if isinstance(value, (int, float)):
        try:
            return format(value, spec)
        except (ValueError, TypeError):
            return str(value)
    if isinstance(value, (dict, list)):
        return "?"
    return _printable(str(value)[:200])


def _printable(text: str) -> str:
    """Control characters escaped, so that a name with a newline or an escape sequence stays on its line
    and cannot repaint the terminal."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def _summary_text(run_dir: Path, meta: dict | None = None) -> str:
    meta = read_run_meta(run_dir) if meta is None else meta
    get = lambda key: meta_value(meta, key)  # noqa: E731
    s = get("summary") if isinstance(get("summary"), dict) else {}
    t = get("timings_s") if isinstance(get("timings_s"), dict) else {}
    lines = [
        f"run        {_printable(str(run_dir))}",
        f"status     {_fmt(get('status'))}",
        f"scenario   {_fmt(get('scenario.name'))}  ({_fmt(get('scenario_source'))})",
        f"engine     {_fmt(get('engine.name'))} {_fmt(get('engine.version')) if get('engine.version') else ''}",
        f"specimen   {_fmt(get('specimen.particles'))} particles, {_fmt(get('specimen.bonds'))} bonds, "
        f"hash {_fmt(get('specimen.hash'))[:12]}",
        f"dt         {_fmt(get('stability.dt_used'), '.4g')} s ({_fmt(get('stability.dt_over_limit'), '.3f')} of the "
        f"stability limit {_fmt(get('stability.dt_limit'), '.4g')} s)",
    ]
    if s:
        lines += [
            f"bonds      {_fmt(s.get('bonds_intact_first'))} -> {_fmt(s.get('bonds_intact_last'))} intact",
            f"forces     max top {_fmt(s.get('max_top_force_N'), '.4g')} N, "
            f"max bottom {_fmt(s.get('max_bottom_force_N'), '.4g')} N",
        ]
    lines += _failure_lines(get("events"), get("fragments"))
    from .response import summary_lines

    lines += summary_lines(meta.get("response"))
    if t:
        lines.append("time       " + ", ".join(f"{k} {_fmt(v, '.2f')} s" for k, v in t.items()))
    if meta.get("error"):
        lines.append(f"error      {_fmt(meta['error'])}")
    return "\n".join(lines)


def _failure_lines(ev, frag) -> list[str]:
    """The break and fragment summary of run.json["events"] and ["fragments"] (demcross/events.py,
    fragments.py); nothing for a run from before them."""
    lines = []
    if isinstance(ev, dict) and ev.get("available"):
        by_mode = ev.get("by_mode") if isinstance(ev.get("by_mode"), dict) else {}
        modes = ", ".join(f"{_fmt(m)} {_fmt(c)}" for m, c in by_mode.items() if c)
        first = ev.get("first_break_step")
        lines.append(f"breaks     {_fmt(ev.get('count'))}" + (f" ({modes})" if modes else "")
                     + (f", the first at step {_fmt(first)}" if first is not None else ""))
    elif isinstance(ev, dict):
        lines.append("breaks     not known: this engine logs no breaks")
    if isinstance(frag, dict) and frag.get("available"):
        below = frag.get("step_largest_below_half")
        lines.append(f"fragments  {_fmt(frag.get('fragments_at_end'))} at step {_fmt(frag.get('last_step'))}, the "
                     f"largest {_fmt(frag.get('largest_fragment_mass_fraction_at_end'), '.3g')} of the mass"
                     + (f" (below half from step {_fmt(below)})" if below is not None else ""))
    return lines


@main.command()
@click.argument("run_dir", type=click.Path(path_type=Path))
def show(run_dir):
    """Print a summary of a run directory."""
    meta = read_run_meta(run_dir)
    click.echo(_summary_text(run_dir, meta))
    if RunDir(run_dir).dataset_parquet.is_file():
        df = read_run_dataset(run_dir)
        click.echo(_rows_text(run_dir, df))


@main.command()
@click.option("--json", "as_json", is_flag=True)
def engines(as_json):
    """List the engines found here, their versions, and each adapter's fidelity to each law's parts
    (`laws`; `fidelity`: the paper's law's) and to each load case's parts."""
    from . import laws
    from .registry import engine_names, get_adapter
    from .loadcases import case_fidelity
    from .scenario import load_scenario

    examples = {model: load_scenario(laws.law_module(model).EXAMPLE) for model in laws.LAWS}
    report = []
    for name in engine_names():
        try:
            adapter = get_adapter(name)
        except DemcrossError as exc:
            report.append({"name": name, "found": False, "detail": str(exc)})
            continue
        info = adapter.probe(adapter.default_profile())
        per_law = {model: adapter.fidelity_table(sc) for model, sc in examples.items()}
        report.append({**info.as_dict(), "supports": adapter.supports, "laws": per_law,
                       "fidelity": per_law[laws.DEFAULT], "load_cases": case_fidelity(adapter)})
    if as_json:
        click.echo(json.dumps(report, indent=2))
        return
    for e in report:
        mark = "found  " if e["found"] else "missing"
        click.echo(f"{e['name']:10s} {mark} {e.get('version') or ''}  {e.get('binary') or ''}  {e.get('detail', '')}")
        for model, rows in e.get("laws", {}).items():
            click.echo(f"  law {model}")
            for item in rows:
                click.echo(f"    {item['part']:28s} {item['level']:13s} {item['how']}")
        for item in e.get("load_cases", []):
            part = f"case {item['case']}" + (f": {item['part']}" if item["part"] else "")
            click.echo(f"    {part:26s} {item['level']:13s} {item['how']}")


@main.command()
@click.argument("engine")
@click.option("--force", is_flag=True, help="rebuild even if the cache has this build")
def build(engine, force):
    """Build an engine from source into the cache (LIGGGHTS with the project's styles)."""
    from .registry import get_adapter

    click.echo(get_adapter(engine).build(force=force))


def _slurm_options(command):
    """--profile slurm and the cluster's settings, each also read from its DEMCROSS_SLURM_* variable."""
    from .cluster import ENV

    options = [
        click.option("--profile", default=None, metavar="NAME|DIR",
                     help="a profile under workflows/profiles (local, slurm) or a folder of your own"),
        click.option("--slurm-account", envvar=ENV["account"], default=None, show_envvar=True,
                     help="SLURM account of the jobs (default: the cluster's)"),
        click.option("--slurm-partition", envvar=ENV["partition"], default=None, show_envvar=True,
                     help="SLURM partition of the jobs (default: the cluster's)"),
        click.option("--slurm-runtime", envvar=ENV["runtime_min"], type=click.IntRange(min=1), default=None,
                     show_envvar=True, help="time limit of every job, minutes (default: each run's estimate)"),
        click.option("--slurm-mem-mb", envvar=ENV["mem_mb"], type=click.IntRange(min=1), default=None,
                     show_envvar=True, help="memory of every job, MB (default: each run's estimate)"),
        click.option("--slurm-jobs", envvar=ENV["jobs"], type=click.IntRange(min=1), default=100, show_default=True,
                     show_envvar=True, help="jobs queued at once"),
        click.option("--slurm-poll", envvar=ENV["poll_s"], type=click.IntRange(min=1), default=None,
                     show_envvar=True, help="seconds to the first job status check (default: the profile's 20)"),
    ]
    for option in reversed(options):
        command = option(command)
    return command


def _slurm_settings(kw: dict):
    from .cluster import SlurmSettings

    return SlurmSettings(account=kw.pop("slurm_account"), partition=kw.pop("slurm_partition"),
                         runtime_min=kw.pop("slurm_runtime"), mem_mb=kw.pop("slurm_mem_mb"),
                         jobs=kw.pop("slurm_jobs"), poll_s=kw.pop("slurm_poll"))


@main.command()
@click.option("--out", type=click.Path(path_type=Path), default=None,
              help="[default: results/reproduce; --law parallel-bond: results/reproduce-parallel-bond, so that one "
                   "law's report never replaces the other's]")
@click.option("--engine", "engines", multiple=True,
              help="only these engines, repeated or comma-separated (default: every installed one)")
@click.option("--realisations", type=click.IntRange(1, 1000), default=5, show_default=True,
              help="ensemble size per engine")
@click.option("--preset", "presets", multiple=True,
              help="scenarios to run (default: the law's, paper-literal and paper for nowicki)")
@click.option("--law", type=click.Choice(["nowicki", "parallel-bond"]), default="nowicki", show_default=True,
              help="the law to reproduce: parallel-bond runs pbm-ucs, pbm-brazilian and pbm-tension on every engine "
                   "that runs it, each beside the reference emulating that engine's own law")
@click.option("--cores", type=click.IntRange(min=1), default=2, show_default=True,
              help="engine runs at once (local profile)")
@_slurm_options
@click.option("--force", is_flag=True, help="redo every run, even finished ones")
def reproduce(out, engines, realisations, presets, law, cores, profile, force, **slurm):
    """The main job: paper-literal and paper on every installed engine (--law parallel-bond: the parallel
    bond's lab tests on every engine that runs it), and the comparison report."""
    from .reproduce import parse_engines, reproduce as run_reproduction

    if out is None:
        out = Path("results/reproduce" if law == "nowicki" else f"results/reproduce-{law}")
    report = run_reproduction(out, force=force, engines=parse_engines(engines), realisations=realisations,
                              presets=tuple(presets) or None, cores=cores, profile=profile,
                              slurm=_slurm_settings(slurm), law=law)
    click.echo(f"report: {report.resolve()}")


@main.command()
@click.option("--out", type=click.Path(path_type=Path), default=Path("results/smoke"), show_default=True)
@click.option("--engine", "engines", multiple=True,
              help="only these engines, repeated or comma-separated (default: every installed one)")
@click.option("--realisations", type=click.IntRange(1, 1000), default=3, show_default=True)
@_slurm_options
def smoke(out, engines, realisations, profile, **slurm):
    """CI smoke pipeline: every installed engine on the smoke preset, fails if an engine disagrees."""
    from .reproduce import parse_engines, smoke as run_smoke

    report = run_smoke(out, parse_engines(engines), realisations, profile=profile, slurm=_slurm_settings(slurm))
    click.echo(f"report: {report.resolve()}")


@main.command()
@click.argument("calibration", type=click.Path(path_type=Path))
@click.option("--out", type=click.Path(path_type=Path), required=True,
              help="folder for calibration.json/.csv, calibrated/, report.html and the runs (reused when rerun)")
@click.option("--engine", default="reference", show_default=True, help="the engine every candidate runs on")
@click.option("--cores", type=click.IntRange(min=1), default=2, show_default=True,
              help="engine runs at once (local profile)")
@_slurm_options
def calibrate(calibration, out, engine, cores, profile, **slurm):
    """Micro-parameters from macro targets (docs/calibration.md); exit 0 met, 4 not met within the budget."""
    from .calibrate_methods import calibrate as run_calibration

    result, status = run_calibration(calibration, out, engine=engine, cores=cores, profile=profile,
                                     slurm=_slurm_settings(slurm))
    values = ", ".join(f"{k} = {v:.6g}" for k, v in result["parameters"].items())
    click.echo(f"{'met' if result['met'] else 'NOT met'} in {result['runs']} runs: {values}; "
               f"report: {(Path(out) / 'report.html').resolve()}")
    sys.exit(status)


@main.command()
@click.argument("campaign", type=click.Path(path_type=Path))
@click.option("--out", type=click.Path(path_type=Path), required=True,
              help="folder for envelope.json/.csv, report.html and the runs (reused when rerun)")
@click.option("--engine", default="reference", show_default=True, help="the engine every run uses")
@click.option("--cores", type=click.IntRange(min=1), default=2, show_default=True,
              help="engine runs at once (local profile)")
@_slurm_options
def envelope(campaign, out, engine, cores, profile, **slurm):
    """A strength envelope: triaxial runs over confinements, Mohr-Coulomb and Hoek-Brown fits (docs/load-cases.md)."""
    from .envelope import envelope as run_envelope

    result = run_envelope(campaign, out, engine=engine, cores=cores, profile=profile, slurm=_slurm_settings(slurm))
    mc, hb = result["mohr_coulomb"], result["hoek_brown"]
    phi = mc["friction_angle_deg"]
    click.echo(f"{result['points']} peaks: Mohr-Coulomb c = "
               + ("none" if mc["cohesion_Pa"] is None else f"{mc['cohesion_Pa'] / 1e6:.4g} MPa")
               + f", phi = {'none' if phi is None else format(phi, '.3g')} deg; Hoek-Brown sigma_ci = "
               + ("none" if hb["sigma_ci_Pa"] is None else f"{hb['sigma_ci_Pa'] / 1e6:.4g} MPa, m_i = {hb['m_i']:.3g}")
               + f"; report: {(Path(out) / 'report.html').resolve()}")


@main.command()
@click.argument("run_dirs", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--out", type=click.Path(path_type=Path), required=True, help="folder for report.html, summary.md")
@click.option("--title", default="demcross comparison")
@click.option("--specimen", "specimen_scenario", default=None, help="add a specimen-against-the-paper section")
@click.option("--missing", multiple=True, help="an engine that is not installed (listed in the report)")
@click.option("--check", is_flag=True, help="exit 1 when an engine is flagged")
def compare(run_dirs, out, title, specimen_scenario, missing, check):
    """Compare any set of run directories: curves, pictures, agreement metrics, fidelity, timings."""
    from .validation.compare import compare as compare_runs, load_runs
    from .validation.report import write_report

    runs, failed = load_runs(run_dirs)  # every run checked before anything is written
    out = OutputFolder.of(out, "comparison").claim()
    stats = None
    if specimen_scenario:
        from .scenario import load_scenario
        from .specimen import build_specimen

        stats = build_specimen(load_scenario(specimen_scenario)).statistics()
    missing_engines = None
    if missing:
        from .reproduce import installed_engines

        why = installed_engines()[1]
        missing_engines = {m: why.get(m, "not installed") for m in missing}
    comparison = compare_runs(runs, failed, missing_engines=missing_engines, specimen=stats)
    report, summary = write_report(comparison, out, title=title)
    click.echo(f"wrote {report} and {summary}")
    if check:
        if not comparison.ok:
            for f in comparison.flags:
                click.echo(f"flagged: {f}", err=True)
            for f in failed:
                click.echo(f"failed: {f['engine']} {f['scenario']} ({f['status']}): {f['path']}", err=True)
            sys.exit(1)


def _rows_text(run_dir: Path, df) -> str:
    """Every tenth row of the dataset beside the response's columns, each value with 6 significant
    digits (fixed decimals showed a kinetic energy of 1e-8 J as 0.0)."""
    import pandas as pd

    response = Path(run_dir) / "response.parquet"
    if response.is_file():
        table = pd.read_parquet(response)
        df = df.merge(table[[c for c in table if c not in df or c == "step"]], on="step", how="left")
    shown = df.iloc[:: max(1, len(df) // 10)]
    return shown.to_string(index=False, formatters={
        c: (lambda v: "<NA>" if pd.isna(v) else f"{v:.6g}") for c in shown if shown[c].dtype.kind == "f"})


if __name__ == "__main__":
    main()
