"""Plain values that flow between reference, base controllers and the plant or drives.

These are the in-process form; the bus messages of the session issue wrap the same fields.
They are values: nothing changes one after it is built. They are not frozen dataclasses
because a frozen one costs ~0.2 us more to build (``object.__setattr__`` per field), and a
session builds eight of them per control period.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np


class WheelMode(IntEnum):
    """How the six wheel motors are commanded."""

    VOLTAGE = 0   # MT: PWM duty, expressed as a winding voltage (V)
    VELOCITY = 1  # MV: wheel speed (rad/s), tracked by each motor's own servo
    DISABLED = 2  # drive off, windings open: no current, no torque (the paper's "no input")


@dataclass(slots=True)
class BaseReference:
    """Reference output Y_r = [x_m, y_m, psi_rad] and its first two derivatives (Eq. 25)."""

    Y_r: np.ndarray
    Yd_r: np.ndarray
    Ydd_r: np.ndarray


@dataclass(slots=True)
class BaseMeasurement:
    """What the controller reads: the 12 coordinates and their rates (encoders + pose)."""

    q: np.ndarray
    qd: np.ndarray


@dataclass(slots=True)
class WheelCommand:
    """One command per wheel motor, in volts (VOLTAGE) or wheel rad/s (VELOCITY)."""

    mode: WheelMode
    values: np.ndarray


def wrap_angle(a: float | np.ndarray) -> float | np.ndarray:
    """Wrap to (-pi, pi]: heading errors must not jump by 2 pi."""
    return np.pi - np.mod(np.pi - np.asarray(a), 2.0 * np.pi)


def output_error(ref: BaseReference, meas: BaseMeasurement) -> tuple[np.ndarray, np.ndarray]:
    """e = Y_r - Y and edot = Ydot_r - Ydot (Eq. 25), heading wrapped."""
    e = ref.Y_r - meas.q[:3]
    e[2] = wrap_angle(e[2])
    return e, ref.Yd_r - meas.qd[:3]


class LegMode(IntEnum):
    """How the six leg actuators are commanded."""

    CURRENT = 0   # drive current per leg (A); force = K_f i within current and voltage limits
    LOCKED = 1    # brakes on: each leg a spring of stiffness ``values`` (N/m) at its lock length


@dataclass(slots=True)
class ReferenceWindow:
    """A reference window's samples as (n, 3) or (n, 6) arrays, row i for the window's
    i-th period: converted once per window, not once per sample."""

    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray


@dataclass(slots=True)
class PlatformReference:
    """Top-plate reference q_m = [X, Y, Z, th1, th2, th3] (inertial) and derivatives."""

    q_m: np.ndarray
    qd_m: np.ndarray
    qdd_m: np.ndarray


@dataclass(slots=True)
class PlatformMeasurement:
    """Top-plate state and the base plate's [x, y, psi] and its rates."""

    q_m: np.ndarray
    qd_m: np.ndarray
    q_b: np.ndarray
    qd_b: np.ndarray


@dataclass(slots=True)
class LegCommand:
    mode: LegMode
    values: np.ndarray
