"""Benchmark: the coupled model (base + platform) plus both controllers, per 1 kHz step.

Usage: .venv/bin/python bench/bench_coupled_step.py [--repeat N]

Medians of N blocks of 1000 steps after a warm-up; the closed loop is
``validation.stewart_scenarios.run_stewart`` over 3 s (Eqs. 39-40), including recording.
"""

from __future__ import annotations

import argparse
import platform
import time

import msgspec
import numpy as np
from timing import per_step_us

from rpoemu.control.base_dynamic import DynamicBaseController
from rpoemu.control.stewart_ct import StewartController
from rpoemu.plant_sim.coupled_plant import CoupledPlant
from rpoemu.rig import RigConfig, default_rig_path, load_rig
from rpoemu.signals import (
    BaseMeasurement,
    BaseReference,
    PlatformMeasurement,
)
from rpoemu.validation.stewart_scenarios import StewartCase, plate_reference, run_stewart


def measure(rig: RigConfig, repeat: int) -> dict[str, float]:
    plant = CoupledPlant(rig)
    base = DynamicBaseController(rig.controller_base_model, rig.base_controller)
    stew = StewartController(rig.controller_platform_model, rig.platform_controller,
                             rig.simulation.gravity_m_s2)
    case = StewartCase()
    ref = plate_reference(case, plant.pp.home_height_m, 0.0)
    s = plant.reset(np.zeros(12), np.array([0.1, 0.0, 0.0]), ref.q_m, ref.qd_m)
    bref = BaseReference(np.zeros(3), np.array([0.1, 0.0, 0.0]), np.zeros(3))
    wheel = base.step(0, bref, BaseMeasurement(s.base.q, s.base.qd))
    pm = PlatformMeasurement(s.q_m, s.qd_m, s.base.q[:3], s.base.qd[:3])
    leg = stew.step(0, ref, pm)
    plant_us = per_step_us(lambda: plant.step(wheel.mode, wheel.values, leg.mode, leg.values),
                           1000, repeat)
    base_us = per_step_us(lambda: base.step(0, bref, BaseMeasurement(s.base.q, s.base.qd)),
                          1000, repeat)
    stew_us = per_step_us(lambda: stew.step(0, ref, pm), 1000, repeat)
    run_stewart(rig, StewartCase(duration_s=0.1))
    t0 = time.perf_counter()
    run_stewart(rig, StewartCase(duration_s=3.0))
    loop_s = time.perf_counter() - t0
    total = plant_us + base_us + stew_us
    return {"plant_us": plant_us, "base_us": base_us, "stew_us": stew_us,
            "rtf_steps": 1e3 / total, "rtf_loop": 3.0 / loop_s}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--rig", default=str(default_rig_path()))
    args = parser.parse_args()
    rig = load_rig(args.rig)
    print(f"# coupled step benchmark, Python {platform.python_version()}, control 1000 Hz")
    print("| plant rate | plant step [us] | base ctrl [us] | Stewart ctrl [us] | "
          "RTF from steps | RTF closed loop (3 s) |")
    print("|---|---|---|---|---|---|")
    for hz in (8000.0, 2000.0, 1000.0):
        r = msgspec.structs.replace(rig, simulation=msgspec.structs.replace(
            rig.simulation, plant_rate_Hz=hz))
        m = measure(r, args.repeat)
        print(f"| {hz:g} Hz ({round(hz / 1000)} RK4 sub-steps) | {m['plant_us']:.1f} | "
              f"{m['base_us']:.1f} | {m['stew_us']:.1f} | {m['rtf_steps']:.0f}x | "
              f"{m['rtf_loop']:.0f}x |")


if __name__ == "__main__":
    main()
