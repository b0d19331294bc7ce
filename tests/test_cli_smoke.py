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
    for key in ("scenario", "specimen", "engine", "command", "profile", "timings_s", "fidelity", "host"):
        assert key in meta
    assert meta["scenario"]["time"]["dt"] == 0.002
    assert {i["part"] for i in meta["fidelity"]} >= {"bond_force", "break_compression", "wall_law"}
    assert (out / "inputs" / "rerun.sh").is_file()
    show = demcross("show", out)
    assert show.returncode == 0 and "status     ok" in show.stdout


def test_rerun_script_reproduces_the_raw_output(tmp_path):
    import subprocess

    out = tmp_path / "run"
    assert demcross("run", "smoke", "--out", out, "--quiet").returncode == 0
    first = (out / "raw" / "series.csv").read_bytes()
    (out / "raw" / "series.csv").unlink()
    subprocess.run(["sh", str(out / "inputs" / "rerun.sh")], check=True, capture_output=True)
    assert (out / "raw" / "series.csv").read_bytes() == first


def test_auto_dt_is_resolved_in_run_json(tmp_path):
    out = tmp_path / "run"
    assert demcross("run", "smoke", "--out", out, "--quiet", "--set", 'time.dt="auto"',
                    "--set", "time.safety=0.05").returncode == 0
    meta = json.loads((out / "run.json").read_text())
    assert meta["scenario"]["time"]["dt"] == meta["stability"]["dt_limit"] * 0.05


def test_schema_lists_the_public_fields():
    proc = demcross("schema")
    schema = json.loads(proc.stdout)
    assert {"specimen", "law", "loading", "time", "output"} <= set(schema["properties"])
    assert "bond_stiffness" in json.dumps(schema)


def test_engines_lists_the_reference_with_its_fidelity():
    proc = demcross("engines", "--json")
    assert proc.returncode == 0, proc.stderr
    ref = next(e for e in json.loads(proc.stdout) if e["name"] == "reference")
    assert ref["found"] and all(i["level"] == "exact" for i in ref["fidelity"])
