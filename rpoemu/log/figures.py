"""The analysis' figures (PNG, on matplotlib's Agg canvas, no pyplot state): pose, error,
effort, timing (realtime lateness), events, each declared by its metric
(:mod:`rpoemu.log.metric_defs`). A figure that has nothing to show is None (a
lockstep log has no lateness: the page says so in words). Text from the log is drawn
plain (``_plain``: no mathtext)."""

from __future__ import annotations

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from rpoemu.log.accumulate import Series
from rpoemu.log.page import ENDS, STATS, no_lateness
from rpoemu.log.quantities import quantity, si_prefix, unit_of

MIN_SPAN = 1e-3          # the pose figure's least y span (m, rad): the errors have their own
POSE = (("x", "m"), ("y", "m"), ("z", "m"), ("roll", "rad"), ("pitch", "rad"), ("yaw", "rad"))
BASE_POSE = (("x", "m"), ("y", "m"), ("yaw", "rad"))
ERRORS = {"lab": ("plate_error", ("lab frame",) * 2, "xyz", ("roll", "pitch", "yaw"), "m"),
          "orbit": ("plate_error_orbit", ("orbital frame (RTN)", "chaser body axes"), "RTN",
                    ("rot x", "rot y", "rot z"), "orbit m")}
BANDS = ("#5cb85c", "#5b8fd6", "#c9a227")      # requirement bands: what is allowed
OUTSIDE = {"loc": "upper left", "bbox_to_anchor": (1, 1)}    # a legend right of its plot


def _plain(s: object) -> str:
    return str(s).replace("$", r"\$")          # a dollar sign, not mathtext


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
            f, shown = si_prefix(peak, unit)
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


def fig_timing(result: dict, series: Series) -> Figure | None:
    """(4) how late the realtime loop woke; None for a log without lateness (lockstep: the
    page says so in words, not with an empty box)."""
    if no_lateness(result):
        return None
    t = result.get("timing", {})
    hist = t["lateness_hist_us"]
    fig, ax = _figure(1, 1, (12, 5), "realtime loop: wake-up lateness")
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
