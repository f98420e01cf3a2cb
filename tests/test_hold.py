"""The one attitude-hold object (``rocketflex.design.hold``): its closed loop, controller and law are the shipped
hold as it was defined before it became one object, written out here independently of the code under test:

- closed loop (the former ``rocketflex.analysis.stability.closed_loop``): per channel (pitch, yaw, roll) on
  (att_err.z, att_err.y, att_err.x) and (omega_b.z, omega_b.y, omega_b.x), with K_p, K_d interpolated linearly,

      A_cl = [[A, B_cmd], [-(K_p C_e + K_d C_w)/tau, -I/tau]],  B_cl = [[B_gust], [0]],  C_cl = [C, D_cmd],
      D_cl = D_gust

  (the states of the controller are the filtered commands; D is zero for the measured outputs);
- law (the former CasADi law): xc' = (u_raw - xc)/tau, u = xc, u_raw = -K_p e - K_d (omega - (theta_dot, 0, 0)),
  the gains and the program pitch rate theta_dot = d(pitch)/dt of the nominal trajectory interpolated linearly
  and held beyond the ends.

Tolerances. The plant rows of the closed loop are copied (bitwise equal). The controller rows are the same two
products and one sum in another order: (-K_p/tau) c_e + (-K_d/tau) c_w against -(K_p c_e + K_d c_w)/tau, each
entry within 4 ulp of |K_p c_e| + |K_d c_w| over tau (two roundings per product, one per sum, one division).
The law is evaluated by the same operations in the same order as the reference (bitwise equal, asserted), so the
two flights are equal to the last bit (measured: 0); the assertion allows the integrator's round-off, 1e-12 of
|x| + 1e-12 (a roll-off 1 % slower moves the flight by 1e9 of that scale).
"""

from __future__ import annotations

import casadi as ca
import control
import numpy as np
import pytest

import rocketflex as rf
from rocketflex.analysis.linearize import linearize, operating_point
from rocketflex.analysis.simulate import simulate
from rocketflex.analysis.stability import closed_loop
from rocketflex.design.classical import classical_design
from rocketflex.design.hold import AttitudeHold, attitude_hold
from rocketflex.design.margins import attitude_hold_controller

EPS = np.finfo(float).eps
AXES = ("z", "y", "x")                      # pitch, yaw, roll


@pytest.fixture(scope="module")
def setup(default_rigid):
    t = float(default_rigid.trajectory.time_of_max_q)
    lm = linearize(default_rigid, operating_point(default_rigid, t))
    return default_rigid, lm, attitude_hold(default_rigid)


def reference_closed_loop(lm, hold):
    t, tau = lm.time, hold.tau
    kp = np.array([np.interp(t, hold.times, hold.kp[:, k]) for k in range(3)])
    kd = np.array([np.interp(t, hold.times, hold.kd[:, k]) for k in range(3)])
    Ce = lm.C[[lm.outputs.index(f"att_err.{a}") for a in AXES]]
    Cw = lm.C[[lm.outputs.index(f"omega_b.{a}") for a in AXES]]
    A = np.block([[lm.A, lm.B[:, :3]], [-(kp[:, None] * Ce + kd[:, None] * Cw) / tau, -np.eye(3) / tau]])
    B = np.vstack([lm.B[:, 3:], np.zeros((3, lm.B.shape[1] - 3))])
    scale = (np.abs(kp[:, None] * Ce) + np.abs(kd[:, None] * Cw)) / tau
    return A, B, np.hstack([lm.C, lm.D[:, :3]]), lm.D[:, 3:], scale


def reference_law(model, hold):
    traj = model.trajectory
    names = model.output_names
    t, xc, y = ca.SX.sym("t"), ca.SX.sym("xc", 3), ca.SX.sym("y", len(names))
    kp = ca.interpolant("kp", "linear", [hold.times], hold.kp.ravel(order="C"))
    kd = ca.interpolant("kd", "linear", [hold.times], hold.kd.ravel(order="C"))
    tc = ca.fmin(ca.fmax(t, hold.times[0]), hold.times[-1])
    rate = ca.interpolant("rate", "linear", [traj.times], np.gradient(traj.pitch, traj.times))(tc)
    e = ca.vertcat(*[y[names.index(f"att_err.{a}")] for a in AXES])
    w = ca.vertcat(*[y[names.index(f"omega_b.{a}")] for a in AXES]) - ca.vertcat(rate, 0, 0)
    raw = -kp(tc) * e - kd(tc) * w
    return ca.Function("reference_hold", [t, xc, y], [(raw - xc) / hold.tau, xc])


