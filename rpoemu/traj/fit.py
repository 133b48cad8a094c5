"""``rpoemu check --fit``: a lab mapping under which a trajectory fits the floor and the
platform, when the session's does not: another choice of lab axes (any right-handed signed
permutation of R, T, N), keeping the session's origin (where the target mock-up stands)
when the path fits around it, else an origin that centres the path on the floor; the scales,
the floor and the origin's height stay the session's. Candidates are ordered by how far the
path moves vertically (the platform's stroke is small), then those that keep the origin,
then by how many axes change; each is checked by the full preflight: the first feasible one
is the proposal."""

from __future__ import annotations

from itertools import permutations, product

import msgspec
import numpy as np

from rpoemu.rig import RigConfig
from rpoemu.session_config import Lab, SessionConfig, axis_matrix
from rpoemu.traj.types import RelativeTrajectory


def _axes_choices() -> list[list[str]]:
    out = []
    for perm in permutations("RTN"):
        for signs in product("+-", repeat=3):
            axes = [s + a for s, a in zip(signs, perm, strict=True)]
            if np.linalg.det(axis_matrix(axes)) > 0:
                out.append(axes)
    return out


def candidates(traj: RelativeTrajectory, lab: Lab) -> list[Lab]:
    """Every right-handed axes choice whose path fits the floor's extent, its origin
    centring the path; most promising first."""
    r = traj.states.r_CT_L_m * lab.distance_scale
    (x0, x1), (y0, y1) = lab.floor_x_m, lab.floor_y_m
    found = []
    for axes in _axes_choices():
        p = r @ axis_matrix(axes).T
        lo, hi = p.min(axis=0), p.max(axis=0)
        if hi[0] - lo[0] > x1 - x0 or hi[1] - lo[1] > y1 - y0:
            continue
        ox, oy = lab.origin_m[0], lab.origin_m[1]
        stays = x0 <= ox + lo[0] and ox + hi[0] <= x1 and y0 <= oy + lo[1] and oy + hi[1] <= y1
        if not stays:                  # the target mock-up moves: the path centred instead
            ox = round(float((x0 + x1) / 2 - (lo[0] + hi[0]) / 2), 3)
            oy = round(float((y0 + y1) / 2 - (lo[1] + hi[1]) / 2), 3)
        changed = sum(a != b for a, b in zip(axes, lab.axes, strict=True))
        found.append(((float(hi[2] - lo[2]), not stays, changed),
                      msgspec.structs.replace(lab, axes=axes, origin_m=[ox, oy, lab.origin_m[2]])))
    return [c for _, c in sorted(found, key=lambda f: f[0])]


def propose_lab(traj: RelativeTrajectory, rig: RigConfig, session: SessionConfig
                ) -> tuple[Lab | None, str]:
    """The first candidate the preflight finds feasible, or None and why none is."""
    from rpoemu.traj.preflight import preflight

    tried = candidates(traj, session.lab)
    if not tried:
        r = traj.states.r_CT_L_m * session.lab.distance_scale
        span = float(np.max(np.ptp(r, axis=0)))
        return None, (f"the path spans {span:.3g} m in the lab at distance_scale "
                      f"{session.lab.distance_scale:g}, more than the floor in every "
                      "orientation: lower distance_scale")
    last = ""
    for lab in tried:
        report, _ = preflight(traj, rig, msgspec.structs.replace(session, lab=lab))
        if report.feasible:
            return lab, f"feasible with axes {lab.axes} ({len(tried)} orientations fit the floor)"
        fv = report.first_violation or {}
        last = f"{fv.get('constraint', '?')} at t = {fv.get('t_s', 0):.3f} s"
    return None, (f"{len(tried)} orientations fit the floor, none passes the preflight (the "
                  f"last: {last}): lower distance_scale or slow it down (time_scale)")


def lab_table(lab: Lab) -> str:
    """The ``[lab]`` table to paste into the session file."""
    def num(v: float) -> str:
        return f"{v:.6g}" if "." in f"{v:.6g}" or "e" in f"{v:.6g}" else f"{v:.6g}.0"

    def vec(vs) -> str:
        return "[" + ", ".join(num(v) for v in vs) + "]"

    axes = ", ".join(f'"{a}"' for a in lab.axes)
    return (f"[lab]\ndistance_scale = {num(lab.distance_scale)}\n"
            f"time_scale = {num(lab.time_scale)}\naxes = [{axes}]\n"
            f"origin_m = {vec(lab.origin_m)}\nfloor_x_m = {vec(lab.floor_x_m)}\n"
            f"floor_y_m = {vec(lab.floor_y_m)}\n")
