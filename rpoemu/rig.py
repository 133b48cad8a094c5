"""Rig configuration: one TOML format, loaded into typed, validated structures.

Every field carries its SI unit in its name. Loading rejects unknown keys, wrong types,
missing values and non-physical values with a :class:`~rpoemu.errors.ConfigError` that names
the file, the dotted key, the line (when it can be found) and the reason.

The controllers' model of the base is read separately from the plant's (``[base_model]``,
same schema as ``[base]``); when absent, the controllers use the plant's values.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import msgspec

from rpoemu.config_io import (
    ControlRate,
    PlantRate,
    Strict,
    convert_toml,
    find_line,
    plausible,
    read_config_text,
)
from rpoemu.errors import ConfigError
from rpoemu.registry import load_row
from rpoemu.rig_can import CanConfig
from rpoemu.rig_can import problems as can_problems


def _vector(n: int, lo: float, hi: float):
    """``n`` numbers, each in the plausible range [lo, hi]."""
    return Annotated[list[Annotated[float, plausible(lo, hi)]],
                     msgspec.Meta(min_length=n, max_length=n)]


# Plausible ranges. Each physical field declares its range beside it (config_io.plausible):
# the example rig's value (rpoemu/data/rig.toml, "ex.") and what a lab's rig could use, wide
# by orders of magnitude, yet a value 1000 times the example's (a typo of several orders:
# kg for g, mm for m) or 1e300 is refused with its file:line (tests/test_rig_config.py walks
# every field). Masses and lengths: from a table-top base (a few kg, wheels of 5 mm) to a
# vehicle-sized one (2 t, wheels of 0.5 m); electrical values: from hobby servo to industrial
# drive (1-1000 V, 10 mA-1 kA); rates: 1 Hz to 20 kHz of control, the plant up to 500 kHz.
# Inertias: m r^2 of those masses and sizes, capped so that 1000 x the example is out.
class Geometry(Strict):
    """Base geometry in the paper's symbols (§2.1, Fig. 3)."""

    R_m: Annotated[float, plausible(0.05, 5.0)]          # ex. 0.35; a base 10 cm-10 m across
    """Base centre of mass to pivot distance R (Eq. 1)."""
    rho_m: Annotated[float, plausible(0.005, 0.5)]       # ex. 0.05; castor offsets 5 mm-0.5 m
    """Pivot to wheel-axle centre along c1, rho (Eq. 6). Yu's d."""
    d_m: Annotated[float, plausible(0.005, 0.5)]         # ex. 0.05; half-tracks 5 mm-0.5 m
    """Axle centre to each wheel along c2, d (Eqs. 7-8). Yu's b/2."""
    R_w_m: Annotated[float, plausible(0.005, 0.5)]       # ex. 0.05; wheels 5 mm-0.5 m radius
    """Wheel radius R_w (Eqs. 13-14)."""
    phi_deg: _vector(3, -360.0, 360.0)                   # ex. 0, 120, 240; one turn either way
    """Pivot angles phi_i from b1 (Eq. 1)."""


class Inertia(Strict):
    """Masses and inertias of the 16 bodies: base, 3 castors, 6 shafts, 6 wheels."""

    base_mass_kg: Annotated[float, plausible(1.0, 2000.0)]           # ex. 150
    base_yaw_inertia_kgm2: Annotated[float, plausible(1e-3, 5000.0)]  # ex. 12; 2 t of r 2.2 m
    castor_mass_kg: Annotated[float, plausible(0.05, 200.0)]          # ex. 3; with its motors
    castor_yaw_inertia_kgm2: Annotated[float, plausible(1e-6, 10.0)]  # ex. 0.02
    castor_com_behind_pivot_m: Annotated[float, plausible(0.0, 0.5)]  # ex. 0.03; within a castor
    """Castor body centre of mass, measured from the pivot along -c1."""
    shaft_mass_kg: Annotated[float, plausible(1e-3, 20.0)]            # ex. 0.2
    shaft_spin_inertia_kgm2: Annotated[float, plausible(1e-9, 2e-3)]  # ex. 4e-6; 10 kg of r 2 cm
    shaft_transverse_inertia_kgm2: Annotated[float, plausible(1e-8, 0.05)]  # ex. 6e-5
    shaft_lateral_offset_m: Annotated[float, plausible(0.0, 0.5)]     # ex. 0.025; within d
    """Shaft centre of mass from the axle centre along +-c2."""
    wheel_mass_kg: Annotated[float, plausible(0.01, 50.0)]            # ex. 0.6
    wheel_spin_inertia_kgm2: Annotated[float, plausible(1e-7, 0.5)]   # ex. 7.5e-4; 20 kg, r 0.2 m
    wheel_transverse_inertia_kgm2: Annotated[float, plausible(1e-7, 0.3)]  # ex. 4e-4


