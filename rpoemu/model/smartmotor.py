"""SmartMotor SM2315DT electrical model and its own velocity servo (docs/sources.md:
Animatics' SM2315DT data sheet and Class 5 Developer's Guide).

Torque mode (MT) on these D-style motors is an open-loop PWM duty, not a regulated torque:
the command T in [-counts, counts] sets the winding voltage V = T/counts * V_bus. The current
follows from i = (V - Ke omega_m)/R (the L/R time constant is sub-millisecond and neglected),
limited by the drive to +-i_peak; the motor torque is Kt i and the wheel sees N Kt i.
"""

from __future__ import annotations

import numpy as np

from rpoemu.kernel_cache import njit

# Packed motor: [Kt, Ke, R, i_peak, V_bus, N, counts]
M_KT, M_KE, M_R, M_IMAX, M_VBUS, M_N, M_COUNTS = 0, 1, 2, 3, 4, 5, 6
# Packed servo PID: [kp, ki, kd, kv_ff, integral_limit]
P_KP, P_KI, P_KD, P_KV, P_ILIM = 0, 1, 2, 3, 4


@njit(cache=True)
def quantize_voltage(V, motor):
    """Supply saturation and PWM quantisation: the voltage the motor really applies."""
    counts = motor[M_COUNTS]
    vbus = motor[M_VBUS]
    t = np.rint(V / vbus * counts)
    if t > counts:
        t = counts
    elif t < -counts:
        t = -counts
    return t * vbus / counts


@njit(cache=True)
def winding_current(V, wheel_speed, motor):
    """i = (V - Ke N omega_wheel) / R, clipped by the drive's current limit."""
    i = (V - motor[M_KE] * motor[M_N] * wheel_speed) / motor[M_R]
    imax = motor[M_IMAX]
    if i > imax:
        return imax
    if i < -imax:
        return -imax
    return i


@njit(cache=True)
def wheel_torque(current, motor):
    """Torque at the wheel from the winding current (ideal gearhead): N Kt i."""
    return motor[M_N] * motor[M_KT] * current


@njit(cache=True)
def voltage_for_torque(torque_wheel, wheel_speed, motor):
    """Inverse model used by the dynamic controller: V = R tau/(N Kt) + Ke N omega_wheel.

    Works on scalars and on arrays of the six wheels alike.
    """
    i = torque_wheel / (motor[M_N] * motor[M_KT])
    return motor[M_R] * i + motor[M_KE] * motor[M_N] * wheel_speed


@njit(cache=True)
def servo_step(cmd_wheel_speed, wheel_angle, wheel_speed, state, dt, motor, pid):
    """One sample of the motor's MV-mode servo: PID on position error over time.

    ``state`` = [target motor angle, integral of position error]; the target advances with
    the commanded speed, so after a load transient the motor catches up (overshoots), as
    the SmartMotor does. Returns the commanded winding voltage before quantisation.
    """
    N = motor[M_N]
    w_cmd = N * cmd_wheel_speed
    state[0] += w_cmd * dt
    err = state[0] - N * wheel_angle
    state[1] += err * dt
    lim = pid[P_ILIM]
    if pid[P_KI] > 0.0:
        imax = lim / pid[P_KI]
        if state[1] > imax:
            state[1] = imax
        elif state[1] < -imax:
            state[1] = -imax
    return (pid[P_KP] * err + pid[P_KI] * state[1] + pid[P_KD] * (w_cmd - N * wheel_speed)
            + pid[P_KV] * w_cmd)
