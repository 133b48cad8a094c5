"""CCSDS Attitude Ephemeris Message, KVN, versions 1.0 and 2.0 (CCSDS 504.0-B-1/-2).

Only ATTITUDE_TYPE = QUATERNION. Version 1.0 declares ATTITUDE_DIR (A2B or B2A) and
QUATERNION_TYPE (FIRST: scalar first, LAST: scalar last); version 2.0 is always scalar last and
from REF_FRAME_A to REF_FRAME_B, and a QUATERNION_TYPE keyword there is an error.

Interpretation (stated, since the files leave it to the reader): an A2B quaternion gives the
attitude of frame B relative to frame A, i.e. R(q) maps B components into A (v_A = R v_B);
B2A is its conjugate. REF_FRAME_A may be a local orbital frame (the attitude is then relative
to the target's frame directly) or inertial (then the target's absolute OEM is needed).
Interpolation between samples is slerp.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rpoemu.errors import TrajectoryError
from rpoemu.model.rotations import matrix_to_quat, quat_conj, quat_to_matrix
from rpoemu.traj.formats.base import TrajectoryFile, TrajectoryReader
from rpoemu.traj.formats.kvn import (
    check_choice,
    parse_epoch_field,
    parse_floats,
    parse_header,
    parse_meta,
    parse_time_keys,
    read_lines,
    require,
)
from rpoemu.traj.frames import INERTIAL, LOCAL_ORBITAL, TIME_SYSTEMS
from rpoemu.traj.segments import join_segments
from rpoemu.traj.types import AttitudeSeries, Interpolation
from rpoemu.traj.validate import check_unit_quaternions

HEADER = ("CREATION_DATE", "ORIGINATOR", "MESSAGE_ID", "CLASSIFICATION")
META = ("OBJECT_NAME", "OBJECT_ID", "CENTER_NAME", "REF_FRAME_A", "REF_FRAME_B",
        "ATTITUDE_DIR", "TIME_SYSTEM", "START_TIME", "USEABLE_START_TIME", "USEABLE_STOP_TIME",
        "STOP_TIME", "ATTITUDE_TYPE", "QUATERNION_TYPE", "INTERPOLATION_METHOD",
        "INTERPOLATION_DEGREE")


class AemReader(TrajectoryReader):
    name = "aem"

    def read(self, path: Path) -> TrajectoryFile:
        lines = read_lines(path)
        version, i = parse_header(path, lines, "CCSDS_AEM_VERS", ("1.0", "2.0"), HEADER)
        mandatory = ("OBJECT_NAME", "OBJECT_ID", "REF_FRAME_A", "REF_FRAME_B", "TIME_SYSTEM",
                     "START_TIME", "STOP_TIME", "ATTITUDE_TYPE")
        if version == "1.0":
            mandatory += ("ATTITUDE_DIR",)
        segments, systems, frames_a = [], set(), set()
        while i < len(lines):
            if lines[i].text != "META_START":
                raise TrajectoryError(str(path), f"expected META_START, found "
                                      f"{lines[i].text[:40]!r}", line=lines[i].number)
            meta_line = lines[i].number
            meta, i = parse_meta(path, lines, i, META)
            require(path, meta, mandatory, meta_line)
            systems.add(check_choice(path, meta, "TIME_SYSTEM", TIME_SYSTEMS, "time system"))
            if len(systems) > 1:
                raise TrajectoryError(str(path), "inconsistent time systems between segments",
                                      line=meta["TIME_SYSTEM"][1], key="TIME_SYSTEM")
            frame_a = check_choice(path, meta, "REF_FRAME_A", set(LOCAL_ORBITAL) | INERTIAL,
                                   "frame")
            frames_a.add(frame_a)
            if len(frames_a) > 1:
                raise TrajectoryError(str(path), "segments use different REF_FRAME_A",
                                      line=meta["REF_FRAME_A"][1], key="REF_FRAME_A")
            check_choice(path, meta, "ATTITUDE_TYPE", {"QUATERNION"}, "attitude type")
            scalar_first, b2a = _conventions(path, version, meta)
            if i >= len(lines) or lines[i].text != "DATA_START":
                raise TrajectoryError(str(path), "expected DATA_START after META_STOP",
                                      line=lines[min(i, len(lines) - 1)].number)
            i += 1
            rows = []
            while i < len(lines) and lines[i].text != "DATA_STOP":
                ln = lines[i]
                if ln.key is not None:
                    raise TrajectoryError(str(path), f"keyword {ln.key} inside the data block",
                                          line=ln.number, key=ln.key)
                q = parse_floats(path, ln, (4,), "quaternion")
                q = q if scalar_first else [q[3], q[0], q[1], q[2]]
                rows.append((parse_epoch_field(path, ln), q, ln))
                i += 1
            if i == len(lines):
                raise TrajectoryError(str(path), "DATA_START without DATA_STOP", line=meta_line)
            i += 1
            if not rows:
                raise TrajectoryError(str(path), "segment has no data lines", line=meta_line)
            qs = check_unit_quaternions(str(path), np.array([r[1] for r in rows]),
                                        [r[2].number for r in rows])
            if b2a:
                qs = quat_conj(qs)
            rows = [(e, list(q), ln) for (e, _, ln), q in zip(rows, qs, strict=True)]
            times = parse_time_keys(path, meta)
            if len(rows) == 1:           # one attitude: held over the segment's span
                rows = _held(rows[0], times)
            segments.append((meta_line, frame_a, Interpolation("SLERP", 1), times, rows))
        epochs, q, _ = join_segments(path, segments)
        frame = frames_a.pop()
        if frame in LOCAL_ORBITAL:                      # express relative to RTN
            q = matrix_to_quat(LOCAL_ORBITAL[frame] @ quat_to_matrix(q))
            frame = "RTN"
        att = AttitudeSeries((epochs - epochs[0]) * 1e-9, q, source=str(path),
                             epoch0_ns=int(epochs[0]))
        return TrajectoryFile(path, systems.pop(), attitude=att, attitude_frame=frame)


def _held(row: tuple, times: dict[str, int]) -> list[tuple]:
    """A segment of one attitude line: that attitude from its (useable) start to its stop,
    as two samples (constant under SLERP). A segment whose start is its stop stays one
    sample (and is refused for SLERP, which needs two)."""
    epoch, q, ln = row
    lo = times.get("USEABLE_START_TIME", times["START_TIME"])
    hi = times.get("USEABLE_STOP_TIME", times["STOP_TIME"])
    inside = times["START_TIME"] <= epoch <= times["STOP_TIME"]   # else join_segments says so
    return [(lo, q, ln), (hi, q, ln)] if hi > lo and inside else [row]


def _conventions(path: Path, version: str, meta) -> tuple[bool, bool]:
    """(scalar first?, B2A?) from the version's rules."""
    if version == "2.0":
        if "QUATERNION_TYPE" in meta:
            raise TrajectoryError(str(path), "QUATERNION_TYPE is not allowed in AEM 2.0 "
                                  "(quaternions are scalar-last)",
                                  line=meta["QUATERNION_TYPE"][1], key="QUATERNION_TYPE")
        if "ATTITUDE_DIR" in meta:
            raise TrajectoryError(str(path), "ATTITUDE_DIR is not allowed in AEM 2.0",
                                  line=meta["ATTITUDE_DIR"][1], key="ATTITUDE_DIR")
        return False, False
    if "QUATERNION_TYPE" not in meta:
        raise TrajectoryError(str(path), "missing mandatory keyword QUATERNION_TYPE",
                              line=meta["ATTITUDE_TYPE"][1], key="QUATERNION_TYPE")
    qtype = check_choice(path, meta, "QUATERNION_TYPE", {"FIRST", "LAST"}, "quaternion type")
    direction = check_choice(path, meta, "ATTITUDE_DIR", {"A2B", "B2A"}, "attitude direction")
    return qtype == "FIRST", direction == "B2A"
