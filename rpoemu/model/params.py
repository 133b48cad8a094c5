"""Pack typed base parameters into the flat arrays the compiled kernels take."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rpoemu.rig import BaseParams


@dataclass(frozen=True)
class PackedBase:
    """Arrays for :mod:`rpoemu.model.asoc` and :mod:`rpoemu.model.smartmotor` kernels."""

    geo: np.ndarray     # [R, rho, d, R_w, phi_1..3 (rad), cos phi_1..3, sin phi_1..3]
    pts: np.ndarray     # castor-attached point masses, rows [a_m, s_m, mass_kg]
    inert: np.ndarray   # [m_base, I_base, I_castor_assembly_yaw, I_wheel_spin_eff]
    motor: np.ndarray   # see smartmotor.M_* indices
    fric: np.ndarray    # see friction.F_* indices
    pid: np.ndarray     # see smartmotor.P_* indices

    @property
    def total_mass_kg(self) -> float:
        return float(self.inert[0] + 3.0 * self.pts[:, 2].sum())


def pack_base(p: BaseParams) -> PackedBase:
    """Pack a :class:`~rpoemu.rig.BaseParams` (SI) for the kernels."""
    g, b, m, f = p.geometry, p.inertia, p.motor, p.friction
    phi = [math.radians(a) for a in g.phi_deg]
    geo = np.array([g.R_m, g.rho_m, g.d_m, g.R_w_m, *phi, *np.cos(phi), *np.sin(phi)])
    # Bodies on castor i, positions from the pivot in (c1, c2): castor body on the c1 axis,
    # shafts and wheels on the axle rho behind the pivot; wheel 1 at +d (Eq. 7), wheel 2 at -d.
    pts = np.array([
        [-b.castor_com_behind_pivot_m, 0.0, b.castor_mass_kg],
        [-g.rho_m, +b.shaft_lateral_offset_m, b.shaft_mass_kg],
        [-g.rho_m, -b.shaft_lateral_offset_m, b.shaft_mass_kg],
        [-g.rho_m, +g.d_m, b.wheel_mass_kg],
        [-g.rho_m, -g.d_m, b.wheel_mass_kg],
    ])
    yaw = (b.castor_yaw_inertia_kgm2 + 2 * b.shaft_transverse_inertia_kgm2
           + 2 * b.wheel_transverse_inertia_kgm2)
    # The rotor turns gear_ratio times the wheel: its inertia reflects by N^2.
    spin = b.wheel_spin_inertia_kgm2 + b.shaft_spin_inertia_kgm2 \
        + m.gear_ratio**2 * m.rotor_inertia_kgm2
    inert = np.array([b.base_mass_kg, b.base_yaw_inertia_kgm2, yaw, spin])
    motor = np.array([m.torque_constant_Nm_per_A, m.back_emf_V_s_per_rad,
                      m.winding_resistance_ohm, m.peak_current_A, m.supply_voltage_V,
                      m.gear_ratio, float(m.pwm_full_scale_counts)])
    fric = np.array([1.0 if f.enabled else 0.0, f.wheel_bearing_c_f_Nms_per_rad,
                     f.pivot_bearing_c_f_Nms_per_rad, f.scrub_k_Nm_per_m, f.scrub_b_Nm,
                     f.scrub_radius_cutoff_m, f.sign_smoothing_rad_s])
    v = m.velocity_pid
    pid = np.array([v.kp_V_per_rad, v.ki_V_per_rad_s, v.kd_V_s_per_rad, v.kv_ff_V_s_per_rad,
                    v.integral_limit_V])
    return PackedBase(geo=geo, pts=pts, inert=inert, motor=motor, fric=fric, pid=pid)
