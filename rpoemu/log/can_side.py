"""The CAN side of a log: the candump files the CAN backend writes beside it
(``<log stem>.can-<bus>.log``, :mod:`rpoemu.drivers.raw_log`) against what ``rpoemu
can-budget`` predicts for the rig's buses.

Per bus: frames by CANopen function and by node (CiA 301's predefined connection set, the
COB-ID's top four bits), control cycles (SYNC to SYNC), the bus time of each cycle's frames
with their real stuff bits (each frame's bit stream built and stuffed, its CRC-15 computed:
ISO 11898-1) against the budget's worst case, SYNC interval jitter (a realtime session's;
a lockstep session's cycles follow the host), and every EMCY with its error code."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rpoemu.errors import InputError
from rpoemu.log.metric import Metric

FUNCTIONS = {0: "NMT", 1: "SYNC/EMCY", 2: "TIME", 3: "TPDO1", 4: "RPDO1", 5: "TPDO2",
             6: "RPDO2", 7: "TPDO3", 8: "RPDO3", 9: "TPDO4", 10: "RPDO4", 11: "SDO tx",
             12: "SDO rx", 14: "heartbeat"}
"""CiA 301 predefined connection set: COB-ID >> 7 -> function (node id = COB-ID & 0x7F)."""
SYNC_ID = 0x080


def can_logs(log_path: Path) -> dict[str, Path]:
    """The candump files beside ``log_path``, by bus name."""
    stem = log_path.with_suffix("").name
    prefix = f"{stem}.can-"
    return {p.name[len(prefix):-len(".log")]: p
            for p in sorted(log_path.parent.glob(f"{stem}.can-*.log"))}


def read_candump(path: Path) -> dict[str, np.ndarray]:
    """A candump log (``(t) channel ID#DATA [T|R]``) as arrays: ``t_s``, ``cob_id``,
    ``extended``, ``rtr``, ``dlc``, ``data`` (n, 8), ``tx`` (sent by the master).
    :raises InputError: a line that is not a classic CAN frame, with its line number"""
    t, ids, ext, rtr, dlc, tx, data = [], [], [], [], [], [], []
    with path.open() as f:
        for lineno, line in enumerate(f, 1):
            parts = line.split()
            if not parts:
                continue
            try:
                if len(parts) < 3 or parts[0][0] != "(" or "##" in parts[2]:
                    raise ValueError("not (time) channel ID#DATA")
                ident, _, payload = parts[2].partition("#")
                t.append(float(parts[0][1:-1]))
                ids.append(int(ident, 16))
                ext.append(len(ident) == 8)
                is_rtr = payload[:1] in ("R", "r")
                rtr.append(is_rtr)
                raw = b"" if is_rtr else bytes.fromhex(payload)
                if len(raw) > 8:
                    raise ValueError("more than 8 data bytes")
                dlc.append(int(payload[1:] or 0) if is_rtr else len(raw))
                data.append(raw.ljust(8, b"\0"))
                tx.append(len(parts) > 3 and parts[3] == "T")
            except (ValueError, IndexError) as e:
                raise InputError(str(path), f"not a candump frame: {e}", line=lineno) from e
    n = len(t)
    return {"t_s": np.array(t, float), "cob_id": np.array(ids, np.int64),
            "extended": np.array(ext, bool), "rtr": np.array(rtr, bool),
            "dlc": np.array(dlc, np.int64), "tx": np.array(tx, bool),
            "data": np.frombuffer(b"".join(data), np.uint8).reshape(n, 8)}


def _stats(x: np.ndarray) -> dict:
    if not x.size:
        return {}
    return {"mean": float(x.mean()), "p50": float(np.percentile(x, 50)),
            "p99": float(np.percentile(x, 99)), "max": float(x.max()),
            "min": float(x.min())}


def analyze_bus(frames: dict[str, np.ndarray], bitrate_bps: int, rate_Hz: float,
                predicted, names: dict[int, str], realtime: bool) -> dict:
    """One bus's frames (``read_candump``) against its budget (``BusBudget`` or None)."""
    order = np.argsort(frames["t_s"], kind="stable")      # two writer threads: by time
    f = {k: v[order] for k, v in frames.items()}
    cob, t = f["cob_id"], f["t_s"]
    std = ~f["extended"]
    func = np.where(std, cob >> 7, -1)
    node = np.where(std, cob & 0x7F, -1)
    from rpoemu.log.frame_bits import stuffed_bits  # numba: only when a bus is analysed

    bits = stuffed_bits(cob, f["extended"], f["rtr"], f["dlc"], f["data"])
    by_function: dict[str, int] = {}
    for code, count in zip(*np.unique(func, return_counts=True), strict=True):
        by_function[FUNCTIONS.get(int(code), "extended" if code < 0 else f"0x{code << 7:03X}")
                    ] = int(count)
    sync = np.flatnonzero(std & (cob == SYNC_ID))
    emcy_mask = std & (func == 1) & (node > 0)
    if "SYNC/EMCY" in by_function:
        del by_function["SYNC/EMCY"]
        by_function["SYNC"], by_function["EMCY"] = int(sync.size), int(emcy_mask.sum())
    by_node = {}
    for nid in np.unique(node[(node > 0) & (func != 1) | emcy_mask]).tolist():
        here = node == nid
        by_node[str(nid)] = {"drive": names.get(nid, ""), "frames": int(here.sum()),
                             "received_by_master": int((here & ~f["tx"]).sum()),
                             "sent_by_master": int((here & f["tx"]).sum())}
    out: dict = {"frames": int(cob.size), "bitrate_bps": bitrate_bps, "rate_Hz": rate_Hz,
                 "by_function": dict(sorted(by_function.items())), "by_node": by_node,
                 "cycles": max(int(sync.size) - 1, 0),
                 "before_first_sync": int(sync[0]) if sync.size else int(cob.size),
                 "after_last_sync": int(cob.size - sync[-1] - 1) if sync.size else 0}
    if sync.size >= 2:
        # cycle k: from SYNC k up to (not including) SYNC k + 1
        cyc_bits = np.add.reduceat(bits[sync[0]:sync[-1]], sync[:-1] - sync[0])
        cyc_frames = np.diff(sync)
        period = 1.0 / rate_Hz
        out["bits_per_cycle"] = _stats(cyc_bits.astype(float))
        out["frames_per_cycle"] = _stats(cyc_frames.astype(float))
        out["load"] = {"mean": float(cyc_bits.mean() / bitrate_bps / period),
                       "max": float(cyc_bits.max() / bitrate_bps / period)}
        if predicted is not None:
            out["predicted"] = {"bits_per_cycle_worst_case": predicted.bits_per_cycle,
                                "load_worst_case": predicted.load, "limit": predicted.limit,
                                "fits": predicted.fits}
            out["cycles_over_prediction"] = int((cyc_bits > predicted.bits_per_cycle).sum())
            out["measured_over_predicted"] = float(cyc_bits.mean() / predicted.bits_per_cycle)
        dt = np.diff(t[sync])
        out["sync_interval_s"] = _stats(dt)
        if realtime:
            dev = np.abs(dt - period)
            out["sync_jitter_s"] = {"rms": float(np.sqrt(np.mean((dt - period) ** 2))),
                                    "p99": float(np.percentile(dev, 99)),
                                    "max": float(dev.max())}
        else:
            out["sync_jitter_s"] = None
            out["sync_jitter_note"] = "lockstep: the cycles follow the host, not a clock"
    out["emcy"] = [_emcy(f, int(i), sync, t, rate_Hz, names)
                   for i in np.flatnonzero(emcy_mask)]
    return out


def _emcy(f: dict, i: int, sync: np.ndarray, t: np.ndarray, rate_Hz: float,
          names: dict[int, str]) -> dict:
    d = bytes(f["data"][i][: f["dlc"][i]])
    nid = int(f["cob_id"][i] & 0x7F)
    cycle = int(np.searchsorted(sync, i, side="right") - 1)
    return {"node": nid, "drive": names.get(nid, ""),
            "code": f"0x{int.from_bytes(d[:2], 'little'):04X}" if len(d) >= 2 else "",
            "register": f"0x{d[2]:02X}" if len(d) >= 3 else "",
            "manufacturer": d[3:].hex(), "cycle": cycle,
            "t_s": cycle / rate_Hz if cycle >= 0 else None,   # since the first SYNC
            "wall_s": float(t[i])}


def analyze_can(log_path: Path, rig, clock: str, wheel_mode: str = "") -> dict:
    """Every bus with a candump file beside ``log_path``; {} when there is none. ``rig``:
    the log's own (its ``[can]`` gives the bitrates, the rate and the drives);
    ``wheel_mode``: the wheel drives' mode the session ran them in (its metadata's
    ``can_wheel_mode``), for a rig that leaves it to the base controller."""
    files = can_logs(log_path)
    if not files:
        return {}
    cfg = getattr(rig, "can", None)
    if cfg is None:
        return {bus: {"file": str(p), "problem": "the log's rig has no [can] section"}
                for bus, p in files.items()}
    import msgspec

    from rpoemu.drivers.can_config import budgets, with_wheel_modes

    if wheel_mode:
        cfg = msgspec.structs.replace(cfg, drive=[
            msgspec.structs.replace(d, mode=wheel_mode) if d.kind == "smartmotor" else d
            for d in cfg.drive])
    predicted = {b.bus: b for b in budgets(with_wheel_modes(cfg))}
    out = {}
    for bus, path in files.items():
        spec = next((b for b in cfg.bus if b.name == bus), None)
        if spec is None:
            out[bus] = {"file": str(path), "problem": f"the rig has no bus {bus!r}"}
            continue
        names = {d.node_id: d.name for d in cfg.drive if d.bus == bus}
        r = analyze_bus(read_candump(path), spec.bitrate_bps, cfg.rate_Hz,
                        predicted.get(bus), names, clock == "realtime")
        out[bus] = {"file": str(path), **r}
    return out



def _summary(kept, ctx) -> dict | None:
    meta = ctx.prov.metadata
    return analyze_can(ctx.log.path, ctx.prov.rig, meta.get("clock", ""),
                       meta.get("can_wheel_mode", "")) or None


def _text(buses: dict | None, result: dict) -> list[str]:
    out = []
    for bus, c in (buses or {}).items():
        if "problem" in c:
            out.append(f"CAN bus {bus}: {c['problem']}")
            continue
        line = f"CAN bus {bus}: {c['frames']} frames, {c['cycles']} cycles"
        if "load" in c:
            line += (f"; bus time per cycle mean {c['bits_per_cycle']['mean']:.0f} / max "
                     f"{c['bits_per_cycle']['max']:.0f} bits (load {c['load']['mean']:.1%} / "
                     f"{c['load']['max']:.1%})")
        if "predicted" in c:
            line += (f", predicted worst case {c['predicted']['bits_per_cycle_worst_case']} "
                     f"({c['predicted']['load_worst_case']:.1%}), {c['cycles_over_prediction']}"
                     " cycles above it")
        if c.get("sync_jitter_s"):
            line += f"; SYNC jitter max {c['sync_jitter_s']['max'] * 1e6:.0f} us"
        out.append(line + f"; {len(c['emcy'])} EMCY")
        out += [f"  EMCY node {e['node']} {e['drive']}: code {e['code']} at cycle {e['cycle']}"
                for e in c["emcy"]]
    return out


METRIC = Metric("can", "bits, s", "per CAN bus with a candump file beside the log: frames by "
                "function and node, bus time and load per cycle against the budget, SYNC "
                "jitter, EMCYs", _summary, text=_text, beside_log=True)
"""The CAN backend's own analysis (``rpoemu.registry.METRICS`` finds it by name)."""
