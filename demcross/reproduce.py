"""The main job (`demcross reproduce`) and the smoke pipeline, as Snakemake workflows run as a child.

Snakemake gives what a sweep of engine runs needs and users already run on clusters: finished runs are
reused, an interrupted pipeline resumes, and a profile (workflows/profiles/slurm) runs it unchanged on
SLURM. Its own progress lines ("N of M steps done") are what the user sees.
"""

from __future__ import annotations

import shlex
import subprocess
import sys
from importlib import resources
from pathlib import Path

from .errors import EngineFailure, Interrupted

WORKFLOWS = "demcross.workflows"


def workflow_file(name: str) -> Path:
    return Path(str(resources.files(WORKFLOWS) / name))


def installed_engines() -> tuple[list[str], dict[str, str]]:
    """Engines that answer their probe, and why the others are missing."""
    from demcross.adapters import engine_names, get_adapter

    found, missing = [], {}
    for name in engine_names():
        try:
            adapter = get_adapter(name)
            info = adapter.probe(adapter.default_profile())
        except Exception as exc:  # an adapter that cannot even load is reported, not fatal
            found_ok, detail = False, str(exc)
        else:
            found_ok, detail = info.found, info.detail
        if found_ok:
            found.append(name)
        else:
            missing[name] = detail or "not found"
    return found, missing


def with_emulations(engines: list[str]) -> list[str]:
    """Each engine whose law differs from the paper's brings its like-for-like oracle, reference~NAME."""
    from demcross.adapters import get_adapter

    extra = [f"reference~{e}" for e in engines if get_adapter(e).reference_emulation]
    return engines + extra


def demcross_command() -> str:
    return f"{shlex.quote(sys.executable)} -m demcross.cli"


def run_workflow(snakefile: str, out: Path, config: dict, force: bool = False, cores: int = 2,
                 profile: str | None = None) -> None:
    out = Path(out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    argv = [sys.executable, "-m", "snakemake", "-s", str(workflow_file(snakefile)), "--directory", str(out),
            "--profile", str(workflow_file(f"profiles/{profile or 'local'}")), "--cores", str(cores),
            "--resources", f"engine_runs={cores}", "--config",
            *[f"{k}={v}" for k, v in {"demcross": demcross_command(), **config}.items()]]
    if force:
        argv.append("--forceall")
    try:
        proc = subprocess.run(argv)
    except KeyboardInterrupt:
        raise Interrupted("interrupted: finished runs are kept; run the same command again to resume") from None
    if proc.returncode != 0:
        raise EngineFailure(f"the {snakefile} pipeline failed (snakemake exit {proc.returncode}); "
                            f"its log is under {out / '.snakemake' / 'log'}")


def reproduce(out: Path, force: bool = False, engines: list[str] | None = None, realisations: int = 5,
              presets: tuple[str, ...] = ("paper-literal", "paper"), cores: int = 2, profile: str | None = None) -> Path:
    found, missing = installed_engines()
    chosen = [e for e in (engines or found) if e in found]
    for e in engines or []:
        if e not in found:
            print(f"demcross: engine {e} is not available ({missing.get(e, 'unknown')}): left out", file=sys.stderr)
    if missing:
        print("demcross: engines not installed: " + ", ".join(f"{k} ({v})" for k, v in missing.items()),
              file=sys.stderr)
    print(f"demcross: reproducing {', '.join(presets)} on {', '.join(chosen)}, {realisations} realisations each",
          file=sys.stderr)
    run_workflow("reproduce.smk", out, {
        "engines": ",".join(with_emulations(chosen)), "presets": ",".join(presets), "realisations": realisations,
        "missing": ",".join(f"{k}" for k in missing),
    }, force=force, cores=cores, profile=profile)
    return Path(out) / "report.html"


def smoke(out: Path, engines: list[str] | None = None, realisations: int = 3, cores: int = 2) -> Path:
    found, missing = installed_engines()
    chosen = [e for e in (engines or found) if e in found]
    run_workflow("smoke.smk", out, {"engines": ",".join(with_emulations(chosen)), "realisations": realisations}, force=True,
                 cores=cores)
    return Path(out) / "report.html"
