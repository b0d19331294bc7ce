"""The main job: reproduce the paper test and write a report (for now: reference engine, one plot)."""

from __future__ import annotations

import json
from pathlib import Path

from . import dataset
from .runner import RunRequest, execute
from .scenario import load_scenario


def run_or_reuse(preset: str, engine: str, out: Path, force: bool) -> Path:
    """A finished run (status ok) is reused; anything else is run again."""
    run_dir = out / "runs" / f"{preset}--{engine}"
    meta = run_dir / "run.json"
    if not force and meta.is_file() and json.loads(meta.read_text()).get("status") == "ok":
        return run_dir
    return execute(RunRequest(scenario=load_scenario(preset), engine=engine, out=run_dir, force=True,
                              scenario_source=preset))


def plot_bonds_and_forces(run_dirs: dict[str, Path], target: Path, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_b, ax_f) = plt.subplots(1, 2, figsize=(11, 4.2))
    for label, run_dir in run_dirs.items():
        df = dataset.read(run_dir)
        ax_b.plot(df["step"], df["bonds_intact"], label=label)
        ax_f.plot(df["step"], df["top_force_N"], label=f"{label} F1 (top)")
        ax_f.plot(df["step"], df["bottom_force_N"], "--", label=f"{label} F2 (bottom)")
    ax_b.set(xlabel="step", ylabel="intact bonds", title="intact bonds (paper fig. 16)")
    ax_f.set(xlabel="step", ylabel="platen force [N]", title="platen forces (paper fig. 17)")
    for ax in (ax_b, ax_f):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    target.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(target, dpi=120)
    plt.close(fig)
    return target


def reproduce(out: Path, force: bool = False) -> Path:
    out = Path(out)
    run_dir = run_or_reuse("paper-literal", "reference", out, force)
    return plot_bonds_and_forces({"reference": run_dir}, out / "paper-literal.png",
                                 "paper-literal: the paper's stated numbers")
