"""The table of what each typed option of the command line must refuse and take, written by
option from its help text and what the value means (tests/test_cli_bad_input.py holds the
parser to it): the values never come from the parser's own types."""

from __future__ import annotations

from tests.conftest import REPO

WRITING = {("run",): {"--out": "file"}, ("node",): {"--out": "file"},
           ("gen",): {"--out": "file", "--attitude-out": "file"},
           ("export",): {"-o": "dir"}, ("analyze",): {"--report": "dir"},
           ("compare",): {"--report": "dir"}, ("log", "recover"): {"-o": "file"},
           ("log", "foxglove"): {"-o": "file"}, ("log", "scene"): {"-o": "file"},
           ("validate", "base"): {"--plots": "dir", "--json-out": "file"},
           ("validate", "stewart"): {"--plots": "dir", "--json-out": "file"},
           ("schema",): {"--out": "dir"}, ("pki", "init"): {"dir": "dir"},
           ("pki", "issue"): {"dir": "dir"}, ("pki", "revoke"): {"dir": "dir"},
           ("sweep",): {"--out": "dir"}}
"""Every argument a command writes to (a file or a directory); the rest only read."""


class Int:
    """An integer in [lo, hi]."""

    def __init__(self, lo: int, hi: int | None = None) -> None:
        self.lo, self.hi = lo, hi

    def bad(self) -> list[str]:
        return [str(self.lo - 1), str(self.lo - 2), "1.5", "x", "", *(
            [str(self.hi + 1)] if self.hi is not None else [])]

    def good(self) -> list[str]:
        return [str(self.lo), *([str(self.hi)] if self.hi is not None else [])]


class Real:
    """A finite number above ``gt`` (or from ``ge``), at most ``le``."""

    def __init__(self, gt: float | None = None, ge: float | None = None,
                 le: float | None = None) -> None:
        self.gt, self.ge, self.le = gt, ge, le

    def bad(self) -> list[str]:
        out = ["nan", "inf", "-inf", "x", "", "-1e9"]
        if self.gt is not None:
            out += [f"{self.gt:g}", f"{self.gt - 1:g}"] + (["-0"] if self.gt == 0 else [])
        if self.ge is not None:
            out += [f"{self.ge - 1e-9:.12g}", f"{self.ge - 1:g}"]
        if self.le is not None:
            out += [f"{self.le * 1.001:.12g}"]
        return out

    def good(self) -> list[str]:
        low = [f"{self.gt + 1e-6:.12g}"] if self.gt is not None else [f"{self.ge:g}"]
        return low + ([f"{self.le:g}"] if self.le is not None else [])


class Words:
    """Hand-written refusals and acceptances for an option that is not a number."""

    def __init__(self, bad: list[str], good: list[str]) -> None:
        self._bad, self._good = bad, good

    def bad(self) -> list[str]:
        return self._bad

    def good(self) -> list[str]:
        return self._good


POSITIVE = Real(gt=0)
LISTEN = Words(["notanendpoint", "tcp/127.0.0.1", "tcp/127.0.0.1:65536", "serial/x:1",
                "tcp/:7447", "7447"], ["tcp/127.0.0.1:0", "tls/[::1]:7448", "udp/host:1"])
CONNECT = Words([*LISTEN.bad(), "tcp/127.0.0.1:0"], ["tcp/127.0.0.1:1", "tls/[::1]:65535"])
NAME = Words(["", "a/b", "lab*", "lab$", "lab#1"], ["lab", "lab-2"])
HOST = Words(["", "a/b", "x y", "a*"], ["router.lab", "10.0.0.1"])
OPTION_KINDS = {
    "--rt-priority": Int(1, 99),            # SCHED_FIFO's priorities, sched(7); help: (1-99)
    "--plant-rate": POSITIVE, "--duration": POSITIVE, "--noise-std-m": POSITIVE,
    "--noise-seed": Int(0),                  # a seed: any non-negative integer
    "--live-port": Int(0, 65535),            # a TCP port; help: 0 = any free port
    "--rate": POSITIVE, "--start-timeout": POSITIVE, "--timeout": POSITIVE, "--days": POSITIVE,
    "--at": Real(ge=0),                      # session time starts at 0
    "--tolerance": Real(ge=0),               # help: default 0, identical
    "--altitude-km": Real(gt=0, le=1e6),     # a circular orbit; 1e6 km is past the Moon's
    "--mean-motion-rad-s": Real(gt=0, le=1.0),
    "--start-m": POSITIVE, "--radius-m": POSITIVE, "--accel-m-s2": POSITIVE,
    "--duration-s": POSITIVE, "--step-s": POSITIVE,
    "--end-m": Real(ge=0),                   # help: 0, a contact approach
    "--angle-deg": Real(gt=0, le=3600),      # ten turns at most
    "--workers": Int(1, 256),
    "--listen": LISTEN, "--connect": CONNECT,
    "--can-fault": Words(["emcy", "bogus:wheel1", "emcy:wheel1@-1", "emcy:wheel1@x",
                          "emcy:wheel1@nan", "emcy:"], ["emcy:wheel1", "buserror:base@2.5"]),
    "--window": Words(["5", "5:2", "2:2", "-1:3", "a:b", "0:inf", "nan:1", ""], ["0:1", "2.5:3"]),
    "--align": Words(["near", "grid:", "grid:1", "grid:0ms", "grid:-1ms", "grid:0.5ns", "grid:ms",
                      ""], ["exact", "asof", "grid:1ms", "grid:500us", "grid:0.01s"]),
    "--rig": NAME, "--host": HOST,
}
"""What each typed option must refuse and take, by option (written from its help text and
what the value means, not from the parser's types)."""
BY_COMMAND = {(("validate", "base"), "--duration"): Real(gt=1.0),      # more than 1 s
              (("validate", "stewart"), "--duration"): Real(gt=0.2)}   # more than 0.2 s
"""Where one command's option means another range than the option elsewhere."""
_UNDER_A_FILE = str(REPO / "README.md" / "x" / "out")     # no one can make a directory there


def kind(path, option):
    if option in WRITING.get(path, {}):           # an output: under a file, or the other kind
        other = str(REPO) if WRITING[path][option] == "file" else str(REPO / "README.md")
        return Words([_UNDER_A_FILE, other], [])
    return BY_COMMAND.get((path, option), OPTION_KINDS.get(option))
