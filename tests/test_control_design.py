"""Tests of ``rocketflex.design.classical`` (the classical attitude-control design in its two forms).

References, independent of the code under test:

- Filter closed forms: w^2/(s^2 + 2 zeta w s + w^2) has gain 1/(2 zeta) and phase -90 deg at w; the notch
  (s^2 + 2 zeta_z w s + w^2)/(s^2 + 2 zeta_p w s + w^2) has gain zeta_z/zeta_p at w; the first-order lead
  (1 + s/w_z)/(1 + s/w_p) has its largest phase asin((a - 1)/(a + 1)) at sqrt(w_z w_p), a = w_p/w_z (Ogata,
  *Modern Control Engineering*, 5th ed., sec. 7-11). python-control's ``tf`` evaluates the same coefficients
  independently of the realisation.
- Rigid pitch loop under the shipped PD with roll-off: I theta'' = M_alpha theta + M_delta delta,
  tau u' = -(K_p theta + K_d theta') - u gives the characteristic polynomial
  tau s^3 + s^2 + (K_d mu_c - tau mu_a) s + (K_p mu_c - mu_a) (derived here; mu_c = M_delta/I, mu_a = M_alpha/I).
- The nonlinear law linearised at a time (CasADi Jacobians) must be the StateSpace used for the margins.
- Nonlinear against linear: the closed-loop linear model's response from a perturbed slosh coordinate must
  match the nonlinear simulation's (same design, small amplitude).

Tolerances: rel 1e-12 .. 1e-9 compare two evaluations of the same rational function of degree <= 8 (a
state-space realisation against polynomial coefficients, a CasADi Jacobian against python-control): each is a
few dozen operations on O(1) coefficients at |s| <= 40, rounding error <= ~50 u = 5.5e-15 per evaluation for
well-separated poles (measured <= 1.3e-15), so 1e-12 leaves 180x on that bound. The brentq crossover
(xtol 1e-14) and the phase margins (abs 1e-6 deg) sit 1e5x above their measured 7e-15 and 9e-14.
"""

from __future__ import annotations

import casadi as ca
import control
import numpy as np
import pytest

from rocketflex.analysis.linearize import LinearModel
from rocketflex.analysis.stability import closed_loop
from rocketflex.design.classical import ClassicalDesign, Filter, section
from rocketflex.errors import VehicleError

OUTPUTS = ("att_err.x", "att_err.y", "att_err.z", "omega_b.x", "omega_b.y", "omega_b.z",
           "sensor.g1.x", "sensor.g1.y", "sensor.g1.z", "sensor.g2.x", "sensor.g2.y", "sensor.g2.z")


def synthetic_design(**kw) -> ClassicalDesign:
    times = np.array([0.0, 10.0])
    kp = np.array([[1.0, 1.2, 0.5], [3.0, 3.2, 0.7]])
    kd = np.array([[0.4, 0.45, 0.2], [0.8, 0.85, 0.3]])
    args = dict(times=times, kp=kp, kd=kd, tau=0.1, output_names=OUTPUTS)
    args.update(kw)
    return ClassicalDesign(**args)


FULL = dict(rate_sensors={"g1": 0.3, "g2": 0.7}, sensor_bandwidth_hz=20.0,
            filters=(Filter("lead", 0.8, phase_deg=30.0), Filter("notch", (2.0, 3.0), (0.0, 10.0), depth=15.0),
                     Filter("lowpass", 5.0, zeta=0.6)),
            roll_filters=(Filter("lowpass", 4.0),), delay=0.02, sample_rate=50.0, pade_order=2)


