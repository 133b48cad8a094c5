"""``rpoemu analyze LOG --report DIR``: the figures of one analysis (PNG, on matplotlib's Agg
canvas, no pyplot state) and one self-contained page, ``report.html`` (the figures inline as
data URIs; no script, no external resource, a Content-Security-Policy forbidding any). Every
text from the log is escaped (``html.escape``; ``_plain`` in a figure: no mathtext)."""

from __future__ import annotations

import base64
import html
import json
import math
from collections.abc import Callable, Iterable
from itertools import zip_longest
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from rpoemu.errors import InputError
from rpoemu.log.accumulate import Series
from rpoemu.log.verdict import headline

DPI = 100
MIN_SPAN = 1e-3          # the pose figure's least y span (m, rad): the errors have their own
STATS = ("rms", "p50", "p95", "p99", "max")
POSE = (("x", "m"), ("y", "m"), ("z", "m"), ("roll", "rad"), ("pitch", "rad"), ("yaw", "rad"))
BASE_POSE = (("x", "m"), ("y", "m"), ("yaw", "rad"))
ERRORS = {"lab": ("plate_error", ("lab frame",) * 2, "xyz", ("roll", "pitch", "yaw"), "m"),
          "orbit": ("plate_error_orbit", ("orbital frame (RTN)", "chaser body axes"), "RTN",
                    ("rot x", "rot y", "rot z"), "orbit m")}
PREFIXES = ((1.0, ""), (1e-3, "m"), (1e-6, "µ"), (1e-9, "n"))
UNITS = (("_deg_s", "deg/s"), ("_m_s", "m/s"), ("_As", "A s"), ("_Ns", "N s"), ("_Hz", "Hz"),
         ("_us", "µs"), ("_rad", "rad"), ("_deg", "deg"), ("_m", "m"), ("_s", "s"),
         ("_A", "A"), ("_N", "N"), ("_J", "J"), ("_V", "V"))      # by key suffix, longest first
ENDS = ("finished", "stopped")
BANDS = ("#5cb85c", "#5b8fd6", "#c9a227")      # requirement bands: what is allowed
OUTSIDE = {"loc": "upper left", "bbox_to_anchor": (1, 1)}    # a legend right of its plot


# -- numbers and text
def unit_of(key: str) -> str:
    """The unit a result key names by its suffix (``closing_rate_m_s`` -> ``m/s``)."""
    key = key.split("[", 1)[0].rsplit(".", 1)[-1]
    return next((u for s, u in UNITS if key.endswith(s)), "")


def _prefix(peak: float, unit: str) -> tuple[float, str]:
    """A length's or angle's SI prefix that shows ``peak`` from 1 to 1000 (down to nano)."""
    if unit not in ("m", "rad", "orbit m") or not math.isfinite(peak) or peak == 0:
        return 1.0, unit
    f, p = next(((f, p) for f, p in PREFIXES if abs(peak) >= f), PREFIXES[-1])
    return f, (f"orbit {p}m" if unit == "orbit m" else p + unit)


def quantity(v: object, unit: str = "") -> str:
    """A value as the report shows it: 4 significant digits, a length or an angle with an SI
    prefix (``391.2 nm``), a count as it is, ``-`` for none."""
    if v is None or isinstance(v, bool):
        return {None: "-", True: "yes", False: "no"}[v]
    if not isinstance(v, float):
        return f"{v} {unit}".strip() if isinstance(v, int) else str(v)
    f, u = _prefix(v, unit) if math.isfinite(v) else (1.0, unit)
    return f"{v / f:.4g} {u}".strip()


def _h(x: object) -> str:
    return html.escape(str(x), quote=True)


def _plain(s: object) -> str:
    return str(s).replace("$", r"\$")          # a dollar sign, not mathtext


# -- figures
def _empty(ax, text: str) -> None:
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, fontsize=12,
            parse_math=False)
    ax.set(xticks=[], yticks=[])


def _figure(rows: int, cols: int, size: tuple[float, float], title: str):
    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    fig.suptitle(_plain(title))
    return fig, fig.subplots(rows, cols, squeeze=rows * cols == 1)


def _label(ax, title: str, ylabel: str, legend: dict | None = None) -> None:
    ax.set(title=title, xlabel="session time (s)", ylabel=ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, **(legend or {}))


def fig_pose(result: dict, series: Series) -> Figure:
    """(1) reference against emulated pose: the plate per axis, the base's x, y, yaw."""
    fig, axes = _figure(3, 3, (14, 10), "planned (reference) against emulated pose")
    panels = [("plate", i, *a) for i, a in enumerate(POSE)] + \
        [("base", i, *a) for i, a in enumerate(BASE_POSE)]
    for ax, (body, i, name, unit) in zip(axes.flat, panels, strict=True):
        emu, ref = series.get(body), series.get(f"{body}_ref")     # the same stamps
        if not len(emu):
            _empty(ax, f"no {body} samples with a plan")
            continue
        ax.plot(emu[:, 0], emu[:, 1 + i], lw=1.6, label="emulated")
        ax.plot(ref[:, 0], ref[:, 1 + i], "--", lw=1.2, color="k", label="reference")
        lo, hi = ax.get_ylim()
        if hi - lo < MIN_SPAN:                  # numerical noise on a still axis: flat
            ax.set_ylim((lo + hi - MIN_SPAN) / 2, (lo + hi + MIN_SPAN) / 2)
        ax.ticklabel_format(axis="y", useOffset=False)
        _label(ax, f"{body} {name}", f"{name} ({unit})")
    return fig


