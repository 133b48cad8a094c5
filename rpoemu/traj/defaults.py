"""The defaults a session's plan was made with that change what is emulated, in words: the
preflight says them (``rpoemu check``, ``rpoemu run``; ``defaults`` in their JSON) and the log
keeps them (``emulation_defaults``, shown by ``rpoemu log info`` and in analyze's
provenance), so that a held attitude or a rate taken from the rig is never silent.

What counts: what the trajectory files leave out (the attitude, held; the interpolation),
the control rate the session leaves to the rig, the simulated plant's rate, the controllers'
models when the rig gives none of its own (they then know the plant exactly), gravity, and
the controllers the session leaves to [control]'s defaults.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

from rpoemu.rig import RigConfig
from rpoemu.session_config import Control
from rpoemu.traj.types import RelativeTrajectory

METADATA_KEY = "emulation_defaults"
"""The log's metadata key: the defaults joined by SEPARATOR (which none of them holds)."""
SEPARATOR = "; "


def _keys(path: str | Path) -> dict:
    """The TOML file's tables and keys as written (it was validated already)."""
    return tomllib.loads(Path(path).read_text(encoding="utf-8"))


def emulation_defaults(traj: RelativeTrajectory, rig: RigConfig, rig_path: str | Path,
                       session_path: str | Path, *,
                       control_rate: tuple[float, str] | None = None,
                       plant_rate: tuple[float, str] | None = None,
                       base_controller_given: bool = False) -> list[str]:
    """Each default in words. ``control_rate``: (Hz, whose) when the session gave none;
    ``plant_rate``: (Hz, whose) when neither ``--plant-rate`` nor the session's [sim] did
    (the simulated plant only)."""
    out = list(traj.defaults)
    if control_rate is not None:
        out.append(f"control rate: {control_rate[0]:g} Hz, {control_rate[1]} (the session's "
                   "[split] gives no control_rate_Hz)")
    if plant_rate is not None:
        out.append(f"plant rate: {plant_rate[0]:g} Hz, {plant_rate[1]} (no --plant-rate, the "
                   "session has no [sim])")
    platform = rig.platform is not None
    for table, part, present in (("base_model", "base", True),
                                 ("platform_model", "platform", platform)):
        if present and getattr(rig, table) is None:
            out.append(f"the controllers' model of the {part}: the plant's own values (the rig "
                       f"has no [{table}]): they know the plant exactly")
    written = _keys(rig_path)
    if "gravity_m_s2" not in written.get("simulation", {}):
        out.append(f"gravity: {rig.simulation.gravity_m_s2:g} m/s^2, standard gravity (the "
                   "rig's [simulation] gives no gravity_m_s2)")
    control = _keys(session_path).get("control", {})
    left = [(k, getattr(Control(), k)) for k, used in (("base", not base_controller_given),
                                                       ("platform", platform))
            if used and k not in control]
    if left:
        out.append("controllers: " + ", ".join(f"{k} {v!r}" for k, v in left)
                   + ", the defaults (the session's [control] names none)")
    return out
