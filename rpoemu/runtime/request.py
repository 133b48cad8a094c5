"""What a session is made from: ``rpoemu run``'s options as fields, so a lab's scripts and
tests build a session without a command line (``rpoemu.testing`` does). Numbers and a
backend's options are checked here as the command line checks them."""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, field, fields
from pathlib import Path

from rpoemu.errors import InputError

GENERIC = ("trajectory", "rig", "session", "attitude", "target", "format", "backend",
           "base_controller", "realtime", "rt_priority", "plant_rate", "duration", "out")


@dataclass
class RunRequest:
    trajectory: str | Path
    rig: str | Path | None = None
    """Default: the packaged rig (examples/rig.toml in a clone)."""
    session: str | Path | None = None
    """Default: the packaged session (examples/session.toml in a clone)."""
    attitude: str | Path | None = None
    target: str | Path | None = None
    format: str | None = None
    backend: str = "sim"
    backend_args: dict = field(default_factory=dict)
    """The chosen backend's own options by their dest (``{"can_interface": "virtual"}``),
    typed and checked by its :class:`~rpoemu.backend.options.BackendOptions`."""
    base_controller: str | None = None
    realtime: bool = False
    rt_priority: int | None = None
    """Realtime: SCHED_FIFO at this priority (1-99) for the session's processes once it
    runs (docs/benchmarks.md: what it does to missed periods under load)."""
    plant_rate: float | None = None
    duration: float | None = None
    out: str | Path = "out/session.mcap"
    scene: bool = True
    """The rig's frames and scene in the log, for viewers (Foxglove)."""
    options: dict | None = None
    """The command line as given, for the log (default: these fields)."""

    def __post_init__(self) -> None:
        from rpoemu.backend import (
            BACKENDS,
            backend_class,
            backend_names,
            backend_options,
        )
        from rpoemu.rig import default_rig_path
        from rpoemu.session_config import default_session_path

        self.trajectory = str(self.trajectory)
        self.rig = str(self.rig or default_rig_path())
        self.session = str(self.session or default_session_path())
        self.out = str(self.out)
        for name in ("attitude", "target"):
            if getattr(self, name) is not None:
                setattr(self, name, str(getattr(self, name)))
        for name, flag in (("plant_rate", "--plant-rate"), ("duration", "--duration")):
            v = getattr(self, name)
            if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(flag, f"{v!r}: expected a finite number > 0")
        if self.rt_priority is not None:
            check_rt_priority(self.rt_priority, self.realtime)
        if self.backend not in backend_names():
            raise InputError("--backend", f"unknown backend {self.backend!r}; known: "
                             f"{', '.join(backend_names())}")
        self.backend_args = backend_options(self.backend).coerce(self.backend_args, self.backend)
        if self.backend not in BACKENDS:     # a plugin's module imports and takes the options
            backend_class(self.backend)      # it declared apart: checked before anything opens

    @classmethod
    def of(cls, trajectory, **kw) -> RunRequest:
        """Keywords as the fields; any other is an option of the backend (as its dest:
        ``can_interface="virtual"``), joined to ``backend_args``."""
        names = {f.name for f in fields(cls)}
        own = {k: kw.pop(k) for k in list(kw) if k not in names}
        return cls(trajectory, backend_args={**kw.pop("backend_args", {}), **own}, **kw)

    @classmethod
    def from_namespace(cls, args: argparse.Namespace, where: str = "") -> RunRequest:
        """From ``rpoemu run``/``node``'s parsed options. :raises InputError: an option of a
        backend that was not chosen (``where`` says why it cannot apply)"""
        from rpoemu.backend import backend_names, backend_options

        own = {}
        for name in backend_names():
            given = backend_options(name).given(args)
            if name == args.backend and not where:
                own = given
            elif given:
                flag = "--" + next(iter(given)).replace("_", "-")
                raise InputError(flag, where or f"applies to --backend {name} only (this run's "
                                 f"backend is {args.backend!r}): nothing ran")
        options = {k: v if isinstance(v, (str, int, float, bool, type(None))) else
                   [str(x) for x in v] if isinstance(v, (list, tuple)) else str(v)
                   for k, v in sorted(vars(args).items()) if k != "func"}
        return cls(**{k: getattr(args, k) for k in GENERIC if hasattr(args, k)},
                   scene=not getattr(args, "no_scene", False), backend_args=own,
                   options=options)

    def logged_options(self) -> dict:
        if self.options is not None:
            return self.options
        out = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "options"}
        out["backend_args"] = {k: [str(x) for x in v] if isinstance(v, (list, tuple)) else
                               v if isinstance(v, (str, int, float, bool, type(None))) else str(v)
                               for k, v in out["backend_args"].items()}
        return out


def check_rt_priority(priority: object, realtime: bool) -> None:
    """``--rt-priority``: an integer of SCHED_FIFO's range, for a realtime session, that this
    process may take. :raises InputError: else"""
    from rpoemu.runtime.clock import RT_PRIORITY_MAX, check_realtime_priority

    if isinstance(priority, bool) or not isinstance(priority, int) or \
            not 1 <= priority <= RT_PRIORITY_MAX:
        raise InputError("--rt-priority", f"{priority!r}: expected an integer from 1 to "
                         f"{RT_PRIORITY_MAX} (SCHED_FIFO's priorities)")
    if not realtime:
        raise InputError("--rt-priority", "needs --realtime: a lockstep session runs as fast "
                         "as it can, and at a realtime priority would take a whole core from "
                         "everything else")
    try:
        check_realtime_priority(priority)
    except OSError as err:
        raise InputError("--rt-priority", f"{priority}: this process may not use SCHED_FIFO "
                         f"({err.strerror}): run it with CAP_SYS_NICE (systemd: "
                         "AmbientCapabilities=CAP_SYS_NICE) or an RLIMIT_RTPRIO of at least "
                         f"{priority} (ulimit -r; systemd: LimitRTPRIO=)") from err
