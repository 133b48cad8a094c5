"""``rpoemu compare A.mcap B.mcap [C.mcap ...] [--json] [--report DIR] [--fail-if EXPR]``.

``compare(paths)`` reads the logs side by side, once each (:mod:`rpoemu.log.sidebyside`), and
returns one dict: what differs in their provenance and whether they are comparable (same
trajectory hash and rig geometry), every number of each log's analysis flattened to a dotted
path with B - A (two logs) or its distribution (more), and against the first log the state
difference over time and the physics check. The command is thin over it.

``--fail-if`` takes this language (never ``eval``)::

    expr    := and ("or" and)*
    and     := not ("and" not)*
    not     := "not" not | compare
    compare := atom (("<" | "<=" | ">" | ">=" | "==" | "!=") atom)*   (chained: a < b < c)
    atom    := NUMBER | "true" | "false" | "inf" | NAME | "(" expr ")"

A NAME is a dotted path, ``[i]`` for a list's element: ``a.P``, ``b.P``, ``logK.P`` (the first,
second, K-th log's analysis number P); ``delta.P`` = b - a; ``rel.P`` = (b - a) / |a|;
``min.P``, ``median.P``, ``max.P``, ``spread.P`` over all logs; ``state.plate.x_m.max`` (the
state difference: its largest over the pairs); ``physics.differing``,
``physics.first_divergence_s`` (inf when identical); ``physics_identical``,
``unexpected_divergence``, ``comparable`` (1 or 0). A bare number is true when non-zero. A
name the comparison does not have is exit 2; a cross-log name (delta, rel, state, physics)
on logs that are not comparable is exit 1.

Exit: with ``--fail-if``, 1 when any expression holds (the expressions decide, as a CI gate
says what fails it); without, 1 when the physics diverge where they were expected identical;
else 0."""

from __future__ import annotations

import json
import math
import re
import statistics
import sys
from pathlib import Path

from rpoemu.cli_args import OUT_DIR
from rpoemu.errors import EXIT_BAD_INPUT, EXIT_CHECK_FAILED, EXIT_OK, InputError
from rpoemu.log.compare_report import short as _short
from rpoemu.log.sidebyside import flatten, label, metric_table, numbers_of, provenance_diff

CROSS = ("delta.", "rel.", "state.", "physics.", "physics_identical")


def add_command(sub) -> None:
    cp = sub.add_parser("compare")
    cp.add_argument("logs", nargs="+", metavar="LOG", help="two or more rpoemu MCAP logs")
    cp.add_argument("--json", action="store_true", help="print one JSON object")
    cp.add_argument("--report", metavar="DIR", help="write an HTML report and figures",
                    type=OUT_DIR)
    cp.add_argument("--fail-if", metavar="EXPR", action="append",
                    help="exit 1 if this holds, e.g. 'delta.fidelity.lab.position_m.max > 1e-6'"
                    " (repeatable; given, these decide the exit; without, an unexpected "
                    "divergence of the physics exits 1)")
    cp.set_defaults(func=cmd_compare)


