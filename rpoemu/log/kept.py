"""The built-in metrics' accumulators (:class:`rpoemu.log.registry.Accumulator`): what they
keep as the log streams, in bounded memory (per-sample errors as float32, everything else
summed)."""

from __future__ import annotations

import math

import numpy as np

from rpoemu.log.accumulate import Effort, Errors, Windows, wrapped
from rpoemu.log.docking import ContactWatch
from rpoemu.log.frames import attitude_error
from rpoemu.log.metric import Accumulator, Context, Kept

PLATE_LAB_AXES = ("x_m", "y_m", "z_m", "roll_rad", "pitch_rad", "yaw_rad")
PLATE_ORBIT_AXES = ("R_m", "T_m", "N_m", "rot_x_rad", "rot_y_rad", "rot_z_rad")
"""Orbital frame: the position error in RTN (orbit metres); the attitude error as a rotation
vector in the chaser's body axes."""
BASE_AXES = ("x_m", "y_m", "yaw_rad")
HOLD_SPEED_M_S = 1e-5
"""A planned plate speed below this (lab) is a hold."""
REFERENCES = {"BaseReference": "BaseState", "PlatformReference": "PlatformState"}


class StateCounts(Accumulator):
    """States kept (inside the window, finite) and those left out as not finite: counted by
    the analysis itself as it keeps them (:mod:`rpoemu.log.metrics`)."""

    def __init__(self, ctx: Context, kept: Kept) -> None:
        super().__init__(ctx, kept)
        self.kept = 0
        self.non_finite = 0


class Channels(Accumulator):
    """Per channel: messages, first and last stamp, sequence gaps and messages lost; and the
    messages the recorder or the reader could not read (``malformed``)."""

    def __init__(self, ctx: Context, kept: Kept) -> None:
        super().__init__(ctx, kept)
        self.channels: dict[str, dict] = {}
        self.malformed = 0

    def batch(self, batch, cols) -> None:
        topic, schema, seq = batch.channel.topic, batch.channel.schema, batch.sequence
        c = self.channels.get(topic)
        if c is None:
            c = self.channels[topic] = {"schema": schema, "count": 0, "seq_gaps": 0,
                                        "seq_lost": 0, "first_ns": int(batch.session_ns[0]),
                                        "last_ns": 0, "_last_seq": None}
        c["count"] += len(seq)
        if topic.endswith("#malformed"):      # what the recorder could not read a stamp of
            self.malformed += len(seq)
        self.malformed += cols.malformed
        c["first_ns"] = min(c["first_ns"], int(batch.session_ns.min()))
        c["last_ns"] = max(c["last_ns"], int(batch.session_ns.max()))
        full = seq if c["_last_seq"] is None else np.concatenate([[c["_last_seq"]], seq])
        steps = np.diff(full)
        c["seq_gaps"] += int((steps > 1).sum())
        c["seq_lost"] += int(np.clip(steps - 1, 0, None).sum())
        c["_last_seq"] = int(seq[-1])


class Happenings(Accumulator):
    """The session's events, statuses and heartbeats, as logged."""

    SCHEMAS = frozenset({"SessionEvent", "SessionStatus", "Heartbeat"})

    def __init__(self, ctx: Context, kept: Kept) -> None:
        super().__init__(ctx, kept)
        self.events: list[dict] = []
        self.statuses: list[dict] = []
        self.beats: dict[str, list[tuple[int, int]]] = {}

    def message(self, name: str, d: dict) -> None:
        t = d["stamp_ns"].tolist()
        if name == "SessionEvent":
            for t_ns, node, kind, text in zip(t, d["node"], d["kind"], d["text"], strict=True):
                self.events.append({"t_s": t_ns * 1e-9, "node": node, "kind": kind,
                                    "text": str(text)})
        elif name == "SessionStatus":
            for t_ns, state, reason in zip(t, d["state"], d["reason"], strict=True):
                self.statuses.append({"t_s": t_ns * 1e-9, "state": state, "reason": reason})
        else:
            for t_ns, node, wall in zip(t, d["node"], d["wall_ns"].tolist(), strict=True):
                self.beats.setdefault(node, []).append((t_ns, int(wall)))

    def ordered_events(self) -> list[dict]:
        """The events in log order (a log's log time is its session stamp plus one offset:
        a stable sort by stamp is that order)."""
        return sorted(self.events, key=lambda e: e["t_s"])


