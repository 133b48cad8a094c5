"""``rpoemu compare --report DIR``: ``compare.html``, the comparison's tables and the state
difference over time, self-contained (the figure inline as a PNG), readable offline."""

from __future__ import annotations

from pathlib import Path

from rpoemu.log.sidebyside import label


def short(v) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    text = str(v)
    return text if len(text) <= 40 else f"{text[:18]}...({len(text)} chars)"


def write_report(r: dict, series: list, out_dir: Path) -> Path:
    """``DIR/compare.html``: self-contained (the figure inline as a PNG), readable offline."""
    from html import escape

    def table(head: list[str], rows: list[list]) -> str:
        cells = "".join(f"<th>{escape(h)}</th>" for h in head)
        body = "".join("<tr>" + "".join(f"<td>{escape(short(v))}</td>" for v in row) + "</tr>"
                       for row in rows)
        return f"<table><tr>{cells}</tr>{body}</table>"

    logs = [label(i) for i in range(len(r["logs"]))]
    files = [[x, p] for x, p in zip(logs, r["logs"], strict=True)]
    parts = [f"<h1>rpoemu compare</h1>{table(['log', 'file'], files)}",
             *(f"<p class=warn>{escape(w)}</p>" for w in r["warnings"]),
             "<h2>Provenance differences</h2>",
             table(["key", *logs], [[k, *v] for k, v in r["provenance"]["differs"].items()])]
    for pair in r["pairs"]:
        ph, st, b = pair["physics"], pair["state_difference"], logs[pair["b"]]
        f = ph["first_divergence"] or {}
        parts += [f"<h2>A against {b}: physics "
                  f"{'identical' if ph['identical'] else 'diverge'}</h2>",
                  table(["first divergence", "value"], list(f.items())),
                  table(["channel", "compared", "differing"],
                        [[t, c["compared"], c["differing"]] for t, c in ph["channels"].items()]),
                  f"<h3>{escape(st['label'])}: {b} - A at equal stamps</h3>",
                  table(["body", "axis", "RMS", "max", "t of max (s)"],
                        [[body, axis, s["rms"], s["max"], s["t_max_s"]]
                         for body in ("plate", "base") for axis, s in st[body].items()])]
    if series:
        parts.append(f"<img alt='state difference over time' src='data:image/png;base64,"
                     f"{_figure(series, logs)}'>")
    many = len(logs) > 2
    head = ["metric", *logs, *(["min", "median", "max"] if many else ["B - A", "relative"])]
    keys = ("min", "median", "max") if many else ("delta", "relative")
    parts += ["<h2>Metrics</h2>", table(head, [[k, *m["values"], *(m.get(x) for x in keys)]
                                               for k, m in r["metrics"].items()])]
    if r["fail_if"]:
        parts.append(table(["--fail-if", "holds", "problem"],
                           [[x["expr"], x["holds"], x.get("problem", "")] for x in r["fail_if"]]))
    style = ("body{font-family:sans-serif;margin:2em}table{border-collapse:collapse;margin:1em 0}"
             "td,th{border:1px solid #ccc;padding:2px 6px;font-size:90%}.warn{color:#b00}")
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "compare.html"
    path.write_text(f"<!doctype html><html><head><meta charset='utf-8'><title>rpoemu compare"
                    f"</title><style>{style}</style></head><body>{''.join(parts)}</body></html>")
    return path


def _figure(series: list, logs: list[str]) -> str:
    """The state difference over time (each pair's thinned series), as base64 PNG."""
    import base64
    import io

    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 8), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    rows = (("plate", (0, 1, 2), ("x", "y", "z"), "plate position (m)"),
            ("plate", (3, 4, 5), ("roll", "pitch", "yaw"), "plate attitude (rad)"),
            ("base", (0, 1, 2), ("x m", "y m", "yaw rad"), "base pose (m, rad)"))
    for ax, (body, cols, names, title) in zip(axes, rows, strict=True):
        for i, s in enumerate(series, start=1):
            a = s.get(body)
            for c, n in zip(cols, names, strict=True):
                if a.shape[1] > c + 1:
                    ax.plot(a[:, 0], a[:, c + 1], lw=0.8, label=f"{logs[i]} - A {n}")
        ax.set_ylabel(title)
        ax.legend(fontsize=7, ncol=3)
    axes[-1].set_xlabel("session time (s)")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    return base64.b64encode(buf.getvalue()).decode()
