"""``rpoemu run``: preflight, then the embedded session, then the summary from the log."""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import msgspec

from rpoemu import __version__
from rpoemu.backend import backend_options
from rpoemu.cli_args import output_problem
from rpoemu.errors import EXIT_CHECK_FAILED, EXIT_OK, InputError
from rpoemu.rig import at_control_rate, load_rig
from rpoemu.runtime.mcap_log import LOG_TIME_OFFSET
from rpoemu.runtime.request import RunRequest
from rpoemu.runtime.run_checks import check_duration, check_plant_rate
from rpoemu.session_config import load_session, with_control_rate
from rpoemu.traj.defaults import METADATA_KEY, SEPARATOR, emulation_defaults
from rpoemu.traj.load import load_trajectory
from rpoemu.traj.preflight import Plan, check_plan, make_plan


def git_commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                             cwd=Path(__file__).resolve().parent, timeout=5)
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def session_metadata(request, out: Path, plant_rate_Hz: float | None = None,
                     control_rate_Hz: float | None = None) -> dict[str, str]:
    """What the log records to repeat and judge the run: the files (their text and hash),
    the version, the options as given, and when it started (UTC, ISO 8601)."""
    from datetime import UTC, datetime, timedelta

    from rpoemu.runtime.clock import wall_ns

    files = [request.trajectory] + [f for f in (request.attitude, request.target) if f]
    digest = hashlib.sha256()
    for f in files:
        digest.update(Path(f).read_bytes())
    options = request.logged_options()
    start_us = wall_ns() // 1000            # exact in both forms: no float in between
    started = datetime(1970, 1, 1, tzinfo=UTC) + timedelta(microseconds=start_us)
    return {"out": str(out), "rig_toml": Path(request.rig).read_text(),
            "session_toml": Path(request.session).read_text(),
            "trajectory_files": " ".join(str(f) for f in files),
            "trajectory_sha256": digest.hexdigest(), "rpoemu_version": __version__,
            "git_commit": git_commit(), "backend": request.backend,
            "clock": "realtime" if request.realtime else "lockstep",
            "plant_rate_Hz": "" if plant_rate_Hz is None else f"{plant_rate_Hz:g}",
            "control_rate_Hz": "" if control_rate_Hz is None else f"{control_rate_Hz:g}",
            **backend_options(request.backend).metadata(request),
            "bus_layout": options.get("bus") or ",".join(options.get("name") or ()),
            "options_json": json.dumps(options, sort_keys=True),
            "started_utc": started.isoformat(timespec="microseconds"),
            LOG_TIME_OFFSET: str(start_us * 1000)}                 # = started_utc


def truncate(plan: Plan, seconds: float) -> Plan:
    """The first ``seconds`` of a plan (for short runs and tests)."""
    n = min(plan.base.t_s.size, round(seconds / (plan.base.t_s[1] - plan.base.t_s[0])) + 1)
    b, lab = plan.base, plan.lab
    return Plan(replace(lab, t_s=lab.t_s[:n], p_lab_m=lab.p_lab_m[:n], R_lab=lab.R_lab[:n]),
                replace(b, t_s=b.t_s[:n], pos=b.pos[:n], vel=b.vel[:n], acc=b.acc[:n]),
                plan.platform_pose[:n])


def build_setup(request: RunRequest):
    """Everything up to the session, nothing opened: exits 2 on bad input (files and
    options), 1 on an infeasible plan (the report says). The backend's own checks run here
    (:class:`~rpoemu.backend.options.BackendOptions`), its arming comes later. (A
    parsed command line is taken too, as ``rpoemu run`` would.)"""
    from rpoemu.runtime.setup import SessionSetup

    if isinstance(request, argparse.Namespace):
        request = RunRequest.from_namespace(request)

    writable_output(request.out, make=False)      # before any work (a script's request too)
    opts = backend_options(request.backend)
    full_rig = load_rig(request.rig)
    opts.check(request, full_rig)
    given = load_session(request.session)
    session = given
    if request.base_controller:
        session = msgspec.structs.replace(session, control=msgspec.structs.replace(
            session.control, base=request.base_controller))
    full_rig = opts.resolve(request, full_rig, session)
    rate, key = opts.control_rate(full_rig)
    session = with_control_rate(session, rate, request.session,
                                f"the rig's {key} ({request.rig})")
    plant_rate = check_plant_rate(request, session)
    rig = at_control_rate(full_rig, session.split.control_rate_Hz)
    traj = load_trajectory(request.trajectory, attitude=request.attitude,
                           target=request.target, fmt=request.format)
    plan = make_plan(traj, session)
    report = check_plan(plan, rig, session)
    check_duration(request, float(plan.base.t_s[-1] - plan.base.t_s[0]))
    if request.duration is not None:
        plan = truncate(plan, request.duration)
    report.defaults = emulation_defaults(
        traj, full_rig, request.rig, request.session,
        control_rate=None if given.split.control_rate_Hz else (rate, f"the rig's {key}"),
        plant_rate=(rig.simulation.plant_rate_Hz, "the rig's [simulation] plant_rate_Hz")
        if plant_rate is None and request.backend == "sim" else None,
        base_controller_given=bool(request.base_controller))
    out = writable_output(request.out)
    setup = SessionSetup(rig, session, plan, lockstep=not request.realtime,
                         rt_priority=request.rt_priority,
                         backend=request.backend, plant_rate_Hz=plant_rate,
                         scene=request.scene,
                         metadata=session_metadata(request, out, plant_rate,
                                                   session.split.control_rate_Hz))
    setup.metadata[METADATA_KEY] = SEPARATOR.join(report.defaults)
    setup.backend_options = opts.setup_options(request, setup)
    return setup, report


