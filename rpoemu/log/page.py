"""The HTML of the built-in metrics in the report (:mod:`rpoemu.log.report` lays out the
page): tables of escaped cells (``html.escape``), each metric's section with its figures
where they belong (drawn by :mod:`rpoemu.log.figures`, only placed here), or why there is
none."""

from __future__ import annotations

import html
import json
from collections.abc import Iterable
from itertools import zip_longest

from rpoemu.log.quantities import quantity, unit_of

STATS = ("rms", "p50", "p95", "p99", "max")
ENDS = ("finished", "stopped")


def h(x: object) -> str:
    return html.escape(str(x), quote=True)


def table(head: Iterable[object], rows: Iterable[Iterable[object]],
          marks: Iterable[str] = ()) -> str:
    """A table of escaped cells; ``marks``: one CSS class a row (the report's own)."""
    out = ["<table><tr>" + "".join(f"<th>{h(c)}</th>" for c in head) + "</tr>"]
    for row, mark in zip_longest(rows, marks, fillvalue=""):
        cls = f' class="{mark}"' if mark else ""
        out.append(f"<tr{cls}>" + "".join(f"<td>{h(c)}</td>" for c in row) + "</tr>")
    return "\n".join(out) + "</table>"


def kv(d: dict, skip: Iterable[str] = ()) -> str:
    rows = [(k, quantity(v, unit_of(k)) if not isinstance(v, (dict, list)) else
             json.dumps(v)) for k, v in d.items() if k not in skip]
    return table(("", "value"), rows) if rows else "<p>none</p>"


def stats(block: dict | None) -> str:
    if not block or not block.get("samples"):
        return "<p>no samples</p>"
    rows = [(axis, *(quantity(s[k], unit_of(axis if k in STATS else k)) for k in (*STATS,
             "t_max_s"))) for axis, s in block.items() if isinstance(s, dict) and "rms" in s]
    return f"<p>{h(block['samples'])} samples</p>" + \
        table(("axis", "RMS", "p50", "p95", "p99", "max", "t at max"), rows)


def event_text(e: dict) -> str:
    """An event's text in words: the backend's end statistics (its JSON) as ``name value``
    pairs, the histogram left to the timing section."""
    text = str(e.get("text", ""))
    if e.get("kind") not in ENDS or not text.startswith("{"):
        return text
    try:
        got = json.loads(text)
    except ValueError:
        return text
    return ", ".join(f"{k.replace('_', ' ')} {quantity(v, unit_of(k))}"
                     for k, v in got.items() if isinstance(v, int | float))


def no_lateness(result: dict) -> str:
    """Why a log has no lateness histogram ("" if it has one)."""
    t = result.get("timing", {})
    if (t.get("lateness_hist_us") or {}).get("counts"):
        return ""
    clock = result.get("provenance", {}).get("clock", "")
    return ("lockstep: no realtime lateness (the loop steps without waiting on a clock)"
            if clock == "lockstep" else
            f"{clock or 'unknown clock'}: no lateness histogram in the log")


# -- the built-in metrics' sections: (value, result, figures) -> HTML parts
def fidelity(v: dict | None, result: dict, figs: dict[str, str]) -> list[str]:
    v = v or {}
    orbit = v.get("orbit")
    return ["<h2>Emulation fidelity, lab frame</h2>", stats(v.get("lab")),
            "<h2>Emulation fidelity, orbital frame</h2>",
            "<p>position in RTN (orbit metres), attitude as a rotation vector in the chaser's "
            f"body axes; scales {h(json.dumps(orbit.get('scales')))}</p>{stats(orbit)}"
            if orbit else
            "<p>none (the log has no rig or session to map the lab to the orbit)</p>",
            figs.get("error", "")]


def base_tracking(v: dict | None, result: dict, figs: dict[str, str]) -> list[str]:
    return ["<h2>Base tracking</h2>", stats(v), figs.get("pose", "")]


def phases(v: list | None, result: dict, figs: dict[str, str]) -> list[str]:
    rows = [(ph["phase"], quantity(ph["start_s"], "s"), quantity(ph["end_s"], "s"),
             *(quantity(ph["plate_position_m"].get(k), "m") for k in ("rms", "p99", "max")),
             *(quantity(ph["base_position_m"].get(k), "m") for k in ("rms", "max")))
            for ph in v or []]
    return ["<h2>Phases</h2>", table(("phase", "start", "end", "plate RMS", "plate p99",
                                      "plate max", "base RMS", "base max"), rows)
            if rows else "<p>none</p>"]


def effort(v: dict | None, result: dict, figs: dict[str, str]) -> list[str]:
    out = []
    for part, d in (v or {}).items():
        lists = {k: x for k, x in d.items() if isinstance(x, list)}
        n = max((len(x) for x in lists.values()), default=0)
        rows = [(i + 1, *(quantity(x[i], unit_of(k)) if i < len(x) else "-"
                          for k, x in lists.items())) for i in range(n)]
        out.append(f"<h3>{h(part)}</h3>" + kv(d, lists) +
                   (table((part.rstrip("s"), *lists), rows) if rows else ""))
    return ["<h2>Effort</h2>", "\n".join(out) or "<p>no effort (no rig in the log)</p>",
            figs.get("effort", "")]


def timing(v: dict | None, result: dict, figs: dict[str, str]) -> list[str]:
    t = v or {}
    out = [kv(t, ("channels", "heartbeat_lag_s", "lateness_hist_us"))]
    rows = [(topic, c["schema"], c["count"], quantity(c["rate_Hz"], "Hz"), c["seq_gaps"],
             c["seq_lost"]) for topic, c in t.get("channels", {}).items()]
    out.append(table(("channel", "schema", "messages", "rate", "sequence gaps", "lost"), rows))
    lag = t.get("heartbeat_lag_s", {})
    if lag:
        rows = [(n, "ahead", quantity(x["ahead_median"], "s"), quantity(x["ahead_max"], "s"))
                if "ahead_median" in x else
                (n, "behind", quantity(x["median"], "s"), quantity(x["max"], "s"))
                for n, x in lag.items()]
        out.append("<h3>each node's clock against the backend's (by their heartbeats)</h3>" +
                   table(("node", "behind or ahead", "median", "max"), rows))
    drawn = figs.get("timing") or f"<p>{h(no_lateness(result))}</p>"
    return ["<h2>Timing</h2>", "\n".join(out), drawn]


def events(v: list | None, result: dict, figs: dict[str, str]) -> list[str]:
    rows = [(quantity(e["t_s"], "s"), e["node"], e["kind"], event_text(e)) for e in v or []]
    return ["<h2>Events</h2>", table(("t", "node", "kind", "text"), rows)
            if rows else "<p>no events logged</p>", figs.get("events", "")]


def docking(v: dict | None, result: dict, figs: dict[str, str]) -> list[str]:
    return ["<h2>Docking verdict</h2>", kv(v) if v else "<p>none (no approach)</p>"]