# -- the comparison
def compare(paths: list[str | Path], progress_to=None) -> dict:
    """The comparison of two or more logs: ``logs``, ``comparable``, ``warnings``,
    ``provenance`` (``differs``: key -> each log's value), ``metrics`` (dotted path ->
    ``values``, ``delta``, ``relative``; with more than two logs ``min``, ``median``, ``max``,
    ``min_log``, ``max_log``), ``pairs`` (each log against the first: ``physics``,
    ``state_difference``), ``physics_identical``, ``physics_expected_identical`` (lockstep
    runs of the same inputs, rig, session and backend, every log whole and ended alike),
    ``unexpected_divergence`` (expected identical and not: without ``--fail-if``, exit 1),
    and ``series`` (each pair's thinned state difference for figures:
    :class:`~rpoemu.log.accumulate.Series`, not JSON).
    :raises InputError: fewer than two logs, or a missing file"""
    from rpoemu.log.sidebyside import side_by_side

    if len(paths) < 2:
        raise InputError("LOG", f"compare needs two or more logs, got {len(paths)}")
    for p in paths:
        if not Path(p).is_file():
            raise InputError(str(p), "no such log file")
    logs, analyses, pairs = side_by_side(paths, progress_to)
    reports = [a.report(log) for a, log in zip(analyses, logs, strict=True)]
    prov = provenance_diff([log.provenance for log in logs])
    backends = [log.provenance.metadata.get("backend", "") for log in logs]
    out: dict = {"logs": [str(p) for p in paths], "comparable": prov.pop("comparable"),
                 "warnings": prov.pop("warnings"), "provenance": prov}
    from rpoemu.log.verdict import incomplete

    for i, r in enumerate(reports):
        for why in incomplete(r):           # cut, damaged, or a session that did not end done
            out["warnings"].append(f"log {label(i)}: {why}")
    out["metrics"] = metric_table([numbers_of(r) for r in reports])
    out["pairs"] = []
    for i, pair in enumerate(pairs, start=1):
        r = pair.report()
        r["state_difference"]["label"] = (
            f"software- vs hardware-in-the-loop consistency ({backends[0]} against "
            f"{backends[i]})" if backends[i] != backends[0] else "run-to-run state difference")
        out["pairs"].append({"a": 0, "b": i, **r})
    out["physics_identical"] = all(p["physics"]["identical"] for p in out["pairs"])
    lockstep = {log.provenance.metadata.get("clock") for log in logs} == {"lockstep"}
    ends = {(r["complete"], r["end"]["state"]) for r in reports}   # a cut or faulted run
    out["physics_expected_identical"] = lockstep and out["comparable"] and len(ends) == 1 \
        and not any(k.startswith(("rig", "session", "plant_rate_Hz", "backend", "can_",
                                  "options.duration")) for k in prov["differs"])
    out["unexpected_divergence"] = out["physics_expected_identical"] and \
        not out["physics_identical"]
    out["series"] = [pair.series for pair in pairs]         # for the figure; not printed
    return out


# -- names and the --fail-if language
def names(result: dict) -> dict[str, float]:
    """The numbers ``--fail-if`` can name (see the module's doc)."""
    m = result["metrics"]
    ns: dict[str, float] = {"physics_identical": float(result["physics_identical"]),
                            "unexpected_divergence": float(result["unexpected_divergence"]),
                            "comparable": float(result["comparable"])}
    for path, row in m.items():
        for i, v in enumerate(row["values"]):
            if v is not None:
                ns[f"log{i}.{path}"] = v
                if i < 2:
                    ns[f"{'ab'[i]}.{path}"] = v
        for k, key in (("delta", "delta"), ("rel", "relative")):
            if row.get(key) is not None:
                ns[f"{k}.{path}"] = row[key]
        have = [v for v in row["values"] if v is not None and not math.isnan(v)]
        if have:
            ns.update({f"min.{path}": min(have), f"max.{path}": max(have),
                       f"median.{path}": statistics.median(have),
                       f"spread.{path}": max(have) - min(have)})
    for pair in result["pairs"]:
        st = pair["state_difference"]
        for path, v in flatten({k: st[k] for k in ("samples", "unmatched", "plate", "base")},
                                "state").items():
            ns[path] = max(ns.get(path, -math.inf), v)
        ph = pair["physics"]
        first = ph["first_divergence"]
        ns["physics.differing"] = ns.get("physics.differing", 0) + ph["differing"]
        ns["physics.first_divergence_s"] = min(ns.get("physics.first_divergence_s", math.inf),
                                               first["t_s"] if first else math.inf)
    return ns


_TOKEN = re.compile(r"\s*(?:(?P<num>[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)"
                    r"|(?P<op><=|>=|==|!=|<|>)|(?P<par>[()])"
                    r"|(?P<name>[A-Za-z_]\w*(?:[./][\w-]+|\[\d+\])*))")
