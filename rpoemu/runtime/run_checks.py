"""The checks of ``rpoemu run`` and ``rpoemu node`` that need the files: an option that does
not apply to this run, or a number that does not fit its rig, session or plan, is bad input
(exit 2, naming the option), found before anything opens or moves. The single numbers were
checked when parsed (:mod:`rpoemu.cli_args`)."""

from __future__ import annotations

from pathlib import Path

from rpoemu.config_io import find_line
from rpoemu.drivers.can_config import is_virtual, with_interface
from rpoemu.errors import ConfigError, InputError
from rpoemu.rig import RigConfig
from rpoemu.session_config import SessionConfig

CAN_ONLY = (("can_interface", "--can-interface"), ("arm", "--arm"),
            ("metrology", "--metrology"), ("can_fault", "--can-fault"))
"""Options of the CAN backend: given with another backend, they would silently do nothing
(a user would believe a drill or a hardware run happened)."""


def check_backend_options(args, rig: RigConfig) -> None:
    """Options that apply to the chosen backend only; a real CAN interface runs in realtime
    only, with no plant and no drills. Before the arming prompt: nothing is touched."""
    if args.backend != "can":
        for attr, option in CAN_ONLY:
            if getattr(args, attr, None):
                raise InputError(option, f"applies to --backend can only (this run's backend "
                                 f"is {args.backend!r}): nothing ran")
        return
    if rig.can is None:
        raise ConfigError(args.rig, "the CAN backend needs a [can] section", key="can")
    iface = getattr(args, "can_interface", None)
    cfg = with_interface(rig.can, iface) if iface else rig.can
    if is_virtual(cfg):
        if getattr(args, "arm", False):
            raise InputError("--arm", "virtual CAN buses need no arming; it applies to real "
                             "interfaces only")
        return
    real = ", ".join(sorted({f"{b.interface}:{b.channel}" for b in cfg.bus}))
    if not args.realtime:
        raise InputError("--realtime", f"lockstep on real CAN interfaces ({real}): real drives "
                         "cannot wait for a slow host, so realtime is the only clock there; "
                         "add --realtime")
    for attr, option, why in (("can_fault", "--can-fault", "fault drills run on the virtual "
                               "bus only"),
                              ("plant_rate", "--plant-rate", "there is no simulated plant "
                               "behind real drives")):
        if getattr(args, attr, None):
            raise InputError(option, f"{why} (interfaces {real})")
    if getattr(args, "metrology", None) == "plant":
        raise InputError("--metrology", "'plant' needs the simulated plant of virtual buses; "
                         f"on {real} use encoders")


def control_rate(args, rig: RigConfig, session: SessionConfig) -> SessionConfig:
    """The session at its own control rate, else at the rig's for this backend: the CAN
    backend's [can] rate_Hz (one SYNC per period), the sim plant's [base_controller]
    rate_Hz. :raises ConfigError: a CAN run whose rig has no [can]"""
    from rpoemu.session_config import with_control_rate

    if args.backend == "can" and rig.can is not None:
        return with_control_rate(session, rig.can.rate_Hz, args.session,
                                 f"the rig's can.rate_Hz ({args.rig})")
    return with_control_rate(session, rig.base_controller.rate_Hz, args.session,
                             f"the rig's base_controller.rate_Hz ({args.rig})")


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


def check_drills(drills, rig: RigConfig, session_s: float) -> None:
    drives = [d.name for d in rig.can.drive]
    buses = [b.name for b in rig.can.bus]
    for drill in drills:
        drill.check(drives, buses, session_s)