class Tracking(Accumulator):
    """States against their reference samples at equal stamps: the base's errors, the
    plate's in the lab and in the orbital frame; states whose reference window has not come
    yet wait for it (tried again when one comes)."""

    SCHEMAS = frozenset(REFERENCES)

    def __init__(self, ctx: Context, kept: Kept) -> None:
        super().__init__(ctx, kept)
        self.series = kept.series
        self.refs = {"BaseState": Windows(), "PlatformState": Windows()}
        self.base = Errors(BASE_AXES)
        self.plate = Errors(PLATE_LAB_AXES)
        self.orbit = Errors(PLATE_ORBIT_AXES)
        self.pending: dict[str, list] = {"BaseState": [], "PlatformState": []}

    def message(self, name: str, d: dict) -> None:
        state = REFERENCES[name]
        self.refs[state].add(d)
        pending, self.pending[state] = self.pending[state], []
        for d_state in pending:                # states that came before this window:
            self.states(state, d_state)        # tracked now (counted when they came)

    def waiting(self) -> int:
        """States still without a reference sample."""
        return sum(len(d["stamp_ns"]) for v in self.pending.values() for d in v)

    def states(self, name: str, d: dict) -> None:
        t = d["stamp_ns"]
        idx, ref = self.refs[name].match(t)
        if idx.size < t.size:
            rest = np.setdiff1d(np.arange(t.size), idx)
            self.pending[name].append({k: v[rest] for k, v in d.items()})
        if not idx.size:
            return
        if name == "BaseState":
            e = d["pose_m_rad"][idx] - ref["pose_m_rad"]
            e[:, 2] = wrapped(e[:, 2])
            self.base.add(t[idx], e, _moving(ref))
            for key, values in (("base_ref", ref["pose_m_rad"]),
                                ("base", d["pose_m_rad"][idx]), ("base_error", e)):
                self.series.add(key, t[idx], values)
            return
        pose, rp = d["pose_m_rad"][idx], ref["pose_m_rad"]
        e = pose - rp
        e[:, 3:] = wrapped(e[:, 3:])
        moving = _moving(ref)
        self.plate.add(t[idx], e, moving)
        for key, values in (("plate_ref", rp), ("plate", pose), ("plate_error", e)):
            self.series.add(key, t[idx], values)
        lab = self.ctx.lab
        if lab is not None:
            rot = attitude_error(rp, pose) @ lab.A          # body axes of the chaser
            orbit = np.column_stack([lab.vector(e[:, :3]), rot])
            self.orbit.add(t[idx], orbit, moving)
            self.series.add("plate_error_orbit", t[idx], orbit)


class Efforts(Accumulator):
    """Wheel currents and voltages, leg forces and the legs' mechanical work, summed."""

    def __init__(self, ctx: Context, kept: Kept) -> None:
        super().__init__(ctx, kept)
        self.series = kept.series
        self.wheels, self.legs = Effort(), Effort()
        self.leg_work_J = 0.0
        rig = ctx.prov.rig
        self.wheel_limit_A = rig.base.motor.peak_current_A if rig else math.inf
        self.leg_limit_N = rig.platform.actuator.force_limit_N if rig and rig.platform \
            else math.inf

    def states(self, name: str, d: dict) -> None:
        if name == "BaseState":
            self.wheels.add(d["motor_currents_A"], d["motor_voltages_V"], self.wheel_limit_A)
            self.series.add("wheel_current_A", d["stamp_ns"], d["motor_currents_A"])
            return
        forces = d["leg_forces_N"]
        self.series.add("leg_force_N", d["stamp_ns"], forces)
        self.legs.add(forces, None, self.leg_limit_N)
        self.leg_work_J += float(np.abs(forces * d["leg_speeds_m_s"]).sum()) * \
            self.ctx.period_ns * 1e-9


class Contact(Accumulator):
    """The plate's states for the docking verdict at first contact (None without a lab map:
    no target to dock with)."""

    def __init__(self, ctx: Context, kept: Kept) -> None:
        super().__init__(ctx, kept)
        self.watch = ContactWatch(ctx.lab, ctx.prov.session.docking) if ctx.lab else None

    def states(self, name: str, d: dict) -> None:
        if name == "PlatformState" and self.watch is not None:
            self.watch.add(d["stamp_ns"], d["pose_m_rad"], d["velocity_m_s_rad_s"])


def _moving(ref: dict) -> np.ndarray:
    v = ref["velocity_m_s_rad_s"]
    return np.abs(v).max(1) > HOLD_SPEED_M_S