class VelocityPid(Strict):
    """The SmartMotor's own servo (position-error PID, MV mode), in SI at the motor shaft;
    0 turns a term off; the upper ends saturate any supply on a milliradian's error."""

    kp_V_per_rad: Annotated[float, plausible(0.0, 1e4)]        # ex. 32
    ki_V_per_rad_s: Annotated[float, plausible(0.0, 1e5)]      # ex. 380
    kd_V_s_per_rad: Annotated[float, plausible(0.0, 100.0)]    # ex. 0.77
    kv_ff_V_s_per_rad: Annotated[float, plausible(0.0, 10.0)]  # ex. 0.0877 (= Ke; Ke < 5)
    """Velocity feed-forward (KV)."""
    integral_limit_V: Annotated[float, plausible(0.0, 1000.0)]  # ex. 10; at most a supply
    """Anti-windup clamp on the integral contribution (KL)."""


class Motor(Strict):
    """Animatics SmartMotor SM2315DT with its gearhead."""

    torque_constant_Nm_per_A: Annotated[float, plausible(1e-3, 5.0)]  # ex. 0.0877
    back_emf_V_s_per_rad: Annotated[float, plausible(1e-3, 5.0)]      # ex. 0.0877 (= Kt in SI)
    winding_resistance_ohm: Annotated[float, plausible(1e-3, 100.0)]  # ex. 1.2
    continuous_current_A: Annotated[float, plausible(0.01, 500.0)]    # ex. 5.9
    peak_current_A: Annotated[float, plausible(0.01, 1000.0)]         # ex. 9.5
    """Drive current limit (AMPS at its maximum)."""
    supply_voltage_V: Annotated[float, plausible(1.0, 1000.0)]        # ex. 48
    gear_ratio: Annotated[float, plausible(0.1, 2000.0)]              # ex. 10; direct drive is 1
    """Motor turns per wheel turn."""
    rotor_inertia_kgm2: Annotated[float, plausible(1e-8, 0.01)]       # ex. 1.1e-5 (NEMA 23)
    pwm_full_scale_counts: Annotated[int, plausible(10, 1_000_000)]  # ex. 32767 (15 bits)
    """MT command T = +-counts is +-100 % PWM of the supply: the voltage quantum is V/counts."""
    servo_rate_Hz: Annotated[float, plausible(10.0, 100_000.0)]       # ex. 8000 (PID2)
    """Rate of the motor's own PID (PID2 = 8 kHz by default)."""
    velocity_pid: VelocityPid


class Friction(Strict):
    """Disturbances of §3.2: bearing friction Eq. 41 and scrubbing torque Eq. 42."""

    enabled: bool
    wheel_bearing_c_f_Nms_per_rad: Annotated[float, plausible(0.0, 5.0)]   # ex. 0.01
    pivot_bearing_c_f_Nms_per_rad: Annotated[float, plausible(0.0, 20.0)]  # ex. 0.05
    scrub_k_Nm_per_m: Annotated[float, plausible(-1e4, 1e4)]               # ex. -40
    """Slope k of M_s = k r + b; usually negative (less scrubbing at a larger radius)."""
    scrub_b_Nm: Annotated[float, plausible(0.0, 1000.0)]            # ex. 2; mu N a of a 2 t base
    scrub_radius_cutoff_m: Annotated[float, plausible(1e-4, 1.0)]   # ex. 0.05; a contact patch
    sign_smoothing_rad_s: Annotated[float, plausible(1e-6, 5.0)]    # ex. 0.01
    """tanh(Omega/eps) replaces sign(Omega) so the model stays smooth near rest."""


