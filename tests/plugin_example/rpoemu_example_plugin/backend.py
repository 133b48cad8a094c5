"""The sim plant seen through noisy position sensors: white Gaussian noise of
``--noise-std-m`` on the measured base x and y (seeded, so lockstep stays deterministic)."""

from __future__ import annotations

import numpy as np

from rpoemu.plant_sim.backend import SimBackend
from rpoemu_example_plugin.options import NoisyOptions


class NoisySimBackend(SimBackend):
    name = "noisy_sim"
    Options = NoisyOptions

    def __init__(self, rig, plant_rate_Hz=None, noise_std_m: float = 1e-4, seed: int = 0):
        super().__init__(rig, plant_rate_Hz)
        self.noise_std_m = noise_std_m
        self.rng = np.random.default_rng(seed)

    @classmethod
    def from_setup(cls, setup) -> NoisySimBackend:
        o = setup.backend_options
        return cls(setup.rig, setup.plant_rate_Hz, o.get("noise_std_m") or 1e-4,
                   o.get("noise_seed") or 0)

    def _noisy(self, state):
        state.q_b = state.q_b.copy()
        state.q_b[:2] += self.rng.normal(0.0, self.noise_std_m, 2)
        return state

    def start(self, q_b, v_b, q_m, qd_m):
        return self._noisy(super().start(q_b, v_b, q_m, qd_m))

    def step(self, wheel, leg):
        return self._noisy(super().step(wheel, leg))