def _bands(result: dict) -> dict[tuple[str, int], list[tuple[float, float | None, str]]]:
    """Requirements on a fidelity metric (``fidelity.lab.x_m.max``): (frame, 0 position or
    1 attitude) -> [(min |error|, max |error| or None, label)]."""
    out: dict[tuple[str, int], list] = {}
    seen: set[str] = set()
    for row in result.get("requirements", {}).get("rows", []):
        parts = row["metric"].split(".")
        if len(parts) != 4 or parts[0] != "fidelity" or parts[1] not in ERRORS \
                or parts[3] not in STATS or row["metric"] in seen:
            continue
        unit = unit_of(parts[2])
        lo, hi = row.get("min"), row.get("max")
        if unit not in ("m", "rad") or (lo is None and hi is None):
            continue
        seen.add(row["metric"])
        bounds = " ".join(x for x in (lo is not None and f">= {quantity(lo, unit)}",
                                      hi is not None and f"<= {quantity(hi, unit)}") if x)
        out.setdefault((parts[1], int(unit == "rad")), []).append(
            (lo or 0.0, hi, f"required: {parts[2]} {parts[3]} {bounds}"))
    return out


def fig_error(result: dict, series: Series) -> Figure:
    """(2) the plate's error per axis, lab and orbital frame, with any requirement band."""
    fig, axes = _figure(2, 2, (14, 9), "emulation fidelity: plate pose error (emulated - "
                        "planned)")
    bands = _bands(result)
    for c, (frame, (name, titles, pos, att, pos_unit)) in enumerate(ERRORS.items()):
        data = series.get(name)
        for r, (labels, unit, title) in enumerate(((pos, pos_unit, titles[0]),
                                                   (att, "rad", titles[1]))):
            ax = axes[r, c]
            if not len(data):
                _empty(ax, f"no errors in the {title} (no plan, or no rig in the log)")
                continue
            values = data[:, 1 + 3 * r: 4 + 3 * r]
            mine = bands.get((frame, r), [])
            peak = max([float(np.abs(values).max()), *(b[1] or b[0] for b in mine)])
            f, shown = _prefix(peak, unit)
            for i, label in enumerate(labels):
                ax.plot(data[:, 0], values[:, i] / f, lw=1.0, label=label)
            for k, (lo, hi, text) in enumerate(mine):
                for s in (1, -1):
                    kw = {"color": BANDS[k % 3], "label": text if s > 0 else None}
                    if hi is None:
                        ax.axhline(s * lo / f, ls="-.", **kw)
                    else:
                        ax.axhspan(s * lo / f, s * hi / f, alpha=0.12, **kw)
            for k, e in enumerate(x for x in result.get("events", []) if x["kind"] not in ENDS):
                ax.axvline(e["t_s"], color="0.5", lw=0.8, ls=":", label=None if k else "events")
            _label(ax, f"{'position' if r == 0 else 'attitude'} error, {title}",
                   f"error ({shown})", {"loc": "upper left"})
    return fig


def fig_effort(result: dict, series: Series) -> Figure:
    """(3) wheel currents against their continuous rating (and zoomed, if far below it);
    leg forces."""
    rating = result.get("effort", {}).get("wheels", {}).get("continuous_rating_A")
    peak = float(np.abs(series.get("wheel_current_A")[:, 1:]).max(initial=0.0))
    panels = [("wheel_current_A", "wheel currents", "current (A)", True)]
    if rating and 0 < peak < 0.2 * rating:
        panels.append(("wheel_current_A", f"wheel currents, zoomed (peak {peak / rating:.2%} "
                       "of the continuous rating)", "current (A)", False))
    panels.append(("leg_force_N", "leg forces", "force (N)", False))
    fig, axes = _figure(len(panels), 1, (14, 3.6 * len(panels)), "control effort")
    for ax, (name, what, ylabel, limit) in zip(axes.flat, panels, strict=True):
        data = series.get(name)
        if not len(data):
            _empty(ax, f"no {what} logged")
            continue
        for i in range(data.shape[1] - 1):
            ax.plot(data[:, 0], data[:, 1 + i], lw=1.0, label=f"{name.split('_')[0]} {i + 1}")
        if limit and rating:
            for s in (1, -1):
                ax.axhline(s * rating, color="k", ls="--", lw=1.2,
                           label=f"continuous rating ±{rating:g} A" if s > 0 else None)
        _label(ax, what, ylabel, OUTSIDE)
    return fig


