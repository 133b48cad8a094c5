"""One simulated CiA 402 drive on a canopen ``Network`` (a LocalNode underneath).

LocalNode gives the SDO server, the heartbeat producer (0x1017) and EMCY. This class adds what a
drive does and LocalNode does not: the controlword state machine, the mode of operation
(0x6060 -> 0x6061 when 0x6502 offers it), RPDOs written into the object dictionary, and on SYNC
the synchronous TPDOs. The PDO layout is compiled from the object dictionary's own
communication and mapping records (0x1400/0x1600, 0x1800/0x1A00), so a master that remaps them
over SDO changes what the drive sends. The cyclic path reads and writes the data store
directly: canopen's per-variable PDO path costs ~75 us per frame (docs/benchmarks.md, "The
CAN backend").
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from pathlib import Path

import canopen
from canopen.sdo.exceptions import SdoAbortedError

from rpoemu.drivers.cia402 import next_state, statusword_of

EDS_DIR = Path(__file__).resolve().parent.parent / "eds"
SMARTMOTOR_EDS = EDS_DIR / "smartmotor.eds"
LEG_EDS = EDS_DIR / "leg_actuator.eds"
PDO_INVALID = 0x80000000
PDO_RECORDS = range(0x1400, 0x1C00)
MODE_BIT = {3: 2, 4: 3, 7: 6, 10: 9}           # 0x6502 bit of each mode we simulate
ABORT_VALUE_RANGE = 0x06090030
EMCY_HEARTBEAT = 0x8130                        # life guard / heartbeat error
IP_ENABLE, IP_ACTIVE = 0x10, 0x1000            # controlword bit 4, statusword bit 12
# 0x6007 abort connection option -> the state a drive that was enabled goes to
ON_ABORT = {1: "FAULT", 2: "SWITCH ON DISABLED", 3: "QUICK STOP ACTIVE"}


class SimDrive402:
    """A drive slave. ``motion(drive)`` runs on every SYNC before the TPDOs go out, unless
    ``own_sync`` is False: then the owner calls :meth:`transmit_tpdos` itself (the virtual rig
    advances the plant once for all drives of all buses first)."""

    def __init__(self, network: canopen.Network, node_id: int, eds: Path = SMARTMOTOR_EDS,
                 motion: Callable[[SimDrive402], None] | None = None,
                 own_sync: bool = True) -> None:
        self.network = network
        self.node = network.create_node(node_id, str(eds))
        self.motion = motion
        self.state = "SWITCH ON DISABLED"
        self._controlword = 0
        self._store = self.node.data_store
        self._vars: dict[tuple[int, int], canopen.objectdictionary.ODVariable] = {}
        self._watch: threading.Thread | None = None
        self._master_seen = 0.0
        self._stop = threading.Event()
        self._rpdos: dict[int, list[tuple[int, int, int]]] = {}
        self._tpdos: list[tuple[int, list[tuple[int, int, int]]]] = []
        self.node.add_write_callback(self._on_write)
        self._compile_pdos()
        if own_sync:
            network.subscribe(0x80, self._on_sync)
        self._set(0x6041, statusword_of(self.state))
        self.node.nmt.state = "PRE-OPERATIONAL"          # booted: waits for NMT start

    # -- object dictionary helpers
    def _var(self, index: int, subindex: int) -> canopen.objectdictionary.ODVariable:
        var = self._vars.get((index, subindex))
        if var is None:                                   # looked up once per object
            var = self.node.object_dictionary[index]
            if subindex or not isinstance(var, canopen.objectdictionary.ODVariable):
                var = var[subindex]
            self._vars[(index, subindex)] = var
        return var

    def get(self, index: int, subindex: int = 0) -> int:
        return self._var(index, subindex).decode_raw(self.node.get_data(index, subindex))

    def _set(self, index: int, value: int, subindex: int = 0) -> None:
        self._store.setdefault(index, {})[subindex] = self._var(index, subindex).encode_raw(value)

    def set_feedback(self, position: int, current: int = 0, velocity: int = 0) -> None:
        self._set(0x6064, position)
        self._set(0x6078, current)
        self._set(0x606C, velocity)

    @property
    def operational(self) -> bool:
        return self.node.nmt.state == "OPERATIONAL"

    @property
    def mode(self) -> int:
        return self.get(0x6061)

    @property
    def ip_active(self) -> bool:
        """Interpolated position follows its set points (enabled, mode 7, controlword bit 4)."""
        return self.state == "OPERATION ENABLED" and self.mode == 7 and \
            bool(self._controlword & IP_ENABLE)

    def _set_state(self, state: str) -> None:
        self.state = state
        self._set(0x6041, statusword_of(state) | (IP_ACTIVE if self.ip_active else 0))

    # -- configuration written by the master
    def _on_write(self, index, subindex, od, data) -> None:
        if index == 0x6040:
            cw = od.decode_raw(data)
            new = next_state(self.state, cw, self._controlword)
            self._controlword = cw
            self._set_state(new)
        elif index == 0x1016 and subindex == 1:
            self._watch_master(od.decode_raw(data))
        elif index == 0x6060:
            mode = od.decode_raw(data)
            if mode not in MODE_BIT or not self.get(0x6502) >> MODE_BIT[mode] & 1:
                raise SdoAbortedError(ABORT_VALUE_RANGE)
            self._set(0x6061, mode)
        elif index in PDO_RECORDS:
            self._store.setdefault(index, {})[subindex] = bytes(data)   # before the compile
            self._compile_pdos()

    def _entries(self, map_index: int) -> list[tuple[int, int, int]]:
        return [(v >> 16, (v >> 8) & 0xFF, (v & 0xFF) // 8)
                for v in (self.get(map_index, s) for s in range(1, self.get(map_index, 0) + 1))]

    def _compile_pdos(self) -> None:
        """(Re)build the cyclic layout from 0x1400.. / 0x1800.. as the object dictionary has it."""
        od = self.node.object_dictionary
        for cob in self._rpdos:
            self.network.unsubscribe(cob, self._on_rpdo)
        self._rpdos, self._tpdos = {}, []
        for n in range(4):
            if 0x1400 + n in od:
                cob = self.get(0x1400 + n, 1)
                if not cob & PDO_INVALID:
                    self._rpdos[cob & 0x7FF] = self._entries(0x1600 + n)
            if 0x1800 + n in od:
                cob = self.get(0x1800 + n, 1)
                if not cob & PDO_INVALID and 1 <= self.get(0x1800 + n, 2) <= 240:
                    self._tpdos.append((cob & 0x7FF, self._entries(0x1A00 + n)))
        for cob in self._rpdos:
            self.network.subscribe(cob, self._on_rpdo)

    # -- cyclic behaviour
    def _on_rpdo(self, can_id, data, timestamp) -> None:
        if not self.operational:                          # PDOs count only when operational
            return
        at = 0
        for index, sub, size in self._rpdos.get(can_id, ()):
            self._store.setdefault(index, {})[sub] = bytes(data[at:at + size])
            at += size

    def _on_sync(self, can_id, data, timestamp) -> None:
        if self.operational:
            if self.motion is not None:
                self.motion(self)
            self.transmit_tpdos()

    def transmit_tpdos(self) -> None:
        if not self.operational:
            return
        store, get = self._store, self.node.get_data
        for cob, entries in self._tpdos:
            try:     # what LocalNode.get_data returns: no read callback is registered here
                payload = b"".join(store[i][s][:n] for i, s, n in entries)
            except KeyError:                              # an object never written: its default
                payload = b"".join(get(i, s)[:n] for i, s, n in entries)
            self.network.send_message(cob, payload)

    # -- faults (injected by tests and fault drills)
    def fault(self, code: int, register: int = 0x01) -> None:
        """Enter FAULT and send an EMCY (the drive's own reaction is immediate here)."""
        self._set_state("FAULT")
        self.node.emcy.send(code, register)

    # -- heartbeat consumer: the drive watches the master (0x1016) and reacts per 0x6007
    def _watch_master(self, value: int) -> None:
        producer, ms = value >> 16 & 0x7F, value & 0xFFFF
        self._stop.set()
        if self._watch is not None:
            self._watch.join()
        if not ms:
            return
        self._stop = threading.Event()
        self._master_seen = time.monotonic()
        self.network.subscribe(0x700 + producer, self._on_master_beat)
        self._watch = threading.Thread(target=self._watch_loop, args=(ms * 1e-3, self._stop),
                                       daemon=True, name=f"drive{self.node.id}-hb-consumer")
        self._watch.start()

    def _on_master_beat(self, can_id, data, timestamp) -> None:
        self._master_seen = time.monotonic()

    def _watch_loop(self, limit_s: float, stop: threading.Event) -> None:
        while not stop.wait(limit_s / 4):
            if time.monotonic() - self._master_seen > limit_s:
                self.node.emcy.send(EMCY_HEARTBEAT, 0x11)
                if self.state in ("OPERATION ENABLED", "QUICK STOP ACTIVE"):
                    self._set_state(ON_ABORT.get(self.get(0x6007), "FAULT"))
                return

    def close(self) -> None:
        self._stop.set()

    def silence_sdo(self) -> None:
        """The SDO server stops answering (the drive keeps its heartbeat and PDOs)."""
        self.network.unsubscribe(self.node.sdo.rx_cobid, self.node.sdo.on_request)

    def stop_heartbeat(self) -> None:
        self.node.nmt.stop_heartbeat()

