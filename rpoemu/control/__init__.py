"""Controllers as pure reset/step nodes. They import neither zenoh nor can nor canopen.

The seam: a controller is built from the model the controllers believe and its rig section,
``reset(t_ns)`` and ``step(t_ns, reference, measurement) -> command``, and says what it
commands (``commands``: a WheelMode or LegMode). The session's nodes and the validation
scenarios pick one by name from the registries below (lazy imports: a name costs nothing
until used); adding one is a module and a row here, or an installed distribution's
``rpoemu.controllers`` entry point named ``base.NAME`` or ``platform.NAME``
(:mod:`rpoemu.registry`). The contract test runs every one registered.
"""

from __future__ import annotations

from typing import Protocol

from rpoemu.registry import load_row, merged

BASE_CONTROLLERS: dict[str, tuple[str, str]] = {
    "dynamic": ("rpoemu.control.base_dynamic", "DynamicBaseController"),
    "kinematic": ("rpoemu.control.base_kinematic", "KinematicBaseController"),
}
"""Name -> (module, class) of the base's controllers: the paper's dynamic (Eq. 25, winding
voltages) and kinematic (wheel speeds) laws."""
PLATFORM_CONTROLLERS: dict[str, tuple[str, str]] = {
    "computed_torque": ("rpoemu.control.stewart_ct", "StewartController"),
}


class Controller(Protocol):
    commands: object
    """The mode of every command it returns (WheelMode or LegMode)."""

    def reset(self, t_ns: int = 0) -> None: ...

    def step(self, t_ns: int, ref, meas): ...


GROUP = "rpoemu.controllers"


def base_controllers() -> dict[str, tuple[str, str]]:
    """The base's controllers, built-in and plugins'."""
    return merged(BASE_CONTROLLERS, GROUP, "base.")


def platform_controllers() -> dict[str, tuple[str, str]]:
    return merged(PLATFORM_CONTROLLERS, GROUP, "platform.")


def _load(registry: dict[str, tuple[str, str]], name: str, what: str) -> type:
    try:
        row = registry[name]
    except KeyError:
        raise KeyError(f"no {what} controller {name!r}; known: {', '.join(registry)}") from None
    return load_row(row, f"the {what} controller {name!r}")


def base_controller_class(name: str) -> type:
    """:raises KeyError: an unknown name (the message lists the known ones)"""
    return _load(base_controllers(), name, "base")


def platform_controller_class(name: str) -> type:
    return _load(platform_controllers(), name, "platform")
