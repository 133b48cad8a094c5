"""``rpoemu run``: preflight, then the embedded session, then the summary from the log."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import msgspec

from rpoemu import __version__
from rpoemu.config_io import find_line
from rpoemu.drivers.can_config import WHEEL_MODE_OF, budgets, is_virtual, with_interface
from rpoemu.errors import EXIT_CHECK_FAILED, EXIT_OK, ConfigError, InputError, NotArmedError
from rpoemu.rig import RigConfig, at_control_rate, load_rig
from rpoemu.runtime.controllers import base_controller_class
from rpoemu.runtime.run_checks import (
    check_backend_options,
    check_drills,
    check_duration,
    check_plant_rate,
    control_rate,
)
from rpoemu.session_config import SessionConfig, load_session
from rpoemu.traj.load import load_trajectory
from rpoemu.traj.preflight import Plan, check_plan, make_plan


def git_commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                             cwd=Path(__file__).resolve().parent, timeout=5)
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def session_metadata(args, out: Path, plant_rate_Hz: float | None = None,
                     control_rate_Hz: float | None = None) -> dict[str, str]:
    """What the log records to repeat and judge the run: the files (their text and hash),
    the version, the options as given, and when it started (UTC, ISO 8601)."""
    from datetime import UTC, datetime

    from rpoemu.runtime.clock import wall_ns

    files = [args.trajectory] + [f for f in (args.attitude, args.target) if f]
    digest = hashlib.sha256()
    for f in files:
        digest.update(Path(f).read_bytes())
    options = {k: v if isinstance(v, (str, int, float, bool, type(None))) else
               [str(x) for x in v] if isinstance(v, (list, tuple)) else str(v)
               for k, v in sorted(vars(args).items()) if k != "func"}
    started = datetime.fromtimestamp(wall_ns() * 1e-9, UTC)
    return {"out": str(out), "rig_toml": Path(args.rig).read_text(),
            "session_toml": Path(args.session).read_text(),
            "trajectory_files": " ".join(str(f) for f in files),
            "trajectory_sha256": digest.hexdigest(), "rpoemu_version": __version__,
            "git_commit": git_commit(), "backend": args.backend,
            "clock": "realtime" if args.realtime else "lockstep",
            "plant_rate_Hz": "" if plant_rate_Hz is None else f"{plant_rate_Hz:g}",
            "control_rate_Hz": "" if control_rate_Hz is None else f"{control_rate_Hz:g}",
            "can_interface": getattr(args, "can_interface", None) or "",
            "can_faults": " ".join(str(f) for f in getattr(args, "can_fault", None) or ()),
            "metrology": getattr(args, "metrology", None) or "",
            "bus_layout": getattr(args, "bus", None) or ",".join(getattr(args, "name", ())),
            "options_json": json.dumps(options, sort_keys=True),
            "started_utc": started.isoformat(timespec="microseconds")}


def truncate(plan: Plan, seconds: float) -> Plan:
    """The first ``seconds`` of a plan (for short runs and tests)."""
    n = min(plan.base.t_s.size, round(seconds / (plan.base.t_s[1] - plan.base.t_s[0])) + 1)
    b, lab = plan.base, plan.lab
    return Plan(replace(lab, t_s=lab.t_s[:n], p_lab_m=lab.p_lab_m[:n], R_lab=lab.R_lab[:n]),
                replace(b, t_s=b.t_s[:n], pos=b.pos[:n], vel=b.vel[:n], acc=b.acc[:n]),
                plan.platform_pose[:n])


def build_setup(args):
    """Everything up to the session, nothing opened: exits 2 on bad input (files and
    options), 1 on an infeasible plan (the report says)."""
    from rpoemu.runtime.setup import SessionSetup

    full_rig = load_rig(args.rig)
    session = control_rate(args, full_rig, load_session(args.session))
    if getattr(args, "base_controller", None):
        session = msgspec.structs.replace(session, control=msgspec.structs.replace(
            session.control, base=args.base_controller))
    check_backend_options(args, full_rig)
    plant_rate = check_plant_rate(args, session)
    rig = at_control_rate(full_rig, session.split.control_rate_Hz)
    traj = load_trajectory(args.trajectory, attitude=args.attitude, target=args.target,
                           fmt=args.format)
    plan = make_plan(traj, session)
    report = check_plan(plan, rig, session)
    check_duration(args, float(plan.base.t_s[-1] - plan.base.t_s[0]))
    if args.duration is not None:
        plan = truncate(plan, args.duration)
    out = writable_output(args.out)
    setup = SessionSetup(rig, session, plan, lockstep=not args.realtime, backend=args.backend,
                         plant_rate_Hz=plant_rate,
                         metadata=session_metadata(args, out, plant_rate,
                                                   session.split.control_rate_Hz))
    setup.backend_options = can_options(args, rig, out, setup.steps * setup.period_ns * 1e-9,
                                        session)
    return setup, report


def writable_output(path: str) -> Path:
    """``--out``: its directory made if missing, and writable; :raises InputError: else"""
    out = Path(path)
    if out.is_dir():
        raise InputError("--out", f"{out} is a directory; give the log's file name")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise InputError("--out", f"cannot make {out.parent}: {err.strerror}") from err
    if not os.access(out.parent, os.W_OK):
        raise InputError("--out", f"{out.parent} is not writable")
    return out


def can_options(args, rig: RigConfig, out: Path, session_s: float,
                session: SessionConfig) -> dict:
    """``--can-interface``, ``--metrology`` and ``--can-fault`` for the CAN backend (else
    empty), the wheel drives' mode checked against what the base controller commands;
    ``armed`` is set by ``confirm_arming``, last."""
    if args.backend != "can":
        return {}
    rate = rig.base_controller.rate_Hz                  # = the session's, see at_control_rate
    if abs(rate - rig.can.rate_Hz) > 1e-6:
        raise ConfigError(args.session, f"control rate {rate:g} Hz, but the rig's can.rate_Hz "
                          f"is {rig.can.rate_Hz:g} Hz: the CAN backend runs one SYNC per control "
                          "period; make them equal", key="split.control_rate_Hz",
                          line=find_line(Path(args.session).read_text(), "split.control_rate_Hz"))
    modes = sorted({d.mode for d in rig.can.drive if d.kind == "smartmotor"})
    law = session.control.base
    wants = base_controller_class(law).commands
    if [WHEEL_MODE_OF[m] for m in modes] != [wants]:
        fits = [m for m, w in WHEEL_MODE_OF.items() if w == wants]
        raise ConfigError(args.rig, f"the {law} base controller commands {wants.name.lower()} "
                          f"(drive mode {' or '.join(fits)}); the wheel drives are in "
                          f"{', '.join(modes)}", key="can.drive.mode")
    drills = tuple(getattr(args, "can_fault", None) or ())
    check_drills(drills, rig, session_s)
    return {"can_interface": getattr(args, "can_interface", None), "armed": False,
            "raw_log_prefix": str(out.with_suffix("")),
            "metrology": getattr(args, "metrology", None), "drills": drills}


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


def preflight_verdict(setup, report, say) -> bool:
    """The CAN bus budget and the plan's feasibility, said; whether the session may run."""
    if setup.backend == "can" and not can_budget_ok(setup, say):
        say("preflight: the CAN bus budget does not fit; nothing moved")
        return False
    if not report.feasible:
        fv = report.first_violation
        say(f"preflight: INFEASIBLE, first violation at t = {fv['t_s']:.3f} s: "
            f"{fv['constraint']} by {fv['by']:.6g}; nothing moved")
        return False
    return True


