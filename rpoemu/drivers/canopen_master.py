"""CANopen master for one bus: boot, configuration (mode, PDO mapping over SDO), CiA 402 state
changes, heartbeat consumer, EMCY and bus-error watch, and a lockstep cyclic exchange; its own
heartbeat beats only while that exchange is alive (master_heartbeat.py).

Configuration uses canopen (SDO, NMT, EMCY); the cyclic path packs and unpacks PDO frames with
precompiled structs on python-can directly, because canopen's per-variable PDO path costs
~75 us of CPU per frame (measured: docs/benchmarks.md, "The CAN backend"). Every failure is
a typed rpoemu error raised ``from`` the library's own.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import can
import canopen
from canopen.sdo.exceptions import SdoError

from rpoemu.drivers import virtual_can
from rpoemu.drivers.cia402 import CONTROLWORD, state_of
from rpoemu.drivers.master_heartbeat import MasterHeartbeat
from rpoemu.drivers.pdo_layout import Entry, Layout
from rpoemu.errors import BackendInitError, BackendOperationError

DEVICE_TYPE_402 = 0x00020192 & 0xFFFF      # low word: profile 402
PDO_INVALID = 0x80000000
SYNC_ID = 0x080
MASTER_ID = 0x7F            # the master's own heartbeat: 0x77F, watched by every drive (0x1016)
ABORT_QUICK_STOP = 3        # 0x6007: a drive that loses the master quick-stops itself
QUICK_STOP_STAYS = 6        # 0x605A: ramp down, then stay in QUICK STOP ACTIVE (a hold)
IP_ENABLE = 0x10            # controlword bit 4 in interpolated position: follow the set points
# command -> the state a drive must report after it (CiA 402 transitions 2-4, 5, 11, 16)
REACHES = {"shutdown": "READY TO SWITCH ON", "switch on": "SWITCHED ON",
           "enable operation": "OPERATION ENABLED", "disable operation": "SWITCHED ON",
           "quick stop": "QUICK STOP ACTIVE"}
STOPPED = ("QUICK STOP ACTIVE", "SWITCH ON DISABLED", "FAULT")
"""What a drive may report after a quick stop to count as stopped (CiA 402): braking then
holding (it was enabled, transition 11), switched off (it was not, transitions 7 and 10), or
in FAULT, whose drive function is disabled already."""


class DriveFaultError(BackendOperationError):
    """A drive reported a fault (EMCY) or is not in the state it was put in."""


class HeartbeatLostError(BackendOperationError):
    """A drive's heartbeat stopped."""


class CanBusError(BackendOperationError):
    """The bus reported an error frame, or the interface failed."""


@dataclass(frozen=True)
class DriveSpec:
    node_id: int
    eds: str
    layout: Layout
    name: str = ""


class _BusWatch(can.Listener):
    """Error frames and interface failures, seen by the notifier thread."""

    def __init__(self, faults: dict) -> None:
        self.faults = faults

    def on_message_received(self, msg: can.Message) -> None:
        if msg.is_error_frame:
            self.faults.setdefault(0, f"bus error frame (id 0x{msg.arbitration_id:X}, "
                                      f"data {msg.data.hex(' ')})")


