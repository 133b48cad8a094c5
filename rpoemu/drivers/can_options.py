"""The CAN backend's own options and checks (``--can-interface``, ``--arm``, ``--metrology``,
``--can-fault``): a real interface runs in realtime only, with no plant and no drills, and
moves only after ``--arm`` and the rig's name typed back; one SYNC per control period; the
wheel drives' mode follows the base controller; the rates and the bus budget must fit together.
Light: the drivers are imported only by the checks that need them."""

from __future__ import annotations

import argparse
from pathlib import Path

from rpoemu.backend.options import BackendOptions, Option
from rpoemu.errors import ConfigError, InputError, NotArmedError


class Drill:
    """``KIND:TARGET[@SECONDS]`` for ``--can-fault``; the target is checked against the rig
    and the time against the plan later, before anything opens."""

    __name__ = "fault drill"

    def __call__(self, text: str):
        from rpoemu.drivers.sim_drives.fault_drill import FaultDrill

        try:
            return FaultDrill.parse(text)
        except ConfigError as err:
            raise argparse.ArgumentTypeError(err.reason) from None

    def bad_examples(self) -> list[str]:
        return ["emcy", "bogus:wheel1", "emcy:wheel1@-1", "emcy:wheel1@x", "emcy:wheel1@nan"]


DRILL = Drill()


class CanOptions(BackendOptions):
    title = "CAN backend (--backend can)"
    arguments = (
        Option("--can-interface", dict(metavar="NAME", help="put every bus of the rig's [can] "
                                       "on this python-can interface (e.g. virtual)")),
        Option("--arm", dict(action="store_true", help="allow enabling drives on a real "
                             "interface (asks for the rig name)")),
        Option("--metrology", dict(choices=["plant", "encoders"], help="where the base and "
                                   "plate pose come from: the plant behind virtual drives "
                                   "(default on a virtual bus) or wheel odometry + leg forward "
                                   "kinematics (default on real interfaces)")),
        Option("--can-fault", dict(action="append", metavar="KIND:TARGET[@S]", type=DRILL,
                                   help="fault drill on the virtual bus: emcy|heartbeat|"
                                   "sdo:DRIVE, buserror:BUS, noboot|stalefault:DRIVE; at S "
                                   "seconds of session time")),
    )

    @staticmethod
    def _buses(request, rig):
        """The rig's [can] with ``--can-interface`` applied; None for a virtual one, else
        the real interfaces named."""
        from rpoemu.drivers.can_config import is_virtual, with_interface

        iface = request.backend_args.get("can_interface")
        cfg = with_interface(rig.can, iface) if iface else rig.can
        return None if is_virtual(cfg) else \
            ", ".join(sorted({f"{b.interface}:{b.channel}" for b in cfg.bus}))

    def check(self, request, rig) -> None:
        if rig.can is None:
            raise ConfigError(request.rig, "the CAN backend needs a [can] section", key="can")
        args = request.backend_args
        real = self._buses(request, rig)
        if real is None:
            if args.get("arm"):
                raise InputError("--arm", "virtual CAN buses need no arming; it applies to "
                                 "real interfaces only")
            return
        if not request.realtime:
            raise InputError("--realtime", f"lockstep on real CAN interfaces ({real}): real "
                             "drives cannot wait for a slow host, so realtime is the only "
                             "clock there; add --realtime")
        if args.get("can_fault"):
            raise InputError("--can-fault", f"fault drills run on the virtual bus only "
                             f"(interfaces {real})")
        if request.plant_rate is not None:
            raise InputError("--plant-rate", f"there is no simulated plant behind real drives "
                             f"(interfaces {real})")
        if args.get("metrology") == "plant":
            raise InputError("--metrology", "'plant' needs the simulated plant of virtual "
                             f"buses; on {real} use encoders")

    def resolve(self, request, rig, session):
        """The wheel drives' mode from the base controller, and every rate checked against the
        others at once (:mod:`rpoemu.drivers.can_rates`)."""
        from rpoemu.drivers.can_rates import resolve

        return resolve(request, rig, session)

    def control_rate(self, rig) -> tuple[float, str]:
        return rig.can.rate_Hz, "can.rate_Hz"           # one SYNC per control period

    def setup_options(self, request, setup) -> dict:
        """The drills checked against the rig and the plan (the modes and rates were, by
        :meth:`resolve`); ``armed`` is set by :meth:`arm`, last. The log records the wheel
        drives' mode the session resolved."""
        from rpoemu.drivers.can_config import wheel_mode_of

        rig = setup.rig
        setup.metadata["can_wheel_mode"] = wheel_mode_of(rig.can)
        args = request.backend_args
        drills = tuple(args.get("can_fault") or ())
        session_s = setup.steps * setup.period_ns * 1e-9
        drives = [d.name for d in rig.can.drive]
        buses = [b.name for b in rig.can.bus]
        for drill in drills:
            drill.check(drives, buses, session_s)
        return {"can_interface": args.get("can_interface"), "armed": False,
                "raw_log_prefix": str(Path(request.out).with_suffix("")),
                "metrology": args.get("metrology"), "drills": drills}

    def metadata(self, request) -> dict[str, str]:
        args = request.backend_args
        return {"can_interface": args.get("can_interface") or "",
                "can_faults": " ".join(str(f) for f in args.get("can_fault") or ()),
                "metrology": args.get("metrology") or ""}

    def preflight(self, setup, say) -> bool:
        """The bus budget at the session's control rate (= the SYNC rate), each bus said."""
        from rpoemu.drivers.can_config import budgets

        ok = True
        for b in budgets(setup.rig.can, setup.session.split.control_rate_Hz):
            say(f"preflight: {b.explain()}")
            ok &= b.fits
        if not ok:
            say("preflight: the CAN bus budget does not fit; nothing moved")
        return ok

    def arm(self, request, rig, ask=input) -> bool:
        """Hardware moves only after ``--arm`` and the rig name typed back; virtual buses need
        neither. :raises NotArmedError: otherwise (before anything is opened)"""
        real = self._buses(request, rig)
        if real is None:
            return False
        if not request.backend_args.get("arm"):
            raise NotArmedError(f"backend can on real interfaces ({real}) needs --arm; nothing "
                                "was touched")
        try:
            typed = ask(f"ARMING rig {rig.rig.name!r} on {real}: motors will move. Type the rig "
                        "name to continue: ")
        except EOFError:
            typed = ""
        if typed.strip() != rig.rig.name:
            raise NotArmedError(f"the rig name typed back ({typed.strip()!r}) is not "
                                f"{rig.rig.name!r}; nothing was touched")
        return True
