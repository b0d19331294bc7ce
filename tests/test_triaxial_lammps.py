"""`loading.case = "triaxial"` on LAMMPS: the plugin's fix platens ... servo (styles/liggghts/servo_walls.h, the
LIGGGHTS styles' file) against the reference's servo, on the real engine, 1 and 2 MPICH ranks: the checks of
tests/test_triaxial_liggghts.py (pbm-triaxial-smoke undamped and as it stands; confined-smoke made triaxial
under the paper's law, cut mid-consolidation), to round-off before the first break."""

from __future__ import annotations

import pytest
from test_lammps import lammps, lammps_engine  # noqa: F401 (fixtures)
from test_triaxial_liggghts import check_nowicki_triaxial, check_pbm_triaxial_smoke, reference_runs  # noqa: F401

pytestmark = pytest.mark.engine("lammps")
RANKS = [1, 2]


@pytest.mark.parametrize("ranks", RANKS)
def test_pbm_triaxial_smoke_matches_the_reference_to_round_off(tmp_path, lammps, reference_runs, ranks):
    check_pbm_triaxial_smoke(tmp_path, "lammps", ranks, reference_runs, 1e-9)


@pytest.mark.parametrize("ranks", RANKS)
def test_the_papers_law_under_servo_walls_matches_the_reference_to_round_off(tmp_path, lammps, reference_runs, ranks):
    check_nowicki_triaxial(tmp_path, "lammps", ranks, reference_runs, 1e-9)
