"""``rpoemu run``: preflight, then the embedded session, then the summary from the log."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

from rpoemu import __version__
from rpoemu.config_io import find_line
from rpoemu.drivers.can_config import budgets, is_virtual, with_interface
from rpoemu.errors import ConfigError, NotArmedError
from rpoemu.rig import RigConfig, at_control_rate, load_rig
from rpoemu.session_config import load_session
from rpoemu.traj.load import load_trajectory
from rpoemu.traj.preflight import Plan, check_plan, make_plan

EXIT_OK, EXIT_CHECK_FAILED, EXIT_BAD_INPUT = 0, 1, 2


def git_commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                             cwd=Path(__file__).resolve().parent, timeout=5)
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def session_metadata(args, out: Path) -> dict[str, str]:
    files = [args.trajectory] + [f for f in (args.attitude, args.target) if f]
    digest = hashlib.sha256()
    for f in files:
        digest.update(Path(f).read_bytes())
    return {"out": str(out), "rig_toml": Path(args.rig).read_text(),
            "session_toml": Path(args.session).read_text(),
            "trajectory_files": " ".join(str(f) for f in files),
            "trajectory_sha256": digest.hexdigest(), "rpoemu_version": __version__,
            "git_commit": git_commit(), "backend": args.backend,
            "clock": "realtime" if args.realtime else "lockstep"}


def truncate(plan: Plan, seconds: float) -> Plan:
    """The first ``seconds`` of a plan (for short runs and tests)."""
    n = min(plan.base.t_s.size, round(seconds / (plan.base.t_s[1] - plan.base.t_s[0])) + 1)
    b, lab = plan.base, plan.lab
    return Plan(replace(lab, t_s=lab.t_s[:n], p_lab_m=lab.p_lab_m[:n], R_lab=lab.R_lab[:n]),
                replace(b, t_s=b.t_s[:n], pos=b.pos[:n], vel=b.vel[:n], acc=b.acc[:n]),
                plan.platform_pose[:n])


def build_setup(args):
    """Everything up to the session: exits 2 on bad input, 1 on an infeasible plan."""
    from rpoemu.runtime.setup import SessionSetup

    session = load_session(args.session)
    rig = at_control_rate(load_rig(args.rig), session.split.control_rate_Hz)
    traj = load_trajectory(args.trajectory, attitude=args.attitude, target=args.target,
                           fmt=args.format)
    plan = make_plan(traj, session)
    report = check_plan(plan, rig, session)
    if args.duration is not None:
        plan = truncate(plan, args.duration)
    out = Path(args.out)
    setup = SessionSetup(rig, session, plan, lockstep=not args.realtime, backend=args.backend,
                         plant_rate_Hz=args.plant_rate or (session.sim.plant_rate_Hz
                                                           if session.sim else None),
                         metadata=session_metadata(args, out),
                         backend_options=can_options(args, rig, out))
    return setup, report


def can_options(args, rig: RigConfig, out: Path) -> dict:
    """``--can-interface``, ``--arm`` and ``--can-fault`` for the CAN backend (else empty)."""
    if args.backend != "can":
        return {}
    from rpoemu.drivers.sim_drives.virtual_rig import FaultDrill

    if rig.can is None:
        raise ConfigError(args.rig, "the CAN backend needs a [can] section", key="can")
    rate = rig.base_controller.rate_Hz                  # = the session's, see at_control_rate
    if abs(rate - rig.can.rate_Hz) > 1e-6:
        raise ConfigError(args.session, f"control rate {rate:g} Hz, but the rig's can.rate_Hz "
                          f"is {rig.can.rate_Hz:g} Hz: the CAN backend runs one SYNC per control "
                          "period; make them equal", key="split.control_rate_Hz",
                          line=find_line(Path(args.session).read_text(), "split.control_rate_Hz"))
    modes = sorted({d.mode for d in rig.can.drive if d.kind == "smartmotor"})
    if modes != ["profile_torque"]:
        raise ConfigError(args.rig, f"the session's base controller commands winding voltages "
                          f"(profile_torque); the wheel drives are in {', '.join(modes)} "
                          "(those modes serve velocity commands through the backend API)",
                          key="can.drive.mode")
    return {"can_interface": getattr(args, "can_interface", None),
            "armed": getattr(args, "armed", False),
            "raw_log_prefix": str(out.with_suffix("")),
            "metrology": getattr(args, "metrology", None),
            "drills": tuple(FaultDrill.parse(f) for f in getattr(args, "can_fault", None) or ())}


def confirm_arming(args, rig: RigConfig, ask=input) -> bool:
    """Hardware moves only after ``--arm`` and the rig name typed back; virtual buses need
    neither. :raises NotArmedError: otherwise (before anything is opened)"""
    if args.backend != "can" or rig.can is None:
        return False
    iface = getattr(args, "can_interface", None)
    cfg = with_interface(rig.can, iface) if iface else rig.can
    if is_virtual(cfg):
        return False
    real = ", ".join(sorted({f"{b.interface}:{b.channel}" for b in cfg.bus}))
    if not getattr(args, "arm", False):
        raise NotArmedError(f"backend can on real interfaces ({real}) needs --arm; nothing "
                            "was touched")
    try:
        typed = ask(f"ARMING rig {rig.rig.name!r} on {real}: motors will move. Type the rig "
                    "name to continue: ")
    except EOFError:
        typed = ""
    if typed.strip() != rig.rig.name:
        raise NotArmedError(f"the rig name typed back ({typed.strip()!r}) is not "
                            f"{rig.rig.name!r}; nothing was touched")
    return True


def can_budget_ok(setup, say=print) -> bool:
    """The bus budget at the session's control rate (= the SYNC rate); says each bus."""
    cfg = setup.rig.can
    ok = True
    for b in budgets(cfg, setup.session.split.control_rate_Hz):
        say(f"preflight: {b.explain()}")
        ok &= b.fits
    return ok