def run_main(args) -> int:
    from rpoemu.runtime.interrupts import Interrupts
    from rpoemu.runtime.session import run_embedded

    setup, report = build_setup(args)
    # with --json, stdout carries the one JSON object only
    say = (lambda text: print(text, file=sys.stderr)) if args.json else print
    if not preflight_verdict(setup, report, say):
        if args.json:
            print(json.dumps({"state": "infeasible", "exit": EXIT_CHECK_FAILED,
                              "preflight": report.to_dict()}, indent=2))
        return EXIT_CHECK_FAILED
    if args.backend == "can":
        setup.backend_options["armed"] = confirm_arming(args, setup.rig)
    say(f"preflight: feasible ({report.samples} samples); running "
        f"{setup.steps * setup.period_ns * 1e-9:.2f} s "
        f"{'realtime' if args.realtime else 'lockstep'} on backend {args.backend!r}")
    with Interrupts() as interrupts:   # a signal during the summary changes nothing either
        result = run_embedded(setup, bus=args.bus, progress=not (args.no_progress or args.json),
                              interrupts=interrupts)
        summary = session_summary(result)
        if args.json:
            print(json.dumps(summary, indent=2))
        else:
            print_summary(summary)
    return summary["exit"]


def session_summary(result) -> dict:
    """The run's outcome and the log's summary; the real-time factors use the session time
    actually run (the last state's stamp), not the plan's length."""
    from rpoemu.runtime.analysis import summarize

    s = {"state": result.state, "reason": result.reason, "exit": result.exit_code,
         "mcap": str(result.mcap), "wall_s": result.wall_s, "ended_s": result.ended_s,
         **summarize(result.mcap)}
    s["real_time_factor"] = s["session_s"] / result.wall_s if result.wall_s else 0.0
    if s.get("loop_wall_s") and s.get("steps"):
        s["loop_real_time_factor"] = s["session_s"] / s["loop_wall_s"]
    if "log_truncated" in s:        # what the log lost, the supervisor heard
        s["events"] = result.events
        s.update({k: v for k, v in (json.loads(result.stats) if result.stats else {}).items()
                  if k not in s})
        if s["exit"] == EXIT_OK:
            s["exit"] = EXIT_CHECK_FAILED            # a log that lost its end is no success
    return s


