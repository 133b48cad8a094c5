"""Read a session log with rpoemu's Python API: its provenance, a table, the analysis.

Usage: .venv/bin/python examples/analyze_log.py [LOG]   (default: out/demo/session.mcap,
written by `make demo`)
"""

from __future__ import annotations

import sys

import numpy as np

import rpoemu.log


def main(path: str) -> None:
    log = rpoemu.log.open(path)
    prov = log.provenance
    print(f"{path}: rig {prov.rig_name!r}, rpoemu {prov.metadata.get('rpoemu_version')}, "
          f"{prov.metadata.get('clock')} on {prov.metadata.get('backend')}")
    # one channel as columns: stamps in integer nanoseconds, vectors as (n, k) arrays
    plate = log.table("rpoemu.PlatformState", ("pose_m_rad", "leg_forces_N"))
    t_s = plate["stamp_ns"] * 1e-9
    print(f"  {len(t_s)} plate states over {t_s[-1] - t_s[0]:.1f} s; leg force max "
          f"{np.abs(plate['leg_forces_N']).max():.1f} N")
    # the analysis: the same numbers `rpoemu analyze --json` prints
    r = rpoemu.log.analyze(path)
    orbit = r["fidelity"].get("orbit", {})
    if orbit:
        print(f"  emulation error in orbit: position RMS {orbit['position_m']['rms'] * 1e3:.4g} "
              f"mm, max {orbit['position_m']['max'] * 1e3:.4g} mm at t = "
              f"{orbit['position_m']['t_max_s']:.2f} s")
    # the tracking table (what `rpoemu export` writes as aligned.platform): a pyarrow Table
    track, unmatched = rpoemu.log.tracking(path, "platform")
    err = np.abs(track.column("error_z_m").to_numpy())
    print(f"  {track.num_rows} aligned plate samples ({unmatched['states_without_reference']} "
          f"without a reference); |z error| max {err.max() * 1e6:.3g} um")
    d = r.get("docking")
    if d and d["contact"]:
        print(f"  {d['verdict']}: closing {d['closing_rate_m_s']:.4g} m/s, lateral "
              f"misalignment {d['lateral_misalignment_m'] * 1e3:.3g} mm")
    elif d:
        print(f"  {d['verdict']}")             # no contact (closest approach X m at t = T s)
    print(f"  session {r['end']['state']}: {r['end']['reason']}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "out/demo/session.mcap")
