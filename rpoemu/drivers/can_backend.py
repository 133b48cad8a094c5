"""The CAN backend: the session's wheel and leg commands as CiA 402 PDOs on the rig's buses,
its state from the drives' TPDOs.

What the drives measure comes over CAN: wheel angles (encoder counts), motor and leg currents
(mA), leg lengths (um). What no drive measures, the base pose and castor angles, the plate
pose, the rates and the interface wrench, comes from a metrology source: on a virtual bus the
plant simulation behind the simulated drives (a perfect motion-capture stand-in); a real rig
needs a real one, which is not built yet, so a real interface stops after arming with
``BackendNotAvailableError``. Wheel voltages are the duty the drives were told (torque mode).

Mode changes go by SDO, never in the cyclic path: wheels DISABLED -> "disable operation"
(power stage off, windings open); legs LOCKED -> "quick stop" (brakes); back to driving ->
"enable operation". A fault quick-stops every drive on every bus (``emergency_stop``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rpoemu.drivers.can_config import eds_path, is_virtual, with_interface
from rpoemu.drivers.canopen_master import CanopenMaster, DriveSpec, HeartbeatLostError
from rpoemu.drivers.drive_codecs import LegCodec, SmartMotorCodec, smartmotor_units
from rpoemu.drivers.pdo_layout import layout_for
from rpoemu.drivers.raw_log import RawFrameLog
from rpoemu.errors import (
    BackendNotAvailableError,
    BackendOperationError,
    ConfigError,
    NotArmedError,
)
from rpoemu.rig import RigConfig
from rpoemu.runtime.backend import Backend, BackendState
from rpoemu.runtime.clock import sleep_s
from rpoemu.runtime.signals import LegCommand, LegMode, WheelCommand, WheelMode

MODE_OF = {"profile_torque": WheelMode.VOLTAGE, "profile_velocity": WheelMode.VELOCITY}


class CanBackend(Backend):
    name = "can"

    def __init__(self, rig: RigConfig, plant_rate_Hz: float | None = None, *,
                 control_rate_Hz: float | None = None, interface: str | None = None,
                 armed: bool = False, raw_log_prefix: str | None = None,
                 drills: tuple = ()) -> None:
        if rig.can is None or rig.platform is None:
            raise ConfigError("rig", "the CAN backend needs [can] and [platform]", key="can")
        cfg = with_interface(rig.can, interface) if interface else rig.can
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
        self.rig, self.cfg, self.drills = rig, cfg, tuple(drills)
        self.plant_rate_Hz = plant_rate_Hz
        self.period_s = 1.0 / cfg.rate_Hz
        self.raw_log_prefix = raw_log_prefix
        units = smartmotor_units(rig.base.motor, cfg.encoder_counts_per_rev)
        g = rig.platform.geometry
        self.codecs = {d.name: SmartMotorCodec(units, d.mode) if d.kind == "smartmotor"
                       else LegCodec(g.leg_min_length_m, rig.platform.actuator) for d in cfg.drive}
        modes = {d.mode for d in cfg.drive if d.kind == "smartmotor"}
        self.wheel_mode = MODE_OF.get(next(iter(modes), ""), WheelMode.VELOCITY)
        self.force_per_A = None
        self.masters: dict[str, CanopenMaster] = {}
        self.sim = None
        self.raw: RawFrameLog | None = None
        self._wheel_driving = self._legs_driving = False
        self._volts = np.zeros(6)
        self.metrology: BackendState | None = None
        self.notices: list[str] = []

    @classmethod
    def from_setup(cls, setup) -> CanBackend:
        o = setup.backend_options
        return cls(setup.rig, setup.plant_rate_Hz,
                   control_rate_Hz=setup.session.split.control_rate_Hz,
                   interface=o.get("can_interface"), armed=o.get("armed", False),
                   raw_log_prefix=o.get("raw_log_prefix"), drills=o.get("drills", ()))

    # -- bring-up: buses, drives, configuration; nothing moves yet
    def prepare(self) -> None:
        if not self.virtual:
            raise BackendNotAvailableError(
                "armed, but a real rig needs a metrology source for the base and plate pose, "
                "and none is implemented yet (docs/architecture.md); drives were not enabled")
        from rpoemu.drivers.sim_drives.virtual_rig import VirtualRig
        from rpoemu.plant_sim.backend import SimBackend

        plant = SimBackend(self.rig, self.plant_rate_Hz)
        self.force_per_A = float(plant.plant.pp.act[0])
        if self.raw_log_prefix:
            self.raw = RawFrameLog(self.cfg.bus, Path(self.raw_log_prefix))
        self.sim = VirtualRig(plant, self.cfg, self.codecs, self.period_s, self.drills)
        for b in self.cfg.bus:
            specs = [DriveSpec(d.node_id, str(eds_path(d.eds)), layout_for(d.kind, d.mode), d.name)
                     for d in self.cfg.drive if d.bus == b.name]
            self.masters[b.name] = CanopenMaster(b.interface, b.channel, specs,
                                                 self.cfg.heartbeat_ms, b.bitrate_bps, b.name)
        for m in self.masters.values():
            m.boot()
            self.notices += m.reset_faults_at_boot()
            m.configure()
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
        for bus, nids in self._drives(kind).items():
            if nids:
                if command == "enable":
                    self.masters[bus].enable(nids)
                else:
                    self.masters[bus].command(command, nids)

    def start(self, q_b, v_b, q_m, qd_m) -> BackendState:
        if not self.masters:
            self.prepare()
        self.sim.start(q_b, v_b, q_m, qd_m)
        self._command("leg", "enable")
        self._command("leg", "quick stop")            # legs on their brakes until driven
        self._command("smartmotor", "enable")
        self._wheel_driving = True
        # the first state as the drives report it, read by SDO (no SYNC yet: nothing moves)
        return self._state({bus: {n: (m.sdo(n, 0x6041), m.sdo(n, 0x6064), m.sdo(n, 0x6078))
                                  for n in m.node_ids} for bus, m in self.masters.items()})

    # -- one control period
    def step(self, wheel: WheelCommand, leg: LegCommand) -> BackendState:
        self._set_modes(wheel, leg)
        targets: dict[str, dict[int, tuple]] = {b: {} for b in self.masters}
        for d in self.cfg.drive:
            c = self.codecs[d.name]
            v = (wheel.values if d.kind == "smartmotor" else leg.values)[d.index]
            driving = self._wheel_driving if d.kind == "smartmotor" else self._legs_driving
            targets[d.bus][d.node_id] = raw = c.target(float(v) if driving else 0.0)
            if d.kind == "smartmotor":
                self._volts[d.index] = c.si_target(raw[0]) if driving else 0.0
        for bus, m in self.masters.items():
            m.send(targets[bus])
        try:
            fb = {bus: m.receive() for bus, m in self.masters.items()}
        except BackendOperationError as err:
            if self.sim.error is not None:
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
            self._command("leg", "enable" if drive_legs else "quick stop")
            self._legs_driving = drive_legs

    def _state(self, fb: dict[str, dict[int, tuple]]) -> BackendState:
        m = self.metrology = self.sim.state
        q_b, currents = m.q_b.copy(), np.zeros(6)
        lengths, leg_amps = np.zeros(6), np.zeros(6)
        for d in self.cfg.drive:
            f = self.codecs[d.name].feedback(fb[d.bus][d.node_id])
            if d.kind == "smartmotor":
                q_b[6 + d.index], currents[d.index] = f.position, f.current_A
            else:
                lengths[d.index], leg_amps[d.index] = f.position, f.current_A
        volts = self._volts.copy() if self.wheel_mode == WheelMode.VOLTAGE else m.volts_V
        return BackendState(q_b, m.qd_b, currents, volts, m.q_m, m.qd_m, lengths,
                            m.leg_speeds_m_s, leg_amps * self.force_per_A, m.Q_d)

    def safe_command(self) -> tuple[WheelCommand, LegCommand]:
        """Wheels: zero duty (shorted windings brake) or zero speed; legs on their brakes."""
        return (WheelCommand(self.wheel_mode, np.zeros(6)),
                LegCommand(LegMode.LOCKED, np.zeros(6)))

    def emergency_stop(self) -> str:
        if not self.masters:
            return ""                             # nothing was opened, nothing can move
        failed = [f for m in self.masters.values() for f in m.quick_stop_all()]
        n = sum(len(m.node_ids) for m in self.masters.values())
        return f"quick stop sent to {n} drives" + (f"; {'; '.join(failed)}" if failed else "")

    def close(self) -> None:
        if self.masters:
            self.emergency_stop()                 # leave every drive stopped, brakes on
        for m in self.masters.values():
            m.close()
        self.masters = {}
        if self.sim is not None:
            self.sim.close()
            self.sim = None
        if self.raw is not None:
            self.raw.close()
            self.raw = None
