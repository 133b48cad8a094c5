"""``rpoemu log foxglove OLD -o VIEW``: a log with the viewers' scene (an older log, or one
written with ``--no-scene``). Every message as it was, the scene of
:mod:`rpoemu.viz.recording` added (replacing one the log had) from the log's own rig, lab
mapping, references and states, and the log times at the session's real date (``started_utc``
+ session time, as the recorder writes them now: a viewer shows when it ran, not 1970); the
session clock stays in publish_time and in every message's ``stamp_ns``, so the copy
analyses as the original does."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy as np
from mcap.reader import make_reader

from rpoemu.errors import InputError
from rpoemu.runtime.codec import any_encoding
from rpoemu.runtime.mcap_log import LOG_TIME_OFFSET, LogWriter, read_to_the_end, schema_key
from rpoemu.runtime.messages import MESSAGE_TYPES, BaseReference, PlatformReference
from rpoemu.viz.recording import TOPICS, SceneRecorder, schema_of


def _messages(path: Path):
    """(topic, schema name, message encoding, publish_time, sequence, bytes) in log-time
    order."""
    with read_to_the_end(path), path.open("rb") as f:
        for schema, channel, m in make_reader(f).iter_messages(log_time_order=True):
            yield (channel.topic, schema_key(schema.name) if schema else "",
                   channel.message_encoding, m.publish_time, m.sequence, m.data)


def _type(schema: str):
    return MESSAGE_TYPES.get(schema.removeprefix("rpoemu.")) if schema.startswith("rpoemu.") \
        else None


def references(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The plate's planned poses (stamps, (N, 6)) and the base's planned x, y, from the
    log's reference windows."""
    dec = {t: any_encoding(t) for t in (BaseReference, PlatformReference)}
    plate: dict[int, list] = {}
    base: dict[int, list] = {}
    for _, schema, _, _, _, data in _messages(path):
        t = _type(schema)
        if t in dec and (w := dec[t](data)) is not None:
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
            started = datetime.fromisoformat(meta["started_utc"])
            offset = int(meta.get(LOG_TIME_OFFSET) or 1000 * (
                (started - datetime(1970, 1, 1, tzinfo=UTC)) // timedelta(microseconds=1)))
        except (KeyError, ValueError) as err:
            raise InputError(str(src), "no readable started_utc: give --session-clock") \
                from err
    ts, q, base = references(src)
    meta.update({"view_of": str(src), LOG_TIME_OFFSET: str(offset)})
    writer = LogWriter(out, meta)
    viz = SceneRecorder(prov.rig, prov.session.lab.origin_m, ts, q, base,
                        lambda topic, name, data, t: writer.write_json(
                            topic, name, schema_of(name), data, t + offset, t),
                        offset_ns=offset)
    ours = set(TOPICS.values())
    copied = 0
    try:
        viz.start(0)
        for topic, schema, encoding, pub_ns, seq, data in _messages(src):
            if topic in ours:
                continue
            t = _type(schema)
            writer.write(topic, t, data, pub_ns + offset, pub_ns, seq, encoding=encoding)
            copied += 1
            if t is not None:
                viz.on_message(t, None, data, pub_ns)
    finally:
        writer.close()
    return {"copied": copied, "written": writer.count, "offset_ns": offset}
