"""The one place for CasADi plumbing: named Functions, free-symbol checks, smooth helpers, interpolants."""

from __future__ import annotations

import casadi as ca
import numpy as np


def function(name: str, inputs: dict[str, ca.SX], outputs: dict[str, ca.SX], *, cse: bool = False) -> ca.Function:
    """A named ``casadi.Function`` with named inputs/outputs; refuses free symbols."""
    opts = {"cse": cse} if cse else {}
    f = ca.Function(name, list(inputs.values()), list(outputs.values()), list(inputs), list(outputs), opts)
    if f.has_free():
        raise ValueError(f"casadi Function {name!r} has free symbols: {f.get_free()}")
    return f


def smooth_norm(v, eps: float):
    return ca.sqrt(ca.dot(v, v) + eps * eps)


def quat_to_dcm(q) -> ca.SX:
    """Rotation matrix (body -> launch) of the scalar-first quaternion q (not assumed unit)."""
    q0, q1, q2, q3 = q[0], q[1], q[2], q[3]
    return ca.vertcat(
        ca.horzcat(q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3, 2 * (q1 * q2 - q0 * q3), 2 * (q1 * q3 + q0 * q2)),
        ca.horzcat(2 * (q1 * q2 + q0 * q3), q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3, 2 * (q2 * q3 - q0 * q1)),
        ca.horzcat(2 * (q1 * q3 - q0 * q2), 2 * (q2 * q3 + q0 * q1), q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3),
    )


def quat_rate(q, omega, gain: float = 0.0):
    """dq/dt = 1/2 q (x) (0, omega) + gain (1 - |q|^2) q (norm-stabilising term)."""
    q0, q1, q2, q3 = q[0], q[1], q[2], q[3]
    wx, wy, wz = omega[0], omega[1], omega[2]
    dq = 0.5 * ca.vertcat(-q1 * wx - q2 * wy - q3 * wz,
                          q0 * wx + q2 * wz - q3 * wy,
                          q0 * wy - q1 * wz + q3 * wx,
                          q0 * wz + q1 * wy - q2 * wx)
    return dq + gain * (1 - ca.dot(q, q)) * q


def quat_multiply(a, b):
    a0, a1, a2, a3 = a[0], a[1], a[2], a[3]
    b0, b1, b2, b3 = b[0], b[1], b[2], b[3]
    return ca.vertcat(a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
                      a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
                      a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
                      a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0)


def quat_conj(q):
    return ca.vertcat(q[0], -q[1], -q[2], -q[3])


def time_interpolant(name: str, times: np.ndarray, values: np.ndarray) -> ca.Function:
    """Piecewise-linear interpolant in time of tabulated values -> Function(t) -> (n,), clamped.

    ``values`` has one row per time: shape (n_times,) (a scalar schedule) or (n_times, n). Beyond the first
    and last time the end values are held, exactly as :func:`rocketflex.interp.interp_rows` does numerically.
    Used for the modal time slices (linear in time, C0 in t, neglecting dPhi/dt; docs/theory.md) and for
    gain schedules and program rates. The Function evaluates on SX and MX arguments.
    """
    times = np.asarray(times, dtype=float)
    values = np.asarray(values, dtype=float).reshape(len(times), -1)
    if len(times) == 1:
        times = np.array([times[0], times[0] + 1.0])
        values = np.vstack([values, values])
    t = ca.SX.sym("t")
    table = ca.interpolant(name + "_table", "linear", [times], values.ravel(order="C"))
    tc = ca.fmin(ca.fmax(t, float(times[0])), float(times[-1]))
    return ca.Function(name, [t], [table(tc)], ["t"], ["value"])
