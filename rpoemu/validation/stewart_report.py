"""Numbers and figures of the coupled validation (paper §3.2, Figs 10-12, and a sweep)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rpoemu.errors import ConfigError
from rpoemu.model.asoc import null_space, null_space_bias
from rpoemu.model.coupled import coupled_accel_eq37, coupled_accel_reduced
from rpoemu.model.params import pack_base
from rpoemu.model.stewart_dynamics import pack_platform, platform_terms
from rpoemu.model.stewart_lagrange import lagrange_terms
from rpoemu.plant_sim.coupled_plant import CoupledPlant
from rpoemu.rig import RigConfig
from rpoemu.signals import LegMode, WheelMode
from rpoemu.validation.base_scenarios import without_friction
from rpoemu.validation.stewart_scenarios import (
    StewartCase,
    StewartResult,
    run_stewart,
    with_platform_rate,
)

POS_RMS_TARGET_M = 1e-4        # 10 % of the 1 mm amplitude at 10 Hz, 1000 Hz control
SWEEP_FREQUENCIES_HZ = (0.5, 1.0, 2.0, 5.0, 10.0)
SWEEP_RATES_HZ = (250.0, 500.0, 1000.0)


def random_coupled_states(rig: RigConfig, count: int, seed: int = 42):
    """Seeded random states near the workspace: (q_b, v, q_m, qd_m, Q_t, f_legs)."""
    rng = np.random.default_rng(seed)
    z = pack_platform(rig.platform).home_height_m
    for _ in range(count):
        q_b = np.concatenate([rng.uniform(-1, 1, 3), rng.uniform(-np.pi, np.pi, 3),
                              rng.uniform(-20, 20, 6)])
        q_m = np.concatenate([q_b[:2], [z], [0.0, 0.0, q_b[2]]]) + rng.normal(scale=0.02, size=6)
        yield (q_b, rng.normal(scale=0.3, size=3), q_m, rng.normal(scale=0.2, size=6),
               rng.normal(scale=5.0, size=12), rng.normal(loc=60.0, scale=30.0, size=6))


def formulation_agreement(rig: RigConfig, count: int = 50) -> dict[str, float]:
    """Largest relative differences over random states: Kane (virtual work) vs Lagrangian
    for M and h of Eq. 29, and Eqs. 37-38 vs the null-space coupled solve."""
    pb, pp = pack_base(rig.base), pack_platform(rig.platform)
    g = rig.simulation.gravity_m_s2
    worst_M = worst_h = worst_c = 0.0
    for q_b, v, q_m, qd_m, Q_t, f in random_coupled_states(rig, count):
        Q, Qd = np.concatenate((q_m, q_b[:3])), np.concatenate((qd_m, v))
        M, h, *_ = platform_terms(Q, Qd, pp.base_joints, pp.top_joints, pp.inert, g)
        M2, h2 = lagrange_terms(Q, Qd, pp, g)
        worst_M = max(worst_M, np.abs(M - M2).max() / np.abs(M).max())
        worst_h = max(worst_h, np.abs(h - h2).max() / np.abs(h).max())
        a = coupled_accel_reduced(q_b, v, q_m, qd_m, Q_t, f, pb.geo, pb.pts, pb.inert,
                                  pp.base_joints, pp.top_joints, pp.inert, g)
        S = null_space(q_b, pb.geo)
        b = coupled_accel_eq37(q_b, S @ v, q_m, qd_m, Q_t, f, 10.0, pb.geo, pb.pts, pb.inert,
                               pp.base_joints, pp.top_joints, pp.inert, g)
        qdd_b = S @ a[1] + null_space_bias(q_b, v, pb.geo)
        for x, y in ((a[0], b[0]), (qdd_b, b[1]), (a[2], b[2])):
            worst_c = max(worst_c, np.abs(x - y).max() / np.abs(y).max())
    return {"M": float(worst_M), "h": float(worst_h), "coupled": float(worst_c)}


def coupled_energy_drift(rig: RigConfig, duration_s: float = 10.0,
                         stiffness_N_per_m: float = 2.0e4) -> tuple[np.ndarray, np.ndarray]:
    """No actuation, no friction: wheel drives off, legs locked on their brakes (springs of
    the given stiffness, no damping), base coasting and spinning. Returns (t, E/E0 - 1)."""
    plant = CoupledPlant(without_friction(rig))
    q_b = np.zeros(12)
    q_b[3:6] = (0.3, -0.7, 1.2)
    z = plant.pp.home_height_m
    plant.reset(q_b, np.array([0.1, 0.05, 0.3]), np.array([0.0, 0.0, z, 0.0, 0.0, 0.0]),
                np.zeros(6))
    k = np.full(6, stiffness_N_per_m)
    E0 = plant.energy_J(k)
    n = round(duration_s * 1e9 / plant.period_ns)
    every = max(1, n // 1000)
    t, e = [0.0], [0.0]
    for i in range(1, n + 1):
        plant.step(WheelMode.DISABLED, np.zeros(6), LegMode.LOCKED, k)
        if i % every == 0:
            t.append(i * plant.period_ns * 1e-9)
            e.append(plant.energy_J(k) / E0 - 1.0)
    return np.array(t), np.array(e)


def sweep(rig: RigConfig, frequencies=SWEEP_FREQUENCIES_HZ, rates=SWEEP_RATES_HZ,
          ) -> list[dict[str, float]]:
    rows = []
    for rate in rates:
        r = with_platform_rate(rig, rate)
        for f in frequencies:
            m = run_stewart(r, StewartCase(frequency_Hz=f, duration_s=max(2.0, 2.0 / f))).metrics()
            rows.append({"frequency_Hz": f, "control_rate_Hz": rate,
                         "pos_err_rms_m": m["stewart_pos_err_rms_m"],
                         "pos_err_max_m": m["stewart_pos_err_max_m"],
                         "vel_err_rms_mps": m["stewart_vel_err_rms_mps"]})
    return rows


def run_stewart_validation(rig: RigConfig, duration_s: float = 3.0, do_sweep: bool = True):
    """Everything `rpoemu validate stewart` reports; returns (summary, main run, energy, rows)."""
    if rig.platform is None:
        raise ConfigError("rig", "has no [platform] section", key="platform")
    main = run_stewart(rig, StewartCase(duration_s=duration_s))
    t_e, e = coupled_energy_drift(rig)
    agree = formulation_agreement(rig)
    rows = sweep(rig) if do_sweep else []
    summary = {"rig": rig.rig.name, "scenario": "Eqs. 39-40: x_b = 0.1 t, x_s = 1e-3 sin(2 pi "
               "t / 0.1) + 0.1 t, friction and scrubbing on",
               **main.metrics(),
               "coupled_energy_rel_drift_max": float(np.abs(e).max()),
               "coupled_energy_note": "10 s, drives off, legs locked as 2e4 N/m springs, no "
                                      "friction; E = kinetic + gravity (datum: floor) + springs",
               "formulation_agreement_rel": max(agree["M"], agree["h"]),
               "coupled_form_agreement_rel": agree["coupled"],
               "sweep": rows,
               "targets": {"stewart_pos_err_rms_m": POS_RMS_TARGET_M,
                           "coupled_energy_rel_drift_max": 1e-8,
                           "formulation_agreement_rel": 1e-9,
                           "coupled_form_agreement_rel": 1e-10,
                           "leg_force_max_N": rig.platform.actuator.force_limit_N,
                           "leg_speed_max_m_s": rig.platform.actuator.speed_limit_m_s}}
    summary["failed"] = [k for k, lim in summary["targets"].items() if not summary[k] <= lim]
    return summary, main, (t_e, e), rows


def format_sweep(rows: list[dict[str, float]]) -> str:
    rates = sorted({r["control_rate_Hz"] for r in rows})
    freqs = sorted({r["frequency_Hz"] for r in rows})
    table = {(r["frequency_Hz"], r["control_rate_Hz"]): r["pos_err_rms_m"] for r in rows}
    out = ["RMS plate position error [um]   " + "".join(f"{r:>10g} Hz" for r in rates)]
    for f in freqs:
        out.append(f"  sine {f:5g} Hz                " + "".join(
            f"{table[(f, r)] * 1e6:13.2f}" for r in rates))
    return "\n".join(out)


def write_plots(out_dir: Path, main: StewartResult, energy, rows) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []

    def save(fig, name):
        p = out_dir / name
        fig.tight_layout()
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)

    for fig_no, (a, b), scale, unit, title, name in (
            (10, ("q_m", "q_m_ref"), 1e6, "um", "Stewart platform position errors",
             "fig10_stewart_position_errors.png"),
            (11, ("qd_m", "qd_m_ref"), 1e3, "mm/s", "Stewart platform velocity errors",
             "fig11_stewart_velocity_errors.png")):
        err = getattr(main, b) - getattr(main, a)
        fig, axes = plt.subplots(3, 1, figsize=(7, 6), sharex=True)
        for j, ax in enumerate(axes):
            ax.plot(main.t_s, err[:, j] * scale, lw=0.8)
            ax.set_ylabel(f"{'XYZ'[j]} error [{unit}]")
            ax.grid(True, alpha=0.3)
        axes[0].set_title(f"Fig. {fig_no}: {title} (Eq. 40, 10 Hz, 1 mm)")
        axes[-1].set_xlabel("time [s]")
        save(fig, name)
    fig, axes = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    axes[0].plot(main.t_s, main.Q_d[:, 0], label="F_x")
    axes[0].plot(main.t_s, main.Q_d[:, 1], label="F_y")
    axes[0].set(ylabel="force [N]", title="Fig. 12: interaction force and moment Q_d "
                "(base on platform)")
    axes[0].legend()
    axes[1].plot(main.t_s, main.Q_d[:, 2], label="M_z")
    axes[1].set(ylabel="moment [N m]", xlabel="time [s]")
    axes[1].legend()
    save(fig, "fig12_interaction_force.png")
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.semilogy(energy[0], np.abs(energy[1]) + 1e-18)
    ax.set(title="coupled energy, no actuation, no friction", xlabel="time [s]",
           ylabel="|E/E0 - 1| [-]")
    save(fig, "coupled_energy.png")
    if rows:
        fig, ax = plt.subplots(figsize=(7, 4))
        for rate in sorted({r["control_rate_Hz"] for r in rows}):
            sel = [r for r in rows if r["control_rate_Hz"] == rate]
            ax.loglog([r["frequency_Hz"] for r in sel], [r["pos_err_rms_m"] * 1e6 for r in sel],
                      "o-", label=f"{rate:g} Hz control")
        ax.axhline(POS_RMS_TARGET_M * 1e6, color="k", ls="--", lw=0.8, label="target at 10 Hz")
        ax.set(title="Stewart tracking vs sine frequency and control rate",
               xlabel="sine frequency [Hz]", ylabel="RMS position error [um]")
        ax.legend()
        save(fig, "stewart_sweep.png")
    return paths
