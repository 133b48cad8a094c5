"""``rpoemu gen``: write standard approaches from the Clohessy-Wiltshire equations."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from rpoemu.errors import InputError
from rpoemu.traj import cw
from rpoemu.traj.epochs import parse_epoch_ns
from rpoemu.traj.writers import write_aem, write_csv, write_oem

PROFILES = ("vbar", "rbar", "flyaround", "drift")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("profile", choices=PROFILES)
    orbit = p.add_mutually_exclusive_group()
    orbit.add_argument("--altitude-km", type=float, default=400.0,
                       help="circular target orbit altitude (default 400 km)")
    orbit.add_argument("--mean-motion-rad-s", type=float, help="target mean motion n")
    p.add_argument("--start-m", type=float, default=20.0, help="start range (vbar, rbar)")
    p.add_argument("--end-m", type=float, default=0.5, help="final range (vbar, rbar)")
    p.add_argument("--schedule", default="10:0.10,3:0.05,0:0.03",
                   help="closing speed by range: 'above_m:speed_m_s,...' (vbar, rbar)")
    p.add_argument("--holds", default="11:60,3:30", help="hold points 'range_m:seconds,...'")
    p.add_argument("--accel-m-s2", type=float, default=0.005, help="speed changes at this rate")
    p.add_argument("--radius-m", type=float, default=10.0, help="fly-around radius")
    p.add_argument("--angle-deg", type=float, default=90.0, help="fly-around angle")
    p.add_argument("--duration-s", type=float, default=600.0, help="flyaround, drift")
    p.add_argument("--state", default="0,-20,0,0,0.01,0",
                   help="drift initial state 'x,y,z,xd,yd,zd' (m, m/s, RTN)")
    p.add_argument("--step-s", type=float, default=1.0, help="sample spacing in the file")
    p.add_argument("--epoch", default="2026-01-01T00:00:00", help="epoch of the first sample")
    p.add_argument("--out", required=True, help="FILE.oem (an AEM is written beside it) or "
                   "FILE.csv")
    p.add_argument("--attitude-out", help="AEM path (default: the OEM path with .aem)")


def _pairs(text: str, what: str) -> list[tuple[float, float]]:
    try:
        return [(float(a), float(b)) for a, b in (item.split(":") for item in text.split(",")
                                                   if item)]
    except ValueError as err:
        raise InputError(f"--{what}", f"expected 'a:b,c:d', got {text!r}") from err


def generate(args: argparse.Namespace) -> list[str]:
    n = args.mean_motion_rad_s or cw.mean_motion(args.altitude_km * 1e3)
    if args.profile in ("vbar", "rbar"):
        if not args.start_m > args.end_m > 0:
            raise InputError("--start-m", "needs start > end > 0")
        t, s = cw.range_profile(_pairs(args.schedule, "schedule"),
                                dict(_pairs(args.holds, "holds")), args.start_m, args.end_m,
                                args.accel_m_s2, args.step_s)
        ap = cw.straight_line(n, args.profile, t, s)
    elif args.profile == "flyaround":
        ap = cw.fly_around(n, args.radius_m, math.radians(args.angle_deg), args.duration_s,
                           args.step_s)
    else:
        try:
            X0 = np.array([float(x) for x in args.state.split(",")])
        except ValueError as err:
            raise InputError("--state", f"expected six numbers, got {args.state!r}") from err
        if X0.size != 6:
            raise InputError("--state", "expected six numbers")
        ap = cw.free_drift(n, X0, args.duration_s, args.step_s)
    try:
        epoch0 = parse_epoch_ns(args.epoch)
    except ValueError as err:
        raise InputError("--epoch", str(err)) from err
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