class BaseParams(Strict):
    """Everything the base model needs: geometry, bodies, motors, friction."""

    geometry: Geometry
    inertia: Inertia
    motor: Motor
    friction: Friction


class DynamicGains(Strict):
    """Eq. 25 gains, per output [x, y, psi]: poles from 0 up to a few hundred rad/s."""

    K1_per_s2: _vector(3, 0.0, 5e4)    # ex. 100
    K2_per_s: _vector(3, 0.0, 1e4)     # ex. 20
    K3_per_s3: _vector(3, 0.0, 1e5)    # ex. 200


class KinematicGains(Strict):
    """Kinematic law V_c = Ydot_r - K (Y - Y_r), per output [x, y, psi]."""

    K_per_s: _vector(3, 0.0, 1000.0)   # ex. 5


class BaseController(Strict):
    rate_Hz: ControlRate
    dynamic: DynamicGains
    kinematic: KinematicGains


class Simulation(Strict):
    plant_rate_Hz: PlantRate
    """Integration rate of the plant (a multiple of the control rate)."""
    baumgarte_alpha_per_s: Annotated[float, plausible(0.0, 5000.0)]    # ex. 10; alpha h << 1
    """Velocity-level constraint stabilisation of the full form (ref [11])."""
    gravity_m_s2: Annotated[float, plausible(9.7, 9.9)] = 9.80665
    """A ground rig's: 9.78 m/s^2 at the equator to 9.83 at the poles."""


Point3 = _vector(3, -2.0, 2.0)          # joints within 2 m of the platform's frame origin
Joints6 = Annotated[list[Point3], msgspec.Meta(min_length=6, max_length=6)]


class PlatformGeometry(Strict):
    """Stewart platform joints and limits (paper §3.1); ex. a 0.3 m / 0.2 m radius 6-6."""

    base_joints_m: Joints6
    """Base joints B_i in the platform base frame (fixed to the mobile base, z up)."""
    top_joints_m: Joints6
    """Top joints s_i in the top-plate frame, origin at the plate's centre of mass."""
    mount_height_m: Annotated[float, plausible(0.01, 3.0)]       # ex. 0.30
    """Platform base frame above the mobile base's centre of mass plane."""
    nominal_height_m: Annotated[float, plausible(0.01, 3.0)]     # ex. 0.40
    """Top-plate centre of mass above the platform base frame at the home pose."""
    leg_min_length_m: Annotated[float, plausible(0.01, 3.0)]     # ex. 0.35
    leg_max_length_m: Annotated[float, plausible(0.01, 3.0)]     # ex. 0.45
    max_base_joint_angle_deg: Annotated[float, msgspec.Meta(gt=0, lt=90)]   # ex. 45
    max_top_joint_angle_deg: Annotated[float, msgspec.Meta(gt=0, lt=90)]    # ex. 45
    min_singular_value: Annotated[float, plausible(1e-6, 10.0)]  # ex. 0.05; home has ~0.26
    """Smallest singular value of the leg Jacobian still considered away from singularity."""


class TopPlate(Strict):
    mass_kg: Annotated[float, plausible(0.1, 2000.0)]            # ex. 20; a mock-up of 2 t
    principal_inertia_kgm2: _vector(3, 1e-4, 500.0)             # ex. 0.6, 0.6, 1.0
    """About the centre of mass, along the plate axes (Ixx, Iyy, Izz)."""


class Leg(Strict):
    """Two bodies per leg. Spin convention: the leg does not spin about its own axis
    (omega_leg = n x n_dot), so only the transverse inertias enter."""

    cylinder_mass_kg: Annotated[float, plausible(0.01, 100.0)]                   # ex. 1.5
    cylinder_transverse_inertia_kgm2: Annotated[float, plausible(1e-6, 5.0)]     # ex. 0.012
    cylinder_com_from_base_joint_m: Annotated[float, plausible(0.0, 3.0)]        # ex. 0.12
    piston_mass_kg: Annotated[float, plausible(0.01, 100.0)]                     # ex. 0.5
    piston_transverse_inertia_kgm2: Annotated[float, plausible(1e-6, 2.0)]       # ex. 0.004
    piston_com_from_top_joint_m: Annotated[float, plausible(0.0, 3.0)]           # ex. 0.10


