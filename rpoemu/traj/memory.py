"""The memory a trajectory's reading and its plan may take, estimated before either allocates:
a file or a plan above the bound is bad input (exit 2 naming the cause), not a MemoryError.

The bound: half of this machine's memory (or of the container's, its cgroup limit), since the
session beside the plan (the log writer's buffers, the compiled kernels, the bus) needs the
rest; ``RPOEMU_PLAN_MEMORY_GIB`` sets it instead (a larger machine, or a smaller test). The
costs per unit are measured peaks, rounded up (bench/bench_plan_memory.py, tracemalloc): the
plan's arrays at the control rate (make_plan and check_plan: 544-626 B a sample, with a
platform) and the readers' lines (CSV 420 B a line, OEM 817 B, AEM 909 B). An hour at 1 kHz
is 3.6 M samples, 2.4 GiB at most.
"""

from __future__ import annotations

import os
from pathlib import Path

from rpoemu.errors import InputError, TrajectoryError

ENV = "RPOEMU_PLAN_MEMORY_GIB"
PLAN_BYTES_PER_SAMPLE = 700
READ_BYTES_PER_LINE = 1024
GIB = 1 << 30
_CGROUP_MAX = Path("/sys/fs/cgroup/memory.max")


def limit_bytes() -> tuple[int, str]:
    """(the bound, where it comes from in words).
    :raises InputError: ``RPOEMU_PLAN_MEMORY_GIB`` is not a positive number"""
    text = os.environ.get(ENV)
    if text is not None:
        try:
            gib = float(text)
        except ValueError:
            gib = float("nan")
        if not gib > 0 or gib == float("inf"):
            raise InputError(ENV, f"must be a positive number of GiB, not {text!r}")
        return int(gib * GIB), f"set by {ENV}"
    total = _machine_bytes()
    return total // 2, f"half of this machine's {_size(total)}; {ENV} sets it"


def _machine_bytes() -> int:
    try:
        total = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, ValueError, OSError):   # no sysconf (Windows): a modest machine
        total = 16 * GIB
    try:
        cgroup = _CGROUP_MAX.read_text().strip()
        if cgroup.isdigit():
            total = min(total, int(cgroup))
    except OSError:
        pass
    return total


def _size(n: float) -> str:
    for unit, scale in (("TiB", 1 << 40), ("GiB", GIB), ("MiB", 1 << 20), ("KiB", 1 << 10)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{n:.0f} B"


def refuse_above(path: str, needed_bytes: float, what: str, *, key: str | None = None,
                 line: int | None = None) -> None:
    """:raises TrajectoryError: ``what`` would take ``needed_bytes``, more than the bound"""
    limit, why = limit_bytes()
    if not needed_bytes <= limit:                   # inf and nan too
        raise TrajectoryError(path, f"{what} would take {_size(needed_bytes)}, more than the "
                              f"{_size(limit)} allowed ({why})", key=key, line=line)


def count(x: float) -> str:
    """A count in digits while it is one a machine could hold, else in powers of ten."""
    return f"{x:.0f}" if x < 1e15 else f"{x:.3g}"


def count_lines(path: Path) -> int:
    """Lines of a file, read in blocks (nothing of it kept). :raises OSError: unreadable"""
    n, last = 0, b"\n"
    with path.open("rb") as f:
        while block := f.read(1 << 20):
            n += block.count(b"\n")
            last = block[-1:]
    return n + (last != b"\n")
