"""The docking verdict: the emulated chaser at the end of its approach (the plan's last
moving sample), in the target's orbital frame and units, as a docking system's contact
envelope judges it (e.g. IDSS, ``examples/requirements/idss.toml``).

- docking axis n: the planned line of sight, target -> chaser, at that instant;
- closing rate -v.n and lateral rate |v - (v.n) n| of the emulated relative velocity;
- lateral misalignment |r - (r.n) n| of the emulated relative position;
- attitude: the rotation from the planned to the emulated attitude as a vector in the
  chaser's body axes; roll is its part about the chaser's docking axis (body +y, as
  ``rpoemu gen`` points it), pitch/yaw the part across it (combined); the same split for
  the body rates relative to RTN.
"""

from __future__ import annotations

import math

import numpy as np

from rpoemu.log.frames import LabMap, attitude_error

DOCKING_AXIS_BODY = 1
"""The chaser's docking axis: body +y."""


def docking_verdict(last: tuple, lab: LabMap, axis: int = DOCKING_AXIS_BODY) -> dict:
    """``last``: (stamp_ns, pose, rate, planned pose, planned rate) of the plate, lab units."""
    stamp_ns, pose, rate, ref_pose, _ = last
    pose, rate, ref_pose = (np.asarray(x, float)[None] for x in (pose, rate, ref_pose))
    r = lab.position(pose)[0]
    v = lab.velocity(rate)[0]
    r_plan = lab.position(ref_pose)[0]
    n = r_plan / np.linalg.norm(r_plan)
    v_along = float(v @ n)
    r_along = float(r @ n)
    rot = (attitude_error(ref_pose, pose) @ lab.A)[0]             # body axes of the chaser
    omega = lab.body_rate(pose, rate)[0]
    across = [i for i in range(3) if i != axis]
    deg = math.degrees
    return {"at_s": stamp_ns * 1e-9, "at_orbit_s": stamp_ns * 1e-9 / lab.time_scale,
            "range_m": float(np.linalg.norm(r)),
            "closing_rate_m_s": -v_along,
            "lateral_rate_m_s": float(np.linalg.norm(v - v_along * n)),
            "lateral_misalignment_m": float(np.linalg.norm(r - r_along * n)),
            "roll_misalignment_deg": abs(deg(rot[axis])),
            "pitch_yaw_misalignment_deg": deg(math.hypot(*rot[across])),
            "roll_rate_deg_s": abs(deg(omega[axis])),
            "pitch_yaw_rate_deg_s": deg(math.hypot(*omega[across]))}