class CanopenMaster:
    """One bus; drives by node id. ``close`` is idempotent."""

    SDO_TIMEOUT_S = 0.3
    SDO_ATTEMPTS = 3
    """An unanswered SDO request is sent up to this many times in all (canopen's MAX_RETRIES
    counts attempts; every SDO the master sends is idempotent): a drive that missed a frame,
    or a simulated drive whose thread a loaded host held up past 0.3 s (seen once in a local
    CI run), is not a failed boot; a silent drive still fails, after 0.9 s."""

    def __init__(self, interface: str, channel: str, drives: list[DriveSpec],
                 heartbeat_ms: int = 50, bitrate_bps: int | None = None, name: str = "") -> None:
        self.name = name or channel
        self.network = canopen.Network()
        kwargs = {} if bitrate_bps is None or interface == "virtual" else {"bitrate": bitrate_bps}
        try:
            virtual_can.connect(self.network, interface, channel, inline=True, **kwargs)
        except (can.CanError, OSError, ValueError, ImportError) as err:
            raise BackendInitError(f"cannot open CAN {interface}:{channel}: {err}") from err
        self.specs = {d.node_id: d for d in drives}
        self.node_ids = sorted(self.specs)
        self.heartbeat_ms = heartbeat_ms
        self.nodes: dict[int, canopen.RemoteNode] = {}
        self.faults: dict[int, str] = {}           # node id (0: the bus) -> why
        self.expected = dict.fromkeys(self.node_ids, "SWITCH ON DISABLED")
        self._last_beat: dict[int, float] = {}
        self._feedback: dict[int, tuple] = {}
        self._got = threading.Condition()
        self._rx = {0x180 + n: (n, self.specs[n].layout.tpdo_struct) for n in self.node_ids}
        self._tx = {n: (0x200 + n, self.specs[n].layout.rpdo_struct) for n in self.node_ids}
        self._n_drives = len(self.node_ids)
        self._heartbeat: MasterHeartbeat | None = None
        self._closed = False
        self.network.notifier.add_listener(_BusWatch(self.faults))
        try:
            for nid in self.node_ids:
                node = self.network.add_node(nid, self.specs[nid].eds)
                node.sdo.RESPONSE_TIMEOUT = self.SDO_TIMEOUT_S
                node.sdo.MAX_RETRIES = self.SDO_ATTEMPTS
                node.emcy.add_callback(lambda err, nid=nid: self._on_emcy(nid, err))
                self.network.subscribe(0x700 + nid, lambda cid, data, ts, nid=nid:
                                       self._on_heartbeat(nid))
                self.network.subscribe(0x180 + nid, self._on_tpdo)
                self.nodes[nid] = node
        except (OSError, ValueError, KeyError) as err:
            self.close()
            raise BackendInitError(f"{self.name}: cannot load the EDS of node {nid}: {err}") \
                from err

    def label(self, nid: int) -> str:
        name = self.specs[nid].name if nid in self.specs else ""
        return f"{self.name} node {nid}" + (f" ({name})" if name else "")

    # -- callbacks (no blocking, no bus calls)
    def _on_emcy(self, nid: int, err) -> None:
        if err.code & 0xFF00:                     # 0x00xx is "error reset / no error"
            self.faults.setdefault(nid, f"EMCY 0x{err.code:04X}")

    def _on_heartbeat(self, nid: int) -> None:
        self._last_beat[nid] = time.monotonic()

    def _on_tpdo(self, cob_id: int, data, timestamp) -> None:
        nid, st = self._rx[cob_id]
        if len(data) == st.size:
            with self._got:
                self._feedback[nid] = st.unpack(data)
                if len(self._feedback) == self._n_drives:   # one wake-up per cycle, not
                    self._got.notify_all()                  # one per TPDO (GIL hand-offs)

    # -- configuration
    def sdo(self, nid: int, index: int, subindex: int = 0, value: int | None = None) -> int:
        """Read (``value`` None) or write one object; :raises BackendInitError: naming it"""
        try:
            var = self.nodes[nid].sdo[index]
            if subindex or not isinstance(var, canopen.sdo.Variable):
                var = var[subindex]
            if value is None:
                return var.raw
            var.raw = value
            return value
        except SdoError as err:
            what = "read" if value is None else f"write {value:#x} to"
            raise BackendInitError(f"{self.label(nid)}: SDO {what} 0x{index:04X}:{subindex:02X} "
                                   f"failed: {err}") from err

    def boot(self) -> None:
        """NMT pre-operational; per drive: identity by SDO (a drive that does not answer did
        not boot), its heartbeat (0x1017), its watch on ours (0x1016, reaction 0x6007: quick
        stop), and its CiA 402 state read back: anything left enabled is switched off."""
        self.network.nmt.state = "PRE-OPERATIONAL"
        self._heartbeat = MasterHeartbeat(self.network.bus, 0x700 + MASTER_ID,
                                          self.heartbeat_ms * 1e-3)
        self._heartbeat.start()
        for nid in self.node_ids:
            try:
                dtype = self.sdo(nid, 0x1000)
            except BackendInitError as err:
                raise BackendInitError(f"{self.label(nid)} did not boot: {err}") from err
            if dtype & 0xFFFF != DEVICE_TYPE_402:
                raise BackendInitError(f"{self.label(nid)}: device type 0x{dtype:08X} is not "
                                       "CiA 402")
            self.sdo(nid, 0x1017, value=self.heartbeat_ms)
            self.sdo(nid, 0x1016, 1, MASTER_ID << 16 | 3 * self.heartbeat_ms)
            self.sdo(nid, 0x6007, value=ABORT_QUICK_STOP)
            state = state_of(self.sdo(nid, 0x6041))
            if state not in ("SWITCH ON DISABLED", "FAULT"):
                self.sdo(nid, 0x6040, value=CONTROLWORD["disable voltage"])
                state = state_of(self.sdo(nid, 0x6041))
            self.expected[nid] = state

    def configure(self, period_s: float | None = None) -> None:
        """Mode of operation (0x6060, checked in 0x6061), quick stop as a hold (0x605A), the
        interpolation period (0x60C2, IP mode) and RPDO1/TPDO1 mapped per layout (disable the
        PDO, clear, write the entries, count, SYNC transmission, enable)."""
        for nid in self.node_ids:
            lay = self.specs[nid].layout
            self.sdo(nid, 0x6060, value=lay.mode_number)
            shown = self.sdo(nid, 0x6061)
            if shown != lay.mode_number:
                raise BackendInitError(f"{self.label(nid)}: mode {lay.mode_number} set, the "
                                       f"drive shows {shown}")
            self.sdo(nid, 0x605A, value=QUICK_STOP_STAYS)
            if lay.mode == "interpolated_position" and period_s is not None:
                self.sdo(nid, 0x60C2, 1, round(period_s * 1e3))
                self.sdo(nid, 0x60C2, 2, -3)               # ms
            self._map(nid, 0x1400, 0x1600, 0x200 + nid, lay.rpdo)
            self._map(nid, 0x1800, 0x1A00, 0x180 + nid, lay.tpdo)

    def _map(self, nid: int, comm: int, mapping: int, cob_id: int,
             entries: tuple[Entry, ...]) -> None:
        self.sdo(nid, comm, 1, cob_id | PDO_INVALID)
        self.sdo(nid, mapping, 0, 0)
        for k, e in enumerate(entries, start=1):
            self.sdo(nid, mapping, k, e.mapping)
        self.sdo(nid, mapping, 0, len(entries))
        self.sdo(nid, comm, 2, 1)                          # transmit / apply on every SYNC
        self.sdo(nid, comm, 1, cob_id)

    def start(self) -> None:
        self.network.nmt.state = "OPERATIONAL"

    def command(self, command: str, nids: list[int] | None = None) -> None:
        """One CiA 402 command by SDO to each drive, checked by its statusword."""
        for nid in self.node_ids if nids is None else nids:
            cw = CONTROLWORD[command]
            if command == "enable operation" and \
                    self.specs[nid].layout.mode == "interpolated_position":
                cw |= IP_ENABLE
            self.sdo(nid, 0x6040, value=cw)
            got = state_of(self.sdo(nid, 0x6041))
            if got != REACHES[command]:
                raise BackendInitError(f"{self.label(nid)}: after {command!r} the drive is in "
                                       f"{got}, not {REACHES[command]}")
            self.expected[nid] = got

    def fault_reset(self, nid: int) -> None:
        """CiA 402 transition 15: a rising edge of controlword bit 7 (0x00 then 0x80);
        :raises BackendInitError: if the drive stays in FAULT (its cause persists)"""
        self.sdo(nid, 0x6040, value=0x00)
        self.sdo(nid, 0x6040, value=CONTROLWORD["fault reset"])
        got = state_of(self.sdo(nid, 0x6041))
        if got != "SWITCH ON DISABLED":
            raise BackendInitError(f"{self.label(nid)}: still {got} after a fault reset")
        self.faults.pop(nid, None)
        self.expected[nid] = got

    def reset_faults_at_boot(self) -> list[str]:
        """Drives that report FAULT before this session enabled anything (a fault left from
        before) get one fault reset; returns what was reset, for the log."""
        done = []
        for nid in self.node_ids:
            if state_of(self.sdo(nid, 0x6041)) == "FAULT":
                self.fault_reset(nid)
                done.append(f"{self.label(nid)}: fault from before the session reset")
        return done

    def enable(self, nids: list[int] | None = None, to: str = "OPERATION ENABLED") -> None:
        """The commands from each drive's present state up to ``to`` (SWITCHED ON: power
        stage ready, brakes still on; OPERATION ENABLED: driving)."""
        path = ("shutdown", "switch on", "enable operation")
        start = {"SWITCH ON DISABLED": 0, "READY TO SWITCH ON": 1, "SWITCHED ON": 2,
                 "QUICK STOP ACTIVE": 2, "OPERATION ENABLED": 3}
        stop = {"SWITCHED ON": 2, "OPERATION ENABLED": 3}[to]
        for nid in self.node_ids if nids is None else nids:
            here = self.expected[nid]
            if here not in start:
                raise BackendInitError(f"{self.label(nid)}: cannot enable from {here}")
            for cmd in path[start[here]:stop]:
                self.command(cmd, [nid])

    def quick_stop_all(self) -> list[str]:
        """Quick stop through every drive's controlword, each confirmed by its statusword
        read back (:data:`STOPPED`); a drive that did not answer, or reports another state,
        is returned, not raised."""
        if self._heartbeat is not None:
            self._heartbeat.disarm()               # an orderly stop: the loop may rest now
        failed = []
        for nid in self.node_ids:
            try:
                self.nodes[nid].sdo[0x6040].raw = CONTROLWORD["quick stop"]
                status = self.nodes[nid].sdo[0x6041].raw
            except (SdoError, can.CanError) as err:
                failed.append(f"{self.label(nid)}: quick stop failed: {err}")
                continue
            self.expected[nid] = state = state_of(status)
            if state not in STOPPED:
                failed.append(f"{self.label(nid)}: {state} after the quick stop (statusword "
                              f"0x{status:04X})")
        return failed

    # -- cyclic exchange (lockstep): RPDOs, SYNC, then every TPDO
    def send(self, targets: dict[int, tuple]) -> None:
        """:raises CanBusError: when the interface refuses a frame"""
        self.check_health()
        if self._heartbeat is not None:
            self._heartbeat.cycle()                # the loop is alive: keep the drives on
        with self._got:
            self._feedback.clear()
        bus = self.network.bus
        try:
            for nid in self.node_ids:
                cob, st = self._tx[nid]
                bus.send(can.Message(arbitration_id=cob, data=st.pack(*targets[nid]),
                                     is_extended_id=False))
            bus.send(can.Message(arbitration_id=SYNC_ID, data=b"", is_extended_id=False))
        except can.CanError as err:
            raise CanBusError(f"{self.name}: send failed: {err}") from err

    def receive(self, timeout_s: float = 0.1) -> dict[int, tuple]:
        """Every drive's TPDO of this cycle, each checked against the state it was put in.
        :raises DriveFaultError: on an EMCY or a drive in another state
        :raises BackendOperationError: when a TPDO does not come back in time"""
        end = time.monotonic() + timeout_s
        with self._got:
            while len(self._feedback) < len(self.node_ids):
                left = end - time.monotonic()
                if left <= 0:
                    missing = sorted(set(self.node_ids) - set(self._feedback))
                    self.check_health()
                    raise BackendOperationError(
                        f"{self.name}: no TPDO from node(s) {missing} within "
                        f"{timeout_s * 1e3:.0f} ms")
                self._got.wait(left)
            fb = dict(self._feedback)
        self.check_health()
        for nid, raw in fb.items():
            if state_of(raw[0]) != self.expected[nid]:
                raise DriveFaultError(f"{self.label(nid)}: {state_of(raw[0])} (statusword "
                                      f"0x{raw[0]:04X}), expected {self.expected[nid]}")
        return fb

    def keep_alive(self) -> None:
        """The loop is alive though it sends no cycle now (a lockstep wait)."""
        if self._heartbeat is not None:
            self._heartbeat.cycle()

    def cycle(self, targets: dict[int, tuple], timeout_s: float = 0.1) -> dict[int, tuple]:
        self.send(targets)
        return self.receive(timeout_s)

    def check_health(self) -> None:
        try:
            self.network.check()                  # the notifier's own receive errors
        except (can.CanError, OSError) as err:
            raise CanBusError(f"{self.name}: receive failed: {err}") from err
        if self.faults:
            nid, why = next(iter(self.faults.items()))
            where = self.name if nid == 0 else self.label(nid)
            cls = CanBusError if nid == 0 else DriveFaultError
            raise cls(f"{where}: {why}")
        now = time.monotonic()
        for nid in self.node_ids:
            last = self._last_beat.get(nid)
            if last is not None and now - last > 3 * self.heartbeat_ms * 1e-3:
                raise HeartbeatLostError(f"{self.label(nid)}: no heartbeat for "
                                         f"{(now - last) * 1e3:.0f} ms")

    def stop_heartbeat(self) -> None:
        """Stop producing the master heartbeat (the drives' 0x1016 watch then trips)."""
        if self._heartbeat is not None:
            self._heartbeat.stop()
            self._heartbeat = None

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self.stop_heartbeat()
            self.network.disconnect()
