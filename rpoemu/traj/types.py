"""Nouns of the trajectory pipeline: relative states and attitudes, SI, frames in names.

Frame L is the target's local orbital frame RTN (Hill): x radial (away from the Earth),
y along-track (V-bar), z orbit normal (H-bar). B is the chaser's body frame.
Quaternions are scalar-first [w, x, y, z]; q_LB rotates B components into L:
v_L = R(q_LB) v_B.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Interpolation:
    """How samples of one segment are interpolated (as the file declares it)."""

    method: str = "LAGRANGE"   # LAGRANGE | HERMITE | LINEAR (positions); SLERP for attitude
    degree: int = 5


@dataclass
class StateSeries:
    """Chaser position (and velocity, when given) relative to the target, in L."""

    t_s: np.ndarray              # (N,) seconds from the first epoch, increasing; an epoch
    #                              two segments share (an impulsive manoeuvre) appears twice
    r_CT_L_m: np.ndarray         # (N, 3)
    v_CT_L_m_s: np.ndarray | None = None
    segments: list[tuple[int, int, Interpolation]] = field(default_factory=list)
    """(first index, end index exclusive, interpolation) per segment."""
    source: str = ""
    epoch0_ns: int = 0           # absolute epoch of t = 0 (ns since 1970, file time scale)
    impulses: list[tuple[float, float]] = field(default_factory=list)
    """(t_s, |delta v| m/s) at each epoch two segments share: the velocity jumps there."""


@dataclass
class AttitudeSeries:
    """Chaser attitude q_LB over time."""

    t_s: np.ndarray              # (N,)
    q_LB: np.ndarray             # (N, 4) scalar-first, unit norm
    source: str = ""
    epoch0_ns: int = 0


@dataclass
class RelativeTrajectory:
    """What the readers deliver: states, and an attitude (constant identity when absent)."""

    states: StateSeries
    attitude: AttitudeSeries | None = None
    defaults: list[str] = field(default_factory=list)
    """What the files left to a default that changes what is emulated, in words (the
    interpolation, the attitude held): said by the preflight, kept in the log."""

    @property
    def duration_s(self) -> float:
        return float(self.states.t_s[-1] - self.states.t_s[0])
