"""`loading.case = "triaxial"` on LIGGGHTS: the servo walls of fix platens ... servo (styles/liggghts/servo_walls.h)
against the reference's ReferenceServo (demcross/loadcases/triaxial.py), on the real engine, 1 and 2 ranks.

Both do docs/load-cases.md's servo step for step, so the runs agree to round-off until the first bond breaks
(the sums over spheres and ranks are in another order: the last bits differ):
- pbm-triaxial-smoke (parallel bond) without local damping, with wall friction 0.3 (the side walls rub as
  they move), the run cut at its step-0 snapshot, so that the second segment's set-up recomputes step 0's
  forces where the walls were without moving them again;
- confined-smoke made triaxial (the paper's law), cut at snapshots mid-consolidation too;
- pbm-triaxial-smoke as it stands (local damping 0.7): the servo holds 10 MPa within the issue's 1 % on the
  engine; against the reference to 1e-3 only, since local damping's sign(v) turns the round-off of
  velocities that are 0 in exact arithmetic into differences of alpha |F| (measured 1.9e-4 of the side
  force, 3.7e-3 of the kinetic energy; the same without servo walls under `confined`:
  tests/test_liggghts_parallel_bond.py runs its cases undamped for that reason).
The checks are functions of the engine so that tests/test_triaxial_lammps.py runs them on LAMMPS.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import run_ok
from test_liggghts import liggghts, liggghts_binary, ranks_args  # noqa: F401 (fixtures)

pytestmark = pytest.mark.engine("liggghts")
RANKS = [1, 2]
# the walls' columns that ReferenceServo records and the engines must reproduce
SERVO_COLUMNS = ("top_force_N", "bottom_force_N", "platen_gap_m", "side_force_x_N", "side_force_y_N",
                 "side_gap_x_m", "side_gap_y_m", "kinetic_energy_J")
# confined-smoke's packing and law, held at 0.05 Pa (its side walls' stress under confined is of that order),
# consolidated over 200 of its 400 steps, then loaded at 1 mm/s: bonds break near the end
NOWICKI_TRIAXIAL = ("--set", "loading.case=triaxial", "--set", "loading.confining_stress=0.05",
                    "--set", "loading.consolidation_steps=200", "--set", "loading.velocity=0.001",
                    "--set", "output.snapshots=[0, 150, 400]")
# pbm-triaxial-smoke without local damping, frictional walls: exact arithmetic has no velocity at round-off
UNDAMPED = ("--set", "law.local_damping=0", "--set", "law.wall_friction=0.3")


def relative_difference(a: pd.DataFrame, b: pd.DataFrame, columns) -> dict:
    """Each column's largest difference over the largest magnitude the reference's column reaches."""
    out = {}
    for col in columns:
        x, y = a[col].astype(float).to_numpy(), b[col].astype(float).to_numpy()
        out[col] = float(np.abs(x - y).max() / max(np.abs(y).max(), 1e-300))
    return out


def before_first_break(df: pd.DataFrame) -> np.ndarray:
    intact = df["bonds_intact"].to_numpy()
    return intact == intact[0]


@pytest.fixture(scope="module")
def reference_runs(tmp_path_factory) -> dict[str, pd.DataFrame]:
    """The reference's runs the engines are compared with, once per module: pbm-triaxial-smoke as it stands
    and undamped, confined-smoke made triaxial."""
    folder = tmp_path_factory.mktemp("triaxial-reference")
    return {"damped": run_ok("pbm-triaxial-smoke", "reference", folder / "damped"),
            "undamped": run_ok("pbm-triaxial-smoke", "reference", folder / "undamped", *UNDAMPED),
            "nowicki": run_ok("confined-smoke", "reference", folder / "nowicki", *NOWICKI_TRIAXIAL)}


def compare(eng: pd.DataFrame, ref: pd.DataFrame, broken: tuple[str, str], what: str) -> dict:
    """The wall columns' differences before the first break (bond counts equal there)."""
    before = before_first_break(ref)
    assert before.sum() > 50
    for counted in ("bonds_intact", *broken):
        assert (eng[counted][before].to_numpy() == ref[counted][before].to_numpy()).all(), counted
    d = relative_difference(eng[before], ref[before], SERVO_COLUMNS)
    print(f"{what} vs reference before the first break:", d)
    return d


