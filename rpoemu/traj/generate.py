"""``rpoemu gen``: write standard approaches from the Clohessy-Wiltshire equations."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from rpoemu.cli_args import OUT_FILE, Number
from rpoemu.errors import InputError
from rpoemu.traj import cw
from rpoemu.traj.epochs import INT64_NS, parse_epoch_ns
from rpoemu.traj.writers import write_aem, write_csv, write_oem

PROFILES = ("vbar", "rbar", "flyaround", "drift")


MAX_SAMPLES = 10_000_000
"""A file of more samples than this is a mistake (``--step-s`` far too small)."""
_POSITIVE_M = Number(float, gt=0, unit="m")
_POSITIVE_S = Number(float, gt=0, unit="s")


PROFILE_DEFAULTS = {
    "start_m": 20.0, "end_m": 0.5, "schedule": "10:0.10,3:0.05,0:0.03", "holds": "11:60,3:30",
    "accel_m_s2": 0.005, "radius_m": 10.0, "angle_deg": 90.0, "duration_s": 600.0,
    "state": "0,-20,0,0,0.01,0",
}
"""The profile options' defaults (the parser's are None, so a given one is told apart)."""
PROFILE_OPTIONS = {
    "vbar": {"start_m", "end_m", "schedule", "holds", "accel_m_s2"},
    "rbar": {"start_m", "end_m", "schedule", "holds", "accel_m_s2"},
    "flyaround": {"radius_m", "angle_deg", "duration_s"},
    "drift": {"state", "duration_s"},
}
"""The profile options each profile uses; another profile's, given, is an error."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    d = PROFILE_DEFAULTS
    p.add_argument("profile", choices=PROFILES)
    orbit = p.add_mutually_exclusive_group()
    orbit.add_argument("--altitude-km", type=Number(float, gt=0, le=1e6, unit="km"),
                       default=None, help="circular target orbit altitude (default 400 km)")
    orbit.add_argument("--mean-motion-rad-s", type=Number(float, gt=0, le=1.0, unit="rad/s"),
                       help="target mean motion n")
    p.add_argument("--start-m", type=_POSITIVE_M, help=f"start range (vbar, rbar; default "
                   f"{d['start_m']:g})")
    p.add_argument("--end-m", type=Number(float, ge=0, unit="m"), help="final range (vbar, "
                   f"rbar; default {d['end_m']:g}, at rest); 0: a contact approach, the "
                   "schedule's last speed held to the port (no braking), the file ending at "
                   "contact")
    p.add_argument("--schedule", help="closing speed by range: 'above_m:speed_m_s,...' (vbar, "
                   f"rbar; default {d['schedule']})")
    p.add_argument("--holds", help=f"hold points 'range_m:seconds,...' (default {d['holds']})")
    p.add_argument("--accel-m-s2", type=Number(float, gt=0, unit="m/s^2"),
                   help=f"speed changes at this rate (default {d['accel_m_s2']:g})")
    p.add_argument("--radius-m", type=_POSITIVE_M, help=f"fly-around radius (default "
                   f"{d['radius_m']:g})")
    p.add_argument("--angle-deg", type=Number(float, gt=0, le=3600, unit="deg"),
                   help=f"fly-around angle (default {d['angle_deg']:g})")
    p.add_argument("--duration-s", type=_POSITIVE_S, help=f"flyaround, drift (default "
                   f"{d['duration_s']:g})")
    p.add_argument("--state", help="drift initial state 'x,y,z,xd,yd,zd' (m, m/s, RTN; "
                   f"default {d['state']})")
    p.add_argument("--step-s", type=_POSITIVE_S, default=1.0, help="sample spacing in the file")
    p.add_argument("--epoch", default="2026-01-01T00:00:00", help="epoch of the first sample")
    p.add_argument("--out", required=True, help="FILE.oem (an AEM is written beside it) or "
                   "FILE.csv", type=OUT_FILE)
    p.add_argument("--attitude-out", help="AEM path (default: the OEM path with .aem)",
                   type=OUT_FILE)


def _check_options(args: argparse.Namespace) -> None:
    """Options of another profile would do nothing: refused; the profile's own take their
    defaults when not given."""
    used = PROFILE_OPTIONS[args.profile]
    for key in sorted(set(PROFILE_DEFAULTS) - used):
        if getattr(args, key) is not None:
            raise InputError(f"--{key.replace('_', '-')}", f"does not apply to the "
                             f"{args.profile} profile (it uses "
                             f"{', '.join('--' + k.replace('_', '-') for k in sorted(used))})")
    for key in used:
        if getattr(args, key) is None:
            setattr(args, key, PROFILE_DEFAULTS[key])
    if args.out and Path(args.out).suffix.lower() == ".csv" and args.attitude_out:
        raise InputError("--attitude-out", "a CSV file holds the attitude itself")


