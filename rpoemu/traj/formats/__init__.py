"""Trajectory readers by name, chosen by ``--format`` or by file suffix.

Adding a format: one module with a :class:`~rpoemu.traj.formats.base.TrajectoryReader`
subclass, a row in ``READERS`` (and in ``SUFFIXES``), and its row in the reader contract test
(``tests/traj/test_reader_contract.py``).
"""

from __future__ import annotations

import importlib
from pathlib import Path

from rpoemu.errors import TrajectoryError
from rpoemu.traj.formats.base import TrajectoryFile, TrajectoryReader

READERS: dict[str, tuple[str, str]] = {
    "csv": ("rpoemu.traj.formats.csv_table", "CsvReader"),
    "oem": ("rpoemu.traj.formats.oem", "OemReader"),
    "aem": ("rpoemu.traj.formats.aem", "AemReader"),
}
SUFFIXES: dict[str, str] = {".csv": "csv", ".oem": "oem", ".aem": "aem"}


def reader_for(path: Path, fmt: str | None = None) -> TrajectoryReader:
    """The reader registered under ``fmt``, or for the file's suffix.

    :raises ~rpoemu.errors.TrajectoryError: for an unknown name or suffix (lists the valid ones)
    """
    name = fmt or SUFFIXES.get(Path(path).suffix.lower())
    if name not in READERS:
        raise TrajectoryError(str(path), f"unknown trajectory format {fmt or Path(path).suffix!r}"
                              f"; known formats: {', '.join(sorted(READERS))} (suffixes "
                              f"{', '.join(sorted(SUFFIXES))})")
    module, cls = READERS[name]
    return getattr(importlib.import_module(module), cls)()


def read_file(path: str | Path, fmt: str | None = None) -> TrajectoryFile:
    path = Path(path)
    return reader_for(path, fmt).read(path)
