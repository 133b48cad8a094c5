"""The plate's rate and acceleration made per window equal, bit for bit, numpy's gradient
over the whole plan (what the reference node published before windows were made alone)."""

from __future__ import annotations

import numpy as np

from rpoemu.traj.playback import Playback


def test_every_window_equals_the_whole_plan_s_gradient_bit_for_bit():
    rng = np.random.default_rng(7)
    n, dt = 503, 1e-3
    q = np.cumsum(rng.normal(size=(n, 6)), axis=0) * 1e-3
    p = Playback(dt, q[:, :3], q[:, :3], q[:, :3], q)
    qd = np.gradient(q, dt, axis=0)
    qdd = np.gradient(qd, dt, axis=0)
    for k, end in [(0, 1), (0, 2), (0, 50), (1, 3), (2, 52), (50, 100), (450, 500),
                   (452, 503), (500, 503), (501, 503), (502, 503), (0, n)]:
        got = p.plate_window(k, end)
        for a, b in zip(got, (q[k:end], qd[k:end], qdd[k:end]), strict=True):
            assert a.shape == b.shape and a.tobytes() == b.tobytes(), (k, end)


def test_a_two_sample_plan_has_its_one_sided_rates():
    q = np.array([[0.0] * 6, [1.0] * 6])
    p = Playback(0.5, q[:, :3], q[:, :3], q[:, :3], q)
    _, qd, qdd = p.plate_window(1, 2)
    assert qd.tolist() == [[2.0] * 6] and qdd.tolist() == [[0.0] * 6]
