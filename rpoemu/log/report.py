"""``rpoemu analyze LOG --report DIR``: the figures of one analysis (:mod:`rpoemu.log.figures`)
and one self-contained page, ``report.html`` (the figures inline as data URIs; no script, no
external resource, a Content-Security-Policy forbidding any). Every text from the log is
escaped (``html.escape``)."""

from __future__ import annotations

import base64
import html
import json
from collections.abc import Iterable
from itertools import zip_longest
from pathlib import Path

from rpoemu.errors import InputError
from rpoemu.log.accumulate import Series
from rpoemu.log.figures import ENDS, FIGURES, STATS, no_lateness
from rpoemu.log.quantities import quantity, unit_of
from rpoemu.log.verdict import headline

DPI = 100


def _h(x: object) -> str:
    return html.escape(str(x), quote=True)


def event_text(e: dict) -> str:
    """An event's text in words: the backend's end statistics (its JSON) as ``name value``
    pairs, the histogram left to the timing section."""
    text = str(e.get("text", ""))
    if e.get("kind") not in ENDS or not text.startswith("{"):
        return text
    try:
        stats = json.loads(text)
    except ValueError:
        return text
    return ", ".join(f"{k.replace('_', ' ')} {quantity(v, unit_of(k))}"
                     for k, v in stats.items() if isinstance(v, int | float))



# -- the page
def _table(head: Iterable[object], rows: Iterable[Iterable[object]],
           marks: Iterable[str] = ()) -> str:
    """A table of escaped cells; ``marks``: one CSS class a row (this module's own)."""
    out = ["<table><tr>" + "".join(f"<th>{_h(c)}</th>" for c in head) + "</tr>"]
    for row, mark in zip_longest(rows, marks, fillvalue=""):
        cls = f' class="{mark}"' if mark else ""
        out.append(f"<tr{cls}>" + "".join(f"<td>{_h(c)}</td>" for c in row) + "</tr>")
    return "\n".join(out) + "</table>"


def _kv(d: dict, skip: Iterable[str] = ()) -> str:
    rows = [(k, quantity(v, unit_of(k)) if not isinstance(v, (dict, list)) else
             json.dumps(v)) for k, v in d.items() if k not in skip]
    return _table(("", "value"), rows) if rows else "<p>none</p>"


def _stats(block: dict | None) -> str:
    if not block or not block.get("samples"):
        return "<p>no samples</p>"
    rows = [(axis, *(quantity(s[k], unit_of(axis if k in STATS else k)) for k in (*STATS,
             "t_max_s"))) for axis, s in block.items() if isinstance(s, dict) and "rms" in s]
    return f"<p>{_h(block['samples'])} samples</p>" + \
        _table(("axis", "RMS", "p50", "p95", "p99", "max", "t at max"), rows)


def _effort(effort: dict) -> str:
    out = []
    for part, d in effort.items():
        lists = {k: v for k, v in d.items() if isinstance(v, list)}
        n = max((len(v) for v in lists.values()), default=0)
        rows = [(i + 1, *(quantity(v[i], unit_of(k)) if i < len(v) else "-"
                          for k, v in lists.items())) for i in range(n)]
        out.append(f"<h3>{_h(part)}</h3>" + _kv(d, lists) +
                   (_table((part.rstrip("s"), *lists), rows) if rows else ""))
    return "\n".join(out) or "<p>no effort (no rig in the log)</p>"


def _timing(t: dict) -> str:
    out = [_kv(t, ("channels", "heartbeat_lag_s", "lateness_hist_us"))]
    rows = [(topic, c["schema"], c["count"], quantity(c["rate_Hz"], "Hz"), c["seq_gaps"],
             c["seq_lost"]) for topic, c in t.get("channels", {}).items()]
    out.append(_table(("channel", "schema", "messages", "rate", "sequence gaps", "lost"), rows))
    lag = t.get("heartbeat_lag_s", {})
    if lag:
        rows = [(n, "ahead", quantity(v["ahead_median"], "s"), quantity(v["ahead_max"], "s"))
                if "ahead_median" in v else
                (n, "behind", quantity(v["median"], "s"), quantity(v["max"], "s"))
                for n, v in lag.items()]
        out.append("<h3>each node's clock against the backend's (by their heartbeats)</h3>" +
                   _table(("node", "behind or ahead", "median", "max"), rows))
    return "\n".join(out)


def _requirements(req: dict | None) -> str:
    if not req:
        return "<p>no requirements given (<code>--require FILE.toml</code>)</p>"
    rows = req.get("rows", [])
    met = sum(1 for r in rows if r["met"])
    body = [(r["metric"], *(quantity(r[k], unit_of(r["metric"])) for k in ("value", "min", "max")),
             "met" if r["met"] else "NOT MET", r["problem"], r["why"]) for r in rows]
    return (f"<p>{_h(req.get('name') or '')} ({_h(req.get('file', ''))}): "
            f"<b>{met} of {len(rows)} met</b></p>" +
            _table(("metric", "value", "min", "max", "verdict", "problem", "why"), body,
                   ["ok" if r["met"] else "bad" for r in rows]))


CSS = """body{font:14px/1.4 sans-serif;margin:1em auto;max-width:1400px;padding:0 1em}
table{border-collapse:collapse;margin:.5em 0 1em}td,th{border:1px solid #ccc;padding:2px 8px;
text-align:left;vertical-align:top;word-break:break-word;max-width:60em}th{background:#eee}
.ok td,.good{background:#e6f4e6}.bad td,.fail{background:#fbe3e3}.warn{background:#fdf1d6}
.banner{padding:.5em 1em}img{max-width:100%;height:auto;border:1px solid #ddd}"""
CSP = "default-src 'none'; img-src data:; style-src 'unsafe-inline'"


