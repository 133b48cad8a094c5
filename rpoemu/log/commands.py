"""``rpoemu analyze``, ``replay`` and ``rpoemu log info|recover|foxglove|scene``: thin over
:mod:`rpoemu.log`. Exit 0 ok; 1 a requirement failed, the log has no states, or it is
incomplete (its session did not end ``done``, it is cut short or damaged; ``analyze
--allow-incomplete`` analyses it anyway); 2 bad input (a file that is no MCAP log too)."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from rpoemu.cli_args import NON_NEGATIVE, NON_NEGATIVE_S, OUT_DIR, OUT_FILE
from rpoemu.errors import EXIT_CHECK_FAILED, EXIT_OK, InputError
from rpoemu.runtime.mcap_walk import require_mcap


def window(text: str) -> tuple[float, float]:
    """``START:END`` in seconds of session time, 0 <= START < END."""
    start, sep, end = text.partition(":")
    try:
        a, b = float(start), float(end)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected START:END in seconds") from None
    if not (sep and math.isfinite(a) and math.isfinite(b) and 0 <= a < b):
        raise argparse.ArgumentTypeError(f"{text!r}: needs 0 <= START < END, both finite")
    return a, b


window.bad_examples = lambda: ["5", "5:2", "-1:3", "a:b", "0:inf"]  # type: ignore[attr-defined]


def add_commands(sub, only: str | None = None) -> None:
    """The log commands (``only``: that one of them alone)."""
    if only in (None, "analyze"):
        _add_analyze(sub)
    if only in (None, "log"):
        _add_log(sub)
    if only in (None, "export"):
        from rpoemu.log import export

        export.add_command(sub)
    if only in (None, "compare"):
        from rpoemu.log import compare

        compare.add_command(sub)
    if only in (None, "replay"):
        _add_replay(sub)


def _add_analyze(sub) -> None:
    an = sub.add_parser("analyze")
    an.add_argument("log", help="an rpoemu MCAP log (one cut short is read as far as it "
                    "goes, a damaged chunk skipped)")
    an.add_argument("--json", action="store_true", help="print one JSON object")
    an.add_argument("--window", type=window, metavar="START:END",
                    help="only states between these session times (s)")
    an.add_argument("--require", metavar="FILE.toml", help="thresholds on the analysis' "
                    "numbers (a file, or 'idss': the IDSS contact envelope rpoemu ships): "
                    "exit 1 naming each missed")
    an.add_argument("--report", metavar="DIR", help="write one self-contained HTML file and "
                    "its figures (PNG) into DIR", type=OUT_DIR)
    an.add_argument("--allow-incomplete", action="store_true", help="a log whose session "
                    "did not end done (faulted, stopped, still running), or that is cut short "
                    "or damaged, still exits 0 if its requirements pass (it is analysed "
                    "either way; without this it exits 1)")
    an.set_defaults(func=cmd_analyze)


def _add_log(sub) -> None:
    log = sub.add_parser("log")
    log_sub = log.add_subparsers(dest="log_command", required=True)
    info = log_sub.add_parser("info", help="channels, counts, rates, duration, provenance, "
                              "whether the file is complete")
    info.add_argument("log")
    info.add_argument("--json", action="store_true", help="print one JSON object")
    info.set_defaults(func=cmd_info)
    rec = log_sub.add_parser("recover", help="copy every intact chunk of a log cut short "
                             "(a killed recorder, a full disk) or damaged into a valid one")
    rec.add_argument("log")
    rec.add_argument("-o", "--out", required=True, metavar="OUT.mcap", type=OUT_FILE)
    rec.set_defaults(func=cmd_recover)
    fox = log_sub.add_parser("foxglove", help="a copy for viewers: the rig's 3D scene, "
                             "frames and plots added (deploy/foxglove/rpoemu.json lays them "
                             "out), log times at the session's real date")
    fox.add_argument("log")
    fox.add_argument("-o", "--out", required=True, metavar="VIEW.mcap", type=OUT_FILE)
    fox.add_argument("--session-clock", action="store_true", help="keep the log times on the "
                     "session clock (from 0) instead of the real date")
    fox.set_defaults(func=cmd_foxglove)
    pic = log_sub.add_parser("scene", help="draw the log's 3D scene at one instant (PNG), "
                             "from its own Foxglove messages")
    pic.add_argument("log")
    pic.add_argument("-o", "--out", required=True, metavar="SCENE.png", type=OUT_FILE)
    pic.add_argument("--at", type=NON_NEGATIVE_S, default=None, metavar="S",
                     help="session time (default: the last frame)")
    pic.set_defaults(func=cmd_scene)


def _add_replay(sub) -> None:
    rep = sub.add_parser("replay")
    rep.add_argument("log")
    from rpoemu.control import base_controllers

    rep.add_argument("--base-controller", choices=list(base_controllers()), default=None,
                     help="what another base law would have commanded on that run (open "
                     "loop: the states stay the recorded ones)")
    rep.add_argument("--rig", metavar="FILE.toml", help="controllers' gains and models from "
                     "this rig file instead of the log's")
    rep.add_argument("--tolerance", type=NON_NEGATIVE, default=0.0, metavar="X",
                     help="largest difference per command value still accepted (default 0: "
                     "identical)")
    rep.add_argument("--json", action="store_true", help="print one JSON object")
    rep.set_defaults(func=cmd_replay)


def cmd_analyze(args) -> int:
    from rpoemu.extras import need
    from rpoemu.log.metrics import run_analysis
    from rpoemu.log.requirements import check, load_requirements, requirements_path
    from rpoemu.log.verdict import verdict

    if args.report:
        need("analysis", "--report", "matplotlib")
    reqs = load_requirements(args.require) if args.require else None   # before reading
    result, analysis = run_analysis(require_mcap(args.log), args.window,
                                    figures=bool(args.report), progress_to=sys.stderr)
    if reqs is not None:
        result["requirements"] = {"file": str(requirements_path(args.require)),
                                  "name": reqs.meta.name,
                                  "rows": check(result, reqs)}
    result["verdict"] = verdict(result, args.allow_incomplete)
    result["exit"] = EXIT_OK if result["verdict"]["passed"] else EXIT_CHECK_FAILED
    if args.report:
        from rpoemu.log.report import write_report

        result["report"] = str(write_report(result, analysis.series, Path(args.report)))
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print_analysis(result)
    return result["exit"]


def print_analysis(r: dict) -> None:
    """The text summary: the log's head and end, then every registered metric's lines
    (:mod:`rpoemu.log.registry`), then the requirements."""
    from rpoemu.log.registry import metrics
    from rpoemu.log.verdict import headline

    p = r["provenance"]
    print(f"{r['log']}: {headline(r)}")
    print(f"  rig {p['rig']!r}, {p['clock']} on {p['backend']}, rpoemu "
          f"{p['rpoemu_version']}; log {'whole' if r['complete'] else 'NOT WHOLE'}")
    print_damage(r)
    for d in filter(None, p.get("emulation_defaults", "").split("; ")):   # traj/defaults.py
        print(f"  default: {d}")
    end = r["end"]
    print(f"session {end['state']}: {end['reason']}")
    if r["states"] == 0:
        print("the log holds no states: nothing to analyse")
        return
    for m in metrics():
        if m.text is not None and m.name in r:
            for line in m.text(r[m.name], r):
                print(line)
    for row in r.get("requirements", {}).get("rows", []):
        verdict = "met" if row["met"] else f"NOT MET: {row['problem']}"
        print(f"  require {row['metric']}: {verdict}")


def print_damage(r: dict) -> None:
    """How the file is not whole, a line each."""
    if r["truncated"]:
        print(f"  cut short: {r['truncated']}")
    for what, found in (("damaged chunk skipped", r["damaged_chunks"]),
                        ("damaged", r["damaged_records"])):
        for d in found:
            print(f"  {what} at byte {d['offset']}: {d['why']}")


def cmd_info(args) -> int:
    from rpoemu.log.model import Log

    log = Log(args.log)
    channels: dict[str, dict] = {}
    for batch, _ in log.batches({}):
        c = channels.setdefault(batch.channel.topic, {"schema": batch.channel.schema,
                                                      "count": 0, "first_ns": None,
                                                      "last_ns": None})
        c["count"] += len(batch)
        lo, hi = int(batch.session_ns.min()), int(batch.session_ns.max())
        c["first_ns"] = lo if c["first_ns"] is None else min(c["first_ns"], lo)
        c["last_ns"] = hi if c["last_ns"] is None else max(c["last_ns"], hi)
    first = min((c["first_ns"] for c in channels.values()), default=0)
    last = max((c["last_ns"] for c in channels.values()), default=0)
    span = (last - first) * 1e-9
    for c in channels.values():
        c["rate_Hz"] = c["count"] / span if span > 0 else 0.0
    out = {"log": str(log.path), "bytes": log.path.stat().st_size,
           "complete": log.whole,
           "truncated": log.truncated, "damaged_chunks": log.damaged_chunks,
           "damaged_records": log.damaged_records,
           "messages": sum(c["count"] for c in channels.values()),
           "duration_s": span, "channels": channels,
           "provenance": log.provenance.to_dict()}
    if args.json:
        print(json.dumps(out, indent=2))
        return EXIT_OK
    print(f"{out['log']}: {out['bytes']} bytes, {out['messages']} messages, "
          f"{span:.3f} s, {'complete' if out['complete'] else 'NOT WHOLE'}")
    print_damage(out)
    for k, v in out["provenance"].items():
        if v and k != "options":
            print(f"  {k:18s} {v}")
    for topic, c in sorted(channels.items()):
        print(f"  {topic:44s} {c['schema']:26s} {c['count']:9d}  {c['rate_Hz']:9.2f} Hz")
    return EXIT_OK


def cmd_recover(args) -> int:
    from rpoemu.runtime.mcap_log import salvage

    src = require_mcap(args.log)
    out = _out(args.out, src)
    s = salvage(src, out)
    state = "was cut short" if s.truncated else "is damaged" if s.damaged_chunks or \
        s.damaged_records else "was whole already"
    lost = len(s.damaged_chunks)
    print(f"{src} {state}: {s.messages} messages of {s.chunks} intact chunks written to "
          f"{out}; {lost} damaged chunk{'' if lost == 1 else 's'} dropped")
    print_damage({"truncated": s.truncated, "damaged_chunks": s.damaged_chunks,
                  "damaged_records": s.damaged_records})
    return EXIT_OK if s.messages or state == "was whole already" else EXIT_CHECK_FAILED


def _out(path: str, src: Path) -> Path:
    out = Path(path)
    if out.resolve() == src.resolve():
        raise InputError("--out", "must not be the log itself")
    return out


def cmd_foxglove(args) -> int:
    from rpoemu.viz.view_log import write_view

    src = require_mcap(args.log)
    out = _out(args.out, src)
    n = write_view(src, out, real_date=not args.session_clock)
    when = f"+ {n['offset_ns']} ns (the real date)" if n["offset_ns"] else "on the session clock"
    print(f"wrote {out}: {n['copied']} messages of {src} and {n['written'] - n['copied']} of "
          f"the scene; log times {when}")
    return EXIT_OK


def cmd_scene(args) -> int:
    from rpoemu.extras import need

    need("analysis", "rpoemu log scene", "matplotlib")
    from rpoemu.viz.render import render

    when = render(require_mcap(args.log), Path(args.out), args.at)
    print(f"wrote {args.out}: the scene at t = {when:.3f} s")
    return EXIT_OK


def cmd_replay(args) -> int:
    from rpoemu.log.replay import replay

    r = replay(require_mcap(args.log), args.base_controller, args.rig, args.tolerance)
    if args.json:
        print(json.dumps(r, indent=2))
    else:
        loop = (f" (open loop: {r['controllers']['base']} on the states of a "
                f"{r['recorded_base_controller']} run)" if r["open_loop"] else "")
        print(f"{r['log']}: replayed through {r['controllers']['base']} and "
              f"{r['controllers']['platform']}{loop}: {r['verdict'].upper()}")
        if r["first_divergence"]:
            f = r["first_divergence"]
            print(f"  first divergence: {f['channel']} at t = {f['t_s']:.6f} s")
        for ch, c in r["channels"].items():
            extra = f", {c['unmatched']} unmatched" if c["unmatched"] else ""
            if c["comparable"]:
                print(f"  {ch:13s} {c['compared']:7d} commands ({c['recorded_mode']}): max "
                      f"|diff| {c['max_abs_diff']:.6g}, RMS {c['rms_diff']:.6g}{extra}")
            else:
                print(f"  {ch:13s} {c['compared']:7d} commands: {c['replayed_mode']} replayed "
                      f"where the log has {c['recorded_mode']}, not comparable; replayed RMS "
                      f"{c['replayed_rms']:.6g}, max |value| {c['replayed_max_abs']:.6g}{extra}")
    if r["open_loop"] and not r["comparable"]:
        return EXIT_OK                     # a what-if with another kind of command
    return EXIT_OK if r["within_tolerance"] else EXIT_CHECK_FAILED
