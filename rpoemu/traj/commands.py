"""``rpoemu check``: the preflight of a trajectory (parse, map into the lab, split base and
platform, check every sample), its defaults and, with ``--fit``, a lab mapping that fits."""

from __future__ import annotations

import argparse
import json

import msgspec

from rpoemu.cli_args import add_plan_arguments
from rpoemu.errors import EXIT_CHECK_FAILED, EXIT_OK
from rpoemu.rig import load_rig


def add_check(sub) -> None:
    chk = sub.add_parser("check")
    add_plan_arguments(chk)
    chk.add_argument("--json", action="store_true", help="print one JSON object")
    chk.add_argument("--fit", action="store_true", help="if the session's lab mapping does not "
                     "fit, propose lab axes and an origin that do (a [lab] table to paste); "
                     "the exit code stays the given session's verdict")
    chk.set_defaults(func=cmd_check)


def cmd_check(args: argparse.Namespace) -> int:
    from rpoemu.session_config import load_session, with_control_rate
    from rpoemu.traj.defaults import emulation_defaults
    from rpoemu.traj.load import load_trajectory
    from rpoemu.traj.preflight import preflight

    rig = load_rig(args.rig)
    given = load_session(args.session)
    whose = "the rig's base_controller.rate_Hz"
    session = with_control_rate(given, rig.base_controller.rate_Hz, args.session, whose)
    traj = load_trajectory(args.trajectory, attitude=args.attitude, target=args.target,
                           fmt=args.format)
    report, _ = preflight(traj, rig, session)
    report.defaults = emulation_defaults(traj, rig, args.rig, args.session, control_rate=None if
                                         given.split.control_rate_Hz else
                                         (session.split.control_rate_Hz, whose))
    out = report.to_dict()
    out["impulses"] = [{"t_s": t, "delta_v_m_s": dv} for t, dv in traj.states.impulses]
    if args.fit and not report.feasible:
        from rpoemu.traj.fit import lab_table, propose_lab

        lab, why = propose_lab(traj, rig, session)
        out["fit"] = {"lab": msgspec.to_builtins(lab) if lab else None, "why": why,
                      "table": lab_table(lab) if lab else None}
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        verdict = "feasible" if report.feasible else "INFEASIBLE"
        print(f"{args.trajectory}: {verdict}; {report.duration_s:.3f} s, {report.samples} "
              f"samples at {session.split.control_rate_Hz:g} Hz")
        for d in report.defaults:
            print(f"default: {d}")
        for t, dv in traj.states.impulses:
            print(f"impulsive manoeuvre (two segments share the epoch) at t = {t:.3f} s: "
                  f"velocity jump {dv:.6g} m/s")
        print("smallest margin per constraint (negative: violated):")
        for k, v in report.margins.items():
            print(f"  {k:36s} {v: .6g}")
        if report.first_violation:
            fv = report.first_violation
            print(f"first violation: t = {fv['t_s']:.3f} s, {fv['constraint']} by {fv['by']:.6g}")
        if "fit" in out:
            fit = out["fit"]
            print(f"--fit: {fit['why']}" + (":\n" + fit["table"] if fit["table"] else ""))
    return EXIT_OK if report.feasible else EXIT_CHECK_FAILED
