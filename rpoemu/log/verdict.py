"""The verdict on one analysed log, and why, in words: a run passes when its session ended
``done``, its log is whole (not cut short, no chunk or record damaged), it holds states and
every requirement is met. ``--allow-incomplete`` lets an incomplete log pass on its
requirements alone (still named: ``incomplete``). What ``analyze --json`` prints as
``verdict``, the text summary's first line and the HTML report's banner."""

from __future__ import annotations

SHOWN = 3
"""Damaged chunks or records named in a reason; the others are counted."""


def incomplete(result: dict) -> list[str]:
    """Why the log does not tell of a whole run: its end, then the file."""
    out = []
    end = result.get("end") or {}
    state, reason = end.get("state", "unknown"), end.get("reason", "")
    if "t_s" not in end:
        out.append("the log holds no session status")
    elif state in ("stopped", "faulted"):
        out.append(f"the session ended {state}: {reason}")
    elif state != "done":
        out.append(f"the session did not end: its last status is {state}"
                   f"{f' ({reason})' if reason else ''} at t = {end['t_s']:.3f} s")
    if result.get("truncated"):
        out.append("the log is cut short: " + str(result["truncated"]).removeprefix(
            f"{result.get('log', '')}: "))
    chunks, records = result.get("damaged_chunks") or [], result.get("damaged_records") or []
    if chunks:
        out.append(f"{_count(len(chunks), 'damaged chunk')} skipped: {_where(chunks)}")
    if records:
        out.append(f"the file is damaged outside its chunks' data ({len(records)} "
                   f"{'place' if len(records) == 1 else 'places'}, no message lost): "
                   f"{_where(records)}")
    return out


def failures(result: dict) -> list[str]:
    """Why the run fails whatever the log's state: no states, requirements not met (those
    missed for one reason together: seven docking rows without contact are one reason)."""
    out = [] if result.get("states") else ["the log holds no states: nothing to analyse"]
    by_problem: dict[str, list[str]] = {}
    for r in result.get("requirements", {}).get("rows", []):
        if not r["met"]:
            by_problem.setdefault(r["problem"], []).append(r["metric"])
    return out + [f"requirement {names[0]} not met: {problem}" if len(names) == 1 else
                  f"requirements {', '.join(names)} not met: {problem}"
                  for problem, names in by_problem.items()]


def verdict(result: dict, allow_incomplete: bool = False) -> dict:
    """``passed``, ``why`` not (what fails it, first the log's incompleteness unless
    allowed), ``incomplete`` (allowed or not) and whether it was allowed."""
    short = incomplete(result)
    why = ([] if allow_incomplete else short) + failures(result)
    return {"passed": not why, "why": why, "incomplete": short,
            "incomplete_allowed": allow_incomplete}


def headline(result: dict) -> str:
    """The verdict in one line: ``PASS: ...``, ``PASS (incomplete, ...)`` or ``FAIL: ...``."""
    v = result.get("verdict") or verdict(result)
    if not v["passed"]:
        return "FAIL: " + "; ".join(v["why"])
    if v["incomplete"]:
        return "PASS (incomplete, analysed anyway: " + "; ".join(v["incomplete"]) + ")"
    rows = result.get("requirements", {}).get("rows", [])
    met = f", {_count(len(rows), 'requirement')} met" if rows else ""
    return f"PASS: the session ended done, the log is whole{met}"


def _count(n: int, what: str) -> str:
    return f"{n} {what}{'' if n == 1 else 's'}"


def _where(found: list[dict]) -> str:
    named = ", ".join(f"at byte {d['offset']} ({d['why']})" for d in found[:SHOWN])
    return named + (f" and {len(found) - SHOWN} more" if len(found) > SHOWN else "")