def fig_timing(result: dict, series: Series) -> Figure:
    """(4) how late the realtime loop woke (a lockstep log has no lateness: it says so)."""
    t = result.get("timing", {})
    hist, clock = t.get("lateness_hist_us"), result.get("provenance", {}).get("clock", "")
    fig, ax = _figure(1, 1, (12, 5 if hist else 2.5), "realtime loop: wake-up lateness")
    if not hist or not hist.get("counts"):
        _empty(ax, "lockstep: no lateness (the loop steps without waiting on a clock)"
               if clock == "lockstep" else
               f"{clock or 'unknown clock'}: no lateness histogram in the log")
        return fig
    edges, counts = hist["edges"], hist["counts"]
    names = [*(f"{a:g}-{b:g}" for a, b in zip(edges[:-1], edges[1:], strict=False)),
             f"> {edges[-1]:g}", *[""] * len(counts)][:len(counts)]    # one a count
    x = np.arange(len(counts))
    bars = ax.bar(x, counts, color=["C0"] * (len(counts) - 1) + ["C3"], log=max(counts) > 0)
    ax.bar_label(bars, [str(n) if n else "" for n in counts], fontsize=8)
    ax.set_xticks(x, names, rotation=30, ha="right")
    stats = ", ".join(f"{k[7:-3]} {quantity(t[k], 'µs')}" for k in ("jitter_p50_us",
                      "jitter_p99_us", "jitter_max_us") if k in t)
    ax.set(title=f"lateness per control period ({stats}; last bin: beyond the last edge)",
           xlabel="lateness (µs)", ylabel="control periods")
    ax.grid(alpha=0.3, axis="y")
    return fig


def fig_events(result: dict, series: Series) -> Figure:
    """(5) the session's events on its time axis, one row per node."""
    fig, ax = _figure(1, 1, (14, 5), "session events")
    events = result.get("events", [])
    if not events:
        _empty(ax, "no events logged")
        return fig
    nodes = sorted({str(e["node"]) for e in events})
    row = {n: i for i, n in enumerate(nodes)}
    for k, kind in enumerate(sorted({str(e["kind"]) for e in events})):
        mine = [e for e in events if str(e["kind"]) == kind]
        ax.scatter([e["t_s"] for e in mine], [row[str(e["node"])] for e in mine], s=50,
                   marker="ovs^D<>p*h"[k % 10], color=f"C{k % 10}", label=_plain(kind), zorder=3)
    end = max(result.get("timing", {}).get("session_s") or 0.0, *(e["t_s"] for e in events))
    for k, e in enumerate(events[:40]):
        text = str(e["kind"] if e["kind"] in ENDS else e["text"])   # not the end's statistics
        right = e["t_s"] > 0.6 * end
        ax.annotate(text if len(text) <= 48 else text[:47] + "…", (e["t_s"], row[str(e["node"])]),
                    xytext=(-5 if right else 5, 6 + 9 * (k % 3)), textcoords="offset points",
                    ha="right" if right else "left", fontsize=7, parse_math=False)
    ax.set_yticks(range(len(nodes)), [_plain(n) for n in nodes])
    ax.set_ylim(-0.5, len(nodes) - 0.2)
    ax.set_xlim(0, end * 1.02 + 1e-3)
    more = f" (first 40 of {len(events)} labelled)" if len(events) > 40 else ""
    _label(ax, f"events by node{more}", "node", {"title": "kind", **OUTSIDE})
    return fig


FIGURES: tuple[tuple[str, str, Callable[[dict, Series], Figure]], ...] = (
    ("pose", "Pose: planned against emulated", fig_pose),
    ("error", "Fidelity: plate error, lab and orbital frame", fig_error),
    ("effort", "Effort: wheel currents and leg forces", fig_effort),
    ("timing", "Timing: realtime loop lateness", fig_timing),
    ("events", "Events", fig_events))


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
    events = [(quantity(e["t_s"], "s"), e["node"], e["kind"], e["text"])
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
        "<h2>Timing</h2>", _timing(result.get("timing", {})), figs.get("timing", ""),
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
    """The figures (``pose.png``, ``error.png``, ``effort.png``, ``timing.png``,
    ``events.png``) and ``report.html`` (them inline) into ``out_dir``; the page's path.

    :raises InputError: ``out_dir`` exists and is no directory"""
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError("--report", f"{out_dir} exists and is not a directory")
    out_dir.mkdir(parents=True, exist_ok=True)
    for name, _, make in FIGURES:
        make(result, series).savefig(out_dir / f"{name}.png", dpi=DPI)
    figures = [(n, title, (out_dir / f"{n}.png").read_bytes()) for n, title, _ in FIGURES]
    page = out_dir / "report.html"
    page.write_text(render_html(result, figures), encoding="utf-8")
    return page

