"""Session configuration (TOML, next to the rig file): how a trajectory maps into the lab, how
it is split between base and platform, and the docking geometry the analysis judges.
Validated like the rig file (file, key, line)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import msgspec

from rpoemu.config_io import Strict, convert_toml, find_line, plausible, read_config_text
from rpoemu.errors import ConfigError
from rpoemu.rig import ControlRate, PlantRate  # the rates' ranges: one declaration

if TYPE_CHECKING:
    import numpy as np

LabLength = Annotated[float, plausible(-100.0, 100.0)]
"""A place in the lab: within 100 m of its origin (ex. a 7 m x 10 m floor; a hangar's 50 m)."""
Pair = Annotated[list[LabLength], msgspec.Meta(min_length=2, max_length=2)]
AXIS = r"^[+-](R|T|N)$"
_AXIS = {"R": 0, "T": 1, "N": 2}


def axis_matrix(axes: list[str]) -> np.ndarray:
    """A (3x3) with v_lab = A v_RTN for axes like ["+T", "+R", "-N"] (:class:`Lab`)."""
    import numpy as np  # here: loading a session needs no numpy until it is checked

    A = np.zeros((3, 3))
    for row, a in enumerate(axes):
        A[row, _AXIS[a[1]]] = 1.0 if a[0] == "+" else -1.0
    return A


class Lab(Strict):
    """Similitude: lab length = distance_scale x orbit length, lab time = time_scale x orbit
    time; so velocities scale by distance_scale/time_scale and accelerations by
    distance_scale/time_scale^2, angles not at all, angular rates by 1/time_scale. Gravity on
    the platform is 1 g whatever the scales (the emulated spacecraft feel none)."""

    distance_scale: Annotated[float, plausible(1e-6, 10.0)]
    """ex. 0.2; a 100 km approach in a 10 cm lab to a 10:1 close-up of a docking port."""
    time_scale: Annotated[float, plausible(0.01, 100.0)]
    """ex. 1 (real time); 100x slower to 100x faster."""
    axes: Annotated[list[Annotated[str, msgspec.Meta(pattern=AXIS)]],
                    msgspec.Meta(min_length=3, max_length=3)]
    """Lab x, y, z as signed RTN axes, e.g. ["+T", "+R", "-N"]; must be right-handed."""
    origin_m: Annotated[list[LabLength], msgspec.Meta(min_length=3, max_length=3)]
    """Lab position of the target point; z is the height above the platform base frame."""
    floor_x_m: Pair
    floor_y_m: Pair
    """Floor area the base centre of mass may use (the base's footprint is added)."""


class Split(Strict):
    """The base's limits: ex. 0.3 m/s, 0.3 m/s^2, 1 m/s^3 (yaw alike, in rad); a lab's from
    a crawl (0.1 mm/s) to a vehicle's (10 m/s, 5 g, 500 m/s^3)."""

    replan_rate_Hz: ControlRate                                        # ex. 100
    """ruckig replans the base path at this rate and is sampled at the control rate."""
    lookahead_s: Annotated[float, plausible(1e-3, 100.0)]              # ex. 0.5
    base_smoothing_s: Annotated[float, plausible(0.0, 100.0)]          # ex. 1
    """Zero-phase moving-average width applied to the base's target (fast motion stays on
    the platform); 0 turns it off."""
    base_max_velocity_m_s: Annotated[float, plausible(1e-4, 10.0)]
    base_max_acceleration_m_s2: Annotated[float, plausible(1e-4, 50.0)]
    base_max_jerk_m_s3: Annotated[float, plausible(1e-4, 500.0)]
    base_max_yaw_rate_rad_s: Annotated[float, plausible(1e-4, 20.0)]
    base_max_yaw_acceleration_rad_s2: Annotated[float, plausible(1e-4, 100.0)]
    base_max_yaw_jerk_rad_s3: Annotated[float, plausible(1e-4, 500.0)]
    singularity_check_every: Annotated[int, plausible(1, 1000)] = 10
    """The leg Jacobian's smallest singular value is checked on every n-th sample."""
    control_rate_Hz: ControlRate | None = None
    """Omitted: the rig's, what its hardware runs (``with_control_rate``: the CAN backend's
    [can] rate_Hz, the simulated plant's [base_controller] rate_Hz), so that the same files
    run on either backend; given, it must suit the backend (the CAN check says so)."""


class Sim(Strict):
    plant_rate_Hz: PlantRate
    """Integration rate of the simulated backend for this session (overrides the rig's). With
    the dynamic base controller (voltage held per period) the control rate is enough: the
    Eq. 39-40 run gives the same errors to 9 digits at 1 kHz and 8 kHz (docs/benchmarks.md)."""


class Control(Strict):
    """Which controllers run the session, by name (rpoemu/control: the registry);
    ``rpoemu run --base-controller NAME`` overrides ``base``."""

    base: str = "dynamic"
    platform: str = "computed_torque"


Vector3 = Annotated[list[Annotated[float, plausible(-100.0, 100.0)]],
                    msgspec.Meta(min_length=3, max_length=3)]
"""A port's position in its frame (orbit m: the ISS's ports lie within about 50 m of its
centre; ex. 0) or a direction (normalised: ex. unit vectors; 100 is a typo's size)."""


def _zero() -> list[float]:
    return [0.0, 0.0, 0.0]


class Docking(Strict):
    """The docking geometry the analysis' verdict judges at first contact
    (``rpoemu/log/docking.py``), in orbit metres. The target frame is RTN centred on the
    target point (the lab's ``origin_m``; the target holds its attitude in RTN); the chaser
    frame is its body (the plate's axes, as the trajectory's attitude gives them). An axis is
    the port's outward normal, ``up`` its roll reference (perpendicular to it)."""

    contact_distance_m: Annotated[float, plausible(0.001, 10.0)] = 0.15
    """The ports are in contact from this distance on (centre to centre). Above the IDSS
    lateral misalignment limit (0.10 m) with margin, so that an approach up to 0.15 m off
    the axis still makes contact and is judged on its misalignment instead of reading
    "no contact"; small enough that contact comes within 1.5-3 s of the ports meeting at
    IDSS closing rates (0.05-0.10 m/s)."""
    target_port_m: Vector3 = msgspec.field(default_factory=_zero)
    target_port_axis: Vector3 | None = None
    """Omitted: the signed RTN axis nearest the direction from the target port to the
    chaser's port at the first state analysed (the port faces the approaching chaser: -T for
    ``rpoemu gen vbar``, -R for ``gen rbar``)."""
    target_port_up: Vector3 | None = None
    """Omitted: +N (+R when the axis is along N); given, it needs target_port_axis."""
    chaser_port_m: Vector3 = msgspec.field(default_factory=_zero)
    chaser_port_axis: Vector3 = msgspec.field(default_factory=lambda: [0.0, 1.0, 0.0])
    """Body +y: the docking axis ``rpoemu gen`` points at the target."""
    chaser_port_up: Vector3 = msgspec.field(default_factory=lambda: [0.0, 0.0, 1.0])
    """Body +z: along the orbit normal, as ``rpoemu gen`` points it."""


class SessionConfig(Strict):
    lab: Lab
    split: Split
    sim: Sim | None = None
    control: Control = msgspec.field(default_factory=Control)
    docking: Docking = msgspec.field(default_factory=Docking)


def parse_session(text: str, path: str | Path = "<string>", *,
                  controllers_known: bool = True) -> SessionConfig:
    """``controllers_known``: the controllers it names must be installed here (a session to
    run; not a log's, which may name a lab's plugin this machine lacks).
    :raises ~rpoemu.errors.ConfigError: on a syntax, schema or consistency error"""
    path = str(path)
    cfg = convert_toml(text, path, SessionConfig)
    axes = [a[1] for a in cfg.lab.axes]
    if sorted(axes) != ["N", "R", "T"]:
        raise ConfigError(path, "must name each of R, T, N once", key="lab.axes",
                          line=find_line(text, "lab.axes"))
    import numpy as np

    if np.linalg.det(axis_matrix(cfg.lab.axes)) < 0:
        raise ConfigError(path, "is left-handed (a mirror image); flip one sign",
                          key="lab.axes", line=find_line(text, "lab.axes"))
    for key in ("floor_x_m", "floor_y_m"):
        lo, hi = getattr(cfg.lab, key)
        if not lo < hi:
            raise ConfigError(path, "needs [min, max] with min < max", key=f"lab.{key}",
                              line=find_line(text, f"lab.{key}"))
    if cfg.split.control_rate_Hz is not None:
        _check_replan(cfg, path, text, "control_rate_Hz")
    _check_docking(cfg.docking, path, text)
    if not controllers_known:
        return cfg
    from rpoemu.control import base_controllers, platform_controllers

    for key, known in (("base", base_controllers()), ("platform", platform_controllers())):
        if getattr(cfg.control, key) not in known:
            raise ConfigError(path, f"{getattr(cfg.control, key)!r}: no such controller; "
                              f"known: {', '.join(known)}", key=f"control.{key}",
                              line=find_line(text, f"control.{key}"))
    return cfg


PERPENDICULAR_COS = 1e-6
"""A port's up and axis whose angle's cosine is at most this are perpendicular."""


def _check_docking(d: Docking, path: str, text: str) -> None:
    import numpy as np

    def fail(key: str, reason: str) -> None:
        raise ConfigError(path, reason, key=f"docking.{key}",
                          line=find_line(text, f"docking.{key}"))

    for key in ("target_port_axis", "target_port_up", "chaser_port_axis", "chaser_port_up"):
        v = getattr(d, key)              # finite and in range: msgspec checked (Vector3)
        if v is not None and not np.any(v):
            fail(key, "must not be zero (a direction)")
    if d.target_port_up is not None and d.target_port_axis is None:
        fail("target_port_up", "needs target_port_axis (the axis it is perpendicular to)")
    for side in ("target", "chaser"):
        axis, up = getattr(d, f"{side}_port_axis"), getattr(d, f"{side}_port_up")
        if axis is None or up is None:
            continue
        cos = float(np.dot(axis, up) / np.linalg.norm(axis) / np.linalg.norm(up))
        if abs(cos) > PERPENDICULAR_COS:
            fail(f"{side}_port_up", f"must be perpendicular to {side}_port_axis (they make "
                 f"{np.degrees(np.arccos(np.clip(cos, -1, 1))):.6g} deg)")


def _check_replan(cfg: SessionConfig, path: str, text: str, whose: str) -> None:
    ratio = cfg.split.control_rate_Hz / cfg.split.replan_rate_Hz
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise ConfigError(path, f"{whose} ({cfg.split.control_rate_Hz:g} Hz) must be an integer "
                          "multiple of it", key="split.replan_rate_Hz",
                          line=find_line(text, "split.replan_rate_Hz"))


def with_control_rate(cfg: SessionConfig, rate_Hz: float, path: str | Path = "<string>",
                      whose: str = "the rig's control rate") -> SessionConfig:
    """The session at ``rate_Hz`` when it gives none itself (else as it is).
    :raises ConfigError: the replan rate does not divide that rate"""
    if cfg.split.control_rate_Hz is not None:
        return cfg
    out = msgspec.structs.replace(cfg, split=msgspec.structs.replace(cfg.split,
                                                                     control_rate_Hz=rate_Hz))
    text = Path(path).read_text() if Path(path).is_file() else ""
    _check_replan(out, str(path), text, whose)
    return out


def load_session(path: str | Path) -> SessionConfig:
    return parse_session(read_config_text(path), path)


def default_session_path() -> Path:
    return Path(__file__).resolve().parent / "data" / "session.toml"   # package data