def print_summary(s: dict) -> None:
    """The summary of ``rpoemu run``, or of a node process's supervisor (what it knows
    without the log: the backend's statistics and the events)."""
    print(f"session {s['state']}: {s['reason']}")
    rows = [("base position error RMS / max", "base_pos_err_rms_m", "base_pos_err_max_m", 1e3,
             "mm"),
            ("Stewart position error RMS / max", "stewart_pos_err_rms_m",
             "stewart_pos_err_max_m", 1e6, "um")]
    for label, a, b, scale, unit in rows:
        if a in s:
            print(f"  {label:34s} {s[a] * scale:10.3f} / {s[b] * scale:.3f} {unit}")
    if "session_s" in s:
        print(f"  {'session time run':34s} {s['session_s']:10.3f} s")
    if s.get("ended_s") is not None:
        print(f"  {'ended at (the backend clock)':34s} {s['ended_s']:10.3f} s")
    if "states_published" in s:
        print(f"  {'states published':34s} {s['states_published']:10d}")
    print(f"  {'deadline misses':34s} {s.get('deadline_misses', 0):10d}")
    if s.get("overruns"):
        print(f"  {'loop overruns (> 1 period late)':34s} {s['overruns']:10d}")
    print(f"  {'missed command periods':34s} {s.get('missed_command_periods', 0):10d}")
    if "messages" in s:
        print(f"  {'messages recorded':34s} {s['messages']:10d}")
    if "real_time_factor" in s:
        loop = (f"; the control loop alone {s['loop_real_time_factor']:.2f}x"
                if "loop_real_time_factor" in s else "")
        print(f"  {'real-time factor':34s} {s['real_time_factor']:10.2f}x ({s['wall_s']:.1f} s "
              f"wall, start and end included{loop})")
    for e in s.get("events", ()):
        if e["kind"] not in ("finished", "stopped"):
            head, _, rest = e["text"].partition("\n")
            print(f"  event {e['node']}: {e['kind']}: {head}"
                  + (" (traceback in the log)" if rest else ""))
    if "mcap" in s:
        print(f"  log: {s['mcap']}")
    if "log_truncated" in s:
        print(f"  log TRUNCATED: {s['log_truncated']}")
    print(f"  exit code {s['exit']}")
