"""Messages defined once: schemas generated and current, codec validation, keys in one place."""

from __future__ import annotations

import json
import re
from pathlib import Path

import msgspec
import numpy as np
import pytest

from rpoemu.runtime.codec import Decoder, encode
from rpoemu.runtime.keys import Keys
from rpoemu.runtime.messages import (
    MESSAGE_TYPES,
    BaseReference,
    WheelCommand,
    json_schema,
    schema_name,
)

REPO = Path(__file__).resolve().parents[2]
UNIT = re.compile(r"_(m|rad|s|ns|A|V|N|N_m|m_s|rad_s|m_s2|rad_s2|m_s_rad_s|m_s2_rad_s2|m_rad"
                  r"|N_N_N_m)$")
NOT_PHYSICAL = {"stamp_ns", "seq", "mode", "values", "state", "reason", "node", "kind", "text",
                "source", "wall_ns", "session_id"}


def test_checked_in_schemas_are_current():
    for t in MESSAGE_TYPES.values():
        path = REPO / "schemas" / f"{schema_name(t)}.json"
        assert json.loads(path.read_text()) == json_schema(t), f"regenerate: rpoemu schema ({t})"
    assert len(list((REPO / "schemas").glob("*.json"))) == len(MESSAGE_TYPES)


@pytest.mark.parametrize("t", list(MESSAGE_TYPES.values()), ids=lambda t: t.__name__)
def test_every_field_has_a_unit_or_is_not_a_quantity(t):
    for f in msgspec.structs.fields(t):
        assert f.name in NOT_PHYSICAL or UNIT.search(f.name), (t.__name__, f.name)
    assert {"stamp_ns", "seq"} <= {f.name for f in msgspec.structs.fields(t)}


def test_round_trip_and_validation():
    """Each rejected payload is counted, and its error names what is wrong with it (the field
    and the problem), so a log of malformed input says why each was dropped."""
    m = WheelCommand(stamp_ns=5, seq=1, mode="velocity", values=[0.5] * 6)
    dec = Decoder(WheelCommand, "json")       # as an older log holds it (today's bus: CDR,
    assert dec(msgspec.json.encode(m)) == m   # tests/runtime/test_wire.py)
    assert (dec.malformed, dec.last_error) == (0, "")
    bad = [  # payload, what its error must name
        (b'{"stamp_ns": 1, "seq": 0, "mode": "torque", "values": [0,0,0,0,0,0]}',
         ("'torque'", "$.mode")),                    # not one of the modes
        (b'{"stamp_ns": 1, "seq": 0, "mode": "voltage", "values": [0, 0]}',
         ("length", "6", "$.values")),               # two values, six wheels
        (b"not json", ("malformed",)),               # not JSON at all
    ]
    for n, (payload, names) in enumerate(bad, start=1):
        assert dec(payload) is None, payload
        assert dec.malformed == n
        assert all(word in dec.last_error for word in names), (payload, dec.last_error)
    assert "$." not in dec.last_error                # invalid JSON: no field to blame
    assert dec(msgspec.json.encode(m)) == m and dec.malformed == 3   # a good one after


def test_a_reference_window_round_trips_and_refuses_ragged_or_empty_samples():
    w = BaseReference(stamp_ns=2_000_000, seq=3, period_ns=1_000_000,
                      pose_m_rad=[[0.0, 1.0, 2.0], [0.5, 1.5, 2.5]],
                      velocity_m_s_rad_s=[[0.1] * 3, [0.2] * 3],
                      acceleration_m_s2_rad_s2=[[0.0] * 3, [0.3] * 3])
    dec = Decoder(BaseReference, "json")      # as 0.3's logs hold it (CDR: test_wire.py)
    assert dec(msgspec.json.encode(w)) == w
    assert Decoder(BaseReference)(encode(w)) == w
    assert [w.stamp_of(i) for i in range(2)] == [2_000_000, 3_000_000]
    good = json.loads(msgspec.json.encode(w))
    assert dec(json.dumps({**good, "velocity_m_s_rad_s": [[0.1] * 3]}).encode()) is None
    assert "as many velocities and accelerations as poses" in dec.last_error
    for field, value in (("pose_m_rad", []), ("period_ns", 0),
                         ("acceleration_m_s2_rad_s2", [[0.0] * 3, [0.3] * 2])):
        assert dec(json.dumps({**good, field: value}).encode()) is None, field
    assert dec.malformed == 4


def test_keys_and_their_types():
    k = Keys("rigA")
    assert k.base_cmd == "rpoemu/rigA/base/cmd"
    assert k.type_of(k.base_state).__name__ == "BaseState"
    assert k.type_of(k.heartbeat("backend")).__name__ == "Heartbeat"
    assert k.type_of("rpoemu/other/base/cmd") is None


def test_no_key_literal_outside_keys_module():
    for path in (REPO / "rpoemu").rglob("*.py"):
        if path.name == "keys.py":
            continue
        assert not re.search(r"[\"']rpoemu/", path.read_text()), path


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_state_and_command_builders_refuse_what_json_cannot_carry(bad):
    """msgspec writes NaN and infinities as null; the builders refuse them, naming the type
    and the stamp, before anything is encoded or sent."""
    from rpoemu.backend import BackendState
    from rpoemu.errors import NonFiniteError
    from rpoemu.runtime import convert
    from rpoemu.signals import LegCommand, LegMode, WheelCommand, WheelMode

    ok6, bad6 = np.zeros(6), np.array([0.0, 1.0, bad, 0.0, 0.0, 0.0])
    q = np.zeros(12)
    qd = q.copy()
    qd[7] = bad
    state = BackendState(q, np.zeros(12), ok6, ok6, bad6, ok6, ok6, ok6, ok6, np.zeros(3))
    cases = [
        ("BaseState", lambda: convert.base_state_msg(7, 0, q, qd, ok6, ok6)),
        ("PlatformState", lambda: convert.platform_state_msg(7, 0, state)),
        ("WheelCommand", lambda: convert.wheel_cmd_msg(7, 0, WheelCommand(WheelMode.VOLTAGE,
                                                                          bad6))),
        ("LegCommand", lambda: convert.leg_cmd_msg(7, 0, LegCommand(LegMode.CURRENT, bad6))),
    ]
    for name, build in cases:
        with pytest.raises(NonFiniteError, match=f"{name} at 7 ns"):
            build()
    assert convert.wheel_cmd_msg(7, 0, WheelCommand(WheelMode.VOLTAGE, ok6)).values == [0.0] * 6
