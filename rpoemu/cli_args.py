"""Argument types of the command line: every number and endpoint is checked where argparse
parses it, so a bad value exits 2 naming its option before any file, bus or drive is opened.

Each type knows values it must refuse (``bad_examples``): ``tests/test_cli_bad_input.py``
walks the parser and tries them on every option, so a new option cannot skip validation.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import tempfile
from pathlib import Path


class Number:
    """An int or float within bounds, finite; ``Number(float, gt=0)`` for a positive
    duration. Refusals say the bound (argparse prefixes the option's name)."""

    def __init__(self, kind: type = float, *, gt: float | None = None, ge: float | None = None,
                 le: float | None = None, unit: str = "") -> None:
        self.kind, self.gt, self.ge, self.le, self.unit = kind, gt, ge, le, unit
        self.__name__ = kind.__name__          # argparse names the type in its messages

    def __call__(self, text: str) -> float | int:
        try:
            value = self.kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{text!r} is not {'an integer' if self.kind is int else 'a number'}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{text!r}: must be finite")
        for ok, words, bound in ((self.gt is None or value > self.gt, "more than", self.gt),
                                 (self.ge is None or value >= self.ge, "at least", self.ge),
                                 (self.le is None or value <= self.le, "at most", self.le)):
            if not ok:
                raise argparse.ArgumentTypeError(f"{text}: must be {words} {bound:g}"
                                                 f"{' ' + self.unit if self.unit else ''}")
        return value

    def bad_examples(self) -> list[str]:
        """Values this type must refuse: out of each bound, not finite, not a number."""
        out = ["nan", "inf", "x"] if self.kind is float else ["1.5", "x"]
        low = self.gt if self.gt is not None else self.ge
        if low is not None:
            out.append(str(low if self.gt is not None else low - 1))
            out.append(str(low - 5))
        if self.le is not None:
            out.append(str(self.le + 1))
        return out


POSITIVE_S = Number(float, gt=0, unit="s")
POSITIVE_HZ = Number(float, gt=0, unit="Hz")
RT_PRIORITY = Number(int, ge=1, le=99)
"""SCHED_FIFO's priorities (sched(7))."""
PORT = Number(int, ge=0, le=65535)
NON_NEGATIVE_S = Number(float, ge=0, unit="s")
NON_NEGATIVE = Number(float, ge=0)

_ENDPOINT = re.compile(r"^(?P<proto>tcp|udp|tls|quic|ws)/(?P<host>\[[0-9a-fA-F:]+\]|[^/:\[\]]+)"
                       r":(?P<port>\d{1,5})(?P<rest>[?#].*)?$")


class Endpoint:
    """A Zenoh endpoint ``proto/host:port`` (tcp, udp, tls, quic, ws), optionally with Zenoh's
    ``?metadata`` or ``#config`` tail. Port 0 (the kernel picks one) only where listening."""

    __name__ = "endpoint"

    def __init__(self, listen: bool) -> None:
        self.listen = listen

    def __call__(self, text: str) -> str:
        m = _ENDPOINT.match(text)
        if m is None:
            raise argparse.ArgumentTypeError(
                f"{text!r} is not a Zenoh endpoint: expected PROTO/HOST:PORT, e.g. "
                "tcp/127.0.0.1:7447 (PROTO one of tcp, udp, tls, quic, ws)")
        port = int(m["port"])
        if not (0 if self.listen else 1) <= port <= 65535:
            raise argparse.ArgumentTypeError(
                f"{text!r}: port {port} out of range (1-65535"
                f"{', or 0 for any free port' if self.listen else ''})")
        return text

    def bad_examples(self) -> list[str]:
        return ["notanendpoint", "tcp/127.0.0.1", "tcp/127.0.0.1:70000", "serial/x:1"] + \
            ([] if self.listen else ["tcp/127.0.0.1:0"])


LISTEN_ENDPOINT = Endpoint(listen=True)
CONNECT_ENDPOINT = Endpoint(listen=False)


def output_problem(path: str | Path, directory: bool = False) -> str | None:
    """Why a command could not write ``path`` (a file, or with ``directory`` a directory it
    makes or fills), None if it can; nothing is left behind. A missing directory counts as
    makeable when a probe directory can be made (and removed) in its nearest existing
    ancestor: that also holds for root, where permission bits do not stop a write, and
    catches read-only mounts and a path under a regular file."""
    path = Path(path)
    if path.exists():
        if path.is_dir() != directory:
            return (f"{path} is a file, not a directory" if directory else
                    f"{path} is a directory; give a file name")
        return None if os.access(path, os.W_OK) else f"{path} is not writable"
    ancestor = path.parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        return f"cannot make {path.parent}: {ancestor} is a file, not a directory"
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".rpoemu-probe-", dir=ancestor))
    except OSError as err:
        where = f"make {path.parent}" if ancestor != path.parent else f"write in {ancestor}"
        return f"cannot {where}: {err.strerror or err}"
    return None


class OutputPath:
    """A file (or ``directory``) a command writes, checked where argparse parses it: a path
    that cannot be written is a usage error naming the option before any work starts
    (:func:`output_problem`). Every writing option takes one (tests/test_cli_bad_input.py)."""

    def __init__(self, directory: bool = False) -> None:
        self.directory = directory
        self.__name__ = "output directory" if directory else "output file"

    def __call__(self, text: str) -> str:
        problem = output_problem(text, self.directory)
        if problem is not None:
            raise argparse.ArgumentTypeError(problem)
        return text

    def bad_examples(self) -> list[str]:
        """Under a regular file (no one, root included, can make a directory there), and
        an existing path of the other kind."""
        here = Path(__file__).resolve()
        return [str(here / "x" / "out"), str(here if self.directory else here.parent)]


OUT_FILE = OutputPath()
OUT_DIR = OutputPath(directory=True)


def add_plan_arguments(p: argparse.ArgumentParser, what: str = "CSV or CCSDS OEM file"
                       ) -> None:
    """The files a plan is made of (``run``, ``node``, ``check``, ``view``): the trajectory,
    the rig, the session, an attitude, a target, the format."""
    from rpoemu.rig import default_rig_path
    from rpoemu.traj.formats import reader_names

    p.add_argument("trajectory", help=what)
    p.add_argument("--rig", default=str(default_rig_path()), help="rig TOML file")
    p.add_argument("--session", default=None, help="session TOML (lab mapping, split; "
                   "default the packaged session: examples/session.toml in a clone)")
    p.add_argument("--attitude", metavar="FILE.aem", help="attitude for an OEM trajectory")
    p.add_argument("--target", metavar="FILE.oem",
                   help="the target's absolute OEM, when TRAJ is the chaser's absolute OEM")
    p.add_argument("--format", choices=reader_names(), help="the trajectory's format "
                   "(default: by its suffix)")
