"""A sweep's SPEC.toml: the session's files, what varies and how, how many samples, the seed,
the metrics and requirements to report. Paths in it are relative to the file.

::

    [sweep]
    trajectory = "../vbar_demo.oem"
    attitude = "../vbar_demo.aem"
    rig = "../rig.toml"                # default: the packaged rig
    duration_s = 20.0                  # default: the whole plan
    samples = 100
    seed = 1
    metrics = ["fidelity.orbit.position_m.rms", "base_tracking.position_m.max"]
    requirements = "../requirements/idss.toml"     # optional

    [[vary]]
    path = "base.inertia.base_mass_kg" # a rig key (file = "session": a session key)
    distribution = "normal"            # normal (mean, std), uniform (low, high), discrete (values)
    relative = true                    # a factor on the nominal value (mean 1)
    std = 0.05
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path
from typing import Annotated, Literal

import msgspec
import numpy as np

from rpoemu.config_io import Strict, convert_toml, find_line, read_config_text
from rpoemu.errors import ConfigError

_PATH = re.compile(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)*(\[\d+\])?")


class Vary(Strict):
    path: Annotated[str, msgspec.Meta(min_length=1)]
    distribution: Literal["normal", "uniform", "discrete"]
    file: Literal["rig", "session"] = "rig"
    relative: bool = False
    mean: float | None = None
    std: float | None = None
    low: float | None = None
    high: float | None = None
    values: list[float] | None = None


class Sweep(Strict):
    trajectory: str
    samples: Annotated[int, msgspec.Meta(ge=1, le=100_000)]
    seed: Annotated[int, msgspec.Meta(ge=0)]
    attitude: str | None = None
    target: str | None = None
    rig: str | None = None
    session: str | None = None
    duration_s: Annotated[float, msgspec.Meta(gt=0)] | None = None
    metrics: list[str] = msgspec.field(default_factory=lambda: [
        "fidelity.orbit.position_m.rms", "fidelity.lab.position_m.max",
        "base_tracking.position_m.rms"])
    requirements: str | None = None


class SweepSpec(Strict):
    sweep: Sweep
    vary: Annotated[list[Vary], msgspec.Meta(min_length=1)]


def load_spec(path: str | Path) -> tuple[SweepSpec, Path]:
    """The spec and its directory. :raises ConfigError: file, line and key of what is wrong
    (a distribution without its parameters, a path that is not a dotted key, a file that is
    not there)"""
    path = Path(path)
    text = read_config_text(path)
    spec = convert_toml(text, str(path), SweepSpec)
    for i, v in enumerate(spec.vary):
        key = f"vary[{i}]"
        need = {"normal": ("std",), "uniform": ("low", "high"), "discrete": ("values",)}
        missing = [n for n in need[v.distribution] if getattr(v, n) is None]
        bad = missing or (v.distribution == "uniform" and not v.low < v.high) or \
            (v.distribution == "normal" and not (v.std > 0 and math.isfinite(v.std))) or \
            (v.distribution == "discrete" and not v.values) or \
            (v.distribution == "normal" and not v.relative and v.mean is None)
        if bad:
            what = f"needs {', '.join(missing)}" if missing else "has an empty or reversed range"
            if not missing and v.distribution == "normal" and v.mean is None:
                what = "needs mean (or relative = true: a factor of mean 1)"
            raise ConfigError(str(path), f"a {v.distribution} distribution {what}",
                              key=key, line=find_line(text, f"{key}.distribution"))
        if not _PATH.fullmatch(v.path):
            raise ConfigError(str(path), f"{v.path!r} is not a dotted key (a.b.c or a.b[2])",
                              key=f"{key}.path", line=find_line(text, f"{key}.path"))
    for name in ("trajectory", "attitude", "target", "rig", "session", "requirements"):
        f = getattr(spec.sweep, name)
        if f is not None and not (path.parent / f).is_file():
            looked = (path.parent / f).resolve()
            hint = ""
            if Path(f).is_file():           # as from here: a spec copied elsewhere, say
                rel = os.path.relpath(Path(f).resolve(), path.parent.resolve())
                hint = f"; a path is relative to the spec's folder: {rel!r} names {f}"
            raise ConfigError(str(path), f"{f}: no such file (relative to the spec, that is "
                              f"{looked}){hint}", key=f"sweep.{name}",
                              line=find_line(text, f"sweep.{name}"))
    return spec, path.parent


def draw(spec: SweepSpec, nominal: list[float]) -> np.ndarray:
    """(samples, parameters): each parameter's values, drawn from one generator seeded by the
    spec in a fixed order (the same spec and seed give the same table on any cluster)."""
    rng = np.random.default_rng(spec.sweep.seed)
    n = spec.sweep.samples
    out = np.empty((n, len(spec.vary)))
    for j, v in enumerate(spec.vary):
        if v.distribution == "normal":
            x = rng.normal(v.mean if v.mean is not None else 1.0, v.std, n)
        elif v.distribution == "uniform":
            x = rng.uniform(v.low, v.high, n)
        else:
            x = np.asarray(v.values)[rng.integers(0, len(v.values), n)]
        out[:, j] = x * nominal[j] if v.relative else x
    return out
