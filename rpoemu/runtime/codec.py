"""JSON encoding of messages; decoding validates and counts malformed input instead of raising."""

from __future__ import annotations

import msgspec

from rpoemu.runtime.messages import Message

_ENCODER = msgspec.json.Encoder()


def encode(msg: Message) -> bytes:
    return _ENCODER.encode(msg)


class Decoder:
    """Typed decoder for one message type; malformed payloads are counted, not raised."""

    def __init__(self, t: type[Message]) -> None:
        self.type = t
        self._dec = msgspec.json.Decoder(t)
        self.malformed = 0
        self.last_error = ""

    def __call__(self, data: bytes) -> Message | None:
        try:
            return self._dec.decode(data)
        except msgspec.DecodeError as err:          # ValidationError is a DecodeError
            self.malformed += 1
            self.last_error = str(err)
            return None
