"""The backend seam: what turns commands into motion and reports state.

A backend knows nothing of the bus; the backend node (:mod:`rpoemu.runtime.nodes.backend`)
handles keys, timing and watchdogs. Backends are chosen by name (lazy imports, like
python-can's interfaces): the built-in ``BACKENDS`` and any installed distribution's
``rpoemu.backends`` entry point (:mod:`rpoemu.registry`). A backend's own command-line
options and their checks are its :class:`~rpoemu.backend.options.BackendOptions`
(``Backend.Options``; the built-ins' live in light modules, ``BACKEND_OPTIONS``, so that
``--help`` imports no drivers). Adding one is one module and its row; the contract test
(``tests/runtime/test_backend_contract.py``) runs every registered backend.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from rpoemu.backend.options import BackendOptions
from rpoemu.errors import BackendNotAvailableError
from rpoemu.registry import PluginError, load_row, merged, plugin_rows
from rpoemu.signals import LegCommand, WheelCommand


@dataclass(slots=True)
class BackendState:
    """One period's measurements, in SI."""

    q_b: np.ndarray          # (12,) base coordinates
    qd_b: np.ndarray
    currents_A: np.ndarray
    volts_V: np.ndarray
    q_m: np.ndarray          # (6,) plate, inertial
    qd_m: np.ndarray
    leg_lengths_m: np.ndarray
    leg_speeds_m_s: np.ndarray
    leg_forces_N: np.ndarray
    Q_d: np.ndarray


@dataclass(frozen=True)
class StopReport:
    """What ``emergency_stop`` did: ``text`` for the log (empty: nothing to say), and whether
    every actuator confirmed it (a session whose stop is not confirmed is faulted, never
    done). Both are said by every stop: there is no default confirmation."""

    text: str
    confirmed: bool


class Backend(ABC):
    """``prepare`` (connect, configure; nothing moves), ``start`` at an initial state, then one
    ``step`` per control period; ``emergency_stop`` on a fault, ``close`` at the end."""

    name = ""
    Options: type[BackendOptions] = BackendOptions
    """Its own options (none by default); a plugin backend sets its subclass here."""
    notices: list[str] | tuple[str, ...] = ()
    """Things ``prepare`` did that belong in the log (e.g. a fault reset at boot)."""
    step_is_io = True
    """Its ``step`` talks to hardware when called (the drives' SYNC), so a realtime loop
    calls it at the start of the period. False for a computation (the simulated plant): the
    loop steps as soon as the period's commands are in and publishes the state at the next
    period's start, so the step's time is not taken out of the next round trip."""

    @classmethod
    def from_setup(cls, setup) -> Backend:
        """Built from a :class:`~rpoemu.runtime.setup.SessionSetup` (its ``backend_options``)."""
        return cls(setup.rig, setup.plant_rate_Hz)

    def prepare(self) -> None:  # noqa: B027 (optional hook)
        """Open buses, boot and configure drives. Nothing moves; may take a while."""

    @abstractmethod
    def start(self, q_b: np.ndarray, v_b: np.ndarray, q_m: np.ndarray, qd_m: np.ndarray
              ) -> BackendState:
        """Arm and report the initial state (hardware: read it; sim: set it)."""

    @abstractmethod
    def step(self, wheel: WheelCommand, leg: LegCommand) -> BackendState:
        """Apply one period of commands and report the state at the end of it."""

    @abstractmethod
    def safe_command(self) -> tuple[WheelCommand, LegCommand]:
        """What to apply on a stop: wheels braking, legs holding."""

    @abstractmethod
    def emergency_stop(self) -> StopReport:
        """Stop every actuator now by the hardware's own means (at every session's end, and
        on a fault; never raises), confirmed only if every actuator reports it stopped. Until
        the next ``start`` the actuators stay stopped, whatever ``step`` is given (as a
        quick-stopped CiA 402 drive ignores its targets). Abstract: a backend that forgot its
        stop cannot be built, rather than confirm a stop it never made."""

    def idle(self) -> None:  # noqa: B027 (optional hook)
        """Called about every 0.1 s while a lockstep session waits for its commands, or a
        realtime one for its first (its clock starts with them): keep what watches the loop
        alive (nothing moves meanwhile). Realtime never waits once its clock runs."""

    def close(self) -> None:  # noqa: B027 (optional hook: nothing to release by default)
        """Release resources; idempotent."""

    def __enter__(self) -> Backend:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


BACKENDS: dict[str, tuple[str, str]] = {
    "sim": ("rpoemu.plant_sim.backend", "SimBackend"),
    "can": ("rpoemu.drivers.can_backend", "CanBackend"),
}
"""The built-in backends; :func:`backend_names` adds the plugins'."""
BACKEND_OPTIONS: dict[str, tuple[str, str]] = {
    "can": ("rpoemu.drivers.can_options", "CanOptions"),
}
"""The built-ins' options, apart from their (heavy) modules; a plugin declares its own by an
``rpoemu.backend_options`` entry point (:data:`OPTIONS_GROUP`), so that ``--help`` imports
none of its backend."""
GROUP = "rpoemu.backends"
OPTIONS_GROUP = "rpoemu.backend_options"


def backend_names() -> list[str]:
    """Every registered backend, built-in or plugin, sorted."""
    return sorted(merged(BACKENDS, GROUP))


def backend_class(name: str) -> type[Backend]:
    """:raises BackendNotAvailableError: for an unknown name (lists the known ones), or one
    whose module does not import"""
    rows = merged(BACKENDS, GROUP)
    if name not in rows:
        raise BackendNotAvailableError(f"unknown backend {name!r}; known: "
                                       f"{', '.join(sorted(rows))}")
    try:
        cls = load_row(rows[name], f"backend {name!r}")
    except PluginError as err:
        raise BackendNotAvailableError(str(err)) from err
    if not (isinstance(cls, type) and issubclass(cls, Backend)):
        raise BackendNotAvailableError(f"backend {name!r} ({rows[name][0]}:{rows[name][1]}) is "
                                       "not a rpoemu.backend.Backend subclass")
    declared = plugin_rows(OPTIONS_GROUP).get(name)
    if declared is not None and cls.Options is not _declared_options(name):
        raise BackendNotAvailableError(
            f"backend {name!r}: its class's Options ({cls.Options.__qualname__}) is not the "
            f"one its {OPTIONS_GROUP} entry point declares ({declared[0]}:{declared[1]})")
    return cls


def _declared_options(name: str) -> type[BackendOptions] | None:
    """The options class a built-in's light module or a plugin's entry point declares."""
    rows = merged(BACKEND_OPTIONS, OPTIONS_GROUP)
    return load_row(rows[name], f"the options of backend {name!r}") if name in rows else None


def backend_options(name: str) -> BackendOptions:
    """The options of backend ``name``: declared apart from its module (a built-in's, or a
    plugin's ``rpoemu.backend_options`` entry point), else its class's ``Options``."""
    declared = _declared_options(name)
    if declared is not None:
        return declared()
    if name in BACKENDS:
        return BackendOptions()
    return backend_class(name).Options()