# ---------------------------------------------------------------------------------------------- filters
def test_filter_sections_closed_forms():
    f = 1.7
    w = 2 * np.pi * f
    for flt in (Filter("lowpass", f, zeta=0.4), Filter("notch", f, depth=18.0, width=0.25),
                Filter("lead", f, phase_deg=35.0), Filter("lead", f, phase_deg=-20.0)):
        num, den = flt.coefficients(f)
        ss = control.ss(*(np.array(m, dtype=float) for m in section(num, den)))
        tf = control.tf([float(c) for c in num], [float(c) for c in den])
        for s in (0.3j, 1j * w, 40j, 0.5 + 2j):
            assert complex(ss(s)) == pytest.approx(complex(tf(s)), rel=1e-12)
        r = complex(ss(1j * w))
        if flt.kind == "lowpass":
            assert abs(r) == pytest.approx(1 / (2 * 0.4), rel=1e-12)
            assert np.degrees(np.angle(r)) == pytest.approx(-90.0, abs=1e-9)
        elif flt.kind == "notch":
            assert 20 * np.log10(abs(r)) == pytest.approx(-18.0, abs=1e-9)
        else:
            # unit gain and the requested phase at f, which is the phase maximum of the lead-lag
            assert abs(r) == pytest.approx(1.0, rel=1e-12)
            assert np.degrees(np.angle(r)) == pytest.approx(flt.phase_deg, abs=1e-9)
            a = (1 + np.sin(np.radians(flt.phase_deg))) / (1 - np.sin(np.radians(flt.phase_deg)))
            assert abs(complex(ss(0.0))) == pytest.approx(1 / np.sqrt(a), rel=1e-12)
            ph = [np.angle(complex(ss(1j * w * x))) for x in (0.97, 1.03)]
            assert all(abs(p) < abs(np.angle(r)) for p in ph)
    with pytest.raises(VehicleError):
        Filter("bandpass", 1.0)
    with pytest.raises(VehicleError):
        Filter("notch", (1.0, 2.0))                       # a schedule needs its times


def test_controller_statespace_closed_form():
    d = synthetic_design(**FULL)
    t = 4.0
    for ch in ("pitch", "yaw", "roll"):
        K = d.controller(t, ch)
        kp, kd = d.gains(t, ch)
        k = ("pitch", "yaw", "roll").index(ch)
        assert kp == pytest.approx(np.interp(t, d.times, d.kp[:, k])) and kd == pytest.approx(np.interp(t, d.times,
                                                                                                          d.kd[:, k]))
        ws = 2 * np.pi * 20.0
        for s in (0.5j, 3j, 17j):
            F = 1.0 / (0.1 * s + 1)
            for flt in d.channel_filters(ch):
                num, den = flt.coefficients(flt.frequency_hz(t))
                F *= np.polyval(num, s) / np.polyval(den, s)
            expect = np.array([-kp, -kd * ws / (s + ws)]) * F
            assert np.allclose(K(s).ravel(), expect, rtol=1e-10)
            Kd = d.controller(t, ch, delay=True)
            pn, pd_ = control.pade(d.total_delay, 2)
            assert np.allclose(Kd(s).ravel(), expect * np.polyval(pn, s) / np.polyval(pd_, s), rtol=1e-9)
    # the notch schedule is interpolated in time
    assert d.filters[1].frequency_hz(4.0) == pytest.approx(2.4)
    assert d.total_delay == pytest.approx(0.02 + 0.01)
    assert d.sensors("yaw") == {"sensor.g1.y": 0.3, "sensor.g2.y": 0.7}