_OPS = {"<": float.__lt__, "<=": float.__le__, ">": float.__gt__, ">=": float.__ge__,
        "==": float.__eq__, "!=": float.__ne__}
_WORDS = {"true": 1.0, "false": 0.0, "inf": math.inf}


def parse(text: str) -> tuple[tuple, list[str]]:
    """``text`` as a tree of tuples, and the names it uses.
    :raises InputError: it is not of the language"""
    tokens, pos = [], 0
    while pos < len(text.rstrip()):
        m = _TOKEN.match(text, pos)
        if m is None or m.end() == pos:
            raise InputError("--fail-if", f"{text!r}: cannot read {text[pos:].strip()!r}")
        tokens.append((m.lastgroup, m.group(m.lastgroup)))
        pos = m.end()
    tokens.append(("end", ""))
    at, used = [0], []

    def take(kind: str, value: str | None = None) -> str:
        k, v = tokens[at[0]]
        if k != kind or (value is not None and v != value):
            raise InputError("--fail-if", f"{text!r}: expected {value or kind}, found "
                             f"{v or 'the end'!r}")
        at[0] += 1
        return v

    def chain(word: str, sub) -> tuple:
        parts = [sub()]
        while tokens[at[0]] == ("name", word):
            take("name", word)
            parts.append(sub())
        return parts[0] if len(parts) == 1 else (word, parts)

    def neg() -> tuple:
        if tokens[at[0]] == ("name", "not"):
            take("name", "not")
            return ("not", neg())
        atoms, ops = [atom()], []
        while tokens[at[0]][0] == "op":
            ops.append(take("op"))
            atoms.append(atom())
        return atoms[0] if not ops else ("cmp", atoms, ops)

    def atom() -> tuple:
        kind, v = tokens[at[0]]
        if (kind, v) == ("par", "("):
            take("par", "(")
            inner = chain("or", lambda: chain("and", neg))
            take("par", ")")
            return inner
        if kind == "num" or v in _WORDS:
            at[0] += 1
            return ("num", _WORDS.get(v) if v in _WORDS else float(v))
        if kind != "name" or v in ("and", "or", "not"):
            raise InputError("--fail-if", f"{text!r}: expected a number or a name, found "
                             f"{v or 'the end'!r}")
        at[0] += 1
        used.append(v)
        return ("name", v)

    tree = chain("or", lambda: chain("and", neg))
    take("end")
    return tree, used


def evaluate(tree: tuple, ns: dict[str, float]) -> float:
    kind, arg = tree[0], tree[1]
    if kind in ("num", "name"):
        return arg if kind == "num" else float(ns[arg])
    if kind in ("not", "and", "or"):
        return float(not evaluate(arg, ns) if kind == "not" else
                     (all if kind == "and" else any)(evaluate(t, ns) for t in arg))
    values = [evaluate(t, ns) for t in arg]
    return float(all(_OPS[op](x, y) for op, x, y in zip(tree[2], values, values[1:],
                                                         strict=False)))


def fail_if(result: dict, exprs: list[str], parsed: list[tuple]) -> list[dict]:
    """One row per expression: holds or not, or why it cannot be evaluated."""
    ns = names(result)
    rows = []
    for text, (tree, used) in zip(exprs, parsed, strict=True):
        unknown = [n for n in used if n not in ns]
        row: dict = {"expr": text, "holds": None}
        if unknown:
            row["problem"] = f"no such name: {', '.join(unknown)}"
        elif not result["comparable"] and any(n.startswith(CROSS) for n in used):
            row.update(holds=True, problem="the logs are not comparable (see the warnings)")
        else:
            row["holds"] = bool(evaluate(tree, ns))
        rows.append(row)
    return rows


