"""A CAN session's rates and wheel drive modes, resolved and checked together, before anything
is planned or opened.

What must fit (each a value in one of three places: the rig's ``[can]``, the session's
``[split]`` and ``[sim]``, and the options):

- the wheel drives' mode carries what the base controller commands (a drive that names no
  mode takes the controller's: :data:`~rpoemu.drivers.can_config.DEFAULT_WHEEL_MODE`);
- one SYNC per control period: the session's control rate, if it gives one, is ``[can]
  rate_Hz``;
- every bus's cyclic traffic at that rate, in those modes, within its load limit
  (:mod:`rpoemu.drivers.bus_budget`);
- ruckig's replan rate divides the control rate;
- behind virtual drives, the simulated plant steps a whole number of times per SYNC.

A change of one (``--base-controller kinematic``: the velocity layout is longer, so the bus
no longer fits at 500 Hz) moves the others, so every misfit is named at once with a set of
rates that fits (:class:`~rpoemu.errors.ConflictError`), as ``check --fit`` does for the lab.
"""

from __future__ import annotations

import math
from pathlib import Path

import msgspec

from rpoemu.config_io import find_line
from rpoemu.drivers.can_config import (
    DEFAULT_WHEEL_MODE,
    WHEEL_MODE_OF,
    budgets,
    is_virtual,
    with_interface,
)
from rpoemu.errors import ConfigError, ConflictError, InputError


def _text(path) -> str:
    p = Path(path)
    return p.read_text() if p.is_file() else ""


def _multiple(rate: float, of: float) -> bool:
    ratio = rate / of
    return round(ratio) >= 1 and abs(ratio - round(ratio)) <= 1e-9


def resolve(request, rig, session):
    """The rig as this session runs it: wheel drives that name no mode in the base
    controller's. :raises ConflictError: every value that does not fit, and a set that does"""
    from rpoemu.control import base_controller_class

    cfg = rig.can
    law = session.control.base
    wants = base_controller_class(law).commands
    rig_text, session_text = _text(request.rig), _text(request.session)
    problems: list[InputError] = []

    wheels = [i for i, d in enumerate(cfg.drive) if d.kind == "smartmotor"]
    named = sorted({cfg.drive[i].mode for i in wheels if cfg.drive[i].mode is not None})
    fits = [m for m, w in WHEEL_MODE_OF.items() if w == wants]
    if any(WHEEL_MODE_OF.get(m) != wants for m in named):
        first = next(i for i in wheels if cfg.drive[i].mode is not None)
        problems.append(ConfigError(
            request.rig, f"the {law} base controller commands {wants.name.lower()} (drive mode "
            f"{' or '.join(fits)}); the wheel drives are in {', '.join(named)}",
            key=f"can.drive[{first}].mode", line=find_line(rig_text, f"can.drive[{first}].mode")))
    rep = msgspec.structs.replace
    mode = named[0] if named and WHEEL_MODE_OF.get(named[0]) == wants else \
        DEFAULT_WHEEL_MODE[wants]
    resolved = rep(cfg, drive=[rep(d, mode=mode) if d.kind == "smartmotor" else d
                               for d in cfg.drive])

    sync = cfg.rate_Hz
    given = session.split.control_rate_Hz
    rate = sync if given is None else given
    if given is not None and abs(given - sync) > 1e-6:
        problems.append(ConfigError(
            request.session, f"control rate {given:g} Hz, but the rig's can.rate_Hz is "
            f"{sync:g} Hz: the CAN backend runs one SYNC per control period",
            key="split.control_rate_Hz", line=find_line(session_text, "split.control_rate_Hz")))
    over = [b for b in budgets(resolved, sync) if not b.fits]
    for b in over:
        problems.append(ConfigError(
            request.rig, f"{b.explain()} (wheel drives in {mode})", key="can.rate_Hz",
            line=find_line(rig_text, "can.rate_Hz")))
    replan = session.split.replan_rate_Hz
    if not _multiple(rate, replan):
        problems.append(ConfigError(
            request.session, f"{replan:g} Hz does not divide the control rate {rate:g} Hz "
            "(ruckig replans every whole number of periods)", key="split.replan_rate_Hz",
            line=find_line(session_text, "split.replan_rate_Hz")))
    virtual = is_virtual(with_interface(cfg, request.backend_args["can_interface"])
                         if request.backend_args.get("can_interface") else cfg)
    plant, plant_at = _plant_rate(request, session, session_text)
    if virtual and plant is not None and not _multiple(plant, rate):
        where, key, line = plant_at
        problems.append(ConfigError(
            where, f"{plant:g} Hz is not an integer multiple of the control rate {rate:g} Hz "
            "(the plant behind the virtual drives steps a whole number of times per SYNC)",
            key=key, line=line))
    if not problems:
        return rep(rig, can=resolved)
    raise ConflictError("the CAN session's modes and rates do not fit together", problems,
                        _fix(request, resolved, rate, replan, plant if virtual else None,
                             given, named, fits, mode))


def _plant_rate(request, session, session_text: str) -> tuple[float | None, tuple]:
    if request.plant_rate is not None:
        return request.plant_rate, ("--plant-rate", None, None)
    if session.sim is not None:
        return session.sim.plant_rate_Hz, (request.session, "sim.plant_rate_Hz",
                                           find_line(session_text, "sim.plant_rate_Hz"))
    return None, ((), None, None)


def _fix(request, resolved, rate: float, replan: float, plant: float | None,
         given: float | None, named: list[str], fits: list[str], mode: str) -> str:
    """The highest rate at or below the one asked for at which every bus fits and ruckig
    replans a whole number of periods; the plant keeps its steps per period."""
    cap = min([rate, *(b.max_rate_Hz for b in budgets(resolved, rate))])
    k = math.floor(cap / replan + 1e-9)
    new_rate, new_replan = (k * replan, replan) if k >= 1 else (float(math.floor(cap)),) * 2
    out = []
    if named and named != [mode]:
        out.append(f"the wheel drives' mode {' or '.join(fits)}, or none (they follow the "
                   f"controller) ({request.rig})")
    if abs(new_rate - resolved.rate_Hz) > 1e-6:
        out.append(f"[can] rate_Hz = {new_rate:g} ({request.rig})")
    if given is not None and abs(new_rate - given) > 1e-6:
        out.append(f"[split] control_rate_Hz = {new_rate:g} ({request.session}; or none: it "
                   "follows the rig)")
    if new_replan != replan:
        out.append(f"[split] replan_rate_Hz = {new_replan:g} ({request.session})")
    if plant is not None:
        steps = max(1, round(plant / rate))
        if abs(steps * new_rate - plant) > 1e-6:
            out.append(f"--plant-rate {steps * new_rate:g}" if request.plant_rate is not None
                       else f"[sim] plant_rate_Hz = {steps * new_rate:g} ({request.session})")
    return "; ".join(out)
