"""The paper's stated numbers, on the reference: the null result the report explains."""

import json

from helpers import run_ok


def test_paper_literal_breaks_no_bond(tmp_path):
    df = run_ok("paper-literal", "reference", tmp_path / "run")
    assert list(df["step"]) == list(range(101))
    assert (df["bonds_intact"] == 10350).all()
    assert (df["bonds_broken_tension"] == 0).all() and (df["bonds_broken_compression"] == 0).all()
    # platens travel a*t^2/2 = 5 um each: the gap closes by 10 um
    assert abs(df["platen_gap_m"].iloc[0] - df["platen_gap_m"].iloc[-1] - 1e-5) < 1e-15
    top, bottom = df["top_force_N"].iloc[-1], df["bottom_force_N"].iloc[-1]
    assert 1e-7 < top < 1e-4 and 1e-7 < bottom < 1e-4  # tiny, yet the platens do touch the specimen
    meta = json.loads((tmp_path / "run" / "run.json").read_text())
    assert meta["stability"]["dt_used"] == 0.001
    assert len(list((tmp_path / "run" / "snapshots").glob("*.vtu"))) == 4
