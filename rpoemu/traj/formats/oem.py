"""CCSDS Orbit Ephemeris Message, KVN, versions 2.0 and 3.0 (CCSDS 502.0-B-2/-3).

Relative OEMs (REF_FRAME a local orbital frame, see :mod:`rpoemu.traj.frames`) give the chaser
relative to the target directly; inertial OEMs (EME2000, GCRF, ICRF) are absolute and need the
target's OEM too. Units in the file are km and km/s. Several segments, COMMENT lines, optional
accelerations (ignored: the planner differentiates what it uses) and covariance blocks
(validated, not used). Interpolation as declared (LAGRANGE, HERMITE, LINEAR; default
LAGRANGE 5) within each segment; consecutive segments may not leave a gap longer than two
sample spacings.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rpoemu.errors import TrajectoryError
from rpoemu.traj.formats.base import AbsoluteStates, TrajectoryFile, TrajectoryReader
from rpoemu.traj.formats.kvn import (
    Line,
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
from rpoemu.traj.segments import impulses_of, join_segments
from rpoemu.traj.types import Interpolation, StateSeries

HEADER = ("CREATION_DATE", "ORIGINATOR", "MESSAGE_ID", "CLASSIFICATION")
META = ("OBJECT_NAME", "OBJECT_ID", "CENTER_NAME", "REF_FRAME", "REF_FRAME_EPOCH",
        "TIME_SYSTEM", "START_TIME", "USEABLE_START_TIME", "USEABLE_STOP_TIME", "STOP_TIME",
        "INTERPOLATION", "INTERPOLATION_DEGREE")
MANDATORY = ("OBJECT_NAME", "OBJECT_ID", "CENTER_NAME", "REF_FRAME", "TIME_SYSTEM",
             "START_TIME", "STOP_TIME")
METHODS = {"LAGRANGE", "HERMITE", "LINEAR"}


class OemReader(TrajectoryReader):
    name = "oem"

    def read(self, path: Path) -> TrajectoryFile:
        lines = read_lines(path)
        _, i = parse_header(path, lines, "CCSDS_OEM_VERS", ("2.0", "3.0"), HEADER)
        segments, defaulted = [], []
        frames, systems, centers = set(), set(), set()
        while i < len(lines):
            if lines[i].text != "META_START":
                raise TrajectoryError(str(path), f"expected META_START, found "
                                      f"{lines[i].text[:40]!r}", line=lines[i].number)
            meta_line = lines[i].number
            meta, i = parse_meta(path, lines, i, META)
            require(path, meta, MANDATORY, meta_line)
            frame = check_choice(path, meta, "REF_FRAME", set(LOCAL_ORBITAL) | INERTIAL,
                                 "frame")
            system = check_choice(path, meta, "TIME_SYSTEM", TIME_SYSTEMS, "time system")
            frames.add(frame in LOCAL_ORBITAL)
            systems.add(system)
            centers.add(meta["CENTER_NAME"][0])
            if len(systems) > 1:
                raise TrajectoryError(str(path), "inconsistent time systems between segments",
                                      line=meta["TIME_SYSTEM"][1], key="TIME_SYSTEM")
            if len(frames) > 1:
                raise TrajectoryError(str(path), "segments mix relative and inertial frames",
                                      line=meta["REF_FRAME"][1], key="REF_FRAME")
            interp = _interpolation(path, meta)
            if "INTERPOLATION" not in meta or ("INTERPOLATION_DEGREE" not in meta
                                               and interp.method == "LAGRANGE"):
                defaulted.append(meta_line)
            times = parse_time_keys(path, meta)
            rows: list[tuple[int, list[float], Line]] = []
            while i < len(lines) and lines[i].text not in ("META_START", "COVARIANCE_START"):
                ln = lines[i]
                if ln.key is not None:
                    raise TrajectoryError(str(path), f"keyword {ln.key} inside the data block",
                                          line=ln.number, key=ln.key)
                rows.append((parse_epoch_field(path, ln),
                             parse_floats(path, ln, (6, 9), "state")[:6], ln))
                i += 1
            if i < len(lines) and lines[i].text == "COVARIANCE_START":
                i = _skip_covariance(path, lines, i)
            if not rows:
                raise TrajectoryError(str(path), "segment has no data lines", line=meta_line)
            segments.append((meta_line, frame, interp, times, rows))
        epochs, states, parts = join_segments(path, segments)
        t = (epochs - epochs[0]) * 1e-9
        r, v = states[:, :3] * 1e3, states[:, 3:6] * 1e3          # km -> m
        kicks = impulses_of(path, t, r, v)          # checks the two sides' positions agree
        system = systems.pop()
        notes = [f"interpolation: LAGRANGE degree 5, the OEM's default, in the segment(s) at "
                 f"line(s) {', '.join(map(str, defaulted))} (no INTERPOLATION or "
                 "INTERPOLATION_DEGREE given)"] if defaulted else []
        first_frame = segments[0][1]
        if first_frame in LOCAL_ORBITAL:
            M = LOCAL_ORBITAL[first_frame]
            return TrajectoryFile(path, system, states=StateSeries(
                t, r @ M.T, v @ M.T, parts, source=str(path), epoch0_ns=int(epochs[0]),
                impulses=kicks), defaults=notes)
        if len(centers) > 1:
            raise TrajectoryError(str(path), "segments have different CENTER_NAME values",
                                  line=segments[-1][0], key="CENTER_NAME")
        return TrajectoryFile(path, system, absolute=AbsoluteStates(
            t, r, v, first_frame, centers.pop(), parts, int(epochs[0]), str(path)),
            defaults=notes)


def _interpolation(path: Path, meta) -> Interpolation:
    method = "LAGRANGE"
    if "INTERPOLATION" in meta:
        method = check_choice(path, meta, "INTERPOLATION", METHODS, "interpolation")
    degree = 5 if method == "LAGRANGE" else (3 if method == "HERMITE" else 1)
    if "INTERPOLATION_DEGREE" in meta:
        value, number = meta["INTERPOLATION_DEGREE"]
        try:
            degree = int(value)
        except ValueError as err:
            raise TrajectoryError(str(path), f"malformed integer {value!r}", line=number,
                                  key="INTERPOLATION_DEGREE") from err
        if not 1 <= degree <= 15:
            raise TrajectoryError(str(path), "INTERPOLATION_DEGREE must be 1..15", line=number,
                                  key="INTERPOLATION_DEGREE")
    return Interpolation(method, degree)


def _skip_covariance(path: Path, lines: list[Line], i: int) -> int:
    start = lines[i].number
    i += 1
    values = 0
    while i < len(lines) and lines[i].text != "COVARIANCE_STOP":
        ln = lines[i]
        if ln.key is None:
            for f in ln.text.split():
                try:
                    if not np.isfinite(float(f)):
                        raise ValueError(f)
                except ValueError as err:
                    raise TrajectoryError(str(path), f"malformed covariance value {f!r}",
                                          line=ln.number) from err
                values += 1
        elif ln.key == "EPOCH":
            if values % 21:
                raise TrajectoryError(str(path), "covariance matrix needs 21 values",
                                      line=ln.number)
        i += 1
    if i == len(lines):
        raise TrajectoryError(str(path), "COVARIANCE_START without COVARIANCE_STOP", line=start)
    if values % 21:
        raise TrajectoryError(str(path), "covariance matrix needs 21 values", line=start)
    return i + 1