def test_law_linearisation_is_the_statespace():
    """CasADi Jacobians of the nonlinear law at a time = the channel StateSpaces (with the Pade delay)."""
    d = synthetic_design(**FULL)
    law = d.law
    t = 7.0
    nx = d.n_states
    xc, y = ca.SX.sym("xc", nx), ca.SX.sym("y", len(OUTPUTS))
    res = law(t, xc, y)
    jac = ca.Function("j", [xc, y], [ca.jacobian(res[0], xc), ca.jacobian(res[0], y), ca.jacobian(res[1], xc),
                                     ca.jacobian(res[1], y)])
    A, B, C, D = (np.array(m) for m in jac(np.zeros(nx), np.zeros(len(OUTPUTS))))
    lin = control.ss(A, B, C, D)
    assert lin.nstates == sum(d.controller(t, ch, delay=True).nstates for ch in ("pitch", "yaw", "roll"))
    for j, (ch, a) in enumerate((("pitch", "z"), ("yaw", "y"), ("roll", "x"))):
        K = d.controller(t, ch, delay=True)
        ie = OUTPUTS.index(f"att_err.{a}")
        ir = [OUTPUTS.index(f"sensor.g1.{a}"), OUTPUTS.index(f"sensor.g2.{a}")]
        for s in (0.4j, 5j, 30j):
            G = lin(s)[j]                                  # row of channel j: responses to every output y
            assert G[ie] == pytest.approx(K(s)[0, 0], rel=1e-9)
            assert G[ir[0]] == pytest.approx(0.3 * K(s)[0, 1], rel=1e-9)
            assert G[ir[1]] == pytest.approx(0.7 * K(s)[0, 1], rel=1e-9)
            others = [i for i in range(len(OUTPUTS)) if i not in [ie, *ir]]
            assert np.allclose(G[others], 0.0)
    # the trimmed start: the chain holds the command, in equilibrium with the attitude error that gives it
    cmd = np.array([0.01, -0.02, 0.003])
    x0 = d.steady_state(t, cmd)
    yv = np.zeros(len(OUTPUTS))
    for k, (ch, a) in enumerate((("pitch", "z"), ("yaw", "y"), ("roll", "x"))):
        yv[OUTPUTS.index(f"att_err.{a}")] = cmd[k] / d.controller(t, ch, delay=True)(0.0)[0, 0].real
    xd, u = (np.array(v).ravel() for v in law(t, x0, yv))
    assert np.allclose(xd, 0.0, atol=1e-12) and np.allclose(u, cmd, rtol=1e-12)


def rigid3_lm(mu_c, mu_a):
    """Three decoupled rigid axes theta_k'' = mu_a theta_k + mu_c delta_k (pitch z, yaw y, roll x without mu_a)."""
    states = ("phi.x", "phi.y", "phi.z", "omega_b.x", "omega_b.y", "omega_b.z")
    A = np.zeros((6, 6))
    A[:3, 3:] = np.eye(3)
    A[4, 1] = A[5, 2] = mu_a
    B = np.zeros((6, 6))
    B[5, 0] = B[4, 1] = B[3, 2] = mu_c          # delta_cmd.pitch -> z, yaw -> y, roll -> x
    C = np.vstack([np.eye(6), np.hstack([np.zeros((3, 3)), np.eye(3)])])
    outs = ("att_err.x", "att_err.y", "att_err.z", "omega_b.x", "omega_b.y", "omega_b.z", "sensor.g1.x",
            "sensor.g1.y", "sensor.g1.z")
    inputs = ("delta_cmd.pitch", "delta_cmd.yaw", "delta_cmd.roll", "wind_gust.x", "wind_gust.y", "wind_gust.z")
    return LinearModel(A, B, C, np.zeros((9, 6)), states, inputs, outs, 5.0)


def test_closed_loop_rigid_closed_form_and_shipped_hold():
    mu_c, mu_a = 2.5, 1.2
    lm = rigid3_lm(mu_c, mu_a)
    d = synthetic_design(output_names=lm.outputs)
    cl = d.closed_loop(lm)
    ev = np.sort_complex(np.linalg.eigvals(cl.A))
    # the shipped attitude hold's closure (rocketflex.analysis.stability.closed_loop) of the same gains
    ref = np.sort_complex(np.linalg.eigvals(closed_loop(lm, None, d).A))
    assert np.allclose(ev, ref, atol=1e-10)
    kp, kd = d.gains(5.0, "pitch")
    roots = np.roots([0.1, 1.0, kd * mu_c - 0.1 * mu_a, kp * mu_c - mu_a])
    for r in roots:
        assert np.min(np.abs(ev - r)) < 1e-9
    assert cl.inputs == ("wind_gust.x", "wind_gust.y", "wind_gust.z")
    # yaw and roll closed, pitch open: its command stays an input and its pair of rigid roots stays unstable
    part = d.closed_loop(lm, channels=("yaw", "roll"))
    assert part.inputs[0] == "delta_cmd.pitch" and np.max(np.linalg.eigvals(part.A).real) == pytest.approx(
        np.sqrt(mu_a), rel=1e-9)


