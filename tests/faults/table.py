"""``docs/faults.md``: the fault campaign's table, written from a run; its outcome columns
read back for the comparison with a fresh run."""

from __future__ import annotations

from pathlib import Path

from tests.faults.evidence import Row, mask

COLUMNS = ("fault", "injected", "detected at (s)", "motors told", "braking (s)",
           "messages lost", "state", "exit", "cause as printed")
HEAD = """# The fault campaign

Written by `tests/faults/test_campaign.py` from a real run of every fault (real Zenoh
sessions and processes, MCAP files, CANopen frames on python-can's virtual buses; this
2-core VM). `make test` fails when a fresh run's outcomes (fault, motors told, state, exit,
cause with its numbers masked) differ from this table; the timings (injected, detected,
braking, losses) are this run's. `RPOEMU_WRITE_FAULTS=1 make test` rewrites it.

- **detected at**: session time of the first evidence in the log (a fault, watchdog or
  e-stop event, or a status leaving "running"); none when the recorder itself was killed.
- **motors told**: "braked at 0 V": every state after the backend's e-stop event has 0 V on
  every wheel (the safe command: shorted windings, legs on their brakes), for **braking**
  seconds of session time; on CAN, then the quick stop (CiA 402 controlword 0x0002 by SDO)
  each drive got, and how many drives confirmed it (their SDO response, from the candump
  files).
- **messages lost**: base states missing between the first and the last in the log (gaps),
  and those the backend published after the log's end (as its final statistics say); "closed"
  or "recovered" is how the log was read (a killed recorder leaves a log to recover).
- **exit**: of `rpoemu run`, or of the supervisor's `rpoemu node` process (for a killed
  supervisor, of the other nodes' process); 0 only for a completed trajectory.

"""
FOOT = """
The unauthorised publisher runs on the secured bus (`--secure`: mutual TLS, the router's
default-deny ACL): its puts never reach a subscriber, so the session completes. Without
`--secure` any process that reaches the bus can publish, and what it can do is bounded by
the rows above (a malformed or second command faults the session). The router names each
refused put (certificate, key) in its output; a revoked certificate is refused the same way,
and a node refuses a router whose certificate is not the lab's router's (`deploy/README.md`).

The five rows of two sessions on one rig (`tests/faults/session_rows.py`): the row is
session A's, which must complete untouched; B's refusal (exit 2, naming A's id, host and
start) is checked before the row is made. "Two hosts" are two run directories on this one
(two host locks), so that the router's `session/owner` alone must tell the sessions apart.

The SIGSTOP rows freeze one node's process (lockstep, as peers, the default deadlines): its
token stays up, so only its silence tells. The others end the session on it within the beat
deadline (2 s of wall time in lockstep, 1 s in realtime: at the lockstep's pace that is
several seconds of session time), brake and exit without waiting for it; then it resumes and
ends too. A frozen backend cannot brake until it resumes ("none"; on CAN the drives'
heartbeat consumer stops them, the CAN heartbeat row's mechanism); a frozen recorder's log
ends at the freeze, and the fault is in the summary of the supervisor's process, which can
still write. The forged rows put, mid-session, a payload that names another node on a
node's own key (the only keys the secured router lets that node put): the supervisor takes
the sender from the key and faults on the lie; before, a forged "finished" ended the session
`done` after 123 of 4000 steps.
"""


def _cell(value) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.3f}"
    return str(value).replace("|", "\\|").replace("\n", " ")


def write_table(rows: list[Row], path: Path) -> str:
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    for r in rows:
        lines.append("| " + " | ".join(_cell(v) for v in (
            r.fault, r.injected, r.detected, r.motors, r.braking_s, r.lost, r.state,
            r.exit_code, r.cause)) + " |")
    text = HEAD + "\n".join(lines) + "\n" + FOOT
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return text


def committed_outcomes(path: Path) -> list[tuple]:
    """The outcome columns of each row of a written table, masked as ``Row.outcome``."""
    out = []
    for line in path.read_text().splitlines():
        if not line.startswith("| ") or line.startswith("| fault |"):
            continue
        cells = [c.strip().replace("\\|", "|") for c in line.strip("|").split(" | ")]
        values = dict(zip(COLUMNS, cells, strict=True))
        out.append((values["fault"], values["motors told"], values["state"], values["exit"],
                    mask(values["cause as printed"])))
    return out
