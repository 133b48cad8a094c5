"""CSV trajectories: a header of named columns, one sample per row.

Columns: ``t_s, x_m, y_m, z_m`` (chaser relative to target in the target's RTN frame: x radial
out, y along-track, z orbit normal), optionally ``vx_m_s, vy_m_s, vz_m_s``, and an attitude as
either ``qw, qx, qy, qz`` (q_LB, scalar first) or ``roll_rad, pitch_rad, yaw_rad`` with
R_LB = Rz(yaw) Ry(pitch) Rx(roll) (rotations about the fixed RTN axes x, then y, then z).
Without attitude columns the attitude is constant (identity). Lines starting with ``#`` are
comments. Positions interpolate by cubic Lagrange (Hermite when velocities are given),
attitudes by slerp.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from rpoemu.errors import TrajectoryError
from rpoemu.model.rotations import euler_zyx_to_quat
from rpoemu.traj.formats.base import TrajectoryFile, TrajectoryReader
from rpoemu.traj.types import AttitudeSeries, Interpolation, StateSeries
from rpoemu.traj.validate import check_times, check_unit_quaternions

POSITION = ("t_s", "x_m", "y_m", "z_m")
VELOCITY = ("vx_m_s", "vy_m_s", "vz_m_s")
QUAT = ("qw", "qx", "qy", "qz")
EULER = ("roll_rad", "pitch_rad", "yaw_rad")


class CsvReader(TrajectoryReader):
    name = "csv"

    def read(self, path: Path) -> TrajectoryFile:
        p = str(path)
        try:
            lines = path.read_text(encoding="utf-8").splitlines()
        except (OSError, UnicodeDecodeError) as err:
            raise TrajectoryError(p, f"cannot read: {err}") from err
        rows = [(n, s.strip()) for n, s in enumerate(lines, 1)
                if s.strip() and not s.strip().startswith("#")]
        if not rows:
            raise TrajectoryError(p, "empty file: no header")
        hline, header = rows[0]
        cols = [c.strip() for c in header.split(",")]
        known = set(POSITION + VELOCITY + QUAT + EULER)
        for c in cols:
            if c not in known:
                raise TrajectoryError(p, f"unknown column {c!r}; columns are "
                                      f"{', '.join(POSITION + VELOCITY)} and either "
                                      f"{', '.join(QUAT)} or {', '.join(EULER)}",
                                      line=hline, key=c)
        if len(set(cols)) != len(cols):
            raise TrajectoryError(p, "a column appears twice", line=hline)
        for group in (POSITION,):
            for c in group:
                if c not in cols:
                    raise TrajectoryError(p, f"missing column {c!r}", line=hline, key=c)
        has_v = any(c in cols for c in VELOCITY)
        has_q = any(c in cols for c in QUAT)
        has_e = any(c in cols for c in EULER)
        for flag, group in ((has_v, VELOCITY), (has_q, QUAT), (has_e, EULER)):
            if flag and not all(c in cols for c in group):
                missing = next(c for c in group if c not in cols)
                raise TrajectoryError(p, f"missing column {missing!r} of its group",
                                      line=hline, key=missing)
        if has_q and has_e:
            raise TrajectoryError(p, "give either quaternion or roll/pitch/yaw columns, not both",
                                  line=hline)
        data = np.empty((len(rows) - 1, len(cols)))
        numbers = [n for n, _ in rows[1:]]
        for r, (n, s) in enumerate(rows[1:]):
            fields = [f.strip() for f in s.split(",")]
            if len(fields) != len(cols):
                raise TrajectoryError(p, f"{len(fields)} fields, the header has {len(cols)}",
                                      line=n)
            for c, f in enumerate(fields):
                try:
                    x = float(f)
                except ValueError as err:
                    raise TrajectoryError(p, f"malformed number {f!r}", line=n,
                                          key=cols[c]) from err
                if not math.isfinite(x):
                    raise TrajectoryError(p, f"{f} is not a finite number", line=n, key=cols[c])
                data[r, c] = x
        if data.shape[0] < 2:
            raise TrajectoryError(p, "needs at least two samples", line=hline)
        col = {c: data[:, k] for k, c in enumerate(cols)}
        t = col["t_s"]
        check_times(p, t, numbers, "t_s")
        t = t - t[0]
        r = np.column_stack([col[c] for c in POSITION[1:]])
        v = np.column_stack([col[c] for c in VELOCITY]) if has_v else None
        interp = Interpolation("HERMITE", 3) if has_v else Interpolation("LAGRANGE", 3)
        states = StateSeries(t, r, v, [(0, t.size, interp)], source=p)
        attitude = None
        if has_q:
            q = np.column_stack([col[c] for c in QUAT])
            q = check_unit_quaternions(p, q, numbers)
            attitude = AttitudeSeries(t, q, source=p)
        elif has_e:
            attitude = AttitudeSeries(t, euler_zyx_to_quat(col["roll_rad"], col["pitch_rad"],
                                                           col["yaw_rad"]), source=p)
        notes = [] if has_v else ["interpolation: cubic Lagrange through the positions (the "
                                  "CSV has no velocity columns, with which it is Hermite)"]
        return TrajectoryFile(path, "UTC", states=states, attitude=attitude, defaults=notes)