def render_html(result: dict, figures: list[tuple[str, str, bytes]]) -> str:
    """The page of one analysis; ``figures``: (name, title, PNG bytes), embedded inline."""
    p, end = result.get("provenance", {}), result.get("end", {})
    verdict, colon, why = headline(result).partition(":")
    tone = {"FAIL": "fail", "PASS": "good"}.get(verdict, "warn")   # warn: incomplete, passed
    always = ("rig", "rpoemu_version", "git_commit", "backend", "clock", "trajectory_files",
              "trajectory_sha256", "started_utc")               # the rest when they are set
    prov = [(k, v or "-") for k, v in p.items()
            if (v or k in always) and k not in ("options", "problems")]
    prov += [("options", json.dumps(p["options"]))] if p.get("options") else []
    prov += [("problem", x) for x in p.get("problems", [])]
    counts = {k: result[k] for k in ("states", "non_finite_states", "states_without_reference",
                                     "malformed", "fields_missing", "non_finite_metrics",
                                     "exit") if k in result}
    orbit = result.get("fidelity", {}).get("orbit")
    phases = [(ph["phase"], quantity(ph["start_s"], "s"), quantity(ph["end_s"], "s"),
               *(quantity(ph["plate_position_m"].get(k), "m") for k in ("rms", "p99", "max")),
               *(quantity(ph["base_position_m"].get(k), "m") for k in ("rms", "max")))
              for ph in result.get("phases", [])]
    events = [(quantity(e["t_s"], "s"), e["node"], e["kind"], event_text(e))
              for e in result.get("events", [])]
    figs = {name: f'<figure id="{name}"><figcaption><h3>{_h(title)}</h3></figcaption><img '
            f'alt="{_h(title)}" src="data:image/png;base64,{base64.b64encode(png).decode()}">'
            "</figure>" for name, title, png in figures}
    parts = [
        f"<h1>rpoemu analysis: {_h(result.get('log', ''))}</h1>",
        f'<p class="banner {tone}"><b>{_h(verdict)}</b>{_h(colon + why)}<br>session '
        f"{_h(end.get('state', 'unknown'))} ({_h(end.get('reason', ''))})"
        f"{' at t = ' + _h(quantity(end['t_s'], 's')) if 't_s' in end else ''}; log "
        f"{'whole' if result.get('complete') else 'NOT WHOLE'}; exit "
        f"{_h(result.get('exit', '-'))}</p>",
        "<h2>Provenance</h2>", _table(("", "value"), prov),
        "<h2>Session</h2>", _kv(counts),
        "<h2>Emulation fidelity, lab frame</h2>", _stats(result.get("fidelity", {}).get("lab")),
        "<h2>Emulation fidelity, orbital frame</h2>",
        "<p>position in RTN (orbit metres), attitude as a rotation vector in the chaser's body "
        f"axes; scales {_h(json.dumps(orbit.get('scales')))}</p>{_stats(orbit)}" if orbit else
        "<p>none (the log has no rig or session to map the lab to the orbit)</p>",
        figs.get("error", ""),
        "<h2>Base tracking</h2>", _stats(result.get("base_tracking")), figs.get("pose", ""),
        "<h2>Phases</h2>", _table(("phase", "start", "end", "plate RMS", "plate p99",
                                   "plate max", "base RMS", "base max"), phases)
        if phases else "<p>none</p>",
        "<h2>Effort</h2>", _effort(result.get("effort", {})), figs.get("effort", ""),
        "<h2>Timing</h2>", _timing(result.get("timing", {})),
        figs.get("timing", "") or f"<p>{_h(no_lateness(result))}</p>",
        "<h2>Events</h2>", _table(("t", "node", "kind", "text"), events)
        if events else "<p>no events logged</p>", figs.get("events", ""),
        "<h2>Docking verdict</h2>",
        _kv(result["docking"]) if result.get("docking") else "<p>none (no approach)</p>",
        "<h2>Requirements</h2>", _requirements(result.get("requirements"))]
    return (f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
            f'<meta http-equiv="Content-Security-Policy" content="{CSP}">'
            f'<link rel="icon" href="data:,"><title>rpoemu analysis: '
            f"{_h(Path(str(result.get('log', ''))).name)}</title><style>{CSS}</style></head>"
            "<body>\n" + "\n".join(parts) + "\n</body></html>\n")


def write_report(result: dict, series: Series, out_dir: Path) -> Path:
    """The figures (``pose.png``, ``error.png``, ``effort.png``, ``timing.png`` in realtime,
    ``events.png``) and ``report.html`` (them inline) into ``out_dir``; the page's path.

    :raises InputError: ``out_dir`` exists and is no directory"""
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError("--report", f"{out_dir} exists and is not a directory")
    out_dir.mkdir(parents=True, exist_ok=True)
    figures = []
    for name, title, make in FIGURES:
        fig = make(result, series)
        (out_dir / f"{name}.png").unlink(missing_ok=True)      # an older report's
        if fig is not None:
            fig.savefig(out_dir / f"{name}.png", dpi=DPI)
            figures.append((name, title, (out_dir / f"{name}.png").read_bytes()))
    page = out_dir / "report.html"
    page.write_text(render_html(result, figures), encoding="utf-8")
    return page