def test_closed_loop_is_the_former_closed_loop_matrix(setup):
    model, lm, hold = setup
    A, B, C, D, scale = reference_closed_loop(lm, hold)
    n = lm.A.shape[0]
    for cl in (hold.closed_loop(lm), closed_loop(lm, model, hold)):
        assert np.array_equal(cl.A[:n], A[:n]) and np.array_equal(cl.B, B)
        assert np.array_equal(cl.C, C) and np.array_equal(cl.D, D)
        assert np.array_equal(cl.A[n:, n:], A[n:, n:])
        assert np.all(np.abs(cl.A[n:, :n] - A[n:, :n]) <= 4 * EPS * scale)
        assert cl.states == lm.states + ("controller.pitch.0", "controller.yaw.0", "controller.roll.0")
        assert cl.inputs == lm.inputs[3:] and cl.outputs == lm.outputs
    # the shape the hold's own controller StateSpaces give when python-control closes them by signal names
    plant = lm.to_statespace()
    ks = [hold.controller(lm.time, ch) for ch in ("pitch", "yaw", "roll")]
    assert [k.input_labels for k in ks] == [[f"att_err_{a}", f"omega_b_{a}"] for a in AXES]
    closed = control.interconnect([plant, *ks], inputs=[u for u in plant.input_labels if "gust" in u],
                                  outputs=list(plant.output_labels))
    # python-control orders the states plant first, then the controllers: the same matrix to round-off, each entry
    # within 4 ulp of its scale (measured: plant rows 0.5 ulp of the entry in 4 entries, exact elsewhere;
    # controller rows 0.7 ulp of |K_p c_e| + |K_d c_w| over tau)
    n_cl = A.shape[0]
    err = np.abs(closed.A - A)
    assert closed.A.shape == (n_cl, n_cl) and np.all(err[:n] <= 4 * EPS * np.abs(A[:n]))
    assert np.all(err[n:, :n] <= 4 * EPS * scale) and np.array_equal(closed.A[n:, n:], A[n:, n:])
    # every former entry point is the object: margins' controller, the classical design without extras
    k_old = attitude_hold_controller(hold, lm.time, "pitch")
    assert np.allclose(k_old(2j), ks[0](2j), rtol=1e-14)
    cd = classical_design(model)
    assert np.array_equal(cd.closed_loop(lm).A, hold.closed_loop(lm).A)


def test_law_and_flight_are_the_former_hold(setup):
    model, _, hold = setup
    ref = reference_law(model, hold)
    rng = np.random.default_rng(3)
    for t in (-1.0, 0.0, 17.3, model.trajectory.time_of_max_q, 1e3):      # inside and beyond the schedule
        xc, y = rng.normal(size=3), rng.normal(size=len(model.output_names))
        got, want = hold.law(t, xc, y), ref(t, xc, y)
        for g, w in zip(got, want, strict=True):
            assert np.array_equal(np.array(g), np.array(w))
    t0, t1 = 60.0, 63.0
    a = simulate(model, t1, t0=t0, dt=0.1, feedback=hold, rtol=1e-8, atol=1e-8)
    b = simulate(model, t1, t0=t0, dt=0.1, feedback=ref, rtol=1e-8, atol=1e-8)
    assert a.ok and b.ok
    def difference(r):
        return np.max(np.abs(r.states - b.states) / (1e-12 * np.abs(b.states) + 1e-12))

    print(f"\nhold against the former law: largest difference / (1e-12 |x| + 1e-12) = {difference(a):.2g}")
    assert difference(a) <= 1.0
    # a law that differs (roll-off 1 % slower) flies measurably differently: the comparison can fail (measured
    # 9.8e8 on this scale, 7.7e-3 in the largest state)
    slow = AttitudeHold(hold.times, hold.kp, hold.kd, 1.01 * hold.tau, hold.output_names, hold.program_rate)
    assert difference(simulate(model, t1, t0=t0, dt=0.1, feedback=slow, rtol=1e-8, atol=1e-8)) > 1e6


def test_the_hold_is_public_and_documented():
    assert rf.AttitudeHold is AttitudeHold and "AttitudeHold" in rf.__all__
    for name in ("control_name", "state_weights", "pitch_plane_states", "Filter", "mode_frequency_schedule"):
        assert name in rf.__all__ and name in dir(rf)
