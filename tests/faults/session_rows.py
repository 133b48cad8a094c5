"""The fault campaign's rows of two sessions on one rig (tests/runtime/two_sessions.py): the
row is session A's (it must complete untouched); B's refusal, exit 2 naming A, is checked
before a row is made."""

from __future__ import annotations

from tests.faults import campaign as c
from tests.runtime import two_sessions as two


def _refused(procs: dict, codes: dict) -> None:
    for g, p in procs.items():
        assert codes[g] == 2 and two.BUSY in p.output, (g, codes[g], p.output[-1500:])


def _b_refused(name: str, scenario, stem: str, injected: str, reporter: str):
    """A row of session A while B, started once A runs, is refused: ``scenario`` from
    tests/runtime/two_sessions.py; ``reporter`` the process of A whose summary is the row."""
    def run(tmp, make_setup):
        s = scenario(c.fresh_dir(tmp / stem))
        assert s.a_running_when_b_ended
        _refused(s.b, s.codes_b)
        return c.row_of_cli(name, injected, s.codes_a[reporter], s.a[reporter].output,
                            s.logs[0])
    return run


def together(tmp, make_setup):
    s = two.together(c.fresh_dir(tmp / "together"))
    runs = {**{("a", g): p for g, p in s.a.items()}, **{("b", g): p for g, p in s.b.items()}}
    codes = {**{("a", g): x for g, x in s.codes_a.items()},
             **{("b", g): x for g, x in s.codes_b.items()}}
    winner = next(k for k in runs if k[1] == two.CONTROL and codes[k] == 0)
    loser = next(k for k in runs if k[1] == two.CONTROL and k != winner)
    _refused({loser: runs[loser]}, codes)
    log = next(p for p in s.logs if p.exists())
    return c.row_of_cli(TOGETHER, "A and B (2 processes each, two hosts) on one router at "
                        "once: one runs, the other refused, exit 2", codes[winner],
                        runs[winner].output, log)


def foreign_status(tmp, make_setup):
    _, r = c.embedded(make_setup, "foreign-status", during=c.foreign_statuses, duration=3.0)
    return c.row_of_result(FOREIGN, "2 raw puts at 1 s: \"faulted\" of another id, of none",
                           r)


BUSY_ROUTER = "a second session on the router of a running one"
TOGETHER = "two sessions started at once on one router"
TWO_RUNS = "a second rpoemu run on one host"
TWO_MESHES = "a second peer mesh on one host"
FOREIGN = "statuses of another session on session/status"
RUNS = {
    BUSY_ROUTER: _b_refused(BUSY_ROUTER, two.busy_router, "busy-router", "B (2 processes, "
                            "another host) on A's router once A runs: refused, exit 2",
                            two.CONTROL),
    TOGETHER: together,
    TWO_RUNS: _b_refused(TWO_RUNS, two.two_runs, "two-runs", "B: rpoemu run, same rig and "
                         "host, once A runs: refused, exit 2", "run"),
    TWO_MESHES: _b_refused(TWO_MESHES, two.two_meshes, "two-meshes", "B: rpoemu run --bus "
                           "mesh, same rig and host, once A (peer processes) runs: refused, "
                           "exit 2", two.CONTROL),
    FOREIGN: foreign_status,
}
EXPECTED = {name: ("done", 0, "none", r"trajectory complete") for name in RUNS}
