"""``rpoemu log foxglove OLD -o VIEW``: a copy of a log for viewers. Every message as it was,
the scene of :mod:`rpoemu.viz.recording` added (replacing one the log had) from the log's
own rig, lab mapping, references and states, and the log times moved to the session's real
date (``started_utc`` + session time: a viewer shows when it ran, not 1970; every message's
``stamp_ns`` still holds the session clock). Analyse the original: the copy is for looking."""

from __future__ import annotations

from datetime import datetime
from pathlib import Path

import numpy as np
from mcap.reader import make_reader

from rpoemu.errors import InputError, RecordingError
from rpoemu.runtime.mcap_log import LogWriter
from rpoemu.runtime.messages import MESSAGE_TYPES, BaseReference, PlatformReference
from rpoemu.viz.recording import TOPICS, SceneRecorder, schema_of


def _messages(path: Path):
    """(topic, schema name, log_time, publish_time, sequence, bytes) in log-time order."""
    try:
        with path.open("rb") as f:
            for schema, channel, m in make_reader(f).iter_messages(log_time_order=True):
                yield (channel.topic, schema.name if schema else "", m.log_time,
                       m.publish_time, m.sequence, m.data)
    except Exception as err:  # noqa: BLE001 - mcap raises several kinds; say which file
        raise RecordingError(f"{path}: cannot be read to the end ({type(err).__name__}: "
                             f"{err}); `rpoemu log recover` it first") from err


def _type(schema: str):
    return MESSAGE_TYPES.get(schema.removeprefix("rpoemu.")) if schema.startswith("rpoemu.") \
        else None


def references(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The plate's planned poses (stamps, (N, 6)) and the base's planned x, y, from the
    log's reference windows."""
    import msgspec

    dec = {t: msgspec.json.Decoder(t).decode for t in (BaseReference, PlatformReference)}
    plate: dict[int, list] = {}
    base: dict[int, list] = {}
    for _, schema, _, _, _, data in _messages(path):
        t = _type(schema)
        if t in dec:
            w = dec[t](data)
            into = plate if t is PlatformReference else base
            for i, pose in enumerate(w.pose_m_rad):
                into[w.stamp_of(i)] = pose
    if not plate:
        raise InputError(str(path), "holds no PlatformReference: nothing to draw the plan from")
    ts = np.array(sorted(plate), dtype=np.int64)
    b = np.array([base[k] for k in sorted(base)]) if base else np.zeros((1, 3))
    return ts, np.array([plate[k] for k in ts]), b


def write_view(src: Path, out: Path, real_date: bool = True) -> dict:
    from rpoemu.log.model import open_log

    log = open_log(src)
    prov = log.provenance
    if prov.rig is None or prov.session is None:
        raise InputError(str(src), "its rig or session text is missing or unreadable: "
                         + "; ".join(prov.problems))
    meta = dict(log.metadata)
    offset = 0
    if real_date:
        try:
            offset = round(datetime.fromisoformat(meta["started_utc"]).timestamp() * 1e9)
        except (KeyError, ValueError) as err:
            raise InputError(str(src), "no readable started_utc: give --session-clock") \
                from err
    ts, q, base = references(src)
    meta.update({"view_of": str(src), "log_time_offset_ns": str(offset)})
    writer = LogWriter(out, meta)
    viz = SceneRecorder(prov.rig, prov.session.lab.origin_m, ts, q, base,
                        lambda topic, name, data, t: writer.write_json(topic, name,
                                                                       schema_of(name), data, t),
                        offset_ns=offset)
    ours = set(TOPICS.values())
    copied = 0
    try:
        viz.start(0)
        for topic, schema, log_ns, pub_ns, seq, data in _messages(src):
            if topic in ours:
                continue
            t = _type(schema)
            writer.write(topic, t, data, log_ns + offset, pub_ns + offset, seq)
            copied += 1
            if t is not None:
                viz.on_message(t, None, data, log_ns)
    finally:
        writer.close()
    return {"copied": copied, "written": writer.count, "offset_ns": offset}
