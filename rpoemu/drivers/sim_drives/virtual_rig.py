"""The drive side of a virtual CAN backend: one simulated CiA 402 drive per wheel motor and
leg on the rig's buses (python-can virtual channels), moved by the plant simulation.

The drives' networks take their frames in the sender's thread (``InlineVirtualBus``,
drivers/virtual_can.py: no notifier thread hand-off per frame). When every bus has seen its
SYNC, the last one advances the plant one control period with the targets the drives hold
(latched from the RPDOs that came before the SYNC), and every drive answers with TPDOs carrying
the state at the end of that period: the same contract as the sim backend, so lockstep runs
compare one to one. Drive states map onto the plant as a real drive behaves:
OPERATION ENABLED follows the target; QUICK STOP ACTIVE brakes (wheels shorted, legs on their
brakes); any other state opens the wheel windings and sets the leg brakes. The plant takes one
mode per group, so a group with mixed states brakes as a whole (it lasts until the session
quick-stops every drive, a cycle or two).

Faults for drills and tests (``FaultDrill``): an EMCY, a heartbeat that stops, an SDO server
that goes silent, an error frame on a bus, a drive that never boots, and a drive still in FAULT
from before the session (``stalefault``: the master resets it at boot and logs it).
"""

from __future__ import annotations

import math
import threading

import can
import canopen
import numpy as np

from rpoemu.backend import BackendState
from rpoemu.drivers import virtual_can
from rpoemu.drivers.can_config import eds_path
from rpoemu.drivers.drive_codecs import LegCodec, SmartMotorCodec
from rpoemu.drivers.sim_drives.drive402 import SimDrive402
from rpoemu.drivers.sim_drives.fault_drill import FaultDrill
from rpoemu.plant_sim.backend import SimBackend
from rpoemu.rig_can import CanConfig
from rpoemu.signals import LegCommand, LegMode, WheelCommand, WheelMode

EMCY_OVERCURRENT = 0x2310
ENABLED, QUICK_STOP = "OPERATION ENABLED", "QUICK STOP ACTIVE"