def test_margins_of_the_design_match_loop_margins_with_exact_delay():
    """design.margins = loop_margins on the same controller with the exact delay and ZOH: against the closed form
    of the rigid loop, the ZOH's gain sinc(wT/2) moves the crossover and the phase margin loses w_c (tau + T/2)."""
    from scipy.optimize import brentq

    from rocketflex.design.margins import loop_margins

    mu_c, mu_a = 2.5, 1.2
    lm = rigid3_lm(mu_c, mu_a)
    d0 = synthetic_design(output_names=lm.outputs)
    d1 = synthetic_design(output_names=lm.outputs, delay=0.02, sample_rate=50.0)
    m0, m1 = d0.margins(lm, w_min=1e-4), d1.margins(lm, w_min=1e-4)
    K = d0.controller(5.0)

    def L0(w):                       # -K(jw) [1, jw] mu_c/((jw)^2 - mu_a): the rigid pitch loop, closed form
        s = 1j * w
        k = K(s).ravel()
        return -(k[0] + k[1] * s) * mu_c / (s * s - mu_a)

    wc0 = brentq(lambda w: abs(L0(w)) - 1.0, 0.5, 20.0, xtol=1e-14)
    wc1 = brentq(lambda w: abs(L0(w)) * np.sinc(w * 0.01 / np.pi) - 1.0, 0.5, 20.0, xtol=1e-14)
    assert m0.crossings["gain"][0] == pytest.approx(wc0, rel=1e-9)
    assert m1.crossings["gain"][0] == pytest.approx(wc1, rel=1e-9)
    pm1 = 180.0 + np.degrees(np.angle(L0(wc1)) - wc1 * (0.02 + 0.01))
    assert m1.rigid["phase_margin_deg"] == pytest.approx(pm1, abs=1e-6)
    assert m0.rigid["phase_margin_deg"] == pytest.approx(180.0 + np.degrees(np.angle(L0(wc0))), abs=1e-6)
    ref = loop_margins(lm, d1.controller(5.0), sensors={"omega_b.z": 1.0}, delay=0.02, sample_rate=50.0, w_min=1e-4)
    assert ref.to_dict() == m1.to_dict()


def test_bad_design_input_is_one_clear_error():
    from rocketflex import load_vehicle
    from rocketflex.design.classical import classical_design
    from rocketflex.eom.model import build_model

    model = build_model(load_vehicle("rigid-with-engine"), "rigid")
    with pytest.raises(VehicleError, match="rate_sensors"):
        classical_design(model, rate_sensors={"no_such_gyro": 1.0})
    with pytest.raises(VehicleError):
        classical_design(model, omega_c=-1.0)
    with pytest.raises(VehicleError):
        synthetic_design().controller(1.0, "spin")


# ---------------------------------------------------------------------------------------------- nonlinear
VEHICLE = """
name = "gimballed-tank"
description = "rigid body, one slosh tank, one gimballed engine, one rate gyro; in vacuum without gravity"
beam_elements = 24

[[segments]]
name = "body"
start = 0.0
end = 12.0
diameter = 3.0
mass_per_length = 2000.0
ei_y = 1.0e13
ei_z = 1.0e13
gj = 1.0e13
ea = 1.0e14

[[tanks]]
name = "tank"
start = 1.0
end = 5.0
radius = 1.4
role = "oxidizer"
propellant = "water"
density = 1000.0
kinematic_viscosity = 1.0e-6
fill = 0.7
slosh_model = "spring-mass"
engines = ["engine"]

[[engines]]
name = "engine"
station = 11.5
thrust_vac = 8.0e5
isp_vac = 1.0e5
exit_area = 0.0
mass = 500.0
mixture_ratio = 1.0
inertia_gimbal = 300.0
arm = 0.5
gimballed = true
cutoff_time = 100.0
actuator = { frequency_hz = 15.0, damping = 0.7, rate_limit_deg_s = 200.0, angle_limit_deg = 20.0 }

[[sensors]]
name = "gyro"
kind = "rate_gyro"
station = 2.0
bandwidth_hz = 40.0

[flight]
gravity = false
atmosphere = false
t_final = 20.0
"""


