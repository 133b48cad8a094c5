"""``rpoemu analyze`` judges a log for what it is: a session that did not end ``done``
(faulted by a CAN drill, stopped by an operator's e-stop, a log whose last status is
``running``, one without any status), a log cut short or a requirement missed exits 1 and says
so on its first line, with the fault's reason or the requirement and its value; the option
``--allow-incomplete`` analyses an incomplete one anyway (exit 0 if the requirements pass). The
reasons are read from the logs here by the ``mcap`` package, apart from rpoemu's reader. The
full-length demo's log passes."""

from __future__ import annotations

import json

import pytest

from rpoemu.cli import main
from tests.log.conftest import last_status
from tests.log.rewrite import rewrite
from tests.runtime.conftest import session_args


def _last_status(path) -> dict:
    return last_status(path)


@pytest.fixture(scope="module")
def stopped_log(tmp_path_factory):
    """A real session stopped by an operator's e-stop at 0.5 s of session time."""
    from rpoemu.runtime.run import build_setup
    from tests.runtime.test_session_edges import _run_with_estop

    setup, report = build_setup(session_args(tmp_path_factory.mktemp("stopped") / "s.mcap",
                                             duration=3.0))
    assert report.feasible
    r = _run_with_estop(setup, 500_000_000)
    assert r.state == "stopped", r.reason
    return r.mcap


def _analyze(capsys, *args) -> tuple[int, list[str]]:
    code = main(["analyze", *map(str, args)])
    return code, capsys.readouterr().out.splitlines()


def _analyze_json(capsys, *args) -> tuple[int, dict]:
    code = main(["analyze", *map(str, args), "--json"])
    return code, json.loads(capsys.readouterr().out)


@pytest.mark.timeout(180)
def test_a_faulted_session_fails_and_says_its_fault_first(faulted_log, capsys):
    end = _last_status(faulted_log)
    assert end["state"] == "faulted" and "EMCY 0x2310" in end["reason"]
    code, lines = _analyze(capsys, faulted_log)
    assert code == 1
    assert lines[0].startswith(f"{faulted_log}: FAIL: the session ended faulted: "
                               f"{end['reason']}"), lines[0]
    code, r = _analyze_json(capsys, faulted_log)
    assert code == r["exit"] == 1 and r["complete"]          # whole: the session faulted
    assert r["verdict"]["passed"] is False
    assert r["verdict"]["why"] == [f"the session ended faulted: {end['reason']}"]


@pytest.mark.timeout(180)
def test_allow_incomplete_analyses_it_anyway_and_the_requirements_still_count(
        faulted_log, tmp_path, capsys):
    code, lines = _analyze(capsys, faulted_log, "--allow-incomplete")
    assert code == 0
    assert lines[0].startswith(f"{faulted_log}: PASS (incomplete, analysed anyway: the "
                               "session ended faulted: "), lines[0]
    req = tmp_path / "req.toml"
    req.write_text('[[require]]\nmetric = "fidelity.lab.position_m.max"\nmax = 1e-12\n')
    code, r = _analyze_json(capsys, faulted_log, "--allow-incomplete", "--require", req)
    assert code == 1
    value = r["fidelity"]["lab"]["position_m"]["max"]
    assert r["verdict"]["why"] == [f"requirement fidelity.lab.position_m.max not met: "
                                   f"{value:.6g} above the maximum 1e-12"]
    assert r["verdict"]["incomplete"][0].startswith("the session ended faulted: ")


def test_a_session_stopped_by_an_e_stop_fails(stopped_log, capsys):
    end = _last_status(stopped_log)
    assert end["state"] == "stopped"
    code, lines = _analyze(capsys, stopped_log)
    assert code == 1
    assert lines[0] == f"{stopped_log}: FAIL: the session ended stopped: {end['reason']}"


def test_a_log_whose_last_status_is_running_fails(session_log, tmp_path, capsys):
    """As a log of a session whose router died looks: it ends ``running``."""
    cut = tmp_path / "running.mcap"
    rewrite(session_log, cut, lambda s, m: None if s == "rpoemu.SessionStatus"
            and m["state"] not in ("armed", "running") else m)
    end = _last_status(cut)
    assert end["state"] == "running"
    code, lines = _analyze(capsys, cut)
    assert code == 1
    assert lines[0] == (f"{cut}: FAIL: the session did not end: its last status is running "
                        f"at t = {end['stamp_ns'] * 1e-9:.3f} s")
    none = tmp_path / "none.mcap"
    rewrite(session_log, none, lambda s, m: None if s == "rpoemu.SessionStatus" else m)
    code, lines = _analyze(capsys, none)
    assert code == 1 and lines[0] == f"{none}: FAIL: the log holds no session status"
    assert _analyze(capsys, none, "--allow-incomplete")[0] == 0


def test_a_log_cut_short_fails_unless_allowed(session_log, tmp_path, capsys):
    cut = tmp_path / "cut.mcap"
    raw = session_log.read_bytes()
    cut.write_bytes(raw[: int(len(raw) * 0.6)])
    code, r = _analyze_json(capsys, cut)
    assert code == 1 and not r["complete"]
    why = r["verdict"]["why"]
    assert why[0].startswith("the session did not end: its last status is running")
    assert why[1].startswith("the log is cut short: the file ends early (its writer died or "
                             "its disk failed); read up to byte ")
    assert why[1].endswith(f" of {int(len(raw) * 0.6)}")
    assert _analyze(capsys, cut, "--allow-incomplete")[0] == 0


def test_a_missed_requirement_is_named_with_its_value_first(session_log, tmp_path, capsys):
    req = tmp_path / "req.toml"
    req.write_text('[[require]]\nmetric = "fidelity.lab.position_m.max"\nmax = 1e-12\n\n'
                   '[[require]]\nmetric = "timing.deadline_misses"\nmax = 0\n')
    code, r = _analyze_json(capsys, session_log, "--require", req)
    value = r["fidelity"]["lab"]["position_m"]["max"]
    code, lines = _analyze(capsys, session_log, "--require", req)
    assert code == 1
    assert lines[0] == (f"{session_log}: FAIL: requirement fidelity.lab.position_m.max not "
                        f"met: {value:.6g} above the maximum 1e-12")


@pytest.mark.timeout(300)
def test_the_full_length_demo_passes(demo_log, capsys):
    assert _last_status(demo_log)["state"] == "done"
    code, lines = _analyze(capsys, demo_log)
    assert code == 0
    assert lines[0] == f"{demo_log}: PASS: the session ended done, the log is whole"
    code, r = _analyze_json(capsys, demo_log)
    assert code == 0 and r["complete"] and r["damaged_chunks"] == []
    assert r["verdict"] == {"passed": True, "why": [], "incomplete": [],
                            "incomplete_allowed": False}
