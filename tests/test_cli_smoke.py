import json

from helpers import demcross


def test_smoke_run_writes_dataset_and_metadata(tmp_path):
    out = tmp_path / "run"
    proc = demcross("run", "smoke", "--engine", "reference", "--out", out, "--quiet")
    assert proc.returncode == 0, proc.stderr
    meta = json.loads((out / "run.json").read_text())
    assert meta["status"] == "ok"
    assert (out / "dataset.parquet").is_file() and (out / "dataset.csv").is_file()
    assert meta["summary"]["bonds_intact_last"] < meta["summary"]["bonds_intact_first"]
