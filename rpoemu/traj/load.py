"""Combine trajectory files into one relative trajectory, and sample it on a time grid."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rpoemu.errors import TrajectoryError
from rpoemu.model.rotations import matrix_to_quat, quat_to_matrix
from rpoemu.traj.formats import read_file
from rpoemu.traj.frames import relative_state
from rpoemu.traj.interpolate import hermite, lagrange, linear, slerp
from rpoemu.traj.segments import impulses_of
from rpoemu.traj.types import AttitudeSeries, RelativeTrajectory, StateSeries


def sample_positions(s: StateSeries, tq: np.ndarray) -> np.ndarray:
    """Positions at tq (inside [t0, tN]) by each segment's declared interpolation; between
    segments (a bridgeable gap, see :mod:`rpoemu.traj.segments`) linearly. At an epoch two
    segments share, the later one's (segments taken last to first)."""
    out = np.empty((tq.size, 3))
    done = np.zeros(tq.size, dtype=bool)
    for a, b, interp in reversed(s.segments):
        t, r = s.t_s[a:b], s.r_CT_L_m[a:b]
        m = (tq >= t[0]) & (tq <= t[-1]) & ~done
        if not m.any():
            continue
        if interp.method == "HERMITE" and s.v_CT_L_m_s is not None:
            out[m] = hermite(t, r, s.v_CT_L_m_s[a:b], tq[m])
        elif interp.method == "LINEAR":
            out[m] = linear(t, r, tq[m])
        else:
            out[m] = lagrange(t, r, tq[m], interp.degree)
        done |= m
    if not done.all():
        out[~done] = linear(s.t_s, s.r_CT_L_m, tq[~done])
    return out


def sample_attitude(a: AttitudeSeries | None, tq: np.ndarray) -> np.ndarray:
    if a is None:
        return np.tile([1.0, 0.0, 0.0, 0.0], (tq.size, 1))
    return slerp(a.t_s, a.q_LB, tq)


def _absolute_times(t: np.ndarray, epoch0_ns: int, ref_ns: int) -> np.ndarray:
    return t + (epoch0_ns - ref_ns) * 1e-9


def load_trajectory(path: str | Path, attitude: str | Path | None = None,
                    target: str | Path | None = None, fmt: str | None = None
                    ) -> RelativeTrajectory:
    """Read a trajectory (CSV, relative OEM, or absolute chaser OEM with ``target``) and an
    optional AEM; everything relative to the target, in RTN, time from the first sample.

    :raises ~rpoemu.errors.TrajectoryError: naming the file, line and field
    """
    f = read_file(path, fmt)
    p = str(path)
    if f.states is None and f.absolute is None:
        raise TrajectoryError(p, "holds attitude only; give it with --attitude")
    lof, notes = None, [f"{p}: {n}" for n in f.defaults]
    if f.absolute is not None:
        if target is None:
            raise TrajectoryError(p, f"is an absolute ephemeris ({f.absolute.frame}); give the "
                                  "target's OEM with --target to make it relative")
        tf = read_file(target, "oem")
        if tf.absolute is None:
            raise TrajectoryError(str(target), "the target OEM must be absolute (inertial)")
        notes += [f"{target}: {n}" for n in tf.defaults]
        if tf.time_system != f.time_system:
            raise TrajectoryError(str(target), f"time system {tf.time_system} differs from "
                                  f"{f.time_system} of {p}", key="TIME_SYSTEM")
        if (tf.absolute.frame, tf.absolute.center) != (f.absolute.frame, f.absolute.center):
            raise TrajectoryError(str(target), "frame or centre differs from the chaser's",
                                  key="REF_FRAME")
        c, tt = f.absolute, tf.absolute
        tc = _absolute_times(c.t_s, c.epoch0_ns, tt.epoch0_ns)
        if tc[0] < tt.t_s[0] - 1e-9 or tc[-1] > tt.t_s[-1] + 1e-9:
            raise TrajectoryError(str(target), "does not cover the chaser's time span")
        ts = StateSeries(tt.t_s, tt.r_I_m, tt.v_I_m_s, tt.segments)
        r_t = sample_positions(ts, tc)
        vs = StateSeries(tt.t_s, tt.v_I_m_s, None, tt.segments)
        v_t = sample_positions(vs, tc)
        rho, rho_dot, C = relative_state(r_t, v_t, c.r_I_m, c.v_I_m_s)
        states = StateSeries(c.t_s, rho, rho_dot, c.segments, source=p, epoch0_ns=c.epoch0_ns,
                             impulses=impulses_of(path, c.t_s, rho, rho_dot))
        lof = (c.t_s, C)
    else:
        states = f.states
    att = f.attitude
    if attitude is not None:
        af = read_file(attitude, "aem")
        if af.attitude is None:
            raise TrajectoryError(str(attitude), "holds no attitude")
        if states.epoch0_ns and af.time_system != f.time_system:
            raise TrajectoryError(str(attitude), f"time system {af.time_system} differs from "
                                  f"{f.time_system} of {p}", key="TIME_SYSTEM")
        a = af.attitude
        ta = _absolute_times(a.t_s, a.epoch0_ns, states.epoch0_ns) if states.epoch0_ns \
            else a.t_s
        if ta[0] > states.t_s[0] + 1e-6 or ta[-1] < states.t_s[-1] - 1e-6:
            raise TrajectoryError(str(attitude), "does not cover the trajectory's time span")
        q = a.q_LB
        if af.attitude_frame != "RTN":
            if lof is None:
                raise TrajectoryError(str(attitude), f"attitude relative to the inertial frame "
                                      f"{af.attitude_frame} needs absolute OEMs (--target)")
            qi = slerp(ta, q, lof[0])                  # q_IB on the state epochs
            q = matrix_to_quat(lof[1] @ quat_to_matrix(qi))
            ta = lof[0]
        att = AttitudeSeries(ta, q, source=str(attitude))
    if att is None:
        notes.append(f"attitude: held at identity (q_LB = [1, 0, 0, 0]: the chaser's body axes "
                     f"along the target's RTN) for the whole run: {p} gives none and no "
                     "attitude file was given (--attitude FILE.aem)")
    return RelativeTrajectory(states, att, notes)
