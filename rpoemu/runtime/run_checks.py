"""The generic checks of ``rpoemu run`` and ``rpoemu node`` that need the files: a number that
does not fit the session or the plan is bad input (exit 2, naming the option), found before
anything opens or moves. The single numbers were checked when parsed (:mod:`rpoemu.cli_args`),
a backend's own options by the backend (:mod:`rpoemu.backend.options`)."""

from __future__ import annotations

from pathlib import Path

from rpoemu.config_io import find_line
from rpoemu.errors import ConfigError, InputError
from rpoemu.session_config import SessionConfig


def check_plant_rate(args, session: SessionConfig) -> float | None:
    """The sim plant's rate (``--plant-rate``, else the session's [sim]): an integer multiple
    (>= 1) of the control rate, or the plant would not step a whole number of times per
    period."""
    control = session.split.control_rate_Hz
    if args.plant_rate is not None:
        rate, where, key = args.plant_rate, "--plant-rate", None
    elif session.sim is not None:
        rate, where, key = session.sim.plant_rate_Hz, args.session, "sim.plant_rate_Hz"
    else:
        return None
    ratio = rate / control
    if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-9:
        line = find_line(Path(args.session).read_text(), key) if key else None
        raise ConfigError(where, f"{rate:g} Hz is not an integer multiple of the control rate "
                          f"{control:g} Hz (the plant steps a whole number of times per "
                          "period)", key=key, line=line)
    return rate


def check_duration(args, plan_s: float) -> None:
    if args.duration is not None and args.duration > plan_s + 1e-9:
        raise InputError("--duration", f"{args.duration:g} s is longer than the plan "
                         f"({plan_s:.3f} s)")