class LegActuator(Strict):
    """Motor + gear + ball screw, current-controlled drive."""

    torque_constant_Nm_per_A: Annotated[float, plausible(1e-3, 5.0)]   # ex. 0.1
    back_emf_V_s_per_rad: Annotated[float, plausible(1e-3, 5.0)]       # ex. 0.1
    winding_resistance_ohm: Annotated[float, plausible(1e-3, 100.0)]   # ex. 0.8
    current_limit_A: Annotated[float, plausible(0.01, 1000.0)]         # ex. 20
    supply_voltage_V: Annotated[float, plausible(1.0, 1000.0)]         # ex. 48
    gear_ratio: Annotated[float, plausible(0.01, 500.0)]               # ex. 1 (screw on the shaft)
    screw_lead_m: Annotated[float, plausible(1e-4, 0.2)]               # ex. 0.010; 1-50 mm usual
    """Leg travel per screw turn."""
    rotor_inertia_kgm2: Annotated[float, plausible(1e-8, 0.01)]        # ex. 2e-5
    efficiency: Annotated[float, plausible(0.05, 1.0)]                 # ex. 0.9; ball screws 0.9
    force_limit_N: Annotated[float, plausible(1.0, 1e5)]               # ex. 1000
    speed_limit_m_s: Annotated[float, plausible(1e-3, 10.0)]           # ex. 0.25

    @property
    def rad_per_m(self) -> float:
        """Motor angle per leg length: gear x one screw turn per lead."""
        return 2.0 * math.pi * self.gear_ratio / self.screw_lead_m

    @property
    def force_per_A(self) -> float:
        """Leg force per drive ampere: efficiency x torque constant x rad_per_m."""
        return self.efficiency * self.torque_constant_Nm_per_A * self.rad_per_m


class PlatformParams(Strict):
    geometry: PlatformGeometry
    top_plate: TopPlate
    leg: Leg
    actuator: LegActuator


class PlatformController(Strict):
    """Computed-torque tracking with an integral term, per q_m = [X, Y, Z, th1, th2, th3]:
    omega_n up to ~2 pi 500 Hz."""

    rate_Hz: ControlRate
    Kp_per_s2: _vector(6, 0.0, 1e7)    # ex. 15800 (omega_n = 2 pi 20 Hz)
    Kd_per_s: _vector(6, 0.0, 1e5)     # ex. 251
    Ki_per_s3: _vector(6, 0.0, 1e8)    # ex. 2e5


class RigInfo(Strict):
    name: Annotated[str, msgspec.Meta(pattern=r"^[a-z0-9][a-z0-9_-]*$")]
    description: str = ""


class RigConfig(Strict):
    rig: RigInfo
    base: BaseParams
    base_controller: BaseController
    simulation: Simulation
    base_model: BaseParams | None = None
    """The controllers' model of the base; the plant's values when absent."""
    platform: PlatformParams | None = None
    platform_controller: PlatformController | None = None
    platform_model: PlatformParams | None = None
    """The Stewart controller's model of the platform; the plant's values when absent."""
    can: CanConfig | None = None
    """Buses and drives of the CAN backend (not needed by the sim backend)."""

    @property
    def controller_base_model(self) -> BaseParams:
        """Model parameters the controllers use (deliberately separate from the plant's)."""
        return self.base_model if self.base_model is not None else self.base

    @property
    def controller_platform_model(self) -> PlatformParams | None:
        return self.platform_model if self.platform_model is not None else self.platform


