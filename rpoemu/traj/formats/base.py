"""The trajectory-reader seam: one small ABC; one module per format."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rpoemu.traj.types import AttitudeSeries, StateSeries


@dataclass
class AbsoluteStates:
    """An ephemeris in an inertial frame (m, m/s), before it is made relative."""

    t_s: np.ndarray
    r_I_m: np.ndarray
    v_I_m_s: np.ndarray
    frame: str
    center: str
    segments: list
    epoch0_ns: int
    source: str


@dataclass
class TrajectoryFile:
    """What one file holds; exactly one of the three is set."""

    path: Path
    time_system: str
    states: StateSeries | None = None          # relative, in L (RTN)
    absolute: AbsoluteStates | None = None     # inertial, needs a second file to be relative
    attitude: AttitudeSeries | None = None     # q_AB with A = attitude_frame
    attitude_frame: str = "RTN"
    defaults: list[str] = field(default_factory=list)
    """What the file leaves to a default that changes what is emulated, in words."""


class TrajectoryReader(ABC):
    """Reads one file format. Every error is a :class:`~rpoemu.errors.TrajectoryError` with
    the file, the line and the field."""

    name: str = ""

    @abstractmethod
    def read(self, path: Path) -> TrajectoryFile:
        """Parse and validate ``path``."""