def run_main(args) -> int:
    from rpoemu.runtime.analysis import summarize
    from rpoemu.runtime.backend import backend_class
    from rpoemu.runtime.session import run_embedded

    backend_class(args.backend)
    args.armed = confirm_arming(args, load_rig(args.rig))
    setup, report = build_setup(args)
    # with --json, stdout carries the one JSON object only
    say = (lambda text: print(text, file=sys.stderr)) if args.json else print
    if args.backend == "can" and not can_budget_ok(setup, say):
        print("preflight: the CAN bus budget does not fit; nothing moved")
        return EXIT_CHECK_FAILED
    if not report.feasible:
        fv = report.first_violation
        print(f"preflight: INFEASIBLE, first violation at t = {fv['t_s']:.3f} s: "
              f"{fv['constraint']} by {fv['by']:.6g}; nothing moved")
        return EXIT_CHECK_FAILED
    if not args.json:
        print(f"preflight: feasible ({report.samples} samples); running "
              f"{setup.steps * setup.period_ns * 1e-9:.2f} s "
              f"{'realtime' if args.realtime else 'lockstep'} on backend {args.backend!r}")
    result = run_embedded(setup, bus=args.bus,
                          progress=not (args.no_progress or args.json))
    summary = {"state": result.state, "reason": result.reason, "mcap": str(result.mcap),
               "wall_s": result.wall_s,
               "real_time_factor": setup.steps * setup.period_ns * 1e-9 / result.wall_s,
               **summarize(result.mcap)}
    if summary.get("loop_wall_s") and summary.get("steps"):
        summary["loop_real_time_factor"] = (summary["steps"] * setup.period_ns * 1e-9
                                            / summary["loop_wall_s"])
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        _print_summary(summary)
    ok = result.state == "done" and "log_truncated" not in summary
    return EXIT_OK if ok else EXIT_CHECK_FAILED


def _print_summary(s: dict) -> None:
    print(f"session {s['state']}: {s['reason']}")
    rows = [("base position error RMS / max", "base_pos_err_rms_m", "base_pos_err_max_m", 1e3,
             "mm"),
            ("Stewart position error RMS / max", "stewart_pos_err_rms_m",
             "stewart_pos_err_max_m", 1e6, "um")]
    for label, a, b, scale, unit in rows:
        if a in s:
            print(f"  {label:34s} {s[a] * scale:10.3f} / {s[b] * scale:.3f} {unit}")
    print(f"  {'deadline misses':34s} {s.get('deadline_misses', 0):10d}")
    if s.get("overruns"):
        print(f"  {'loop overruns (> 1 period late)':34s} {s['overruns']:10d}")
    print(f"  {'missed command periods':34s} {s.get('missed_command_periods', 0):10d}")
    print(f"  {'messages recorded':34s} {s['messages']:10d}")
    loop = (f"; the control loop alone {s['loop_real_time_factor']:.2f}x"
            if "loop_real_time_factor" in s else "")
    print(f"  {'real-time factor':34s} {s['real_time_factor']:10.2f}x ({s['wall_s']:.1f} s wall, "
          f"start and end included{loop})")
    for e in s["events"]:
        if e["kind"] not in ("finished",):
            print(f"  event {e['node']}: {e['kind']}: {e['text']}")
    print(f"  log: {s['mcap']}")
    if "log_truncated" in s:
        print(f"  log TRUNCATED: {s['log_truncated']}")
