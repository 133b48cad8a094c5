"""How the analysis' numbers read in the report and the figures: a unit from a key's suffix,
4 significant digits, a length or an angle with an SI prefix."""

from __future__ import annotations

import math

PREFIXES = ((1.0, ""), (1e-3, "m"), (1e-6, "µ"), (1e-9, "n"))
UNITS = (("_deg_s", "deg/s"), ("_m_s", "m/s"), ("_As", "A s"), ("_Ns", "N s"), ("_Hz", "Hz"),
         ("_us", "µs"), ("_rad", "rad"), ("_deg", "deg"), ("_m", "m"), ("_s", "s"),
         ("_A", "A"), ("_N", "N"), ("_J", "J"), ("_V", "V"))      # by key suffix, longest first


def unit_of(key: str) -> str:
    """The unit a result key names by its suffix (``closing_rate_m_s`` -> ``m/s``)."""
    key = key.split("[", 1)[0].rsplit(".", 1)[-1]
    return next((u for s, u in UNITS if key.endswith(s)), "")


def si_prefix(peak: float, unit: str) -> tuple[float, str]:
    """A length's or angle's SI prefix that shows ``peak`` from 1 to 1000 (down to nano)."""
    if unit not in ("m", "rad", "orbit m") or not math.isfinite(peak) or peak == 0:
        return 1.0, unit
    f, p = next(((f, p) for f, p in PREFIXES if abs(peak) >= f), PREFIXES[-1])
    return f, (f"orbit {p}m" if unit == "orbit m" else p + unit)


def quantity(v: object, unit: str = "") -> str:
    """A value as the report shows it: 4 significant digits, a length or an angle with an SI
    prefix (``391.2 nm``), a count as it is, ``-`` for none."""
    if v is None or isinstance(v, bool):
        return {None: "-", True: "yes", False: "no"}[v]
    if not isinstance(v, float):
        return f"{v} {unit}".strip() if isinstance(v, int) else str(v)
    f, u = si_prefix(v, unit) if math.isfinite(v) else (1.0, unit)
    return f"{v / f:.4g} {u}".strip()


