"""``rpoemu analyze LOG --report DIR``: the figures of one analysis (those its metrics
declare, :mod:`rpoemu.log.registry`) and one self-contained page, ``report.html`` (the
figures inline as data URIs; no script, no external resource, a Content-Security-Policy
forbidding any). Every text from the log is
escaped (``html.escape``)."""

from __future__ import annotations

import base64
import json
from pathlib import Path

from rpoemu.errors import InputError
from rpoemu.log.accumulate import Series
from rpoemu.log.page import event_text, h, kv, table
from rpoemu.log.quantities import quantity, unit_of
from rpoemu.log.registry import metrics
from rpoemu.log.verdict import headline
from rpoemu.registry import load_row

DPI = 100
__all__ = ["event_text", "render_html", "write_report"]


def _requirements(req: dict | None) -> str:
    if not req:
        return "<p>no requirements given (<code>--require FILE.toml</code>)</p>"
    rows = req.get("rows", [])
    met = sum(1 for r in rows if r["met"])
    body = [(r["metric"], *(quantity(r[k], unit_of(r["metric"])) for k in ("value", "min", "max")),
             "met" if r["met"] else "NOT MET", r["problem"], r["why"]) for r in rows]
    return (f"<p>{h(req.get('name') or '')} ({h(req.get('file', ''))}): "
            f"<b>{met} of {len(rows)} met</b></p>" +
            table(("metric", "value", "min", "max", "verdict", "problem", "why"), body,
                  ["ok" if r["met"] else "bad" for r in rows]))


CSS = """body{font:14px/1.4 sans-serif;margin:1em auto;max-width:1400px;padding:0 1em}
table{border-collapse:collapse;margin:.5em 0 1em}td,th{border:1px solid #ccc;padding:2px 8px;
text-align:left;vertical-align:top;word-break:break-word;max-width:60em}th{background:#eee}
.ok td,.good{background:#e6f4e6}.bad td,.fail{background:#fbe3e3}.warn{background:#fdf1d6}
.banner{padding:.5em 1em}img{max-width:100%;height:auto;border:1px solid #ddd}"""
CSP = "default-src 'none'; img-src data:; style-src 'unsafe-inline'"


def render_html(result: dict, figures: list[tuple[str, str, bytes]]) -> str:
    """The page of one analysis; ``figures``: (name, title, PNG bytes), embedded inline and
    placed by their metrics' sections (:mod:`rpoemu.log.registry`), in the registry's order."""
    p, end = result.get("provenance", {}), result.get("end", {})
    verdict, colon, why = headline(result).partition(":")
    tone = {"FAIL": "fail", "PASS": "good"}.get(verdict, "warn")   # warn: incomplete, passed
    always = ("rig", "rpoemu_version", "git_commit", "backend", "clock", "trajectory_files",
              "trajectory_sha256", "started_utc")               # the rest when they are set
    prov = [(k, v or "-") for k, v in p.items()
            if (v or k in always) and k not in ("options", "problems")]
    prov += [("options", json.dumps(p["options"]))] if p.get("options") else []
    prov += [("problem", x) for x in p.get("problems", [])]
    registered = metrics()
    counts = {k: result[k] for k in (*(m.name for m in registered if m.counted),
                                     "fields_missing", "non_finite_metrics", "exit")
              if k in result}
    figs = {name: f'<figure id="{name}"><figcaption><h3>{h(title)}</h3></figcaption><img '
            f'alt="{h(title)}" src="data:image/png;base64,{base64.b64encode(png).decode()}">'
            "</figure>" for name, title, png in figures}
    parts = [
        f"<h1>rpoemu analysis: {h(result.get('log', ''))}</h1>",
        f'<p class="banner {tone}"><b>{h(verdict)}</b>{h(colon + why)}<br>session '
        f"{h(end.get('state', 'unknown'))} ({h(end.get('reason', ''))})"
        f"{' at t = ' + h(quantity(end['t_s'], 's')) if 't_s' in end else ''}; log "
        f"{'whole' if result.get('complete') else 'NOT WHOLE'}; exit "
        f"{h(result.get('exit', '-'))}</p>",
        "<h2>Provenance</h2>", table(("", "value"), prov),
        "<h2>Session</h2>", kv(counts)]
    for m in registered:
        if m.page is not None:
            parts += m.page(result.get(m.name), result, figs)
    parts += ["<h2>Requirements</h2>", _requirements(result.get("requirements"))]
    return (f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
            f'<meta http-equiv="Content-Security-Policy" content="{CSP}">'
            f'<link rel="icon" href="data:,"><title>rpoemu analysis: '
            f"{h(Path(str(result.get('log', ''))).name)}</title><style>{CSS}</style></head>"
            "<body>\n" + "\n".join(parts) + "\n</body></html>\n")


def write_report(result: dict, series: Series, out_dir: Path) -> Path:
    """The figures (``pose.png``, ``error.png``, ``effort.png``, ``timing.png`` in realtime,
    ``events.png``) and ``report.html`` (them inline) into ``out_dir``; the page's path.

    :raises InputError: ``out_dir`` exists and is no directory"""
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError("--report", f"{out_dir} exists and is not a directory")
    out_dir.mkdir(parents=True, exist_ok=True)
    figures = []
    for name, title, make in (f for m in metrics() for f in m.figures):
        if isinstance(make, str):
            make = load_row(tuple(make.split(":", 1)), f"the figure {name!r}")
        fig = make(result, series)
        (out_dir / f"{name}.png").unlink(missing_ok=True)      # an older report's
        if fig is not None:
            fig.savefig(out_dir / f"{name}.png", dpi=DPI)
            figures.append((name, title, (out_dir / f"{name}.png").read_bytes()))
    page = out_dir / "report.html"
    page.write_text(render_html(result, figures), encoding="utf-8")
    return page

