"""Requirements on an analysis: a TOML file of thresholds on any of its numbers, by dotted
path (``docking.closing_rate_m_s``, ``fidelity.orbit.position_m.max``, an index for a list:
``effort.wheels.current_rms_A[2]``, or ``[*]`` for every element) whose first part is a
registered metric (:func:`rpoemu.log.registry.names`; another is bad input, exit 2, before
the log is read). A bare name is one of rpoemu's own files (package data,
``rpoemu/data/requirements/``): ``idss``.

::

    [meta]
    name = "IDSS initial contact"

    [[require]]
    metric = "docking.closing_rate_m_s"
    min = 0.05
    max = 0.10
    why = "IDSS IDD rev. E, 3.2.1.1: closing rate at initial contact"
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Annotated

import msgspec

from rpoemu.config_io import Strict, convert_toml, find_line, read_config_text
from rpoemu.errors import ConfigError

_PART = re.compile(r"([^.\[\]]+)|\[(\d+|\*)\]")
_PATH = re.compile(r"[A-Za-z_]\w*(\[(\d+|\*)\])*(\.[A-Za-z_]\w*(\[(\d+|\*)\])*)*")


class Meta(Strict):
    name: str = ""
    source: str = ""


class Requirement(Strict):
    metric: Annotated[str, msgspec.Meta(min_length=1)]
    min: float | None = None
    max: float | None = None
    why: str = ""


class Requirements(Strict):
    require: Annotated[list[Requirement], msgspec.Meta(min_length=1)]
    meta: Meta = Meta()


BUILT_IN = Path(__file__).resolve().parents[1] / "data" / "requirements"


def requirements_path(name: str | Path) -> Path:
    """The file a ``--require`` names: a path as it is; a bare name (no folder, no suffix)
    that is no file here is rpoemu's own of that name (``idss``)."""
    p = Path(name)
    if p.is_file() or not _bare(p):
        return p
    own = BUILT_IN / f"{p}.toml"
    return own if own.is_file() else p


def _bare(p: Path) -> bool:
    return not p.suffix and len(p.parts) == 1


def load_requirements(path: str | Path) -> Requirements:
    """``path``: a file, or a bare name of rpoemu's own (:func:`requirements_path`).
    :raises ConfigError: file, line and key of what is wrong"""
    resolved = requirements_path(path)
    if not resolved.is_file() and _bare(resolved):
        own = ", ".join(sorted(f.stem for f in BUILT_IN.glob("*.toml")))
        raise ConfigError(str(path), f"no such file, nor one of rpoemu's own ({own})")
    path = resolved
    text = read_config_text(path)
    from rpoemu.log.registry import names  # the metrics: loaded when a file is read

    reqs = convert_toml(text, str(path), Requirements)
    known = names()
    for i, r in enumerate(reqs.require):
        key = f"require[{i}]"
        if r.min is None and r.max is None:
            raise ConfigError(str(path), "needs min, max or both", key=key,
                              line=find_line(text, f"{key}.metric"))
        if r.min is not None and r.max is not None and r.min > r.max:
            raise ConfigError(str(path), f"min {r.min:g} above max {r.max:g}", key=key,
                              line=find_line(text, f"{key}.min"))
        if not _PATH.fullmatch(r.metric):
            raise ConfigError(str(path), f"{r.metric!r} is not a dotted metric path",
                              key=f"{key}.metric", line=find_line(text, f"{key}.metric"))
        head = _PART.match(r.metric).group(0)
        if head not in known:
            raise ConfigError(str(path), f"{r.metric!r}: no metric {head!r} (the metrics: "
                              f"{', '.join(known)})", key=f"{key}.metric",
                              line=find_line(text, f"{key}.metric"))
    return reqs


def lookup(analysis: dict, path: str) -> list[tuple[str, object]]:
    """(concrete path, value) for a dotted path; ``[*]`` expands; a missing part -> []."""
    found = [("", analysis)]
    for m in _PART.finditer(path):
        name, index = m.group(1), m.group(2)
        nxt = []
        for where, v in found:
            if name is not None and isinstance(v, dict) and name in v:
                nxt.append((f"{where}.{name}" if where else name, v[name]))
            elif index == "*" and isinstance(v, list):
                nxt += [(f"{where}[{i}]", x) for i, x in enumerate(v)]
            elif index is not None and index != "*" and isinstance(v, list) \
                    and int(index) < len(v):
                nxt.append((f"{where}[{index}]", v[int(index)]))
        found = nxt
    return found


def metric_paths(analysis: dict) -> list[str]:
    """Every dotted path to a number of the analysis (``[i]`` for a list's element)."""
    out: list[str] = []

    def walk(v, where: str) -> None:
        if isinstance(v, dict):
            for k, x in v.items():
                walk(x, f"{where}.{k}" if where else str(k))
        elif isinstance(v, list):
            for i, x in enumerate(v):
                walk(x, f"{where}[{i}]")
        elif isinstance(v, int | float) and not isinstance(v, bool):
            out.append(where)
    walk(analysis, "")
    return out


def unknown(metric: str, analysis: dict) -> str:
    """Why a path finds nothing: an unknown metric, with the closest ones the analysis has
    (a typo), or a part of the analysis this log does not have (no platform, say)."""
    import difflib

    paths = metric_paths(analysis)
    general = re.sub(r"\[\d+\]", "[*]", metric)
    close = difflib.get_close_matches(metric, paths, n=3, cutoff=0.75) or \
        difflib.get_close_matches(general, sorted({re.sub(r"\[\d+\]", "[*]", p)
                                                   for p in paths}), n=3, cutoff=0.75)
    if close:
        return f"unknown metric {metric!r}; did you mean {' or '.join(map(repr, close))}?"
    head = _PART.match(metric).group(0)
    if head in analysis:
        return f"unknown metric {metric!r} (this log's analysis has {head!r}, but not that)"
    return f"unknown metric {metric!r} (this log's analysis has no {head!r})"


def check(analysis: dict, reqs: Requirements) -> list[dict]:
    """One row per requirement and value: met or not, and why not (a metric the analysis
    does not have, ``unknown`` with close matches, or one that is not a finite number, is
    not met)."""
    rows = []
    for r in reqs.require:
        values = lookup(analysis, r.metric)
        if not values:
            no_contact = _missing(analysis, r.metric)
            rows.append({"metric": r.metric, "value": None, "min": r.min, "max": r.max,
                         "met": False, "why": r.why, "unknown": no_contact is None,
                         "problem": no_contact or unknown(r.metric, analysis)})
            continue
        for where, v in values:
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            problem = "" if ok else f"not a finite number: {v!r}"
            if ok and r.min is not None and v < r.min:
                problem = f"{v:.6g} below the minimum {r.min:g}"
            elif ok and r.max is not None and v > r.max:
                problem = f"{v:.6g} above the maximum {r.max:g}"
            rows.append({"metric": where, "value": v if ok else None, "min": r.min,
                         "max": r.max, "met": not problem, "why": r.why, "problem": problem})
    return rows


def _missing(analysis: dict, path: str) -> str | None:
    """Why a metric is not there when a part of the analysis says it has none (the docking
    verdict without contact: "no contact (closest approach ...)"); None otherwise."""
    parts = path.split(".")
    for i in range(len(parts) - 1, 0, -1):
        for _, v in lookup(analysis, ".".join(parts[:i])):
            if isinstance(v, dict) and v.get("contact") is False and v.get("verdict"):
                return str(v["verdict"])
    return None
