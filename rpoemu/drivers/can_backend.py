"""The CAN backend: the session's wheel and leg commands as CiA 402 PDOs on the rig's buses,
its state from the drives' TPDOs.

What the drives measure comes over CAN: wheel angles (encoder counts), motor and leg currents
(mA), leg lengths (um). What no drive measures, the base pose and castor angles, the plate
pose and the rates, comes from a metrology source (:mod:`rpoemu.drivers.metrology`): on a
virtual bus by default the plant behind the simulated drives (a perfect motion-capture
stand-in), or ``encoders`` (wheel odometry + leg forward kinematics), the default on a real
interface. Wheel voltages are the duty the drives were told (torque mode); the interface wrench
Q_d is known only from the plant (zeros otherwise).

Wheel modes: profile torque carries the dynamic controller's voltages; profile velocity the
wheel speeds; interpolated position their integral, one set point per period.

Mode changes go by SDO (a few SDO round trips inside the period that asks for one, so that
period runs long; they happen only on a watchdog, a brake or a stop): wheels DISABLED ->
"disable operation" (power stage off, windings open); legs LOCKED -> "disable operation"
(SWITCHED ON: brakes on); back to driving -> "enable operation". Before anything is enabled,
the targets left in the drives are zeroed by SDO; legs wait SWITCHED ON until driven. A fault,
and the end of every session, quick-stops every drive on every bus (``emergency_stop``, which
reports how many confirmed).
"""

from __future__ import annotations

from pathlib import Path

import can
import numpy as np

from rpoemu.backend import Backend, BackendState, StopReport
from rpoemu.drivers.can_config import (
    WHEEL_MODE_OF,
    eds_path,
    is_virtual,
    with_interface,
    with_wheel_modes,
)
from rpoemu.drivers.canopen_master import CanopenMaster, DriveSpec, HeartbeatLostError
from rpoemu.drivers.drive_codecs import LegCodec, SmartMotorCodec, smartmotor_units
from rpoemu.drivers.metrology import METROLOGY, EncoderMetrology, Metrology, PlantMetrology
from rpoemu.drivers.pdo_layout import layout_for
from rpoemu.drivers.raw_log import RawFrameLog
from rpoemu.errors import (
    BackendOperationError,
    ConfigError,
    NotArmedError,
)
from rpoemu.model.stewart_dynamics import pack_platform
from rpoemu.rig import RigConfig
from rpoemu.runtime.clock import sleep_s
from rpoemu.signals import LegCommand, LegMode, WheelCommand, WheelMode

# Timing: the virtual drives answer SYNC k with the state at the end of period k (the sim
# backend's contract). Real synchronous TPDOs sample at the SYNC, so on hardware the state
# reported is one period older than in the simulation.
MODE_OF = WHEEL_MODE_OF       # (drivers/can_config.py)