def _pairs(text: str, what: str, positive_second: bool) -> list[tuple[float, float]]:
    try:
        pairs = [(float(a), float(b)) for a, b in (item.split(":") for item in text.split(",")
                                                    if item)]
    except ValueError as err:
        raise InputError(f"--{what}", f"expected 'a:b,c:d', got {text!r}") from err
    for a, b in pairs:
        if not (math.isfinite(a) and math.isfinite(b) and a >= 0 and
                (b > 0 if positive_second else b >= 0)):
            raise InputError(f"--{what}", f"{a:g}:{b:g}: ranges must be >= 0 and "
                             + ("speeds > 0" if positive_second else "hold times >= 0"))
    return pairs


def _check_samples(duration_s: float, step_s: float) -> None:
    if duration_s / step_s > MAX_SAMPLES:
        raise InputError("--step-s", f"{step_s:g} s over {duration_s:g} s would be "
                         f"{duration_s / step_s:.3g} samples (at most {MAX_SAMPLES:,})")


def generate(args: argparse.Namespace) -> list[str]:
    _check_options(args)
    n = args.mean_motion_rad_s or cw.mean_motion((args.altitude_km or 400.0) * 1e3)
    if args.profile in ("vbar", "rbar"):
        if not args.start_m > args.end_m >= 0:
            raise InputError("--start-m", "needs start > end >= 0")
        schedule = _pairs(args.schedule, "schedule", positive_second=True)
        holds = dict(_pairs(args.holds, "holds", positive_second=False))
        if args.end_m == 0 and holds.get(0.0):
            raise InputError("--holds", "0: a contact approach (--end-m 0) does not stop at "
                             "the port")
        slowest = min(v for _, v in schedule) if schedule else 0.0
        if not schedule or slowest <= 0:
            raise InputError("--schedule", "needs at least one range:speed")
        _check_samples((args.start_m - args.end_m) / slowest + sum(holds.values())
                       + 2 * max(v for _, v in schedule) / args.accel_m_s2, args.step_s)
        t, s = cw.range_profile(schedule, holds, args.start_m, args.end_m, args.accel_m_s2,
                                args.step_s, contact=args.end_m == 0)
        ap = cw.straight_line(n, args.profile, t, s)
    elif args.profile == "flyaround":
        _check_samples(args.duration_s, args.step_s)
        ap = cw.fly_around(n, args.radius_m, math.radians(args.angle_deg), args.duration_s,
                           args.step_s)
    else:
        try:
            X0 = np.array([float(x) for x in args.state.split(",")])
        except ValueError as err:
            raise InputError("--state", f"expected six numbers, got {args.state!r}") from err
        if X0.size != 6 or not np.all(np.isfinite(X0)):
            raise InputError("--state", "expected six finite numbers")
        _check_samples(args.duration_s, args.step_s)
        ap = cw.free_drift(n, X0, args.duration_s, args.step_s)
    try:
        epoch0 = parse_epoch_ns(args.epoch)
    except ValueError as err:
        raise InputError("--epoch", str(err)) from err
    end_ns = epoch0 + round(float(ap.t_s[-1]) * 1e9)
    if end_ns > INT64_NS[1]:               # a file written here must read back
        raise InputError("--epoch", f"{args.epoch} plus the profile's {ap.t_s[-1]:.1f} s ends "
                         "past 2262-04-11T23:47:16, the last epoch int64 nanoseconds since "
                         "1970 hold; nothing written")
    comments = [f"rpoemu gen {args.profile}: Clohessy-Wiltshire, mean motion n = {n:.9g} rad/s",
                f"frame RTN of the target (x radial, y along-track, z normal); "
                f"thrust delta-v the CW equations demand: {ap.delta_v_m_s:.6g} m/s"]
    out = Path(args.out)
    if out.suffix.lower() == ".csv":
        write_csv(out, ap.t_s, ap.r_m, ap.v_m_s, ap.q_LB, comments)
        return [f"wrote {out} ({ap.t_s.size} samples, {ap.t_s[-1]:.1f} s)"]
    if out.suffix.lower() != ".oem":
        raise InputError("--out", "must end in .oem or .csv")
    aem = Path(args.attitude_out) if args.attitude_out else out.with_suffix(".aem")
    write_oem(out, epoch0, ap.t_s, ap.r_m, ap.v_m_s, comments)
    write_aem(aem, epoch0, ap.t_s, ap.q_LB)
    return [f"wrote {out} and {aem} ({ap.t_s.size} samples, {ap.t_s[-1]:.1f} s, "
            f"delta-v {ap.delta_v_m_s:.4g} m/s)"]
