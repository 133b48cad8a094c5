"""A backend's own options, declared and checked by the backend (as python-can's interfaces
take their own arguments): ``rpoemu run`` and ``node`` add each registered backend's options
in a group of their own, and the generic path knows none of them. An option of a backend
that was not chosen is an error (it would silently do nothing).

Light on purpose: imported to build ``--help``, so nothing of the drivers here. The hooks
run in this order, all before anything opens: :meth:`~BackendOptions.check`,
:meth:`~BackendOptions.control_rate`, :meth:`~BackendOptions.setup_options`,
:meth:`~BackendOptions.preflight`, and last :meth:`~BackendOptions.arm`.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from rpoemu.errors import InputError

if TYPE_CHECKING:
    from rpoemu.rig import RigConfig
    from rpoemu.runtime.request import RunRequest
    from rpoemu.runtime.setup import SessionSetup


@dataclass(frozen=True)
class Option:
    """One command-line option: ``flag`` and argparse's keyword arguments."""

    flag: str
    kwargs: dict = field(default_factory=dict)

    @property
    def dest(self) -> str:
        return self.flag.lstrip("-").replace("-", "_")

    @property
    def default(self):
        return self.kwargs.get("default", False if self.kwargs.get("action") == "store_true"
                               else None)

    def coerce(self, value):
        """A value given from Python (a library call, a test) through the same type and
        choices as the command line. :raises InputError: naming the option"""
        kind, choices = self.kwargs.get("type"), self.kwargs.get("choices")
        if self.kwargs.get("action") == "append":
            if isinstance(value, str) or not hasattr(value, "__iter__"):
                raise InputError(self.flag, f"expects a list of values, not {value!r}")
            return [self._one(v, kind, choices) for v in value]
        if self.kwargs.get("action") == "store_true":
            if not isinstance(value, bool):
                raise InputError(self.flag, f"is a switch: True or False, not {value!r}")
            return value
        return self._one(value, kind, choices)

    def _one(self, value, kind, choices):
        if kind is not None and isinstance(value, str):
            try:
                value = kind(value)
            except (argparse.ArgumentTypeError, ValueError) as err:
                raise InputError(self.flag, f"{value!r}: {err}") from None
        if choices is not None and value not in choices:
            raise InputError(self.flag, f"{value!r} is not one of {', '.join(map(str, choices))}")
        return value


class BackendOptions:
    """A backend's options and checks. The defaults: no options, the rig's
    [base_controller] rate, nothing to arm (nothing real moves), no preflight of its own."""

    title = ""
    arguments: tuple[Option, ...] = ()

    def add_to(self, parser: argparse.ArgumentParser, backend: str) -> None:
        if not self.arguments:
            return
        group = parser.add_argument_group(self.title or f"backend {backend} (--backend {backend})")
        for opt in self.arguments:
            group.add_argument(opt.flag, **opt.kwargs)

    def given(self, namespace: argparse.Namespace) -> dict:
        """dest -> value of the options given on the command line (not at their default)."""
        return {o.dest: getattr(namespace, o.dest) for o in self.arguments
                if getattr(namespace, o.dest, o.default) != o.default}

    def coerce(self, values: dict, backend: str) -> dict:
        """Options given from Python, typed and checked as on the command line.
        :raises InputError: an option this backend does not have"""
        known = {o.dest: o for o in self.arguments}
        out = {}
        for dest, value in values.items():
            if dest not in known:
                raise InputError(dest, f"backend {backend!r} has no such option; its options: "
                                 f"{', '.join(known) or 'none'}")
            out[dest] = known[dest].coerce(value)
        return out

    def check(self, request: RunRequest, rig: RigConfig) -> None:
        """Refuse what cannot apply to this rig (e.g. lockstep on real hardware)."""

    def resolve(self, request: RunRequest, rig: RigConfig, session) -> RigConfig:
        """The rig as this session runs it (the CAN backend's wheel drives in the mode of
        the session's base controller), every value of the files and options that does not
        fit the others named at once (:class:`~rpoemu.errors.ConflictError`)."""
        return rig

    def control_rate(self, rig: RigConfig) -> tuple[float, str]:
        """The control rate this backend runs at unless the session says otherwise, and
        where it comes from (a rig key)."""
        return rig.base_controller.rate_Hz, "base_controller.rate_Hz"

    def setup_options(self, request: RunRequest, setup: SessionSetup) -> dict:
        """``SessionSetup.backend_options``: what ``Backend.from_setup`` reads."""
        return dict(request.backend_args)

    def metadata(self, request: RunRequest) -> dict[str, str]:
        """What the log records of these options (beside every option in options_json)."""
        return {}

    def preflight(self, setup: SessionSetup, say) -> bool:
        """Checks that need the whole setup (e.g. a bus budget); said, and whether to run."""
        return True

    def arm(self, request: RunRequest, rig: RigConfig, ask=input) -> bool:
        """Whether real actuators may move: a backend that drives hardware asks for explicit
        arming here and raises :class:`~rpoemu.errors.NotArmedError` without it."""
        return False
