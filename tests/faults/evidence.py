"""What a faulted session left behind, measured from its log, its candump files and what its
processes printed: one row of the fault campaign."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import can
import numpy as np

from rpoemu.runtime.mcap_log import read_log, recover

QUICK_STOP = bytes([0x2B, 0x40, 0x60, 0x00, 0x02, 0x00, 0x00, 0x00])
"""SDO download of controlword 0x6040 = 0x0002 (CiA 402 "quick stop")."""
CONFIRMED = bytes([0x60, 0x40, 0x60, 0x00])          # the drive's download response
DETECTION_KINDS = ("fault", "command_watchdog", "state_watchdog", "malformed_command",
                   "command_conflict", "estop")


@dataclass
class Row:
    fault: str
    injected: str                 # how, and when (session time, s)
    detected: str                 # session time (s) of the first evidence, and where from
    motors: str                   # what the motors were told (compared)
    braking_s: float | None       # how long the wheels were held at 0 V (session time)
    lost: str                     # messages lost from the log
    state: str
    exit_code: int
    cause: str
    notes: list[str] = field(default_factory=list)

    def outcome(self) -> tuple:
        """What a fresh run must reproduce (the cause without its numbers); the other
        columns are timings."""
        return self.fault, self.motors, self.state, str(self.exit_code), mask(self.cause)


def mask(text: str) -> str:
    """A cause without its numbers (times, counts, ports): what a fresh run must repeat."""
    return re.sub(r"\d+(\.\d+)?(e-?\d+)?", "#", text.replace("\n", " ").strip())


def readable(path: Path) -> tuple[list, str]:
    """The log's messages and how it was read: as is, or recovered (a killed writer)."""
    try:
        return list(read_log(path)), "closed"
    except Exception:  # noqa: BLE001 - mcap's own error for a file without its summary
        fixed = path.with_suffix(".recovered.mcap")
        recover(path, fixed)
        return list(read_log(fixed)), "recovered"


def detected(log, printed: str = "", state: str = "") -> str:
    """The first evidence's session time in the log; else (the log could not hold it: its
    recorder died, its disk was full) the session's end as the supervisor printed it."""
    if state == "done":
        return "-"
    t = first_detection_s(log)
    if t is not None:
        return f"{t:.3f}"
    for line in printed.splitlines():
        if line.strip().startswith("ended at (the backend clock)"):
            return f"{float(line.split()[-2]):.3f} (the supervisor's end; not in the log)"
    return "-"


def first_detection_s(log) -> float | None:
    """The first fault, watchdog or e-stop event (stamped by the node that saw it, in session
    time); else the first status that left "running" (stamped with the supervisor's latest
    heartbeat of the backend, so a little late or early)."""
    stamps = [lt for _, s, lt, _, m in log if s == "rpoemu.SessionEvent"
              and m.kind in DETECTION_KINDS]
    if not stamps:
        stamps = [lt for _, s, lt, _, m in log if s == "rpoemu.SessionStatus"
                  and m.state in ("stopping", "faulted", "stopped")]
    return min(stamps) * 1e-9 if stamps else None


def braking(log) -> tuple[float | None, bool]:
    """Session time the wheels were at 0 V after the backend's e-stop event, and whether
    every state after it had 0 V on every wheel (the safe command)."""
    estops = [m.stamp_ns for _, s, _, _, m in log if s == "rpoemu.SessionEvent"
              and m.kind == "estop" and m.node == "backend"]
    if not estops:
        return None, False
    after = sorted((lt, m.motor_voltages_V) for _, s, lt, _, m in log
                   if s == "rpoemu.BaseState" and lt > estops[0])
    if not after:
        return 0.0, True
    return (after[-1][0] - estops[0]) * 1e-9, bool(np.allclose([v for _, v in after], 0.0))


def lost_states(log, published: int | None) -> str:
    """States missing from the log: gaps in its stamps, and those published after its end."""
    stamps = sorted(lt for _, s, lt, _, _ in log if s == "rpoemu.BaseState")
    if not stamps:
        return "no states" if not published else f"all {published} states"
    period = stamps[1] - stamps[0] if len(stamps) > 1 else 1
    gaps = sum((b - a) // period - 1 for a, b in zip(stamps, stamps[1:], strict=False))
    tail = "" if published is None else f", {published - len(stamps)} after its end"
    return f"{gaps} gaps{tail}"


def quick_stops(prefix: Path) -> tuple[int, int, int]:
    """(drives, quick stops sent, confirmed) from the candump files of one session."""
    drives = sent = confirmed = 0
    for bus in ("base", "platform"):
        path = prefix.with_name(f"{prefix.name}.can-{bus}.log")
        if not path.exists():
            continue
        frames = list(can.LogReader(str(path)))
        nodes = {m.arbitration_id - 0x600 for m in frames if 0x601 <= m.arbitration_id <= 0x67F}
        stopped = {m.arbitration_id - 0x600 for m in frames
                   if 0x601 <= m.arbitration_id <= 0x67F and bytes(m.data) == QUICK_STOP}
        answered = {m.arbitration_id - 0x580 for m in frames
                    if 0x581 <= m.arbitration_id <= 0x5FF and bytes(m.data[:4]) == CONFIRMED}
        drives += len(nodes)
        sent += len(stopped)
        # a confirmation of a quick stop: the drive answered a 0x6040 download after it
        confirmed += len(stopped & answered & _answered_after_quick_stop(frames))
    return drives, sent, confirmed


def _answered_after_quick_stop(frames, slack_s: float = 0.005) -> set[int]:
    """Drives whose 0x6040 download response came with or after their quick stop. The master
    logs what it sends from its own thread and what it receives from the notifier's, so an
    answer can be logged a moment before its request: ``slack_s`` (the enabling downloads
    were seconds before)."""
    asked = {}
    for m in frames:
        if 0x601 <= m.arbitration_id <= 0x67F and bytes(m.data) == QUICK_STOP:
            asked.setdefault(m.arbitration_id - 0x600, m.timestamp)
    return {m.arbitration_id - 0x580 for m in frames
            if 0x581 <= m.arbitration_id <= 0x5FF and bytes(m.data[:4]) == CONFIRMED
            and m.arbitration_id - 0x580 in asked
            and m.timestamp >= asked[m.arbitration_id - 0x580] - slack_s}


def motors_told(log, can_prefix: Path | None, backend_alive: bool = True,
                absent: str = "killed") -> tuple[str, float]:
    """The motors' part of a row: braking (0 V) after the e-stop, then, on CAN, the quick
    stop each drive confirmed; or nothing, and why (the backend's process ``absent``)."""
    held_s, all_zero = braking(log)
    parts = []
    if held_s is not None:
        parts.append("braked at 0 V" if all_zero else "e-stop, but not 0 V")
    if can_prefix is not None:
        drives, sent, confirmed = quick_stops(can_prefix)
        parts.append(f"quick stop to {sent} of {drives} drives, {confirmed} confirmed")
    if not parts:
        moved = any(s == "rpoemu.BaseState" for _, s, _, _, _ in log)
        parts.append(f"none: the backend's process was {absent}" if not backend_alive else
                     "none needed: nothing had moved" if not moved else "none")
    return "; ".join(parts), held_s
