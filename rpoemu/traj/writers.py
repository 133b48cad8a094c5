"""Write relative trajectories as CCSDS OEM 2.0 + AEM 2.0 (KVN) or as CSV.

The OEM is relative: REF_FRAME = RTN with the target as CENTER_NAME (km, km/s); the AEM gives
q_LB from RTN (frame A) to the chaser body (frame B), scalar last.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rpoemu.traj.epochs import format_epoch


def write_oem(path: Path, epoch0_ns: int, t: np.ndarray, r_m: np.ndarray, v_m_s: np.ndarray,
              comments: list[str], chaser: str = "CHASER", target: str = "TARGET") -> None:
    ep = [format_epoch(epoch0_ns + round(x * 1e9)) for x in t]
    head = ["CCSDS_OEM_VERS = 2.0", "CREATION_DATE = " + format_epoch(epoch0_ns),
            "ORIGINATOR = RPOEMU", "META_START", f"OBJECT_NAME = {chaser}",
            "OBJECT_ID = 2026-000A", f"CENTER_NAME = {target}", "REF_FRAME = RTN",
            "TIME_SYSTEM = UTC", f"START_TIME = {ep[0]}", f"STOP_TIME = {ep[-1]}",
            "INTERPOLATION = LAGRANGE", "INTERPOLATION_DEGREE = 5", "META_STOP"]
    rows = [f"{e} {r[0] / 1e3:.9f} {r[1] / 1e3:.9f} {r[2] / 1e3:.9f} "
            f"{v[0] / 1e3:.12f} {v[1] / 1e3:.12f} {v[2] / 1e3:.12f}"
            for e, r, v in zip(ep, r_m, v_m_s, strict=True)]
    text = [head[0], *[f"COMMENT {c}" for c in comments], *head[1:], *rows]
    path.write_text("\n".join(text) + "\n")


def write_aem(path: Path, epoch0_ns: int, t: np.ndarray, q_LB: np.ndarray,
              chaser: str = "CHASER") -> None:
    ep = [format_epoch(epoch0_ns + round(x * 1e9)) for x in t]
    text = ["CCSDS_AEM_VERS = 2.0", "CREATION_DATE = " + format_epoch(epoch0_ns),
            "ORIGINATOR = RPOEMU", "META_START", f"OBJECT_NAME = {chaser}",
            "OBJECT_ID = 2026-000A", "REF_FRAME_A = RTN", "REF_FRAME_B = SC_BODY_1",
            "TIME_SYSTEM = UTC", f"START_TIME = {ep[0]}", f"STOP_TIME = {ep[-1]}",
            "ATTITUDE_TYPE = QUATERNION", "META_STOP", "DATA_START",
            *[f"{e} {q[1]:.12f} {q[2]:.12f} {q[3]:.12f} {q[0]:.12f}"
              for e, q in zip(ep, q_LB, strict=True)], "DATA_STOP"]
    path.write_text("\n".join(text) + "\n")


def write_csv(path: Path, t: np.ndarray, r_m: np.ndarray, v_m_s: np.ndarray, q_LB: np.ndarray,
              comments: list[str]) -> None:
    lines = [f"# {c}" for c in comments]
    lines.append("t_s,x_m,y_m,z_m,vx_m_s,vy_m_s,vz_m_s,qw,qx,qy,qz")
    for k in range(t.size):
        lines.append(",".join(f"{x:.9g}" for x in (t[k], *r_m[k], *v_m_s[k], *q_LB[k])))
    path.write_text("\n".join(lines) + "\n")
