"""One simulated CiA 402 drive on a canopen ``Network`` (a LocalNode underneath)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import canopen

from rpoemu.drivers.cia402 import next_state, statusword_of

EDS_DIR = Path(__file__).resolve().parent.parent / "eds"
SMARTMOTOR_EDS = EDS_DIR / "smartmotor.eds"


class SimDrive402:
    """A drive slave: heartbeat (0x1017), SDO server and EMCY from LocalNode; here the
    controlword state machine, RPDO data into the object dictionary, and on every SYNC a
    ``motion`` step followed by the TPDOs with synchronous transmission types (1..240)."""

    def __init__(self, network: canopen.Network, node_id: int, eds: Path = SMARTMOTOR_EDS,
                 motion: Callable[[SimDrive402], None] | None = None) -> None:
        self.node = network.create_node(node_id, str(eds))
        self.motion = motion
        self.state = "SWITCH ON DISABLED"
        self._controlword = 0
        self.node.add_write_callback(self._on_write)
        self.node.tpdo.read(from_od=True)
        self.node.rpdo.read(from_od=True)
        for m in self.node.rpdo.map.values():
            m.add_callback(self._on_rpdo)
        network.subscribe(0x80, self._on_sync)
        self._set(0x6041, statusword_of(self.state))
        self.node.nmt.state = "PRE-OPERATIONAL"          # booted: waits for NMT start

    # -- object dictionary helpers
    def get(self, index: int, subindex: int = 0) -> int:
        var = self.node.object_dictionary[index]
        return var.decode_raw(self.node.get_data(index, subindex))

    def _set(self, index: int, value: int, subindex: int = 0) -> None:
        var = self.node.object_dictionary[index]
        self.node.set_data(index, subindex, var.encode_raw(value), check_writable=False)

    def set_feedback(self, position_counts: int, velocity: int = 0, current: int = 0) -> None:
        self._set(0x6064, position_counts)
        self._set(0x606C, velocity)
        self._set(0x6078, current)

    # -- behaviour
    def _on_write(self, index, subindex, od, data) -> None:
        if index == 0x6040:
            cw = od.decode_raw(data)
            new = next_state(self.state, cw, self._controlword)
            self._controlword = cw
            if new != self.state:
                self.state = new
                self._set(0x6041, statusword_of(new))

    def _on_rpdo(self, pdo_map) -> None:
        if self.node.nmt.state != "OPERATIONAL":          # PDOs count only when operational
            return
        for var in pdo_map:
            self.node.set_data(var.index, var.subindex, var.get_data(), check_writable=False)

    def _on_sync(self, can_id, data, timestamp) -> None:
        if self.node.nmt.state != "OPERATIONAL":
            return
        if self.motion is not None:
            self.motion(self)
        for m in self.node.tpdo.map.values():
            if m.enabled and m.trans_type is not None and 1 <= m.trans_type <= 240:
                for var in m:
                    var.set_data(self.node.get_data(var.index, var.subindex))
                m.transmit()

    def fault(self, code: int, register: int = 0x01) -> None:
        """Enter FAULT and send an EMCY (the drive's own reaction is immediate here)."""
        self.state = "FAULT"
        self._set(0x6041, statusword_of("FAULT"))
        self.node.emcy.send(code, register)
