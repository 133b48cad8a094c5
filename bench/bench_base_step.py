"""Benchmark: one base plant step + one controller step at 1 kHz, and the closed loop.

Usage: .venv/bin/python bench/bench_base_step.py [--repeat N]

Prints a Markdown table (append it to docs/benchmarks.md with the date and machine). Times
are medians of N blocks of 2000 steps after a warm-up (numba compiles on first use).
"""

from __future__ import annotations

import argparse
import platform
import time

import msgspec
import numpy as np
from timing import per_step_us

from rpoemu.control import base_controller_class
from rpoemu.plant_sim.base_plant import BasePlant
from rpoemu.rig import RigConfig, default_rig_path, load_rig
from rpoemu.signals import BaseMeasurement, BaseReference
from rpoemu.validation.base_scenarios import TrackingCase, track


def with_plant_rate(rig: RigConfig, hz: float) -> RigConfig:
    return msgspec.structs.replace(rig, simulation=msgspec.structs.replace(
        rig.simulation, plant_rate_Hz=hz))


def measure(rig: RigConfig, controller: str, repeat: int) -> dict[str, float]:
    plant = BasePlant(rig)
    ctrl = base_controller_class(controller)(rig.controller_base_model, rig.base_controller)
    sample = plant.reset(np.zeros(12), np.array([0.1, 0.05, 0.02]))
    ref = BaseReference(np.zeros(3), np.array([0.1, 0.05, 0.02]), np.zeros(3))
    meas = BaseMeasurement(sample.q, sample.qd)
    cmd = ctrl.step(0, ref, meas)
    ctrl_us = per_step_us(lambda: ctrl.step(0, ref, meas), 2000, repeat)
    plant_us = per_step_us(lambda: plant.step(cmd.mode, cmd.values * 0.01), 2000, repeat)
    track(rig, controller, TrackingCase(duration_s=1.0, transient_s=0.5))      # warm-up
    t0 = time.perf_counter()
    track(rig, controller, TrackingCase(duration_s=10.0))
    loop_s = time.perf_counter() - t0
    return {"plant_us": plant_us, "ctrl_us": ctrl_us,
            "rtf_steps": 1e3 / (plant_us + ctrl_us) * (1e3 / rig.base_controller.rate_Hz),
            "rtf_loop": 10.0 / loop_s}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--rig", default=str(default_rig_path()))
    args = parser.parse_args()
    rig = load_rig(args.rig)
    print(f"# base step benchmark, {platform.python_version()}, {platform.machine()}, "
          f"control {rig.base_controller.rate_Hz:g} Hz")
    print("| plant rate | controller | plant step [us] | controller step [us] | "
          "RTF from steps | RTF closed loop (10 s) |")
    print("|---|---|---|---|---|---|")
    for hz in (8000.0, 2000.0, 1000.0):
        r = with_plant_rate(rig, hz)
        for name in ("dynamic", "kinematic"):
            m = measure(r, name, args.repeat)
            print(f"| {hz:g} Hz ({round(hz / rig.base_controller.rate_Hz)} RK4 sub-steps) "
                  f"| {name} | {m['plant_us']:.1f} | {m['ctrl_us']:.1f} | "
                  f"{m['rtf_steps']:.0f}x | {m['rtf_loop']:.0f}x |")


if __name__ == "__main__":
    main()
