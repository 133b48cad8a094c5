"""Controllers as pure reset/step nodes. They import neither zenoh nor can nor canopen.

The seam: a controller is built from the model the controllers believe and its rig section,
``reset(t_ns)`` and ``step(t_ns, reference, measurement) -> command``, and says what it
commands (``commands``: a WheelMode or LegMode). The session's nodes and the validation
scenarios pick one by name from the registries below (lazy imports: a name costs nothing
until used); adding one is a module and a row here (and the contract test runs it).
"""

from __future__ import annotations

import importlib
from typing import Protocol

BASE_CONTROLLERS: dict[str, tuple[str, str]] = {
    "dynamic": ("rpoemu.runtime.controllers.base_dynamic", "DynamicBaseController"),
    "kinematic": ("rpoemu.runtime.controllers.base_kinematic", "KinematicBaseController"),
}
"""Name -> (module, class) of the base's controllers: the paper's dynamic (Eq. 25, winding
voltages) and kinematic (wheel speeds) laws."""
PLATFORM_CONTROLLERS: dict[str, tuple[str, str]] = {
    "computed_torque": ("rpoemu.runtime.controllers.stewart_ct", "StewartController"),
}


class Controller(Protocol):
    commands: object
    """The mode of every command it returns (WheelMode or LegMode)."""

    def reset(self, t_ns: int = 0) -> None: ...

    def step(self, t_ns: int, ref, meas): ...


def _load(registry: dict[str, tuple[str, str]], name: str, what: str) -> type:
    try:
        module, cls = registry[name]
    except KeyError:
        raise KeyError(f"no {what} controller {name!r}; known: {', '.join(registry)}") from None
    return getattr(importlib.import_module(module), cls)


def base_controller_class(name: str) -> type:
    """:raises KeyError: an unknown name (the message lists the known ones)"""
    return _load(BASE_CONTROLLERS, name, "base")


def platform_controller_class(name: str) -> type:
    return _load(PLATFORM_CONTROLLERS, name, "platform")
