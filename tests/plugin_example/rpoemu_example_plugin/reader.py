"""Trajectories as JSON: ``{"samples": [{"t_s": 0, "r_m": [x, y, z], "v_m_s": [...],
"q_LB": [w, x, y, z]}, ...]}``, the chaser relative to the target in RTN (as the CSV)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from rpoemu.errors import TrajectoryError
from rpoemu.traj.formats.base import TrajectoryFile, TrajectoryReader
from rpoemu.traj.types import AttitudeSeries, Interpolation, StateSeries


class JsonReader(TrajectoryReader):
    name = "json"
    example = Path(__file__).with_name("example.json")
    """A good file, for rpoemu's reader contract test."""

    def read(self, path: Path) -> TrajectoryFile:
        p = str(path)
        try:
            doc = json.loads(Path(path).read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError) as err:
            raise TrajectoryError(p, f"cannot read: {err}") from err
        except json.JSONDecodeError as err:
            raise TrajectoryError(p, f"not JSON: {err.msg}", line=err.lineno) from err
        samples = doc.get("samples") if isinstance(doc, dict) else None
        if not isinstance(samples, list) or len(samples) < 2:
            raise TrajectoryError(p, "needs a list of at least two samples", key="samples")
        cols = {"t_s": 1, "r_m": 3, "v_m_s": 3, "q_LB": 4}
        data = {k: [] for k in cols}
        for i, s in enumerate(samples):
            for k, n in cols.items():
                v = s.get(k) if isinstance(s, dict) else None
                v = [v] if n == 1 else v
                if not (isinstance(v, list) and len(v) == n and all(
                        isinstance(x, (int, float)) and math.isfinite(x) for x in v)):
                    raise TrajectoryError(p, f"expects {n} finite number(s)",
                                          key=f"samples[{i}].{k}")
                data[k].append(v)
        t = np.array(data["t_s"])[:, 0]
        if np.any(np.diff(t) <= 0):
            k = int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1
            raise TrajectoryError(p, "times must increase", key=f"samples[{k}].t_s")
        t = t - t[0]
        q = np.array(data["q_LB"])
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        states = StateSeries(t, np.array(data["r_m"]), np.array(data["v_m_s"]),
                             [(0, t.size, Interpolation("HERMITE", 3))], source=p)
        return TrajectoryFile(Path(path), "UTC", states=states,
                              attitude=AttitudeSeries(t, q, source=p))