class VirtualRig:
    def __init__(self, plant: SimBackend, cfg: CanConfig, codecs: dict[str, object],
                 period_s: float, drills: tuple[FaultDrill, ...] = ()) -> None:
        self.plant = plant
        self.cfg = cfg
        self.period_s = period_s
        self.drills = list(drills)
        for f in self.drills:
            f.check([d.name for d in cfg.drive], [b.name for b in cfg.bus], math.inf)
        absent = {f.target for f in self.drills if f.kind == "noboot"}
        self.networks: dict[str, canopen.Network] = {}
        self.by_bus: dict[str, list[SimDrive402]] = {}
        self.wheels: list[tuple[SimDrive402, SmartMotorCodec] | None] = [None] * 6
        self.legs: list[tuple[SimDrive402, LegCodec] | None] = [None] * 6
        self.named: dict[str, SimDrive402] = {}
        for b in cfg.bus:
            net = canopen.Network()
            virtual_can.connect(net, "virtual", b.channel, inline=True)
            net.subscribe(0x80, lambda cid, data, ts, bus=b.name: self._on_sync(bus))
            self.networks[b.name] = net
            self.by_bus[b.name] = []
        for d in cfg.drive:
            if d.name in absent:
                continue
            drive = SimDrive402(self.networks[d.bus], d.node_id, eds_path(d.eds), own_sync=False)
            self.by_bus[d.bus].append(drive)
            self.named[d.name] = drive
            group = self.wheels if d.kind == "smartmotor" else self.legs
            group[d.index] = (drive, codecs[d.name])
        self._synced: set[str] = set()
        self._sync_lock = threading.Lock()
        self._released = False
        self.cycle = 0
        self.state: BackendState | None = None
        self.error: Exception | None = None
        """Why the plant behind the drives stopped (the drives then stop answering SYNC)."""
        self._fire(0.0, at_boot=True)

    # -- the plant behind the drives
    def start(self, q_b, v_b, q_m, qd_m) -> BackendState:
        self.state = self.plant.start(q_b, v_b, q_m, qd_m)
        self._ip_prev = self._encoder_angles()
        self._publish_feedback(self.state, legs_driven=False)
        return self.state

    def _on_sync(self, bus: str) -> None:
        """Delivered in the master's thread (virtual_can.InlineVirtualBus): the last bus's SYNC
        of a period advances the plant, then every bus's drives answer with their TPDOs."""
        with self._sync_lock:
            if self._released:
                return                               # closing, or the plant failed
            self._synced.add(bus)
            if len(self._synced) < len(self.networks):
                return                               # the other buses' SYNCs are to come
            self._synced.clear()
            if not self._advance():
                return
            for drives in self.by_bus.values():
                for drive in drives:
                    drive.transmit_tpdos()

    def _advance(self) -> bool:
        try:
            wheel, leg = self._commands()
            self.state = self.plant.step(wheel, leg)
        except Exception as err:  # noqa: BLE001 - reported by the backend, not the notifier
            self.error = err
            self._released = True                    # no drive answers a SYNC any more
            return False
        self._publish_feedback(self.state, legs_driven=leg.mode == LegMode.CURRENT)
        self.cycle += 1
        self._fire(self.cycle * self.period_s)
        return True

    def _commands(self) -> tuple[WheelCommand, LegCommand]:
        legs = [g for g in self.legs if g is not None]
        if len(legs) == 6 and all(d.state == ENABLED for d, _ in legs):
            leg = LegCommand(LegMode.CURRENT, np.array([c.si_target(d.get(0x6071))
                                                        for d, c in legs]))
        else:
            leg = self.plant.safe_command()[1]           # brakes
        return self._wheel_command(), leg

    def _wheel_command(self) -> WheelCommand:
        wheels = [w for w in self.wheels if w is not None]
        states = [d.state for d, _ in wheels]
        values = np.zeros(6)
        if len(wheels) == 6 and all(s == ENABLED for s in states):
            for i, (d, c) in enumerate(wheels):
                entry = c.layout.rpdo[0]
                values[i] = c.si_target(d.get(entry.index, entry.subindex))
                if d.mode == 7:           # IP: the servo's target moves linearly between points
                    rate = (values[i] - self._ip_prev[i]) / self.period_s if d.ip_active else 0.0
                    values[i], self._ip_prev[i] = rate, values[i]
            return WheelCommand(WheelMode.VOLTAGE if wheels[0][0].mode == 4 else
                                WheelMode.VELOCITY, values)
        self._ip_prev = self._encoder_angles()            # set points restart from here
        if any(s in (ENABLED, QUICK_STOP) for s in states):
            if wheels[0][0].mode == 4:                    # braking: shorted windings
                for i, (d, c) in enumerate(wheels):
                    if d.state == ENABLED:
                        values[i] = c.si_target(d.get(0x6071))
            return WheelCommand(WheelMode.VOLTAGE, values)
        return WheelCommand(WheelMode.DISABLED, values)

    def _encoder_angles(self) -> np.ndarray:
        """Wheel angles as the encoders have them (whole counts)."""
        out = np.zeros(6)
        for i, w in enumerate(self.wheels):
            if w is not None and self.state is not None:
                counts, _ = w[1].raw_feedback(self.state.q_b[6 + i], 0.0)
                out[i] = w[1].units.wheel_rad_from_counts(counts)
        return out

    def _publish_feedback(self, s: BackendState, legs_driven: bool) -> None:
        force_per_A = self.plant.plant.pp.act[0]
        for i, w in enumerate(self.wheels):
            if w is not None:
                w[0].set_feedback(*w[1].raw_feedback(s.q_b[6 + i], s.currents_A[i]))
        for i, g in enumerate(self.legs):
            if g is not None:
                amps = s.leg_forces_N[i] / force_per_A if legs_driven else 0.0
                g[0].set_feedback(*g[1].raw_feedback(s.leg_lengths_m[i], amps))

    # -- fault drills
    def _fire(self, t_s: float, at_boot: bool = False) -> None:
        """Drills that are due. At boot (before any master exists) only those that mean
        "before the session": a fault left over, an SDO server silent from the start; the
        others fire at the end of a cycle, so a master is there to see them."""
        due = [f for f in self.drills if f.at_s <= t_s + 1e-12 and f.kind != "noboot"
               and (f.kind in ("stalefault", "sdo") if at_boot else f.kind != "stalefault")]
        for f in due:
            self.drills.remove(f)
            if f.kind == "buserror":
                self.networks[f.target].bus.send(can.Message(
                    arbitration_id=0x20000080, is_error_frame=True, is_extended_id=True,
                    data=bytes(8)))
            elif f.target in self.named:
                d = self.named[f.target]
                if f.kind in ("emcy", "stalefault"):
                    d.fault(EMCY_OVERCURRENT)
                elif f.kind == "heartbeat":
                    d.stop_heartbeat()
                else:
                    d.silence_sdo()

    def release(self) -> None:
        """No SYNC handler waits any more (a bus that synced alone is let go): from here on
        the drives answer SDO but no longer move the plant."""
        self._released = True

    def close(self) -> None:
        self._released = True
        for d in self.named.values():
            d.stop_heartbeat()
            d.close()
        for net in self.networks.values():
            net.disconnect()
