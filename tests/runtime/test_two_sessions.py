"""Two sessions on one rig (issue 29): each session has an id (in its statuses and the log's
metadata); a second session on a busy rig is refused at start, naming the first (its id,
host and start), and the first completes untouched: on one router (two hosts), started at
the same moment, as two ``rpoemu run`` on one host, as two peer meshes on one host. Real
processes, a real router, real logs."""

from __future__ import annotations

import re

import pytest

from rpoemu.runtime.mcap_log import read_log
from tests.faults.evidence import lost_states, readable
from tests.runtime import two_sessions as two

BUSY = re.compile(r"another session \((?P<id>[0-9a-f]{12}), (?P<host>[^,]+), since "
                  r"(?P<since>\d{4}-\d\d-\d\dT[\d:.]+\+00:00)\) is running on rig tamu-asoc")


def _claim_of(log_path) -> tuple[str, str, str]:
    from mcap.reader import make_reader

    with open(log_path, "rb") as f:
        for m in make_reader(f).iter_metadata():
            if "session_id" in m.metadata:
                md = m.metadata
                return md["session_id"], md["session_host"], md["session_since_utc"]
    raise AssertionError(f"{log_path}: no session id in its metadata")


def _whole_and_done(log_path) -> list:
    """The log closed normally, no base state missing, its last status ``done`` with the
    log's own session id on every status."""
    log, how = readable(log_path)
    assert how == "closed", how
    assert lost_states(log, None).startswith("0 gaps"), lost_states(log, None)
    statuses = [m for _, s, _, _, m in log if s == "rpoemu.SessionStatus"]
    assert [m.state for m in statuses][-1] == "done", [m.state for m in statuses]
    assert {m.session_id for m in statuses} == {_claim_of(log_path)[0]}
    return log


def _refused_naming(output: str, claim: tuple[str, str, str]) -> None:
    m = BUSY.search(output)
    assert m, output[-2000:]
    assert (m["id"], m["host"], m["since"]) == claim, (m.groupdict(), claim)


@pytest.mark.timeout(600)
def test_a_second_session_on_the_router_of_a_running_one_is_refused(tmp_path):
    s = two.busy_router(tmp_path)
    assert s.a_running_when_b_ended, "A ended before B did: nothing was tested"
    assert s.codes_b == {two.CONTROL: 2, two.DEVICES: 2}, {g: p.output[-1500:]
                                                           for g, p in s.b.items()}
    assert s.codes_a == {two.CONTROL: 0, two.DEVICES: 0}, {g: p.output[-1500:]
                                                           for g, p in s.a.items()}
    _whole_and_done(s.logs[0])
    for p in s.b.values():
        _refused_naming(p.output, _claim_of(s.logs[0]))
    assert not s.logs[1].exists()                          # B's recorder never started


@pytest.mark.timeout(600)
def test_two_sessions_started_at_once_one_runs_the_other_is_refused(tmp_path):
    """Two supervisors claim at once; the earlier keeps the rig. Each role's first process
    joins it, the second of each role is refused: one session of six nodes runs."""
    s = two.together(tmp_path)
    codes = {("a", g): c for g, c in s.codes_a.items()} | \
        {("b", g): c for g, c in s.codes_b.items()}
    outputs = {k: (s.a if k[0] == "a" else s.b)[k[1]].output[-1500:] for k in codes}
    for group in two.GROUPS:
        assert sorted(c for (_, g), c in codes.items() if g == group) == [0, 2], outputs
    logs = [p for p in s.logs if p.exists()]
    assert len(logs) == 1, logs                          # one recorder was admitted
    _whole_and_done(logs[0])
    claim = _claim_of(logs[0])
    winner = next(k for k, c in codes.items() if k[1] == two.CONTROL and c == 0)
    assert "session done: trajectory complete" in outputs[winner]
    loser = next(k for k, c in codes.items() if k[1] == two.CONTROL and c == 2)
    _refused_naming(outputs[loser], claim)          # the loser names the session that runs
    refused_devices = next(k for k, c in codes.items() if k[1] == two.DEVICES and c == 2)
    assert f"the session ({claim[0]}, {claim[1]}, since {claim[2]}) on rig tamu-asoc has " \
           "its recorder, backend already" in outputs[refused_devices], outputs


@pytest.mark.timeout(600)
def test_a_second_rpoemu_run_on_one_host_is_refused(tmp_path):
    s = two.two_runs(tmp_path)
    assert s.a_running_when_b_ended, "A ended before B did: nothing was tested"
    assert s.codes_b == {"run": 2}, s.b["run"].output
    assert s.codes_a == {"run": 0}, s.a["run"].output[-2000:]
    _whole_and_done(s.logs[0])
    _refused_naming(s.b["run"].output, _claim_of(s.logs[0]))
    assert not s.logs[1].exists()


@pytest.mark.timeout(600)
def test_a_second_peer_mesh_on_one_host_is_refused(tmp_path):
    """A: a mesh of peer node processes (its supervisor's holds this host's lock); B: an
    embedded mesh (``rpoemu run --bus mesh``). The two meshes share no link: the host's
    lock refuses B."""
    s = two.two_meshes(tmp_path)
    assert s.a_running_when_b_ended, "A ended before B did: nothing was tested"
    assert s.codes_b == {"run": 2}, s.b["run"].output
    assert s.codes_a == {two.CONTROL: 0, two.DEVICES: 0}, {g: p.output[-1500:]
                                                           for g, p in s.a.items()}
    _whole_and_done(s.logs[0])
    _refused_naming(s.b["run"].output, _claim_of(s.logs[0]))
    assert not s.logs[1].exists()


def test_a_status_of_another_session_is_ignored(make_setup):
    """Mid-session, statuses that are not this session's (another id; none, as an older
    supervisor's) say "faulted" on session/status: no node heeds them, the session ends
    ``done`` and its log holds only its own statuses."""
    from tests.faults import campaign as c

    setup, r = c.embedded(make_setup, "foreign-status", during=c.foreign_statuses,
                          duration=3.0)
    assert (r.state, r.exit_code) == ("done", 0), r.reason
    ours = [m for _, s, _, _, m in read_log(r.mcap) if s == "rpoemu.SessionStatus"
            and m.session_id == setup.session_id]
    assert [m.state for m in ours] == ["armed", "running", "done"]
