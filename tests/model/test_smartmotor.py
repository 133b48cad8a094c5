"""SmartMotor SM2315DT model: PWM voltage, back-EMF current, drive limit, own servo."""

from __future__ import annotations

import numpy as np

from rpoemu.model.smartmotor import (
    quantize_voltage,
    servo_step,
    voltage_for_torque,
    wheel_torque,
    winding_current,
)


def test_voltage_is_quantised_to_the_pwm_step_and_saturates(rig, packed):
    m = rig.base.motor
    step = m.supply_voltage_V / m.pwm_full_scale_counts
    assert quantize_voltage(10.0, packed.motor) == round(10.0 / step) * step
    assert abs(quantize_voltage(0.4 * step, packed.motor)) == 0.0
    assert quantize_voltage(0.6 * step, packed.motor) == step
    assert quantize_voltage(1e3, packed.motor) == m.supply_voltage_V
    assert quantize_voltage(-1e3, packed.motor) == -m.supply_voltage_V


def test_current_follows_back_emf_and_is_limited(rig, packed):
    m = rig.base.motor
    w_noload = 12.0 / (m.back_emf_V_s_per_rad * m.gear_ratio)   # wheel speed where V = Ke w
    assert abs(winding_current(12.0, w_noload, packed.motor)) < 1e-12
    i = winding_current(1.0, 0.0, packed.motor)
    assert abs(i - 1.0 / m.winding_resistance_ohm) < 1e-12
    assert winding_current(48.0, 0.0, packed.motor) == m.peak_current_A     # stall: drive limit
    assert winding_current(-48.0, 0.0, packed.motor) == -m.peak_current_A
    assert wheel_torque(2.0, packed.motor) == m.gear_ratio * m.torque_constant_Nm_per_A * 2.0


def test_torque_to_voltage_inverts_the_motor_model(packed):
    for tau, w in ((1.5, 3.0), (-4.0, -1.0), (0.0, 10.0)):
        V = voltage_for_torque(tau, w, packed.motor)
        assert abs(wheel_torque(winding_current(V, w, packed.motor), packed.motor) - tau) < 1e-12
    taus = np.array([1.0, -2.0, 0.5])
    ws = np.array([0.0, 1.0, -3.0])
    assert np.allclose(voltage_for_torque(taus, ws, packed.motor),
                       [voltage_for_torque(t, w, packed.motor) for t, w in zip(taus, ws,
                                                                              strict=True)])


def test_servo_target_advances_with_commanded_speed_and_integral_is_clamped(rig, packed):
    N = rig.base.motor.gear_ratio
    pid = packed.pid
    state = np.zeros(2)
    dt = 1.0 / 8000
    V = servo_step(2.0, 0.0, 0.0, state, dt, packed.motor, pid)
    assert abs(state[0] - N * 2.0 * dt) < 1e-15
    expected = pid[0] * state[0] + pid[1] * state[1] + pid[2] * N * 2.0 + pid[3] * N * 2.0
    assert abs(V - expected) < 1e-12
    for _ in range(100000):                         # a blocked wheel winds the integral up
        servo_step(2.0, 0.0, 0.0, state, dt, packed.motor, pid)
    assert abs(pid[1] * state[1]) <= pid[4] + 1e-12
