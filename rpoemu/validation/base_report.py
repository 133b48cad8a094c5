"""Numbers and figures of the base validation (paper §2.4, Figs 4-9)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from rpoemu.rig import RigConfig
from rpoemu.validation.base_scenarios import (
    FreeMotionResult,
    TrackingCase,
    TrackingResult,
    free_motion,
    track,
    without_friction,
)

# Targets: §2.4 a) energy and constraints; the paper's base accuracy (§1): +-1 cm, +-0.5 deg.
TARGETS = {
    "energy_rel_drift_max": 1e-8,
    "no_side_slip_max": 1e-9,
    "rolling_max": 1e-9,
    "pos_err_ss_max_m": 0.01,
    "yaw_err_ss_max_rad": math.radians(0.5),
}


def run_base_validation(rig: RigConfig, duration_s: float = 10.0
                        ) -> tuple[dict, FreeMotionResult, dict[str, TrackingResult]]:
    """Run §2.4 a) and b) without friction, as the paper does; returns (summary, raw runs)."""
    rig = without_friction(rig)
    free = free_motion(rig, duration_s=duration_s)
    case = TrackingCase(duration_s=duration_s, transient_s=min(3.0, 0.3 * duration_s))
    runs = {name: track(rig, name, case) for name in ("dynamic", "kinematic")}
    summary: dict = {
        "rig": rig.rig.name,
        "duration_s": duration_s,
        "energy_rel_drift_max": float(np.abs(free.energy_rel).max()),
        "energy_rel_drift_max_reduced": float(np.abs(free.energy_rel_reduced).max()),
        "no_side_slip_max": float(np.abs(free.no_side_slip).max()),
        "rolling_max": float(np.abs(free.rolling).max()),
        "holonomic_drift_max_rad": float(np.abs(free.holonomic_drift).max()),
        "constraint_units": "no_side_slip in rad/s (Eq. 12 residual), rolling in m/s (Eq. 13-14)",
        "transient": f"errors after t >= {case.transient_s:g} s count as steady state",
        "reference_velocity": list(case.velocity),
        "initial_error": list(case.initial_error),
    }
    for name, run in runs.items():
        summary[name] = run.metrics()
    summary["targets"] = TARGETS
    summary["failed"] = failed_checks(summary)
    return summary, free, runs


def failed_checks(summary: dict) -> list[str]:
    """Names of the targets the summary misses (an empty list: all met)."""
    failed = [k for k in ("energy_rel_drift_max", "no_side_slip_max", "rolling_max")
              if not summary[k] <= TARGETS[k]]
    for ctrl in ("dynamic", "kinematic"):
        for k in ("pos_err_ss_max_m", "yaw_err_ss_max_rad"):
            if not summary[ctrl][k] <= TARGETS[k]:
                failed.append(f"{ctrl}.{k}")
    return failed


def format_table(summary: dict) -> str:
    """Plain-text table of the tracking comparison."""
    rows = [("RMS position error", "pos_err_rms_m", 1e3, "mm"),
            ("max position error", "pos_err_max_m", 1e3, "mm"),
            ("max position error after transient", "pos_err_ss_max_m", 1e3, "mm"),
            ("max heading error", "yaw_err_max_rad", 180 / math.pi, "deg"),
            ("max heading error after transient", "yaw_err_ss_max_rad", 180 / math.pi, "deg"),
            ("effort  integral sum|i| dt", "effort_As", 1.0, "A s"),
            ("energy  integral sum|V i| dt", "energy_J", 1.0, "J"),
            ("peak current", "current_peak_A", 1.0, "A"),
            ("largest RMS motor current", "current_rms_max_A", 1.0, "A")]
    out = [f"{'':38s}{'dynamic':>12s}{'kinematic':>12s}"]
    for label, key, scale, unit in rows:
        d, k = summary["dynamic"][key] * scale, summary["kinematic"][key] * scale
        out.append(f"{label + ' [' + unit + ']':38s}{d:12.4g}{k:12.4g}")
    out.append("")
    out.append(f"free motion: |delta_e| max {summary['energy_rel_drift_max']:.2e} (full form), "
               f"{summary['energy_rel_drift_max_reduced']:.2e} (reduced); no side slip "
               f"{summary['no_side_slip_max']:.2e} rad/s; rolling {summary['rolling_max']:.2e} m/s")
    out.append("failed: " + (", ".join(summary["failed"]) or "none"))
    return "\n".join(out)


def write_plots(out_dir: Path, free: FreeMotionResult,
                runs: dict[str, TrackingResult]) -> list[Path]:
    """Figs 4-9 as PNG files, titled, with units."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []

    def save(fig, name):
        p = out_dir / name
        fig.tight_layout()
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)

    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(free.t_s, free.energy_rel, label="full form (multipliers, Baumgarte)")
    ax.plot(free.t_s, free.energy_rel_reduced, "--", label="reduced form (null space)")
    ax.set(title="Fig. 4: energy variation, free motion (Eq. 26)", xlabel="time [s]",
           ylabel="delta_e = (E - E0)/E0 [-]")
    ax.legend()
    save(fig, "fig4_energy.png")

    fig, ax = plt.subplots(figsize=(7, 4))
    for i in range(3):
        ax.plot(free.t_s, free.no_side_slip[:, i], label=f"castor {i + 1}")
    ax.set(title="Fig. 5: no-side-slip constraint residual (Eq. 12, full form)",
           xlabel="time [s]", ylabel="omega_i - v_c2/rho [rad/s]")
    ax.legend()
    save(fig, "fig5_no_side_slip.png")

    fig, ax = plt.subplots(figsize=(7, 4))
    for k in range(6):
        ax.plot(free.t_s, free.rolling[:, k], label=f"wheel {k + 1}")
    ax.set(title="Fig. 6: rolling-without-slip residual (Eqs. 13-14, full form)",
           xlabel="time [s]", ylabel="R_w dPi/dt - v_w [m/s]")
    ax.legend(ncol=3)
    save(fig, "fig6_rolling.png")

    fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True)
    labels = [("x error [mm]", 1e3), ("y error [mm]", 1e3), ("heading error [deg]", 180 / math.pi)]
    for name, run in runs.items():
        err = run.Y_r - run.Y
        for j, ax in enumerate(axes):
            ax.plot(run.t_s, err[:, j] * labels[j][1], label=name)
    for j, ax in enumerate(axes):
        ax.set_ylabel(labels[j][0])
        ax.grid(True, alpha=0.3)
    axes[0].set_title("Fig. 7: tracking errors, dynamic vs kinematic controller")
    axes[0].legend()
    axes[-1].set_xlabel("time [s]")
    save(fig, "fig7_tracking_errors.png")

    for fig_no, attr, ylabel, title, fname in (
            (8, "currents_A", "current [A]", "motor currents", "fig8_currents.png"),
            (9, "volts_V", "voltage [V]", "motor voltages", "fig9_voltages.png")):
        fig, axes = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
        for ax, (name, run) in zip(axes, runs.items(), strict=True):
            data = getattr(run, attr)
            for k in range(6):
                ax.plot(run.t_s, data[:, k], lw=0.8, label=f"motor {k + 1}")
            ax.set(ylabel=ylabel, title=f"{name} controller")
            ax.grid(True, alpha=0.3)
        axes[0].legend(ncol=6, fontsize=7)
        axes[-1].set_xlabel("time [s]")
        fig.suptitle(f"Fig. {fig_no}: {title}")
        save(fig, fname)
    return paths
