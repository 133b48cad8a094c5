"""Fault drills of the virtual CAN rig, as the command line gives them (``--can-fault``):
parsed without importing the CAN stack, checked against the rig and the plan before anything
opens."""

from __future__ import annotations

import math
from dataclasses import dataclass

from rpoemu.errors import ConfigError

FAULT_KINDS = ("emcy", "heartbeat", "sdo", "buserror", "noboot", "stalefault")
AT_BOOT = ("noboot", "stalefault")
"""Drills that mean "before the session": a time after them would be ignored."""


@dataclass(frozen=True)
class FaultDrill:
    kind: str
    target: str          # a drive name, or a bus name for "buserror"
    at_s: float = 0.0

    @classmethod
    def parse(cls, text: str) -> FaultDrill:
        """``KIND:TARGET[@SECONDS]``, e.g. ``emcy:wheel3@0.5``.
        :raises ConfigError: (key ``--can-fault``) naming what is wrong"""
        head, sep, at = text.partition("@")
        kind, _, target = head.partition(":")
        if kind not in FAULT_KINDS or not target:
            raise ConfigError("--can-fault", f"{text!r}: expected KIND:TARGET[@SECONDS] with "
                              f"KIND one of {', '.join(FAULT_KINDS)}")
        if sep and kind in AT_BOOT:
            raise ConfigError("--can-fault", f"{text!r}: a {kind} drill is there from boot; "
                              "it takes no time")
        try:
            at_s = float(at) if sep else 0.0
        except ValueError:
            raise ConfigError("--can-fault", f"{text!r}: {at!r} is not a time in s") from None
        if not (math.isfinite(at_s) and at_s >= 0):
            raise ConfigError("--can-fault", f"{text!r}: the time must be a finite number of "
                              "seconds >= 0")
        return cls(kind, target, at_s)

    def __str__(self) -> str:
        return f"{self.kind}:{self.target}" + (f"@{self.at_s:g}" if self.at_s else "")

    def check(self, drives: list[str], buses: list[str], session_s: float) -> None:
        """The target exists on the rig (a bus for ``buserror``, a drive otherwise) and the
        drill fires inside the session. :raises ConfigError: otherwise"""
        names = buses if self.kind == "buserror" else drives
        if self.target not in names:
            raise ConfigError("--can-fault", f"{self.kind}:{self.target}: the rig has no "
                              f"{'bus' if self.kind == 'buserror' else 'drive'} "
                              f"{self.target!r}; it has {', '.join(names)}")
        if self.at_s >= session_s:
            raise ConfigError("--can-fault", f"{self.kind}:{self.target}@{self.at_s:g}: the "
                              f"session ends at {session_s:g} s, before the drill would fire")
