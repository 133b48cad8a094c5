"""The built-in metrics' lines in ``rpoemu analyze``'s text summary: (value, result) ->
lines (:func:`rpoemu.log.commands.print_analysis` prints the head and then every metric's)."""

from __future__ import annotations

from rpoemu.log.docking import docking_line


def _fmt(v: float, unit: str) -> str:
    scale, shown = {"m": (1e3, "mm"), "rad": (1e3, "mrad")}.get(unit, (1.0, unit))
    return f"{v * scale:10.4g} {shown}"


def _block(title: str, block: dict | None) -> list[str]:
    if not block or not block.get("samples"):
        return []
    out = [f"{title}: {block['samples']} samples; RMS / p99 / max (at t)"]
    for axis, s in block.items():
        if isinstance(s, dict) and "rms" in s:
            unit = "rad" if axis.endswith("_rad") else "m"
            name = axis.removesuffix(f"_{unit}")        # shown in mm or mrad, not in m
            out.append(f"  {name:14s} {_fmt(s['rms'], unit)} {_fmt(s['p99'], unit)} "
                       f"{_fmt(s['max'], unit)} (t = {s['t_max_s']:.3f} s)")
    return out


def fidelity(v: dict | None, r: dict) -> list[str]:
    v = v or {}
    return _block("emulation fidelity (plate against its plan), lab frame", v.get("lab")) + \
        _block("emulation fidelity, orbital frame (RTN, orbit units)", v.get("orbit"))


def base_tracking(v: dict | None, r: dict) -> list[str]:
    return _block("base tracking", v)


def phases(v: list | None, r: dict) -> list[str]:
    out = []
    for ph in v or []:
        s = ph["plate_position_m"]
        out.append(f"  phase {ph['phase']:14s} {ph['start_s']:8.2f}-{ph['end_s']:8.2f} s: "
                   f"plate RMS {s.get('rms', 0) * 1e6:.4g} um, max {s.get('max', 0) * 1e6:.4g}"
                   " um")
    return out


def effort(v: dict | None, r: dict) -> list[str]:
    w = (v or {}).get("wheels", {})
    if not w:
        return []
    return [f"effort: wheel current RMS max {max(w['current_rms_A']):.4g} A "
            f"({w['current_rms_over_rating'] * 100:.3g} % of the continuous rating), "
            f"at the drive limit {max(w['time_at_limit_s']):.3g} s; electrical energy "
            f"{w['electrical_energy_J']:.4g} J"]


def timing(t: dict, r: dict) -> list[str]:
    return [f"timing: {t['session_s']:.3f} s of session; deadline misses "
            f"{t.get('deadline_misses', '-')}, missed command periods "
            f"{t.get('missed_command_periods', '-')}; sequence gaps "
            f"{sum(c['seq_gaps'] for c in t['channels'].values())}"]


def events(v: list, r: dict) -> list[str]:
    return [f"  event t = {e['t_s']:.3f} s {e['node']}: {e['kind']}: {e['text']}"
            for e in v if e["kind"] not in ("finished", "stopped")]


def docking(v: dict | None, r: dict) -> list[str]:
    return [docking_line(v)] if v else []
