"""A sweep's results: the table (Parquet, one row a sample: its parameters, its outcome, its
metrics and requirement verdicts) and the report (``report.json``, ``report.md``, one
histogram per metric): each metric's distribution, its sensitivity to each parameter
(Spearman's rank correlation over the completed samples), and the share of samples that meet
each requirement (a sample that did not complete meets none)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np


def write_table(rows: list[dict], path: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    columns = sorted({k for r in rows for k in r}, key=lambda k: (k != "sample", k))
    pq.write_table(pa.table({c: [r.get(c) for r in rows] for c in columns}), path)


def _metric_names(rows: list[dict], names: list[str]) -> list[str]:
    skip = {"sample", "state", "error", *names}
    return sorted({k for r in rows for k in r if k not in skip and not k.startswith("meets:")})


MIN_RANK_SAMPLES = 10
"""Below this many completed samples a rank correlation says little (with 4 samples a rho of
+1 happens by chance one time in 24): the report shows it with that caveat and its p-value."""


def summarize(rows: list[dict], names: list[str]) -> dict:
    from scipy.stats import spearmanr

    done = [r for r in rows if r.get("state") == "done"]
    out: dict = {"samples": len(rows), "completed": len(done),
                 "outcomes": {s: sum(r.get("state") == s for r in rows)
                              for s in sorted({r.get("state") for r in rows})},
                 "failures": [{"sample": r["sample"], "state": r["state"], "error": r["error"]}
                              for r in rows if r.get("state") != "done"],
                 "metrics": {}, "requirements": {}}
    for m in _metric_names(rows, names):
        x = np.array([r[m] for r in done if isinstance(r.get(m), (int, float))], float)
        if not x.size:
            continue
        d = {"n": int(x.size), "mean": float(x.mean()), "std": float(x.std()),
             "min": float(x.min()), "p5": float(np.percentile(x, 5)),
             "p50": float(np.percentile(x, 50)), "p95": float(np.percentile(x, 95)),
             "max": float(x.max()), "sensitivity": {}, "sensitivity_p": {},
             "sensitivity_trusted": bool(x.size >= MIN_RANK_SAMPLES)}
        for p in names:
            pairs = [(r[p], r[m]) for r in done if isinstance(r.get(m), (int, float))]
            a, b = np.array(pairs, float).T if pairs else (np.array([]), np.array([]))
            if a.size >= 3 and np.ptp(a) > 0 and np.ptp(b) > 0:
                got = spearmanr(a, b)
                rho, pvalue = float(got.statistic), float(got.pvalue)
                d["sensitivity"][p] = rho if math.isfinite(rho) else None
                d["sensitivity_p"][p] = pvalue if math.isfinite(pvalue) else None
        out["metrics"][m] = d
    for req in sorted({k for r in rows for k in r if k.startswith("meets:")}):
        met = sum(bool(r.get(req)) for r in rows)
        out["requirements"][req[6:]] = {"met": met, "share": met / len(rows) if rows else 0.0}
    return out


def write_report(rows: list[dict], names: list[str], out: Path) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = summarize(rows, names)
    (out / "report.json").write_text(json.dumps(s, indent=2))
    lines = [f"# Sweep: {s['samples']} samples, {s['completed']} completed", "",
             "outcomes: " + ", ".join(f"{k} {v}" for k, v in s["outcomes"].items()), ""]
    for f in s["failures"]:
        lines.append(f"- sample {f['sample']}: {f['state']}: {f['error']}")
    lines += ["", "| metric | mean | std | p5 | p50 | p95 | max | most sensitive to (rho) |",
              "|---|---|---|---|---|---|---|---|"]
    for m, d in s["metrics"].items():
        sens = sorted(((abs(v), k, v) for k, v in d["sensitivity"].items() if v is not None),
                      reverse=True)
        pv = d["sensitivity_p"].get(sens[0][1]) if sens else None
        top = f"{sens[0][1]} ({sens[0][2]:+.2f}, p {pv:.2g})" if sens and pv is not None \
            else f"{sens[0][1]} ({sens[0][2]:+.2f})" if sens else "-"
        lines.append(f"| {m} | {d['mean']:.4g} | {d['std']:.3g} | {d['p5']:.4g} | "
                     f"{d['p50']:.4g} | {d['p95']:.4g} | {d['max']:.4g} | {top} |")
        x = [r[m] for r in rows if r.get("state") == "done" and isinstance(r.get(m), float)]
        fig, ax = plt.subplots(figsize=(5, 3.2))
        ax.hist(x, bins=max(5, min(30, len(x) // 3)))
        ax.set_xlabel(m)
        ax.set_ylabel("samples")
        ax.set_title(f"{m}: {len(x)} samples", fontsize=8)
        fig.tight_layout()
        fig.savefig(out / f"hist_{m.replace('.', '_')}.png")
        plt.close(fig)
    few = sorted({d["n"] for d in s["metrics"].values() if not d["sensitivity_trusted"]})
    if few:
        lines += ["", f"Caveat: the sensitivities come from {', '.join(map(str, few))} "
                  f"completed sample(s), fewer than {MIN_RANK_SAMPLES}: a rank correlation "
                  "that few says little (see its p-value); run more samples to rank the "
                  "parameters."]
    if s["requirements"]:
        lines += ["", "| requirement | met | share |", "|---|---|---|"]
        lines += [f"| {k} | {v['met']} | {100 * v['share']:.0f} % |"
                  for k, v in s["requirements"].items()]
    (out / "report.md").write_text("\n".join(lines) + "\n")
    return s
