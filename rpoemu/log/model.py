"""A session log as data: ``Log(path)``, its provenance (what the log records of the run:
the rig and session files, trajectory hash, version, options, start), its batches of
columns in one pass, and whole tables for what fits in memory."""

from __future__ import annotations

import functools
import json
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rpoemu.errors import ConfigError, InputError, RecordingError
from rpoemu.log.decode import Columns, Decoders
from rpoemu.log.scan import Batch, LogScan
from rpoemu.runtime.mcap_walk import require_mcap


@dataclass
class Provenance:
    """What the log says about the run that wrote it."""

    metadata: dict[str, str]
    rig: object | None = None              # RigConfig, parsed from the log's own rig text
    session: object | None = None          # SessionConfig
    problems: list[str] = field(default_factory=list)
    """What could not be read (a rig file of another version, say): the analysis goes on
    without what needs it."""

    @property
    def rig_name(self) -> str:
        return self.rig.rig.name if self.rig is not None else ""

    @property
    def control_rate_Hz(self) -> float | None:
        """As the run resolved it (recorded since the session may leave it to the rig),
        else the session file's."""
        try:
            return float(self.metadata["control_rate_Hz"])
        except (KeyError, ValueError):
            return self.session.split.control_rate_Hz if self.session is not None else None

    @property
    def options(self) -> dict:
        try:
            return json.loads(self.metadata.get("options_json", "{}"))
        except ValueError:
            return {}

    def to_dict(self) -> dict:
        keys = ("rpoemu_version", "git_commit", "backend", "clock", "trajectory_files",
                "trajectory_sha256", "plant_rate_Hz", "can_interface", "can_faults",
                "metrology", "bus_layout", "started_utc", "emulation_defaults")
        return {"rig": self.rig_name, **{k: self.metadata.get(k, "") for k in keys},
                "options": self.options, "problems": self.problems}


def provenance_of(metadata: dict[str, str]) -> Provenance:
    from rpoemu.rig import parse_rig
    from rpoemu.session_config import parse_session

    def logged_session(text: str, path: str):     # its controllers may be a lab's plugins
        return parse_session(text, path, controllers_known=False)

    p = Provenance(metadata)
    for attr, key, parse in (("rig", "rig_toml", parse_rig),
                             ("session", "session_toml", logged_session)):
        text = metadata.get(key)
        if text is None:
            p.problems.append(f"the log holds no {key}")
            continue
        try:
            setattr(p, attr, parse(text, f"<the log's {key}>"))
        except (ConfigError, InputError) as err:
            p.problems.append(f"the log's {key} does not read as this version's: {err}")
    return p


FIRST = {"rpoemu.BaseReference": 0, "rpoemu.PlatformReference": 0}
"""Handed on first in a round: what the states are compared with."""


class Log:
    """One log file. ``batches(fields)`` reads it once, chunk by chunk; ``table`` gathers
    one channel's columns whole (for a log that fits in memory)."""

    def __init__(self, path: str | Path) -> None:
        self.path = require_mcap(path)
        self._decoders = Decoders()
        self.truncated = ""
        self.damaged_chunks: list[dict] = []
        """Chunks skipped (``{"offset": byte, "why": text}``), once ``batches`` has run."""
        self.damaged_records: list[dict] = []
        """The file's other damage, likewise (it lost no message)."""
        self.missing: dict[str, set[str]] = {}
        """Fields a schema asked for that the log's messages do not have (another version)."""
        self._metadata: dict[str, str] | None = None

    @property
    def whole(self) -> bool:
        """Nothing cut short, nothing damaged (known once ``batches`` has run)."""
        return not (self.truncated or self.damaged_chunks or self.damaged_records)

    @property
    def metadata(self) -> dict[str, str]:
        """The run's metadata record (read from the file's head)."""
        if self._metadata is None:       # it comes before any message
            self._metadata = LogScan(self.path).head().metadata.get("rpoemu", {})
        return self._metadata

    @functools.cached_property
    def provenance(self) -> Provenance:
        """Parsed once (the rig and session files' text): the analysis asks for it often."""
        return provenance_of(self.metadata)

    def batches(self, fields: dict[str, tuple[str, ...]]) -> Iterator[tuple[Batch, Columns]]:
        """(raw batch, its columns) for every channel whose schema is in ``fields`` (the
        fields asked of it); other channels come with empty columns (their counts and
        sequence numbers still count). One batch per channel and round of the scan (about
        :data:`rpoemu.log.scan.ROUND_BYTES` of messages: numpy's cost per call is then paid
        per thousands of messages, not per tens); a batch's messages are in file order, and
        references are handed on before the states of the same round. Sets ``truncated``,
        ``damaged_chunks`` (each skipped, the rest read) and ``damaged_records``."""
        for batches in self.rounds(fields):
            yield from batches

    def rounds(self, fields: dict[str, tuple[str, ...]]
               ) -> Iterator[Iterator[tuple[Batch, Columns]]]:
        """What :meth:`batches` gives, a round of the scan at a time: once a round's
        iterator is spent, every message of the file up to the round's end has been given
        (what a reader of several logs side by side relies on)."""
        scan = self._scan = LogScan(self.path)
        for batches in scan.rounds():
            held: dict[int, list[Batch]] = {}
            for batch in batches:
                held.setdefault(batch.channel.id, []).append(batch)
            yield self._flush(held, fields)
        h = scan.header
        self.truncated, self.damaged_chunks, self.damaged_records = \
            h.truncated, h.damaged_chunks, h.damaged_records
        if self._metadata is None:
            self._metadata = scan.header.metadata.get("rpoemu", {})

    @property
    def position(self) -> int:
        """The file offset the reading has reached (0 before it starts)."""
        scan = getattr(self, "_scan", None)
        return scan.position if scan is not None else 0

    @functools.cached_property
    def size(self) -> int:
        return self.path.stat().st_size

    def _flush(self, held: dict[int, list[Batch]], fields: dict) -> Iterator[tuple]:
        groups = sorted(held.values(), key=lambda g: FIRST.get(g[0].channel.schema, 1))
        for parts in groups:
            ch = parts[0].channel
            batch = Batch.joined(parts)
            wanted = fields.get(ch.schema)
            if wanted is None:
                yield batch, Columns(len(batch), {})
                continue
            cols = self._decoders.decode(ch, batch, wanted)
            if cols.missing:
                self.missing.setdefault(ch.schema, set()).update(cols.missing)
            yield batch, cols

    def table(self, schema: str, fields: tuple[str, ...]) -> dict[str, np.ndarray]:
        """Every message of one schema as columns (``session_ns`` besides the fields)."""
        parts: list[tuple[np.ndarray, Columns]] = []
        for batch, cols in self.batches({schema: fields}):
            if batch.channel.schema == schema:
                parts.append((batch.session_ns, cols))
        if not parts:
            return {}
        out = {"session_ns": np.concatenate([t for t, _ in parts])}
        for name in parts[0][1].data:
            out[name] = np.concatenate([c.data[name] for _, c in parts])
        return out


def open_log(path: str | Path) -> Log:
    """:raises InputError: no such file, or no MCAP file; RecordingError on reading a
    corrupt one"""
    log = Log(path)
    try:
        _ = log.metadata
    except (OSError, ValueError) as err:
        raise RecordingError(f"{path}: not a readable MCAP log: {err}") from err
    return log
