"""Keyword-value notation (CCSDS KVN) tokens with line numbers, shared by OEM and AEM."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

from rpoemu.errors import TrajectoryError

_KV = re.compile(r"^([A-Z][A-Z0-9_]*)\s*=\s*(.*?)\s*$")


@dataclass(frozen=True)
class Line:
    number: int
    text: str
    key: str | None = None     # for KEY = VALUE lines
    value: str | None = None


def read_lines(path: Path) -> list[Line]:
    """Non-empty, non-COMMENT lines, each with its 1-based number and KEY = VALUE split."""
    try:
        raw = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise TrajectoryError(str(path), f"cannot read: {err}") from err
    out = []
    for n, text in enumerate(raw.splitlines(), start=1):
        s = text.strip()
        if not s or s.startswith("COMMENT"):
            continue
        m = _KV.match(s)
        out.append(Line(n, s, m.group(1), m.group(2)) if m else Line(n, s))
    return out


def parse_floats(path: Path, line: Line, count: tuple[int, ...], what: str) -> list[float]:
    """The numbers after the epoch on a data line; finite, and as many as allowed."""
    fields = line.text.split()[1:]
    if len(fields) not in count:
        raise TrajectoryError(str(path), f"{what} line needs {' or '.join(map(str, count))} "
                              f"numbers after the epoch, found {len(fields)}", line=line.number)
    values = []
    for k, f in enumerate(fields):
        try:
            x = float(f)
        except ValueError as err:
            raise TrajectoryError(str(path), f"malformed number {f!r}", line=line.number,
                                  key=f"value {k + 1}") from err
        if not math.isfinite(x):
            raise TrajectoryError(str(path), f"{f} is not a finite number", line=line.number,
                                  key=f"value {k + 1}")
        values.append(x)
    return values


def require(path: Path, meta: dict[str, tuple[str, int]], keys: tuple[str, ...],
            where: int) -> None:
    for k in keys:
        if k not in meta:
            raise TrajectoryError(str(path), f"missing mandatory keyword {k}", line=where, key=k)


def parse_header(path: Path, lines: list[Line], version_key: str, versions: tuple[str, ...],
                 allowed: tuple[str, ...]) -> tuple[str, int]:
    """The header up to the first META_START: returns (version, index of META_START)."""
    if not lines or lines[0].key != version_key:
        raise TrajectoryError(str(path), f"first line must be {version_key} = ...",
                              line=lines[0].number if lines else None, key=version_key)
    version = lines[0].value or ""
    if version not in versions:
        raise TrajectoryError(str(path), f"unsupported {version_key} {version!r} (supported: "
                              f"{', '.join(versions)})", line=lines[0].number, key=version_key)
    seen: dict[str, tuple[str, int]] = {}
    i = 1
    while i < len(lines) and lines[i].text != "META_START":
        ln = lines[i]
        if ln.key is None or ln.key not in allowed:
            raise TrajectoryError(str(path), f"unexpected line in the header: {ln.text[:40]!r}",
                                  line=ln.number, key=ln.key)
        seen[ln.key] = (ln.value or "", ln.number)
        i += 1
    require(path, seen, ("CREATION_DATE", "ORIGINATOR"), lines[0].number)
    if i == len(lines):
        raise TrajectoryError(str(path), "no META_START: the file has no segment",
                              line=lines[-1].number)
    return version, i


def parse_meta(path: Path, lines: list[Line], i: int, allowed: tuple[str, ...]
               ) -> tuple[dict[str, tuple[str, int]], int]:
    """META_START ... META_STOP at lines[i]; returns (keyword -> (value, line), next index)."""
    start = lines[i].number
    meta: dict[str, tuple[str, int]] = {}
    i += 1
    while i < len(lines) and lines[i].text != "META_STOP":
        ln = lines[i]
        if ln.key is None:
            raise TrajectoryError(str(path), f"expected KEYWORD = value in the metadata, found "
                                  f"{ln.text[:40]!r}", line=ln.number)
        if ln.key not in allowed:
            raise TrajectoryError(str(path), f"unknown keyword {ln.key}", line=ln.number,
                                  key=ln.key)
        meta[ln.key] = (ln.value or "", ln.number)
        i += 1
    if i == len(lines):
        raise TrajectoryError(str(path), "META_START without META_STOP", line=start)
    return meta, i + 1


def parse_time_keys(path: Path, meta: dict[str, tuple[str, int]]) -> dict[str, int]:
    """START/STOP/USEABLE_* epochs as ns, with the keyword's line on error."""
    from rpoemu.traj.epochs import parse_epoch_ns

    out = {}
    for key in ("START_TIME", "STOP_TIME", "USEABLE_START_TIME", "USEABLE_STOP_TIME"):
        if key in meta:
            value, number = meta[key]
            try:
                out[key] = parse_epoch_ns(value)
            except ValueError as err:
                raise TrajectoryError(str(path), str(err), line=number, key=key) from err
    return out


def parse_epoch_field(path: Path, line: Line) -> int:
    from rpoemu.traj.epochs import parse_epoch_ns

    try:
        return parse_epoch_ns(line.text.split()[0])
    except ValueError as err:
        raise TrajectoryError(str(path), str(err), line=line.number, key="epoch") from err


def check_choice(path: Path, meta: dict[str, tuple[str, int]], key: str, choices,
                 what: str) -> str:
    value, number = meta[key]
    if value.upper() not in choices:
        raise TrajectoryError(str(path), f"unknown {what} {value!r} (known: "
                              f"{', '.join(sorted(choices))})", line=number, key=key)
    return value.upper()
