"""A minimal Foxglove WebSocket client (protocol ``foxglove.sdk.v1``: JSON ``advertise`` and
``subscribe``; binary ``messageData`` = opcode 1, uint32 subscription, uint64 log time,
payload), to check what the live view serves."""

from __future__ import annotations

import json
import struct
import time

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

MESSAGE_DATA = 0x01


def collect(url: str, deadline_s: float) -> dict[str, list[tuple[int, dict]]]:
    """Subscribe to every channel advertised; (log time, JSON) per topic until the server
    closes or ``deadline_s`` passes."""
    got: dict[str, list[tuple[int, dict]]] = {}
    topics: dict[int, str] = {}
    end = time.monotonic() + deadline_s
    with connect(url, subprotocols=["foxglove.sdk.v1"], open_timeout=10) as ws:
        while time.monotonic() < end:
            try:
                m = ws.recv(timeout=max(0.1, end - time.monotonic()))
            except (ConnectionClosed, TimeoutError):
                break
            if isinstance(m, str):
                doc = json.loads(m)
                if doc.get("op") == "advertise":
                    new = [c for c in doc["channels"] if c["id"] not in topics]
                    topics.update({c["id"]: c["topic"] for c in new})
                    ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                        {"id": c["id"], "channelId": c["id"]} for c in new]}))
            elif m[0] == MESSAGE_DATA:
                sub, log_ns = struct.unpack_from("<IQ", m, 1)
                got.setdefault(topics[sub], []).append((log_ns, json.loads(m[13:])))
    return got
