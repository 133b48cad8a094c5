"""What a log gets for viewers (Foxglove): the rig's bodies and the planned paths once, then
at ``FRAME_RATE_HZ`` (the first state pair at or after each 20 ms) the frames, the legs and a
rig-independent ``/plots`` message (emulation error per axis, wheel currents against the
drive's limit, leg strokes, the session's state) that ``deploy/foxglove/rpoemu.json``'s
panels read whatever the rig's name. Foxglove's own messages use its published schemas; the
session's channels are untouched (the same bytes as on the bus). The recorder feeds it live
(:mod:`rpoemu.runtime.nodes.recorder`), ``rpoemu log foxglove`` from an old log."""

from __future__ import annotations

import json
from collections.abc import Callable
from functools import cache
from pathlib import Path

import msgspec
import numpy as np

from rpoemu.runtime.codec import any_encoding
from rpoemu.runtime.messages import BaseState, PlatformState, SessionStatus
from rpoemu.viz.scene import FRAME_RATE_HZ, RigScene

TOPICS = {"tf": "/tf", "rig": "/scene/rig", "legs": "/scene/legs", "paths": "/scene/paths",
          "plots": "/plots"}
"""Log-only channels (not bus keys): what a viewer subscribes to."""
SCHEMA_OF = {"/tf": "foxglove.FrameTransforms", "/scene/rig": "foxglove.SceneUpdate",
             "/scene/legs": "foxglove.SceneUpdate", "/scene/paths": "foxglove.SceneUpdate",
             "/plots": "rpoemu.viz.Plots"}
PATH_POINTS = 2000
"""The planned paths are drawn through at most this many points each (the log stays light)."""
AXES = ("x", "y", "z", "roll", "pitch", "yaw")


class Plots(msgspec.Struct):
    """What the layout's plots read, independent of the rig's name: the plate's pose error
    against its plan (lab, m and rad), the wheel currents with the drive's current limit, the
    legs' strokes (length above the minimum, with the stroke) and the session's state."""

    stamp_ns: int
    error: dict[str, float]
    wheel_currents_A: list[float]
    current_limit_A: float
    leg_strokes_m: list[float]
    stroke_m: float
    state: str


@cache
def schema_of(name: str) -> bytes:
    """Foxglove's published JSON Schema of ``foxglove.<Name>`` (package data), or ours."""
    if name == "rpoemu.viz.Plots":
        return json.dumps({**msgspec.json.schema(Plots), "title": name}).encode()
    path = Path(__file__).resolve().parents[1] / "data" / "foxglove" / f"{name[9:]}.json"
    return json.dumps(json.loads(path.read_text()), separators=(",", ":")).encode()


Write = Callable[[str, str, bytes, int], None]
"""write(topic, schema name, JSON bytes, session time ns): the sink adds its log's offset."""


class SceneRecorder:
    """``ref_t_ns`` (N,) and ``ref_q_m`` (N, 6): the plate's planned pose (lab) over time
    (``ref_t_ns`` an int: the period of a grid from 0, a session's plan);
    ``base_path_m`` (M, >= 2): the base's planned x, y. ``offset_ns`` is added to the
    timestamps inside Foxglove's messages (they must be on the log's log_time axis)."""

    def __init__(self, rig, target_lab_m, ref_t_ns: np.ndarray | int, ref_q_m: np.ndarray,
                 base_path_m: np.ndarray, write: Write, offset_ns: int = 0) -> None:
        self.scene = RigScene(rig, target_lab_m)
        self.write, self.offset_ns = write, offset_ns
        self.every_ns = round(1e9 / FRAME_RATE_HZ)
        self.ref_t_ns = ref_t_ns if isinstance(ref_t_ns, int) else np.asarray(ref_t_ns)
        self.ref_q_m = np.asarray(ref_q_m)
        self.base_path_m = np.asarray(base_path_m)
        self.limit_A = rig.base.motor.peak_current_A          # the drive's current limit
        pg = rig.platform.geometry
        self.leg_min_m, self.stroke_m = pg.leg_min_length_m, pg.leg_max_length_m - \
            pg.leg_min_length_m
        self.next_ns = 0
        self.state = "idle"
        self.base: BaseState | None = None
        self._decode = {t: any_encoding(t) for t in (BaseState, PlatformState, SessionStatus)}
        self._encode = msgspec.json.Encoder().encode

    @classmethod
    def of_setup(cls, setup, write: Write, offset_ns: int = 0) -> SceneRecorder:
        p = setup.playback
        # the plate's path on the period grid: an index, not an array of N stamps
        return cls(setup.rig, setup.session.lab.origin_m, setup.period_ns, p.plate_q,
                   p.base_pos, write, offset_ns)

    def _put(self, which: str, message, t_ns: int) -> None:
        topic = TOPICS[which]
        self.write(topic, SCHEMA_OF[topic], self._encode(message), t_ns)

    def start(self, t_ns: int = 0) -> None:
        self._put("rig", self.scene.static(t_ns + self.offset_ns), t_ns)
        every = max(1, -(-len(self.base_path_m) // PATH_POINTS))
        step = max(1, -(-len(self.ref_q_m) // PATH_POINTS))
        self._put("paths", self.scene.paths(t_ns + self.offset_ns, self.base_path_m[::every],
                                            self.ref_q_m[::step, :3]), t_ns)

    def reference_at(self, stamp_ns: int) -> np.ndarray:
        if isinstance(self.ref_t_ns, int):            # the last period at or before it
            k = stamp_ns // self.ref_t_ns
        else:
            k = int(np.searchsorted(self.ref_t_ns, stamp_ns, side="right")) - 1
        return self.ref_q_m[min(max(k, 0), len(self.ref_q_m) - 1)]

    def on_message(self, t: type, msg, data: bytes, stamp_ns: int) -> None:
        """A recorded message (``msg`` decoded already, or None): base and plate states on
        the frame grid become one frame of transforms, legs and plots."""
        if t is BaseState:
            if stamp_ns >= self.next_ns:
                self.base = msg if msg is not None else self._decode[t](data)
        elif t is PlatformState and self.base is not None and self.base.stamp_ns == stamp_ns:
            self._frame(self.base, msg if msg is not None else self._decode[t](data))
            self.base = None
            self.next_ns = stamp_ns - stamp_ns % self.every_ns + self.every_ns
        elif t is SessionStatus:
            self.state = (msg if msg is not None else self._decode[t](data)).state

    def _frame(self, b: BaseState, p: PlatformState) -> None:
        t = b.stamp_ns
        ref = self.reference_at(t)
        view_ns = t + self.offset_ns
        self._put("tf", self.scene.transforms(view_ns, b.pose_m_rad, b.castor_angles_rad,
                                              b.wheel_angles_rad, p.pose_m_rad, ref), t)
        self._put("legs", self.scene.legs(view_ns, b.pose_m_rad, p.pose_m_rad,
                                          p.leg_lengths_m), t)
        err = np.asarray(p.pose_m_rad) - ref
        err[3:] = (err[3:] + np.pi) % (2 * np.pi) - np.pi
        self._put("plots", Plots(t, dict(zip(AXES, map(float, err), strict=True)),
                                 [float(i) for i in b.motor_currents_A], self.limit_A,
                                 [float(x - self.leg_min_m) for x in p.leg_lengths_m],
                                 self.stroke_m, self.state), t)
