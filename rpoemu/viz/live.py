"""A live view of a running session over the Foxglove WebSocket protocol (the ``foxglove-sdk``
package, imported only here): the same channels and bytes a log gets for viewers
(:mod:`rpoemu.viz.recording`: ``/tf``, ``/scene/*``, ``/plots``, 50 Hz), on 127.0.0.1 only,
in its own Foxglove context. The scene and the paths are sent once at the start, so they are
sent again to every client that subscribes to them later. Logging a message hands it to the
SDK's own threads (~10 us, measured in ``bench/bench_viz.py``), so the control loop never
waits for a client."""

from __future__ import annotations

import threading

from rpoemu.errors import BusError

LATCHED = ("/scene/rig", "/scene/paths")
HOST = "127.0.0.1"


class LiveServer:
    """Every channel is made before the server starts: one made while a client connects can
    miss that client's advertisement (seen once in a loaded test run: every frame but none
    of ``/tf``)."""

    def __init__(self, port: int = 8765, name: str = "rpoemu") -> None:
        import foxglove

        from rpoemu.viz.recording import SCHEMA_OF, schema_of

        self._fx = foxglove
        self.context = foxglove.Context()
        self._channels = {topic: foxglove.Channel(
            topic, schema=foxglove.Schema(name=schema, encoding="jsonschema",
                                          data=schema_of(schema)),
            message_encoding="json", context=self.context) for topic, schema in SCHEMA_OF.items()}
        self._latched: dict[str, tuple[bytes, int]] = {}
        self._lock = threading.Lock()
        live = self

        class _Listener(foxglove.ServerListener):
            def on_subscribe(self, client, channel) -> None:
                live._resend(channel.topic)

        try:
            self.server = foxglove.start_server(name=name, host=HOST, port=port,
                                                server_listener=_Listener(),
                                                context=self.context)
        except Exception as err:  # noqa: BLE001 - the SDK raises its own kinds
            raise BusError(f"the live view cannot listen on {HOST}:{port}: {err}") from err
        self.port = self.server.port

    @property
    def url(self) -> str:
        return f"ws://{HOST}:{self.port}"

    def write(self, topic: str, data: bytes, log_ns: int) -> None:
        """One message of a viewers' channel (rpoemu.viz.recording.TOPICS)."""
        if topic in LATCHED:
            with self._lock:
                self._latched[topic] = (data, log_ns)
        self._channels[topic].log(data, log_time=log_ns)

    def _resend(self, topic: str) -> None:
        with self._lock:
            held, ch = self._latched.get(topic), self._channels.get(topic)
        if held is not None and ch is not None:
            ch.log(held[0], log_time=held[1])

    def close(self) -> None:
        self.server.stop()