def _physical_checks(cfg: RigConfig) -> list[tuple[str, str]]:
    """Checks beyond single-field bounds; returns (key, reason) pairs."""
    problems: list[tuple[str, str]] = []
    tables = [("base", cfg.base)]
    if cfg.base_model is not None:
        tables.append(("base_model", cfg.base_model))
    for name, base in tables:
        phi = base.geometry.phi_deg
        if len({round(a % 360.0, 9) for a in phi}) < 3:
            problems.append((f"{name}.geometry.phi_deg", "pivot angles must be distinct"))
        m = base.motor
        if m.continuous_current_A > m.peak_current_A:
            problems.append((f"{name}.motor.continuous_current_A",
                             "must not exceed peak_current_A"))
    ratio = cfg.simulation.plant_rate_Hz / cfg.base_controller.rate_Hz
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        problems.append(("simulation.plant_rate_Hz",
                         "must be an integer multiple of base_controller.rate_Hz"))
    for name, base in tables:
        sr = base.motor.servo_rate_Hz / cfg.simulation.plant_rate_Hz
        if abs(sr - round(sr)) > 1e-9 and abs(1 / sr - round(1 / sr)) > 1e-9:
            problems.append((f"{name}.motor.servo_rate_Hz",
                             "must divide or be a multiple of simulation.plant_rate_Hz"))
    return problems + _platform_checks(cfg) + _section_checks(cfg)


SECTION_CHECKS: dict[str, tuple[str, str]] = {"can": ("rpoemu.drivers.can_config", "problems")}
"""A section's checks against its backend's own tables (the drives' PDO layouts, their EDS
files), by name like the backends' rows: the rig holds plain typed config, and a backend's
tables load only to check a rig that has its section."""


def _section_checks(cfg: RigConfig) -> list[tuple[str, str]]:
    if cfg.can is None:
        return []
    tables = load_row(SECTION_CHECKS["can"], "the [can] section's checks")
    return can_problems(cfg.can) + tables(cfg.can)


def _platform_checks(cfg: RigConfig) -> list[tuple[str, str]]:
    problems: list[tuple[str, str]] = []
    if (cfg.platform is None) != (cfg.platform_controller is None):
        problems.append(("platform_controller" if cfg.platform else "platform",
                         "platform and platform_controller come together"))
    if cfg.platform_model is not None and cfg.platform is None:
        problems.append(("platform_model", "needs a [platform]"))
    for name, p in (("platform", cfg.platform), ("platform_model", cfg.platform_model)):
        if p is None:
            continue
        g = p.geometry
        if g.leg_max_length_m <= g.leg_min_length_m:
            problems.append((f"{name}.geometry.leg_max_length_m",
                             "must exceed leg_min_length_m"))
        I = p.top_plate.principal_inertia_kgm2
        if max(I) > sum(I) - max(I):
            problems.append((f"{name}.top_plate.principal_inertia_kgm2",
                             "violates the triangle inequality of a rigid body"))
    if cfg.platform_controller is not None:
        ratio = cfg.simulation.plant_rate_Hz / cfg.platform_controller.rate_Hz
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            problems.append(("platform_controller.rate_Hz",
                             "simulation.plant_rate_Hz must be an integer multiple of it"))
    return problems


def parse_rig(text: str, path: str | Path = "<string>") -> RigConfig:
    """Parse and validate a rig TOML text.

    :raises ~rpoemu.errors.ConfigError: on any syntax, schema or physical error
    """
    path = str(path)
    cfg = convert_toml(text, path, RigConfig)
    problems = _physical_checks(cfg)
    if problems:
        key, reason = problems[0]
        raise ConfigError(path, reason, key=key, line=find_line(text, key))
    return cfg


def load_rig(path: str | Path) -> RigConfig:
    """Load and validate a rig TOML file.

    :raises ~rpoemu.errors.ConfigError: if the file is missing, unreadable or invalid
    """
    return parse_rig(read_config_text(path), path)


def default_rig_path() -> Path:
    """The example rig, package data (``rpoemu/data/rig.toml``; ``examples/rig.toml`` in a
    clone links to it), so a wheel's ``rpoemu`` has a default too."""
    return Path(__file__).resolve().parent / "data" / "rig.toml"


def at_control_rate(rig: RigConfig, rate_Hz: float) -> RigConfig:
    """The rig with both controllers (and so the plant's period) at a session's control rate:
    in a session the session's [split] control_rate_Hz is the one rate; the rig's own rates
    serve ``rpoemu validate``."""
    rep = msgspec.structs.replace
    plat = rig.platform_controller
    return rep(rig, base_controller=rep(rig.base_controller, rate_Hz=rate_Hz),
               platform_controller=None if plat is None else rep(plat, rate_Hz=rate_Hz))