def test_closed_loop_linear_poles_match_the_nonlinear_response(tmp_path):
    """Rigid-slosh vehicle, classical design (gyro, lead, low-pass, delay): the nonlinear response to a 2 cm slosh
    displacement equals the linear closed loop's (eigenvalues and residues), within 0.5 % of its amplitude; the
    oscillation frequency from the nonlinear zero crossings is the closed-loop slosh pole's.

    The simulation runs at rtol 1e-10, atol 1e-12: at simulate's defaults (1e-6, 1e-6) the difference is the
    integrator's absolute error on the slosh coordinate, ~2e-5 m whatever the amplitude and not monotone in it
    (measured 2.2e-3, 4.2e-3, 1.1e-3 of the amplitude at 0.5, 1 and 2 cm: 1.2x from the threshold at 1 cm).
    At the tight tolerance it is 7.6e-4 of the amplitude at 1, 2 and 4 cm alike (and at rtol 1e-8): a linear
    discrepancy (frozen-time model), not noise; 5e-3 is 6.6x that. The zero-crossing frequency agrees to 4.2e-5
    (rel 1e-3: 24x; crossings sampled at dt = 0.01 s over ~5 periods)."""
    import scipy.signal

    from rocketflex import load_vehicle
    from rocketflex.analysis.linearize import linearize, operating_point
    from rocketflex.analysis.simulate import simulate
    from rocketflex.analysis.stability import eigenmodes
    from rocketflex.design.classical import classical_design
    from rocketflex.eom.model import build_model

    path = tmp_path / "v.toml"
    path.write_text(VEHICLE)
    model = build_model(load_vehicle(str(path)), "rigid-slosh")
    t0 = 2.0
    design = classical_design(model, omega_c=2.0, rate_sensors={"gyro": 1.0}, delay=0.01, sample_rate=100.0,
                              filters=(Filter("lead", 1.0, phase_deg=20.0), Filter("lowpass", 6.0, zeta=0.7)))
    op = operating_point(model, t0)
    lm = linearize(model, op, outputs=("att_err.", "omega_b.", "sensor.", "slosh."))
    cl = design.closed_loop(lm)
    ev = np.linalg.eigvals(cl.A)
    assert np.max(ev.real) < 1e-9          # neutral: lateral drift (no aerodynamics) and roll (one engine)
    name = "slosh.tank.1.y"
    amp = 0.02
    z0 = np.zeros(cl.A.shape[0])
    z0[cl.states.index(name)] = amp
    x0 = np.concatenate([op.x, design.steady_state(t0, op.u[:3])])
    x0[model.layout.states.names.index(name)] += amp
    res = simulate(model, t0 + 6.0, t0=t0, x0=x0, dt=0.01, feedback=design, rtol=1e-10, atol=1e-12)
    assert res.ok
    t = res.times - t0
    y_nl = res.signal(name) - res.signal(name)[0] + amp
    _, y_lin, _ = scipy.signal.lsim(scipy.signal.StateSpace(cl.A, np.zeros((len(z0), 1)),
                                                            cl.C[[cl.outputs.index(name)]], np.zeros((1, 1))),
                                    np.zeros_like(t), t, X0=z0)
    assert np.max(np.abs(y_nl - y_lin)) < 5e-3 * amp            # measured 7.6e-4 (see the docstring)
    slosh = [m for m in eigenmodes(cl) if m.label == name and m.eigenvalue.imag > 0]
    (mode,) = slosh
    zc = t[1:][np.diff(np.sign(y_nl)) != 0]
    f_nl = (len(zc) - 1) / (2 * (zc[-1] - zc[0]))
    assert f_nl == pytest.approx(mode.frequency_hz, rel=1e-3)
