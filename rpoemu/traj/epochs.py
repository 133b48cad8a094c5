"""CCSDS epochs (``YYYY-MM-DDThh:mm:ss[.f]`` and day-of-year ``YYYY-DDDThh:mm:ss[.f]``) as
integer nanoseconds since 1970-01-01 in the file's own time scale. Leap seconds are not
inserted: spans across a UTC leap second are off by one second (none occur in a lab run).
The epochs are held as int64 (numpy): 1677-09-21T00:12:43.145224192 to
2262-04-11T23:47:16.854775807; an epoch outside is refused where it is read."""

from __future__ import annotations

import re
from datetime import UTC, datetime, timedelta

_CAL = re.compile(r"^(\d{4})-(\d{2})-(\d{2})T(\d{2}):(\d{2}):(\d{2})(?:\.(\d{1,9}))?Z?$")
_DOY = re.compile(r"^(\d{4})-(\d{3})T(\d{2}):(\d{2}):(\d{2})(?:\.(\d{1,9}))?Z?$")
_EPOCH0 = datetime(1970, 1, 1, tzinfo=UTC)
INT64_NS = (-(2**63), 2**63 - 1)
"""The epochs int64 nanoseconds since 1970 hold (numpy's datetime64[ns] range)."""


def parse_epoch_ns(text: str) -> int:
    """Parse an epoch; raises ValueError with the reason."""
    m = _CAL.match(text)
    if m:
        y, mo, d, hh, mm, ss, frac = m.groups()
        base = datetime(int(y), int(mo), int(d), int(hh), int(mm), tzinfo=UTC)
    else:
        m = _DOY.match(text)
        if not m:
            raise ValueError(f"not a CCSDS epoch: {text!r}")
        y, doy, hh, mm, ss, frac = m.groups()
        if not 1 <= int(doy) <= 366:
            raise ValueError(f"day of year out of range in {text!r}")
        base = datetime(int(y), 1, 1, int(hh), int(mm), tzinfo=UTC) \
            + timedelta(days=int(doy) - 1)
    if int(ss) > 60:
        raise ValueError(f"seconds out of range in {text!r}")
    ns = int((base - _EPOCH0).total_seconds()) * 1_000_000_000 + int(ss) * 1_000_000_000
    if frac:
        ns += int(frac.ljust(9, "0"))
    if not INT64_NS[0] <= ns <= INT64_NS[1]:
        raise ValueError(f"{text} is {'past' if ns > 0 else 'before'} the epochs that int64 "
                         "nanoseconds since 1970 hold (1677-09-21T00:12:43 to "
                         "2262-04-11T23:47:16)")
    return ns


def format_epoch(ns: int) -> str:
    """Inverse of :func:`parse_epoch_ns` (calendar form, microseconds)."""
    sec, rem = divmod(ns, 1_000_000_000)
    dt = _EPOCH0 + timedelta(seconds=sec)
    return dt.strftime("%Y-%m-%dT%H:%M:%S") + f".{rem // 1000:06d}"
