"""Bus bytes of messages: CDR for the fixed-layout ones (:mod:`rpoemu.runtime.wire`: the
1 kHz states and commands), JSON for the rest; decoding validates and counts malformed input
instead of raising."""

from __future__ import annotations

from typing import Literal

import msgspec

from rpoemu.runtime.messages import Message
from rpoemu.runtime.wire import layout_of

_ENCODER = msgspec.json.Encoder()
Encoding = Literal["cdr", "json"]


def encoding_of(t: type[Message]) -> Encoding:
    """How ``t`` travels (and is logged: MCAP's message encoding)."""
    return "cdr" if layout_of(t) is not None else "json"


def encode(msg: Message) -> bytes:
    lay = layout_of(type(msg))
    return _ENCODER.encode(msg) if lay is None else lay.encode(msg)


class Decoder:
    """Typed decoder for one message type, of the bytes it travels as (or, reading an older
    log, of ``encoding``); malformed payloads are counted, not raised."""

    def __init__(self, t: type[Message], encoding: Encoding | None = None) -> None:
        self.type = t
        lay = layout_of(t)
        if (encoding or encoding_of(t)) == "cdr":
            if lay is None:
                raise ValueError(f"{t.__name__} has no CDR layout")
            self._dec, self._errors = lay.decode, (ValueError,)
        else:
            self._dec, self._errors = msgspec.json.Decoder(t).decode, (msgspec.DecodeError,)
        self.malformed = 0
        self.last_error = ""

    def __call__(self, data: bytes) -> Message | None:
        try:
            return self._dec(data)
        except self._errors as err:            # msgspec's ValidationError is a DecodeError
            self.malformed += 1
            self.last_error = str(err)
            return None


def any_encoding(t: type[Message]):
    """A decoder of ``t`` in either encoding, told apart by CDR's header (a JSON text never
    starts with a zero byte): for bytes from a log of any version. None when malformed."""
    json_dec = Decoder(t, "json")
    cdr_dec = Decoder(t, "cdr") if encoding_of(t) == "cdr" else json_dec
    return lambda data: (cdr_dec if data[:1] == b"\x00" else json_dec)(data)
