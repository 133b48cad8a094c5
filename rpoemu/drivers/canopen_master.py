"""CANopen master for one bus: boot, heartbeat, CiA 402 enable, and a lockstep cyclic exchange.

Configuration uses canopen (SDO, NMT, EMCY); the cyclic path packs and unpacks PDO frames with
precompiled structs on python-can directly, because canopen's per-variable PDO path costs
~75 us of CPU per frame (library notes §3). Every failure is a typed rpoemu error raised
``from`` the library's own.
"""

from __future__ import annotations

import struct
import threading
import time
from dataclasses import dataclass

import can
import canopen
from canopen.sdo.exceptions import SdoError

from rpoemu.drivers.cia402 import CONTROLWORD, state_of
from rpoemu.errors import BackendInitError, BackendOperationError

DEVICE_TYPE_402 = 0x00020192 & 0xFFFF      # low word: profile 402
RPDO = struct.Struct("<h")                  # target torque / force (2 bytes)
TPDO = struct.Struct("<Hih")                # statusword, position, current (8 bytes)


class DriveFaultError(BackendOperationError):
    """A drive reported a fault (EMCY) or left OPERATION ENABLED."""


class HeartbeatLostError(BackendOperationError):
    """A drive's heartbeat stopped."""


@dataclass
class Feedback:
    statusword: int
    position: int
    current: int


class CanopenMaster:
    """One bus; drives by node id. ``close`` is idempotent."""

    SDO_TIMEOUT_S = 0.3
    SYNC_ID = 0x080

    def __init__(self, interface: str, channel: str, node_ids: list[int], eds: str,
                 heartbeat_ms: int = 50) -> None:
        self.network = canopen.Network()
        try:
            self.network.connect(interface=interface, channel=channel)
        except (can.CanError, OSError) as err:
            raise BackendInitError(f"cannot open CAN {interface}:{channel}: {err}") from err
        self.node_ids = list(node_ids)
        self.heartbeat_ms = heartbeat_ms
        self.nodes: dict[int, canopen.RemoteNode] = {}
        self.faults: dict[int, str] = {}
        self._last_beat: dict[int, float] = {}
        self._feedback: dict[int, Feedback] = {}
        self._got = threading.Condition()
        for nid in self.node_ids:
            node = self.network.add_node(nid, eds)
            node.sdo.RESPONSE_TIMEOUT = self.SDO_TIMEOUT_S
            node.emcy.add_callback(lambda err, nid=nid: self._on_emcy(nid, err))
            self.network.subscribe(0x700 + nid, lambda cid, data, ts, nid=nid:
                                   self._on_heartbeat(nid))
            self.network.subscribe(0x180 + nid, lambda cid, data, ts, nid=nid:
                                   self._on_tpdo(nid, data))
            self.nodes[nid] = node
        self._closed = False

    # -- callbacks (no blocking, no bus calls)
    def _on_emcy(self, nid: int, err) -> None:
        self.faults[nid] = f"EMCY 0x{err.code:04X}"

    def _on_heartbeat(self, nid: int) -> None:
        self._last_beat[nid] = time.monotonic()

    def _on_tpdo(self, nid: int, data: bytes) -> None:
        if len(data) == TPDO.size:
            with self._got:
                self._feedback[nid] = Feedback(*TPDO.unpack(bytes(data)))
                self._got.notify_all()

    # -- configuration
    def _sdo(self, nid: int, action: str, index: int, value: int | None = None) -> int:
        try:
            var = self.nodes[nid].sdo[index]
            if value is None:
                return var.raw
            var.raw = value
            return value
        except SdoError as err:
            raise BackendInitError(f"node {nid}: SDO {action} 0x{index:04X} failed: {err}") \
                from err

    def boot(self) -> None:
        """Identity check by SDO (a drive that does not answer did not boot), heartbeat on,
        then NMT OPERATIONAL for the bus."""
        for nid in self.node_ids:
            dtype = self._sdo(nid, "read", 0x1000)
            if dtype & 0xFFFF != DEVICE_TYPE_402:
                raise BackendInitError(f"node {nid}: device type 0x{dtype:08X} is not CiA 402")
            self._sdo(nid, "write", 0x1017, self.heartbeat_ms)
        self.network.nmt.state = "OPERATIONAL"

    def enable(self) -> None:
        """shutdown -> switch on -> enable operation on every drive, checked by statusword."""
        for nid in self.node_ids:
            for cmd, want in (("shutdown", "READY TO SWITCH ON"), ("switch on", "SWITCHED ON"),
                              ("enable operation", "OPERATION ENABLED")):
                self._sdo(nid, "write", 0x6040, CONTROLWORD[cmd])
                got = state_of(self._sdo(nid, "read", 0x6041))
                if got != want:
                    raise BackendInitError(f"node {nid}: after {cmd!r} the drive is in {got}, "
                                           f"not {want}")

    def quick_stop_all(self) -> None:
        """Quick stop through every drive's controlword; errors are collected, not raised."""
        for nid in self.node_ids:
            try:
                self.nodes[nid].sdo[0x6040].raw = CONTROLWORD["quick stop"]
            except SdoError as err:
                self.faults.setdefault(nid, f"quick stop failed: {err}")

    # -- cyclic exchange (lockstep): RPDOs, SYNC, then every TPDO
    def cycle(self, targets: dict[int, int], timeout_s: float = 0.1) -> dict[int, Feedback]:
        """:raises DriveFaultError: on an EMCY or a drive not reporting OPERATION ENABLED
        :raises HeartbeatLostError: when a heartbeat is older than 3 periods
        :raises BackendOperationError: when a TPDO does not come back in time"""
        self.check_health()
        with self._got:
            self._feedback.clear()
        bus = self.network.bus
        for nid in self.node_ids:
            bus.send(can.Message(arbitration_id=0x200 + nid, data=RPDO.pack(targets[nid]),
                                 is_extended_id=False))
        bus.send(can.Message(arbitration_id=self.SYNC_ID, data=b"", is_extended_id=False))
        end = time.monotonic() + timeout_s
        with self._got:
            while len(self._feedback) < len(self.node_ids):
                left = end - time.monotonic()
                if left <= 0:
                    missing = sorted(set(self.node_ids) - set(self._feedback))
                    raise BackendOperationError(f"no TPDO from node(s) {missing} within "
                                                f"{timeout_s * 1e3:.0f} ms")
                self._got.wait(left)
            fb = dict(self._feedback)
        for nid, f in fb.items():
            if state_of(f.statusword) != "OPERATION ENABLED":
                raise DriveFaultError(f"node {nid}: {state_of(f.statusword)} "
                                 f"(statusword 0x{f.statusword:04X})")
        return fb

    def check_health(self) -> None:
        if self.faults:
            nid, why = next(iter(self.faults.items()))
            raise DriveFaultError(f"node {nid}: {why}")
        now = time.monotonic()
        for nid in self.node_ids:
            last = self._last_beat.get(nid)
            if last is not None and now - last > 3 * self.heartbeat_ms * 1e-3:
                raise HeartbeatLostError(f"node {nid}: no heartbeat for "
                                    f"{(now - last) * 1e3:.0f} ms")

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self.network.disconnect()
