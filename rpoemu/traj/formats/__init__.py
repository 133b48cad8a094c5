"""Trajectory readers by name, chosen by ``--format`` or by file suffix.

Adding a format: one module with a :class:`~rpoemu.traj.formats.base.TrajectoryReader`
subclass, a row in ``READERS`` (and in ``SUFFIXES``), and its good file in the reader contract
test (``tests/traj/test_readers.py``); or, from a package of one's own, an ``rpoemu.readers``
entry point named as the format, which reads files of suffix ``.NAME`` (:mod:`rpoemu.registry`)
and whose class gives a good file as ``example`` for the contract test.
"""

from __future__ import annotations

from pathlib import Path

from rpoemu.errors import TrajectoryError
from rpoemu.registry import load_row, merged
from rpoemu.traj.formats.base import TrajectoryFile, TrajectoryReader

READERS: dict[str, tuple[str, str]] = {
    "csv": ("rpoemu.traj.formats.csv_table", "CsvReader"),
    "oem": ("rpoemu.traj.formats.oem", "OemReader"),
    "aem": ("rpoemu.traj.formats.aem", "AemReader"),
}
SUFFIXES: dict[str, str] = {".csv": "csv", ".oem": "oem", ".aem": "aem"}
GROUP = "rpoemu.readers"


def readers() -> dict[str, tuple[str, str]]:
    """Every format, built-in and plugins'."""
    return merged(READERS, GROUP)


def reader_names() -> list[str]:
    return sorted(readers())


def suffixes() -> dict[str, str]:
    """Suffix -> format: the built-ins', then ``.NAME`` for each plugin format."""
    return {**{f".{n}": n for n in readers() if n not in READERS}, **SUFFIXES}


def reader_for(path: Path, fmt: str | None = None) -> TrajectoryReader:
    """The reader registered under ``fmt``, or for the file's suffix.

    :raises ~rpoemu.errors.TrajectoryError: for an unknown name or suffix (lists the valid ones)
    """
    rows, by_suffix = readers(), suffixes()
    name = fmt or by_suffix.get(Path(path).suffix.lower())
    if name not in rows:
        raise TrajectoryError(str(path), f"unknown trajectory format {fmt or Path(path).suffix!r}"
                              f"; known formats: {', '.join(sorted(rows))} (suffixes "
                              f"{', '.join(sorted(by_suffix))})")
    return load_row(rows[name], f"the trajectory reader {name!r}")()


def read_file(path: str | Path, fmt: str | None = None) -> TrajectoryFile:
    """:raises ~rpoemu.errors.TrajectoryError: also for a file whose reading would take more
    memory than :mod:`rpoemu.traj.memory` allows (its lines counted first)"""
    from rpoemu.traj.memory import READ_BYTES_PER_LINE, count_lines, refuse_above

    path = Path(path)
    reader = reader_for(path, fmt)
    try:
        lines = count_lines(path)
    except OSError as err:
        raise TrajectoryError(str(path), f"cannot read: {err.strerror or err}") from err
    refuse_above(str(path), lines * READ_BYTES_PER_LINE,
                 f"reading its {lines} lines ({READ_BYTES_PER_LINE} B a line)")
    return reader.read(path)
