"""``rpoemu sweep`` on a real local Dask cluster (2 workers): the same spec and seed give the
same table; a sample's row is what the same session run alone gives; the draws are the
spec's distributions; the controllers keep the nominal model; a sample that breaks is a row
with its cause; ``--resume`` runs only what is missing."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tomllib

import numpy as np
import pyarrow.parquet as pq
import pytest

from rpoemu.cli import main
from tests.conftest import REPO

NOMINAL = tomllib.loads((REPO / "examples" / "rig.toml").read_text())
SPEC = f"""
[sweep]
trajectory = "{REPO / 'examples' / 'flyaround.csv'}"
duration_s = 1.0
samples = 4
seed = 3
metrics = ["fidelity.lab.position_m.max", "base_tracking.position_m.rms"]

[[vary]]
path = "base.inertia.base_mass_kg"
distribution = "normal"
relative = true
std = 0.1

[[vary]]
path = "platform.top_plate.mass_kg"
distribution = "uniform"
low = 15.0
high = 25.0
"""


def _sweep(spec, out, *extra):
    return subprocess.run([sys.executable, "-m", "rpoemu.cli", "sweep", str(spec), "--out",
                           str(out), "--workers", "2", *extra], capture_output=True,
                          text=True, timeout=900)


@pytest.fixture(scope="module")
def sweeps(tmp_path_factory):
    d = tmp_path_factory.mktemp("sweep")
    (d / "spec.toml").write_text(SPEC)
    for name in ("a", "b"):
        r = _sweep(d / "spec.toml", d / name)
        assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    return d


@pytest.mark.timeout(900)
def test_the_same_spec_and_seed_give_the_same_table(sweeps):
    a = pq.read_table(sweeps / "a" / "results.parquet").to_pylist()
    b = pq.read_table(sweeps / "b" / "results.parquet").to_pylist()
    assert a == b and [r["sample"] for r in a] == [0, 1, 2, 3]
    assert all(r["state"] == "done" for r in a)


def test_the_draws_are_the_specs_distributions(sweeps):
    rows = pq.read_table(sweeps / "a" / "results.parquet").to_pylist()
    rng = np.random.default_rng(3)                  # in the spec's order, parameter by parameter
    mass = NOMINAL["base"]["inertia"]["base_mass_kg"] * rng.normal(1.0, 0.1, 4)
    plate = rng.uniform(15.0, 25.0, 4)
    np.testing.assert_allclose([r["rig:base.inertia.base_mass_kg"] for r in rows], mass)
    np.testing.assert_allclose([r["rig:platform.top_plate.mass_kg"] for r in rows], plate)


def test_the_plant_varies_and_the_controllers_keep_the_nominal_model(sweeps):
    row = pq.read_table(sweeps / "a" / "results.parquet").to_pylist()[2]
    rig = tomllib.loads((sweeps / "a" / "samples" / "0002" / "rig.toml").read_text())
    assert rig["base"]["inertia"]["base_mass_kg"] == row["rig:base.inertia.base_mass_kg"]
    assert rig["base_model"] == NOMINAL["base"]
    assert rig["platform_model"] == NOMINAL["platform"]
    assert rig["platform"]["top_plate"]["mass_kg"] == row["rig:platform.top_plate.mass_kg"]


@pytest.mark.timeout(600)
def test_a_row_is_what_the_same_session_run_alone_gives(sweeps, tmp_path, capsys):
    row = pq.read_table(sweeps / "a" / "results.parquet").to_pylist()[1]
    sample = sweeps / "a" / "samples" / "0001"
    out = tmp_path / "alone.mcap"
    assert main(["run", str(REPO / "examples" / "flyaround.csv"), "--rig",
                 str(sample / "rig.toml"), "--session", str(sample / "session.toml"),
                 "--duration", "1", "--no-scene", "--out", str(out), "--no-progress"]) == 0
    capsys.readouterr()
    assert main(["analyze", str(out), "--json"]) == 0
    a = json.loads(capsys.readouterr().out)
    assert row["fidelity.lab.position_m.max"] == a["fidelity"]["lab"]["position_m"]["max"]
    assert row["base_tracking.position_m.rms"] == a["base_tracking"]["position_m"]["rms"]


@pytest.mark.timeout(900)
def test_resume_runs_only_the_missing_samples(sweeps, tmp_path):
    part = tmp_path / "part"
    shutil.copytree(sweeps / "a", part)
    (part / "samples" / "0002" / "row.json").unlink()
    (part / "results.parquet").unlink()
    r = _sweep(sweeps / "spec.toml", part)
    assert r.returncode == 2 and "--resume" in r.stderr
    r = _sweep(sweeps / "spec.toml", part, "--resume")
    assert r.returncode == 0, r.stderr[-2000:]
    assert "3 rows already" in r.stdout and "1 samples to run" in r.stdout
    assert pq.read_table(part / "results.parquet").to_pylist() == \
        pq.read_table(sweeps / "a" / "results.parquet").to_pylist()


@pytest.mark.timeout(900)
def test_a_sample_that_breaks_is_a_row_with_its_cause(tmp_path):
    spec = SPEC.replace('distribution = "normal"\nrelative = true\nstd = 0.1',
                        'distribution = "discrete"\nvalues = [150.0, -1.0]')
    assert spec != SPEC
    (tmp_path / "spec.toml").write_text(spec)
    r = _sweep(tmp_path / "spec.toml", tmp_path / "out")
    assert r.returncode == 1, r.stderr[-2000:]
    rows = pq.read_table(tmp_path / "out" / "results.parquet").to_pylist()
    assert len(rows) == 4
    for row in rows:
        if row["rig:base.inertia.base_mass_kg"] < 0:
            assert row["state"] == "error" and "base_mass_kg" in row["error"]
        else:
            assert row["state"] == "done"
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report["completed"] == sum(r["state"] == "done" for r in rows) < 4


def test_a_bad_spec_names_file_line_and_key(tmp_path, capsys):
    bad = SPEC.replace("std = 0.1\n", "")
    (tmp_path / "bad.toml").write_text(bad)
    assert main(["sweep", str(tmp_path / "bad.toml"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert f"{tmp_path / 'bad.toml'}:" in err and "`vary[0]`" in err and "needs std" in err
    assert not (tmp_path / "o").exists()


@pytest.mark.timeout(900)
def test_ctrl_c_keeps_the_rows_and_says_how_to_go_on(sweeps, tmp_path):
    """SIGINT mid-sweep: exit 130, the finished rows kept, no worker's traceback; --resume
    then completes the same table."""
    import signal

    from rpoemu.runtime.launch import Proc, cli

    out = tmp_path / "cut"
    p = Proc(subprocess.Popen(cli("sweep", sweeps / "spec.toml", "--out", out, "--workers",
                                  "2"), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                              text=True))
    p.wait_line("1/4 sample", 300)
    p.popen.send_signal(signal.SIGINT)
    assert p.wait(120) == 130
    said = "".join(p.lines)
    assert "interrupted" in said and "--resume continues it" in said
    assert "Traceback" not in said, said[-2000:]
    kept = len(list((out / "samples").glob("*/row.json")))
    assert 1 <= kept < 4
    r = _sweep(sweeps / "spec.toml", out, "--resume")
    assert r.returncode == 0, r.stderr[-2000:]
    assert pq.read_table(out / "results.parquet").to_pylist() == \
        pq.read_table(sweeps / "a" / "results.parquet").to_pylist()


def test_a_copied_spec_says_where_its_relative_paths_point(tmp_path, monkeypatch, capsys):
    """examples/sweep/demo.toml copied elsewhere: its "../vbar_demo.oem" is relative to the
    spec's folder, so it names nothing there; the error says where it looked and, since the
    file is there as seen from the current directory, what the spec should say instead."""
    demo = REPO / "examples" / "sweep" / "demo.toml"
    (tmp_path / "copy.toml").write_text(demo.read_text())
    monkeypatch.chdir(demo.parent)
    assert main(["sweep", str(tmp_path / "copy.toml"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    line = demo.read_text().splitlines().index('trajectory = "../vbar_demo.oem"') + 1
    assert f"copy.toml:{line}: `sweep.trajectory` ../vbar_demo.oem: no such file" in err
    assert str((tmp_path / "../vbar_demo.oem").resolve()) in err
    suggested = err.split("a path is relative to the spec's folder: '")[1].split("'")[0]
    assert (tmp_path / suggested).resolve() == (REPO / "examples" / "vbar_demo.oem").resolve()
    assert not (tmp_path / "o").exists()


def test_sensitivities_from_few_samples_carry_a_caveat_and_their_p_values(tmp_path):
    from scipy import stats

    from rpoemu.sweep.report import MIN_RANK_SAMPLES, write_report

    rng = np.random.default_rng(5)
    for n in (4, 40):
        x = rng.normal(size=n)
        rows = [{"sample": i, "state": "done", "p": float(x[i]),
                 "m": float(2 * x[i] + rng.normal(scale=0.5))} for i in range(n)]
        out = tmp_path / str(n)
        out.mkdir()
        s = write_report(rows, ["p"], out)["metrics"]["m"]
        # the rank correlation and its two-sided p-value, computed here from their definition:
        # Pearson's r of the ranks, and Student's t with n - 2 degrees of freedom
        ra, rb = stats.rankdata([r["p"] for r in rows]), stats.rankdata([r["m"] for r in rows])
        rho = float(np.corrcoef(ra, rb)[0, 1])
        t = rho * np.sqrt((n - 2) / max(1 - rho * rho, 1e-300))
        assert s["sensitivity"]["p"] == pytest.approx(rho)
        assert s["sensitivity_p"]["p"] == pytest.approx(2 * stats.t.sf(abs(t), n - 2), abs=1e-12)
        md = (out / "report.md").read_text()
        assert s["sensitivity_trusted"] == (n >= MIN_RANK_SAMPLES)
        assert ("Caveat: the sensitivities come from 4 completed sample(s)" in md) == (n == 4)
        assert f"p ({rho:+.2f}, p " in md