class CanBackend(Backend):
    name = "can"

    def __init__(self, rig: RigConfig, plant_rate_Hz: float | None = None, *,
                 control_rate_Hz: float | None = None, interface: str | None = None,
                 armed: bool = False, raw_log_prefix: str | None = None,
                 drills: tuple = (), metrology: str | None = None,
                 lockstep: bool = True) -> None:
        if rig.can is None or rig.platform is None:
            raise ConfigError("rig", "the CAN backend needs [can] and [platform]", key="can")
        cfg = with_interface(rig.can, interface) if interface else rig.can
        cfg = with_wheel_modes(cfg)       # a session resolved them (can_rates); else dynamic's
        if control_rate_Hz is not None and abs(control_rate_Hz - cfg.rate_Hz) > 1e-6:
            raise ConfigError("session", f"control rate {control_rate_Hz:g} Hz, but the rig's "
                              f"can.rate_Hz is {cfg.rate_Hz:g} Hz: the CAN backend runs one SYNC "
                              "per control period; make them equal", key="split.control_rate_Hz")
        self.virtual = is_virtual(cfg)
        if not self.virtual and not armed:
            raise NotArmedError("refusing to enable drives on "
                                f"{', '.join(sorted({b.interface for b in cfg.bus}))} without "
                                "--arm and the rig name typed back; nothing was touched")
        if drills and not self.virtual:
            raise ConfigError("--can-fault", "fault drills run on the virtual bus only")
        self.metrology_name = metrology or ("plant" if self.virtual else "encoders")
        if self.metrology_name not in METROLOGY or (self.metrology_name == "plant"
                                                    and not self.virtual):
            raise ConfigError("--metrology", f"{self.metrology_name!r}: use encoders"
                              + (" or plant (virtual buses only)" if self.virtual else ""))
        self.rig, self.cfg, self.drills = rig, cfg, tuple(drills)
        self.plant_rate_Hz = plant_rate_Hz
        self.period_s = 1.0 / cfg.rate_Hz
        # how long a cycle may wait for its TPDOs: generous in lockstep (the plant runs inside
        # the cycle, and the host schedules the virtual drives: 100 ms once ran out on a busy
        # CI host); ten periods in realtime, where the drives hold the last target meanwhile.
        # With the 0.2 s lockstep command wait it stays under the master heartbeat's 0.5 s
        # stall limit (drivers/master_heartbeat.py).
        self.tpdo_timeout_s = 0.25 if lockstep else max(10 * self.period_s, 0.05)
        self.raw_log_prefix = raw_log_prefix
        units = smartmotor_units(rig.base.motor, cfg.encoder_counts_per_rev)
        g = rig.platform.geometry
        self.codecs = {d.name: SmartMotorCodec(units, d.mode) if d.kind == "smartmotor"
                       else LegCodec(g.leg_min_length_m, rig.platform.actuator) for d in cfg.drive}
        modes = {d.mode for d in cfg.drive if d.kind == "smartmotor"}
        self.wheel_mode = MODE_OF.get(next(iter(modes), ""), WheelMode.VELOCITY)
        self.force_per_A = float(pack_platform(rig.platform).act[0])
        self.masters: dict[str, CanopenMaster] = {}
        self.sim = None
        self.raw: RawFrameLog | None = None
        self._wheel_driving = self._legs_driving = False
        self._volts = np.zeros(6)
        self._ip = {d.index for d in cfg.drive if d.mode == "interpolated_position"}
        self._setpoint_rad = np.zeros(6)
        self._wheel_rad = np.zeros(6)
        self.metro: Metrology | None = None
        self._stopped = False
        self.notices: list[str] = []

    @classmethod
    def from_setup(cls, setup) -> CanBackend:
        o = setup.backend_options
        return cls(setup.rig, setup.plant_rate_Hz,
                   control_rate_Hz=setup.session.split.control_rate_Hz,
                   interface=o.get("can_interface"), armed=o.get("armed", False),
                   raw_log_prefix=o.get("raw_log_prefix"), drills=o.get("drills", ()),
                   metrology=o.get("metrology"), lockstep=setup.lockstep)

    # -- bring-up: buses, drives, configuration; nothing moves yet
    def prepare(self) -> None:
        if self.virtual:
            from rpoemu.drivers.sim_drives.virtual_rig import VirtualRig
            from rpoemu.plant_sim.backend import SimBackend

            self.sim = VirtualRig(SimBackend(self.rig, self.plant_rate_Hz), self.cfg,
                                  self.codecs, self.period_s, self.drills)
        self.metro = PlantMetrology(self.sim) if self.metrology_name == "plant" else \
            EncoderMetrology(self.rig, self.period_s)
        if self.raw_log_prefix:
            self.raw = RawFrameLog(Path(self.raw_log_prefix))
        for b in self.cfg.bus:
            specs = [DriveSpec(d.node_id, str(eds_path(d.eds)), layout_for(d.kind, d.mode), d.name)
                     for d in self.cfg.drive if d.bus == b.name]
            m = CanopenMaster(b.interface, b.channel, specs, self.cfg.heartbeat_ms,
                              b.bitrate_bps, b.name)
            self.masters[b.name] = m
            if self.raw is not None:
                self.raw.attach(b.name, m.network)
        for m in self.masters.values():
            m.boot()
            self.notices += m.reset_faults_at_boot()
            m.configure(self.period_s)
            m.start()
        self._await_heartbeats()

    def _await_heartbeats(self) -> None:
        for _ in range(30):
            if all(len(m._last_beat) == len(m.node_ids) for m in self.masters.values()):
                return
            sleep_s(self.cfg.heartbeat_ms * 1e-4)
        silent = [m.label(n) for m in self.masters.values() for n in m.node_ids
                  if n not in m._last_beat]
        raise HeartbeatLostError(f"no heartbeat after boot from {', '.join(silent)}")

    def _drives(self, kind: str) -> dict[str, list[int]]:
        return {b: [d.node_id for d in self.cfg.drive if d.bus == b and d.kind == kind]
                for b in self.masters}

    def _command(self, kind: str, command: str) -> None:
        """``enable`` (driving), ``ready`` (switched on: power stage off, brakes on) or one
        CiA 402 command, to every drive of a kind."""
        for bus, nids in self._drives(kind).items():
            if nids:
                if command in ("enable", "ready"):
                    self.masters[bus].enable(nids, "OPERATION ENABLED" if command == "enable"
                                             else "SWITCHED ON")
                else:
                    self.masters[bus].command(command, nids)

    def _zero_targets(self) -> None:
        """Targets left in the drives from before (a torque, a speed, an old set point) are
        overwritten by SDO before anything is enabled; IP set points start where the wheel is."""
        for d in self.cfg.drive:
            m, e = self.masters[d.bus], self.codecs[d.name].layout.rpdo[0]
            value = m.sdo(d.node_id, 0x6064) if d.mode == "interpolated_position" else 0
            m.sdo(d.node_id, e.index, e.subindex, value)

    def start(self, q_b, v_b, q_m, qd_m) -> BackendState:
        if not self.masters:
            self.prepare()
        if self.sim is not None:
            self.sim.start(q_b, v_b, q_m, qd_m)
        self._zero_targets()
        self._command("leg", "ready")                 # legs on their brakes until driven
        self._command("smartmotor", "enable")
        self._wheel_driving = True
        # the first state as the drives report it, read by SDO (no SYNC yet: nothing moves)
        fb = {bus: {n: (m.sdo(n, 0x6041), m.sdo(n, 0x6064), m.sdo(n, 0x6078))
                    for n in m.node_ids} for bus, m in self.masters.items()}
        return self._state(fb, start=(q_b, q_m))

    # -- one control period
    def step(self, wheel: WheelCommand, leg: LegCommand) -> BackendState:
        self._set_modes(wheel, leg)
        targets: dict[str, dict[int, tuple]] = {b: {} for b in self.masters}
        for d in self.cfg.drive:
            c = self.codecs[d.name]
            v = (wheel.values if d.kind == "smartmotor" else leg.values)[d.index]
            driving = self._wheel_driving if d.kind == "smartmotor" else self._legs_driving
            v = float(v) if driving else 0.0
            if d.kind == "smartmotor" and d.index in self._ip:
                i = d.index
                self._setpoint_rad[i] = (self._setpoint_rad[i] + v * self.period_s if driving
                                         else self._wheel_rad[i])
                v = self._setpoint_rad[i]
            targets[d.bus][d.node_id] = raw = c.target(v)
            if d.kind == "smartmotor" and self.wheel_mode == WheelMode.VOLTAGE:
                self._volts[d.index] = c.si_target(raw[0]) if driving else 0.0
        for m in self.masters.values():         # every bus healthy before any bus moves
            m.check_health()
        for bus, m in self.masters.items():
            m.send(targets[bus])
        try:
            fb = {bus: m.receive(self.tpdo_timeout_s) for bus, m in self.masters.items()}
        except BackendOperationError as err:
            if self.sim is not None and self.sim.error is not None:
                raise BackendOperationError(f"the simulated plant behind the drives failed: "
                                            f"{type(self.sim.error).__name__}: {self.sim.error}"
                                            ) from self.sim.error
            raise err
        return self._state(fb)

    def _set_modes(self, wheel: WheelCommand, leg: LegCommand) -> None:
        if wheel.mode not in (self.wheel_mode, WheelMode.DISABLED):
            raise ConfigError("[can]", f"wheel command in {wheel.mode.name} mode, but the "
                              f"drives are configured for {self.wheel_mode.name}", key="mode")
        drive_wheels = wheel.mode != WheelMode.DISABLED
        if drive_wheels != self._wheel_driving:
            self._command("smartmotor", "enable" if drive_wheels else "disable operation")
            self._wheel_driving = drive_wheels
        drive_legs = leg.mode == LegMode.CURRENT
        if drive_legs != self._legs_driving:
            self._command("leg", "enable" if drive_legs else "disable operation")
            self._legs_driving = drive_legs

    def _state(self, fb: dict[str, dict[int, tuple]], start=None) -> BackendState:
        wheel, currents = np.zeros(6), np.zeros(6)
        lengths, leg_amps = np.zeros(6), np.zeros(6)
        for d in self.cfg.drive:
            f = self.codecs[d.name].feedback(fb[d.bus][d.node_id])
            if d.kind == "smartmotor":
                wheel[d.index], currents[d.index] = f.position, f.current_A
            else:
                lengths[d.index], leg_amps[d.index] = f.position, f.current_A
        p = self.metro.update(wheel, lengths) if start is None else \
            self.metro.reset(start[0], start[1], wheel, lengths)
        self._wheel_rad = wheel
        if start is not None:
            self._setpoint_rad = wheel.copy()
        plant = self.sim.state if self.sim is not None else None
        if self.wheel_mode == WheelMode.VOLTAGE or plant is None:
            volts = self._volts.copy()            # the duty the drives were told (0 if unknown)
        else:
            volts = plant.volts_V
        Q_d = plant.Q_d if plant is not None and self.metrology_name == "plant" else np.zeros(3)
        return BackendState(p.q_b, p.qd_b, currents, volts, p.q_m, p.qd_m, lengths,
                            p.leg_speeds_m_s, leg_amps * self.force_per_A, Q_d)

    def safe_command(self) -> tuple[WheelCommand, LegCommand]:
        """Wheels: zero duty (shorted windings brake) or zero speed; legs on their brakes."""
        return (WheelCommand(self.wheel_mode, np.zeros(6)),
                LegCommand(LegMode.LOCKED, np.zeros(6)))

    def emergency_stop(self) -> StopReport:
        """Quick stop to every drive on every bus; says how many confirmed it (an SDO
        download is confirmed by the drive's response) and which did not."""
        if not self.masters:
            return StopReport("", True)           # nothing was opened, nothing can move
        if self.sim is not None:
            self.sim.release()                    # no simulated drive waits for a SYNC now
        self._stopped = True
        failed = [f for m in self.masters.values() for f in m.quick_stop_all()]
        n = sum(len(m.node_ids) for m in self.masters.values())
        return StopReport(f"quick stop confirmed by {n - len(failed)} of {n} drives"
                          + (f"; FAILED: {'; '.join(failed)}" if failed else ""), not failed)

    def idle(self) -> None:
        """A lockstep session (virtual buses only) waits for a late command: the master's
        heartbeat keeps beating, so the drives do not quick-stop themselves meanwhile."""
        for m in self.masters.values():
            m.keep_alive()

    def close(self) -> None:
        try:
            if self.masters and not self._stopped:
                self.emergency_stop()             # leave every drive stopped, brakes on
        finally:
            # a virtual rig's drives go first: once a master stops its heartbeat they would
            # each report its loss (EMCY 0x8130) into the log after the session's end
            if self.sim is not None:
                self.sim.close()
                self.sim = None
            for m in self.masters.values():
                try:
                    m.close()
                except (can.CanError, OSError) as err:
                    self.notices.append(f"{m.name}: close failed: {err}")
            self.masters = {}
            if self.raw is not None:
                self.raw.close()
                self.raw = None
