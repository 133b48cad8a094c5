"""``rpoemu replay LOG``: the recorded states and references of a session, in stamp order,
through today's controllers (no plant, no bus), their commands against the recorded ones.
For unchanged code and gains: "identical"; else the first stamp and channel that diverge and
the size of the difference over the run. ``--base-controller`` asks what another law would
have commanded on that run: open loop (its commands never reached the plant, whose states are
the recorded ones), so its difference says how the laws differ, not how the run would have;
a law that commands another kind (wheel speeds for voltages) is not comparable value by
value: its commands' size is said instead, and such a what-if exits 0.
``--rig`` replays with another rig file's controller gains and models."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import msgspec
import numpy as np

from rpoemu.errors import InputError
from rpoemu.runtime import convert
from rpoemu.runtime.messages import (
    BaseReference,
    BaseState,
    LegCommand,
    PlatformReference,
    PlatformState,
    WheelCommand,
)

CHANNELS = {"base/cmd": (BaseState, BaseReference, WheelCommand),
            "platform/cmd": (PlatformState, PlatformReference, LegCommand)}


@dataclass
class Diff:
    """Replayed against recorded commands of one channel."""

    compared: int = 0
    first_ns: int | None = None
    first_max_abs: float = 0.0
    max_abs: float = 0.0
    sum_sq: float = 0.0
    count: int = 0
    modes: set = field(default_factory=set)
    unmatched: int = 0
    """Recorded commands with no state and reference to replay (or the other way)."""
    replayed_sum_sq: float = 0.0
    replayed_max: float = 0.0

    def add(self, stamp_ns: int, recorded: np.ndarray, replayed: np.ndarray, mode: tuple):
        self.compared += 1
        self.modes.add(mode)
        self.replayed_sum_sq += float(np.sum(replayed * replayed))
        self.replayed_max = max(self.replayed_max, float(np.abs(replayed).max()))
        d = np.abs(replayed - recorded) if mode[0] == mode[1] else np.full(6, math.inf)
        m = float(d.max())
        if m > 0 and self.first_ns is None:
            self.first_ns, self.first_max_abs = stamp_ns, m
        if math.isfinite(m):
            self.max_abs = max(self.max_abs, m)
            self.sum_sq += float(np.sum(d * d))
            self.count += d.size

    def to_dict(self, tolerance: float) -> dict:
        (rec, rep), *more = sorted(self.modes) if self.modes else [("", "")]
        comparable = rec == rep and not more
        out = {"compared": self.compared, "unmatched": self.unmatched,
               "identical": self.compared > 0 and self.first_ns is None,
               "recorded_mode": rec, "replayed_mode": rep, "comparable": comparable,
               "max_abs_diff": self.max_abs if comparable else None,
               "rms_diff": (math.sqrt(self.sum_sq / self.count) if self.count else 0.0)
               if comparable else None,
               "replayed_rms": math.sqrt(self.replayed_sum_sq / max(1, 6 * self.compared)),
               "replayed_max_abs": self.replayed_max,
               "within_tolerance": self.compared > 0 and comparable
               and self.max_abs <= tolerance}
        if self.first_ns is not None:
            out["first_divergence"] = {"stamp_ns": self.first_ns, "t_s": self.first_ns * 1e-9,
                                       "max_abs": self.first_max_abs}
        return out


def _controllers(rig, session, base_law: str | None):
    from rpoemu.control import base_controller_class, platform_controller_class

    base = base_controller_class(base_law or session.control.base)(
        rig.controller_base_model, rig.base_controller)
    plate = platform_controller_class(session.control.platform)(
        rig.controller_platform_model, rig.platform_controller, rig.simulation.gravity_m_s2)
    base.reset()
    plate.reset()
    return {"base/cmd": base, "platform/cmd": plate}


def replay(path: Path, base_law: str | None = None, rig_path: str | None = None,
           tolerance: float = 0.0) -> dict:
    from rpoemu.log.model import open_log
    from rpoemu.rig import at_control_rate, load_rig
    from rpoemu.runtime.mcap_log import read_log

    log = open_log(path)
    prov = log.provenance
    if prov.rig is None or prov.session is None:
        raise InputError(str(path), "its rig or session text is missing: "
                         + "; ".join(prov.problems))
    rate = prov.control_rate_Hz
    rig = at_control_rate(load_rig(rig_path) if rig_path else prov.rig, rate)
    recorded_law = prov.options.get("base_controller") or prov.session.control.base
    law = base_law or recorded_law
    ctrls = _controllers(rig, msgspec.structs.replace(
        prov.session, control=msgspec.structs.replace(prov.session.control, base=recorded_law)),
        law)
    period = round(1e9 / rate)
    refs: dict[str, dict[int, tuple]] = {c: {} for c in CHANNELS}
    states: dict[str, dict[int, object]] = {c: {} for c in CHANNELS}
    cmds: dict[str, dict[int, object]] = {c: {} for c in CHANNELS}
    for _, _, _, _, msg in read_log(path, log_time_order=False):
        for ch, (st, rf, cm) in CHANNELS.items():
            if isinstance(msg, rf):
                w = convert.reference_window(msg)
                for i in range(len(msg.pose_m_rad)):
                    refs[ch][msg.stamp_of(i)] = (w, i)
            elif isinstance(msg, st):
                states[ch][msg.stamp_ns] = msg
            elif isinstance(msg, cm):
                cmds[ch][msg.stamp_ns] = msg
    diffs = {ch: Diff() for ch in CHANNELS}
    for ch, ctrl in ctrls.items():
        d = diffs[ch]
        for stamp in sorted(states[ch]):
            ref = refs[ch].get(stamp)
            if ref is None or stamp % period:
                continue
            state = states[ch][stamp]
            if ch == "base/cmd":
                cmd = ctrl.step(stamp, convert.base_reference(*ref),
                                convert.base_measurement(state))
                replayed = convert.wheel_cmd_msg(stamp, 0, cmd)
            else:
                cmd = ctrl.step(stamp, convert.platform_reference(*ref),
                                convert.platform_measurement(state))
                replayed = convert.leg_cmd_msg(stamp, 0, cmd)
            rec = cmds[ch].pop(stamp, None)
            if rec is None:
                d.unmatched += 1
                continue
            d.add(stamp, np.array(rec.values), np.array(replayed.values),
                  (rec.mode, replayed.mode))
        d.unmatched += len(cmds[ch])
    channels = {ch: d.to_dict(tolerance) for ch, d in diffs.items()}
    diverged = [ch for ch, c in channels.items() if not c["identical"]]
    first = min((channels[c]["first_divergence"]["stamp_ns"], c) for c in diverged
                if "first_divergence" in channels[c]) if diverged else None
    return {"log": str(path), "controllers": {"base": law, "platform":
                                              prov.session.control.platform},
            "recorded_base_controller": recorded_law, "open_loop": law != recorded_law,
            "rig": rig_path or "the log's", "tolerance": tolerance, "channels": channels,
            "verdict": "identical" if not diverged else "diverged",
            "first_divergence": None if first is None else
            {"channel": first[1], "stamp_ns": first[0], "t_s": first[0] * 1e-9},
            "within_tolerance": all(c["within_tolerance"] for c in channels.values()),
            "comparable": all(c["comparable"] for c in channels.values())}