def writable_output(path: str, make: bool = True) -> Path:
    """``--out``: a file that can be written (:func:`~rpoemu.cli_args.output_problem`), its
    directory made if missing (``make``); :raises InputError: else"""
    problem = output_problem(path)
    if problem is not None:
        raise InputError("--out", problem)
    out = Path(path)
    try:
        if make:
            out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise InputError("--out", f"cannot make {out.parent}: {err.strerror}") from err
    return out


def preflight_verdict(setup, report, say) -> bool:
    """The backend's own preflight (the CAN bus budget) and the plan's feasibility, said
    (an infeasible plan's defaults too); whether the session may run."""
    if not backend_options(setup.backend).preflight(setup, say):
        return False
    if not report.feasible:
        fv = report.first_violation
        say(f"preflight: INFEASIBLE, first violation at t = {fv['t_s']:.3f} s: "
            f"{fv['constraint']} by {fv['by']:.6g}; nothing moved")
        say_defaults(report, say)
        return False
    return True


def say_defaults(report, say) -> None:
    """The defaults that change what is emulated (rpoemu/traj/defaults.py), one a line."""
    for d in report.defaults:
        say(f"preflight: default: {d}")


def run_main(args) -> int:
    request = RunRequest.from_namespace(args)
    if getattr(args, "live_port", None) is not None and not args.live:
        raise InputError("--live-port", "applies with --live only")
    if getattr(args, "live", False):                # before the plan: said at once
        from rpoemu.extras import need

        need("live", "--live")
    lock = _host_lock(request)
    try:
        return _run_locked(args, request, lock.claim)
    finally:
        lock.close()


def _host_lock(request):
    """This host's lock of the rig (``session_claim.HostLock``), taken before the plan is
    made: a second ``rpoemu run`` of the rig is refused at once (exit 2), nothing moved."""
    from rpoemu.runtime.session_claim import Claim, HostLock

    return HostLock(load_rig(request.rig).rig.name, Claim.new())


def _run_locked(args, request, claim) -> int:
    from rpoemu.runtime.interrupts import Interrupts
    from rpoemu.runtime.session import run_embedded
    from rpoemu.runtime.session_claim import name_session

    setup, report = build_setup(request)
    name_session(setup, claim)
    # with --json, stdout carries the one JSON object only
    say = (lambda text: print(text, file=sys.stderr)) if args.json else print
    if not preflight_verdict(setup, report, say):
        if args.json:
            print(json.dumps({"state": "infeasible", "exit": EXIT_CHECK_FAILED,
                              "preflight": report.to_dict()}, indent=2))
        return EXIT_CHECK_FAILED
    setup.backend_options["armed"] = backend_options(args.backend).arm(request, setup.rig)
    if getattr(args, "live", False):
        from rpoemu.viz.live import LiveServer

        setup.live = LiveServer(args.live_port if args.live_port is not None else 8765)
        say(f"live: the scene on {setup.live.url} (Foxglove: open connection, "
            "deploy/foxglove/rpoemu.json)")
    say(f"preflight: feasible ({report.samples} samples); running "
        f"{setup.steps * setup.period_ns * 1e-9:.2f} s "
        f"{'realtime' if args.realtime else 'lockstep'} on backend {args.backend!r}")
    say_defaults(report, say)
    try:
        with Interrupts() as interrupts:   # a signal during the summary changes nothing either
            result = run_embedded(setup, bus=args.bus,
                                  progress=not (args.no_progress or args.json),
                                  interrupts=interrupts)
            summary = session_summary(result)
            if args.json:
                print(json.dumps(summary, indent=2))
            else:
                print_summary(summary)
    finally:
        if setup.live is not None:
            setup.live.close()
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
        from rpoemu.log.timing import timing_counts

        s["events"] = result.events
        heard = json.loads(result.stats) if result.stats else {}
        s.update({k: v for k, v in heard.items() if k not in s})
        s.update(timing_counts(heard or s, s["events"]))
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
    if "deadline_misses" in s:          # the words: README "Timing words", log/timing.py
        unknown = not s.get("timing_complete", True)
        print(f"  {'deadline misses':34s} {s['deadline_misses']:10d}"
              + (" at least (the backend reported no counts: the watchdog trips alone)"
                 if unknown else ""))
        for label, key in (("missed command periods", "missed_command_periods"),
                           ("loop overruns (> 1 period late)", "overruns"),
                           ("watchdog trips", "watchdog_trips")):
            if key in s:
                print(f"  {label:34s} {s[key]:10d}")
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