def check_pbm_triaxial_smoke(tmp_path: Path, engine: str, ranks: int, reference: dict, tolerance: float) -> None:
    """The engine's pbm-triaxial-smoke: undamped, every wall column to `tolerance` of its largest value
    before the first break; as it stands, the servo's hold within the issue's 1 % and the reference's run to
    1e-3; the fidelity row says exact."""
    shear = ("bonds_broken_tension", "bonds_broken_shear")
    undamped = run_ok("pbm-triaxial-smoke", engine, tmp_path / "undamped", *ranks_args(ranks), *UNDAMPED)
    d = compare(undamped, reference["undamped"], shear, f"pbm-triaxial-smoke undamped, {engine} ({ranks} ranks)")
    assert max(d.values()) < tolerance
    damped = run_ok("pbm-triaxial-smoke", engine, tmp_path / "damped", *ranks_args(ranks))
    d = compare(damped, reference["damped"], shear, f"pbm-triaxial-smoke, {engine} ({ranks} ranks)")
    assert max(v for c, v in d.items() if c != "kinetic_energy_J") < 1e-3
    run = json.loads((tmp_path / "damped" / "run.json").read_text())
    props = run["response"]
    assert props["consolidated_axial_stress_Pa"] == pytest.approx(1e7, rel=0.01)
    assert props["confining_stress_deviation"] < 0.01
    assert [r["level"] for r in run["fidelity"] if r["part"] == "servo_walls"] == ["exact"]


def check_nowicki_triaxial(tmp_path: Path, engine: str, ranks: int, reference: dict, tolerance: float) -> None:
    """confined-smoke made triaxial, the paper's law, cut at snapshots mid-run: every wall column to
    `tolerance` before the first break, bond counts equal there."""
    eng = run_ok("confined-smoke", engine, tmp_path / engine, *ranks_args(ranks), *NOWICKI_TRIAXIAL)
    ref = reference["nowicki"]
    assert float(ref["side_force_x_N"].max()) > 0 and not before_first_break(ref).all()
    d = compare(eng, ref, ("bonds_broken_tension", "bonds_broken_compression"),
                f"confined-smoke as triaxial, {engine} ({ranks} ranks)")
    assert max(d.values()) < tolerance


@pytest.mark.parametrize("ranks", RANKS)
def test_pbm_triaxial_smoke_matches_the_reference_to_round_off(tmp_path, liggghts, reference_runs, ranks):
    check_pbm_triaxial_smoke(tmp_path, "liggghts", ranks, reference_runs, 1e-9)


@pytest.mark.parametrize("ranks", RANKS)
def test_the_papers_law_under_servo_walls_matches_the_reference_to_round_off(tmp_path, liggghts, reference_runs,
                                                                              ranks):
    check_nowicki_triaxial(tmp_path, "liggghts", ranks, reference_runs, 1e-9)


def test_a_user_binary_without_the_servo_refuses_triaxial_only(tmp_path, monkeypatch):
    """A LIGGGHTS of older project styles (fix platens without `servo`; a stand-in binary that parses the
    probe deck, no physics): triaxial is exit 2 before any run, naming the keyword and the case."""
    from test_liggghts import fake_liggghts

    from demcross.adapters import get_adapter
    from helpers import demcross

    monkeypatch.setenv("DEMCROSS_LIGGGHTS", str(fake_liggghts(tmp_path, "fix sv all platens", "Illegal fix platens command")))
    adapter = get_adapter("liggghts")
    info = adapter.probe(adapter.default_profile())
    assert info.found and "fix platens ... servo" in info.detail and "triaxial" in info.detail, info.detail
    proc = demcross("run", "pbm-triaxial-smoke", "--engine", "liggghts", "--out", tmp_path / "out")
    assert proc.returncode == 2, proc.stderr
    assert "`fix platens ... servo`" in proc.stderr and "'triaxial'" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "out").exists()


def test_an_envelope_runs_on_liggghts(tmp_path, liggghts):
    """`demcross envelope --engine liggghts` on pbm-envelope-smoke at 5 and 40 MPa: both runs give a point, the
    servo holds each confinement (within 10 % at its 1 m/s: measured 6.9 % and 0.6 %), sigma_1 rises with it,
    the fit and the report are written."""
    from helpers import demcross
    from test_envelope import write_campaign

    out = tmp_path / "envelope"
    proc = demcross("envelope", write_campaign(tmp_path / "campaign.toml"), "--engine", "liggghts", "--cores", "1",
                    "--out", out)
    assert proc.returncode == 0, proc.stderr[-3000:]
    envelope = json.loads((out / "envelope.json").read_text())
    assert envelope["engine"] == "liggghts"
    runs = sorted(envelope["runs"], key=lambda r: r["confining_stress_Pa"])
    assert [r["status"] for r in runs] == ["ok", "ok"]
    for run in runs:
        assert run["confining_stress_held_Pa"] == pytest.approx(run["confining_stress_Pa"], rel=0.1)
        assert run["confining_stress_deviation"] < 0.1
    assert runs[1]["peak_stress_Pa"] > runs[0]["peak_stress_Pa"] + 0.5 * (4e7 - 5e6)
    assert envelope["mohr_coulomb"]["points"] == 2 and (out / "report.html").is_file()