# -- the command
def cmd_compare(args) -> int:
    exprs = args.fail_if or []
    trees = [parse(e) for e in exprs]                     # bad input before any reading
    if args.report:
        from rpoemu.extras import need

        need("analysis", "--report", "matplotlib")
    result = compare(args.logs, progress_to=sys.stderr)
    series = result.pop("series")
    rows = fail_if(result, exprs, trees)
    result["fail_if"] = rows
    unknown = [r for r in rows if r["holds"] is None]
    failed = any(r["holds"] for r in rows) if rows else result["unexpected_divergence"]
    result["exit"] = EXIT_BAD_INPUT if unknown else EXIT_CHECK_FAILED if failed else EXIT_OK
    if args.report:
        from rpoemu.log.compare_report import write_report

        result["report"] = str(write_report(result, series, Path(args.report)))
    if args.json:
        sys.stdout.write(json.dumps(_finite(result), indent=2) + "\n")
    else:
        print_comparison(result)
    for r in unknown:
        sys.stderr.write(f"rpoemu: error: --fail-if {r['expr']!r}: {r['problem']}\n")
    return result["exit"]


def _finite(v):
    """JSON without NaN or infinities (None instead)."""
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_finite(x) for x in v]
    return v


def print_comparison(r: dict) -> None:
    say = sys.stdout.write
    for i, path in enumerate(r["logs"]):
        say(f"{label(i)}: {path}\n")
    for w in r["warnings"]:
        say(f"WARNING: {w}\n")
    differs = r["provenance"]["differs"]
    say(f"provenance: {len(differs)} difference(s)\n" if differs else
        "provenance: the same runs (apart from when and where they were written)\n")
    for k, vals in differs.items():
        shown = " | ".join(_short(v) for v in vals)
        say(f"  {k:44s} {shown}\n")
    for pair in r["pairs"]:
        b = label(pair["b"])
        ph = pair["physics"]
        f = ph["first_divergence"]
        if ph["identical"]:
            say(f"physics A vs {b}: IDENTICAL ({ph['compared']} control-loop messages)\n")
        elif f is None:
            say(f"physics A vs {b}: no control-loop messages to compare\n")
        else:
            by = (f" ({f['field']}: {f['a']!r} -> {f['b']!r}, by {f['difference']:.3g})"
                  if "difference" in f else f" ({f['field']})" if "field" in f else "")
            why = " (UNEXPECTED: lockstep runs of the same inputs)" \
                if r["physics_expected_identical"] else ""
            say(f"physics A vs {b}: DIVERGE{why} at t = {f['t_s']:.6f} s on {f['topic']}: "
                f"{f['kind']}{by}; {ph['differing']} of {ph['compared']} messages differ\n")
        st = pair["state_difference"]
        say(f"{st['label']}, {b} - A at {st['samples']['plate']} equal stamps "
            f"(RMS / max at t):\n")
        for body in ("plate", "base"):
            for axis, s in st[body].items():
                say(f"  {body} {axis:10s} {s['rms']:11.4g} {s['max']:11.4g} "
                    f"(t = {s['t_max_s']:.3f} s)\n")
    rows = [(k, m) for k, m in r["metrics"].items() if len(set(map(repr, m["values"]))) > 1]
    say(f"metrics: {len(rows)} of {len(r['metrics'])} differ (every one with --json)\n")
    many = len(r["logs"]) > 2
    for k, m in rows:
        if many:
            say(f"  {k:52s} min {_short(m.get('min'))} ({label(m.get('min_log', 0))}) median "
                f"{_short(m.get('median'))} max {_short(m.get('max'))} "
                f"({label(m.get('max_log', 0))})\n")
        else:
            rel = m.get("relative")
            say(f"  {k:52s} {_short(m['values'][0])} -> {_short(m['values'][1])} "
                f"(delta {_short(m.get('delta'))}"
                f"{f', {rel * 100:+.3g} %' if rel is not None else ''})\n")
    for row in r["fail_if"]:
        verdict = "HOLDS" if row["holds"] else "holds not" if row["holds"] is False else "?"
        say(f"fail-if {row['expr']}: {verdict}{': ' + row['problem'] if 'problem' in row else ''}"
            "\n")
    if "report" in r:
        say(f"wrote {r['report']}\n")
