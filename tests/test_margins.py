"""Tests of ``rocketflex.design.margins`` (loop-at-the-actuator margins) and ``rocketflex.design.lqr``.

References, independent of the code under test:

- Type-1 second-order loop L = w_n^2/(s (s + 2 zeta w_n)): gain crossover w_c = w_n sqrt(sqrt(1 + 4 zeta^4) -
  2 zeta^2), phase margin PM = atan(2 zeta w_n / w_c) (Ogata, *Modern Control Engineering*, 5th ed., sec. 7-6;
  Franklin, Powell & Emami-Naeini, *Feedback Control of Dynamic Systems*, sec. 6.4), infinite gain margin.
- L = k/(s (s+1) (s+2)): phase -180 deg at w = sqrt(2) where |L| = k/6, so GM = 20 log10(6/k); with a pure
  delay tau the phase margin drops by w_c tau exactly (gain unchanged).
- Rigid pitch plant theta/delta = mu_c/(s^2 - mu_a) (mu_a > 0: statically unstable) under u = -K (1 + T_d s)
  theta: L = K mu_c (1 + T_d s)/(s^2 - mu_a). At s = jw the denominator -(w^2 + mu_a) is real negative, so
  arg L = -180 + atan(T_d w): the phase is -180 deg only at w -> 0 where |L| = K mu_c/mu_a, the lower (aero)
  gain margin 20 log10(K mu_c/mu_a) dB; |L| = 1 gives w_c^4 + (2 mu_a - K^2 mu_c^2 T_d^2) w_c^2 + mu_a^2 -
  K^2 mu_c^2 = 0 and PM = atan(T_d w_c) (derivation: Greensite, *Analysis and Design of Space Vehicle Flight
  Control Systems*, NASA CR-820, 1967, ch. 4, rigid-body attitude loop; here re-derived).
- python-control's ``stability_margins`` (an independent implementation) on low-order loops.
- Scalar LQR dx/dt = a x + b u, J = int q x^2 + r u^2: the Riccati equation 2 a P - b^2 P^2/r + q = 0 gives
  P = r (a + sqrt(a^2 + b^2 q/r))/b^2, K = b P/r = (a + sqrt(a^2 + b^2 q/r))/b, pole a - b K =
  -sqrt(a^2 + b^2 q/r) (Anderson & Moore, *Optimal Control: Linear Quadratic Methods*, sec. 3.3).
"""

from __future__ import annotations

import dataclasses as dc
import json

import control
import numpy as np
import pytest

from rocketflex.analysis.linearize import LinearModel
from rocketflex.design.lqr import apply_gain, lqr_design, pitch_plane_states, state_weights
from rocketflex.design.margins import (
    attitude_hold_controller,
    bode,
    loop_margins,
    lowpass,
    margins_of_loop,
    nichols,
    notch,
)

INPUTS = ("delta_cmd.pitch", "delta_cmd.yaw", "delta_cmd.roll", "wind_gust.x", "wind_gust.y", "wind_gust.z")


def rigid_lm(mu_c, mu_a, bend=None):
    """Linear model of the rigid pitch plant (phi.z, omega_b.z), optionally with one bending mode
    ``bend = (w, zeta, b, c)`` (modal input gain b, rate-gyro slope gain c) seen by ``sensor.gyro.z``."""
    states = ["phi.z", "omega_b.z"]
    A = np.array([[0.0, 1.0], [mu_a, 0.0]])
    B = np.zeros((2, 6))
    B[1, 0] = mu_c
    C = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 1.0]])
    if bend is not None:
        w, z, b, c = bend
        A = np.block([[A, np.zeros((2, 2))], [np.zeros((2, 2)), np.array([[0.0, 1.0], [-w * w, -2 * z * w]])]])
        B = np.vstack([B, np.zeros((2, 6))])
        B[3, 0] = b
        C = np.hstack([C, np.array([[0.0, 0.0], [0.0, 0.0], [0.0, c]])])
        states += ["eta.bend_y.1", "eta_dot.bend_y.1"]
    return LinearModel(A, B, C, np.zeros((3, 6)), tuple(states), INPUTS,
                       ("att_err.z", "omega_b.z", "sensor.gyro.z"), 0.0)


def pd(K, Td):
    return control.ss([], [], [], [[-K, -K * Td]])


# ---------------------------------------------------------------------------------------------- closed forms
@pytest.mark.parametrize("zeta", [0.2, 0.5, 0.9])
def test_second_order_phase_margin_closed_form(zeta):
    wn = 3.0
    L = control.ss(control.tf([wn * wn], [1.0, 2 * zeta * wn, 0.0]))
    m = margins_of_loop(L)
    wc = wn * np.sqrt(np.sqrt(1 + 4 * zeta**4) - 2 * zeta**2)
    pm = np.degrees(np.arctan(2 * zeta * wn / wc))
    assert m["phase_margin_deg"] == pytest.approx(pm, abs=1e-6)
    assert m["gain_margin_db"] is None and m["aero_gain_margin_db"] is None
    _, pm_ct, *_ = control.stability_margins(L)
    assert m["phase_margin_deg"] == pytest.approx(pm_ct, abs=1e-3)


@pytest.mark.parametrize("k", [0.5, 1.0, 3.0])
def test_third_order_gain_margin_and_delay(k):
    L = control.ss(control.tf([k], [1.0, 3.0, 2.0, 0.0]))
    m = margins_of_loop(L)
    assert m["gain_margin_db"] == pytest.approx(20 * np.log10(6 / k), abs=1e-8)
    gm, pm, _, _, wc, _ = control.stability_margins(L)
    assert m["gain_margin_db"] == pytest.approx(20 * np.log10(gm), abs=1e-4)
    assert m["phase_margin_deg"] == pytest.approx(pm, abs=1e-3)
    # the same loop through loop_margins: plant 1/(s(s+1)(s+2)) as a "rate" measurement, static gain -k
    P = control.ss(control.tf([1.0], [1.0, 3.0, 2.0, 0.0]))
    n = P.nstates
    lm = LinearModel(P.A, np.hstack([P.B, np.zeros((n, 5))]), np.vstack([np.zeros((1, n)), P.C]),
                     np.zeros((2, 6)), tuple(f"phi.z{i}" for i in range(n)), INPUTS, ("att_err.z", "omega_b.z"), 0.0)
    ctrl = control.ss([], [], [], [[0.0, -k]])
    tau = 0.1
    md = loop_margins(lm, ctrl, delay=tau, w_min=1e-3)
    assert md.rigid["phase_margin_deg"] == pytest.approx(pm - np.degrees(wc * tau), abs=1e-3)
    mp = loop_margins(lm, ctrl, delay=tau, delay_model="pade", pade_order=6, w_min=1e-3)
    assert mp.rigid["phase_margin_deg"] == pytest.approx(md.rigid["phase_margin_deg"], abs=0.05)
    gm_d, *_ = control.stability_margins(control.series(L, control.ss(control.tf(*control.pade(tau, 6)))))
    assert mp.rigid["gain_margin_db"] == pytest.approx(20 * np.log10(gm_d), abs=1e-3)


@pytest.mark.parametrize("mu_a, mu_c, wc_design", [(1.2, 2.5, 1.5), (0.3, 4.0, 2.0)])
def test_rigid_vehicle_aero_gain_margin_closed_form(mu_a, mu_c, wc_design):
    K = (wc_design**2 + mu_a) / mu_c                 # the shipped attitude-hold design (rocketflex.design.hold)
    Td = 2 * 0.7 * wc_design / mu_c / K
    m = loop_margins(rigid_lm(mu_c, mu_a), pd(K, Td), w_min=1e-5)
    assert m.rigid["aero_gain_margin_db"] == pytest.approx(20 * np.log10(K * mu_c / mu_a), abs=1e-6)
    b = 2 * mu_a - (K * mu_c * Td) ** 2
    wc = np.sqrt((-b + np.sqrt(b * b - 4 * (mu_a**2 - (K * mu_c) ** 2))) / 2)
    assert m.rigid["phase_margin_deg"] == pytest.approx(np.degrees(np.arctan(Td * wc)), abs=1e-6)
    assert m.rigid["gain_margin_db"] is None           # PD without roll-off: no upper -180 deg crossing
    assert m.modes == []
    # with a second-order roll-off (first-order roll-off + actuator lag; one lag alone never returns the phase to
    # -180 deg): the upper crossing agrees with python-control, the lower margin is unchanged
    tau = 0.1
    lag2 = control.ss(control.tf([1.0], [tau * tau, 2 * tau, 1.0]))
    ctrl = control.series(pd(K, Td), lag2)
    m2 = loop_margins(rigid_lm(mu_c, mu_a), ctrl, w_min=1e-5)
    Lss = control.ss(control.tf([K * mu_c * Td, K * mu_c], [1.0, 0.0, -mu_a])) * lag2
    gms, pms, _, wpcs, wgcs, _ = control.stability_margins(Lss, returnall=True)
    upper = [g for g in gms if g > 1]
    assert m2.rigid["gain_margin_db"] == pytest.approx(20 * np.log10(min(upper)), abs=1e-4)
    assert m2.rigid["aero_gain_margin_db"] == pytest.approx(20 * np.log10(K * mu_c / mu_a), abs=1e-5)
    assert m2.rigid["phase_margin_deg"] == pytest.approx(min(pms, key=abs), abs=1e-3)


def test_bending_mode_gain_and_phase_stabilised():
    """A lightly damped mode seen by the rate gyro: the peak of |L| near it (checked on a brute-force grid with
    python-control's own evaluation) decides gain vs phase stabilisation; the residualised rigid loop keeps
    the rigid margins (the mode's static contribution is zero here, rate sensor c eta_dot)."""
    mu_a, mu_c, wcd = 1.0, 3.0, 1.5
    K = (wcd**2 + mu_a) / mu_c
    Td = 1.4 * wcd / mu_c / K
    ctrl = pd(K, Td)
    ref = loop_margins(rigid_lm(mu_c, mu_a), ctrl, w_min=1e-5).rigid
    w_b, zeta = 20.0, 0.005
    for c, kind in ((0.001, "gain"), (0.03, "phase")):
        lm = rigid_lm(mu_c, mu_a, bend=(w_b, zeta, 40.0, c))
        m = loop_margins(lm, ctrl, sensors={"rate": {"sensor.gyro.z": 1.0}}, w_min=1e-5)
        for key in ("gain_margin_db", "phase_margin_deg", "aero_gain_margin_db"):
            assert m.rigid[key] == pytest.approx(ref[key], abs=1e-6) if ref[key] is not None else m.rigid[key] is None
        (mode,) = m.modes
        assert mode["label"] == "bend_y.1" and mode["stabilisation"] == kind
        P = control.ss(lm.A, lm.B[:, :1], lm.C[[0, 2]], np.zeros((2, 1)))
        L = -(control.ss(ctrl) * P)
        ww = np.linspace(0.9 * w_b, 1.1 * w_b, 200001)
        peak = np.max(np.abs(L(1j * ww)).ravel())
        assert mode["gain_margin_db"] == pytest.approx(-20 * np.log10(peak), abs=1e-3)
        if kind == "phase":
            mags = np.abs(L(1j * ww)).ravel()
            idx = np.nonzero(np.diff(np.sign(mags - 1.0)))[0]
            ph = [abs((np.degrees(np.angle(L(1j * ww[i]).item())) + 360.0) % 360.0 - 180.0) for i in idx]
            assert mode["phase_margin_deg"] == pytest.approx(min(ph), abs=0.05)
        else:
            assert mode["phase_margin_deg"] is None


def test_filters_and_blending():
    f = 2.0
    N = notch(f, depth=20.0, width=0.3)
    w0 = 2 * np.pi * f
    assert abs(N(1j * w0)) == pytest.approx(0.1, rel=1e-9)
    # derived: |N(jw)| - 1 = 2 (zeta_z^2 - zeta_p^2) (w0/w)^2 = -2.81e-7 at w = 1e4 rad/s (measured -2.81e-7): 3.6x
    assert abs(N(0.0)) == pytest.approx(1.0) and abs(N(1j * 1e4)) == pytest.approx(1.0, rel=1e-6)
    LP = lowpass(f, 0.5)
    assert abs(LP(0.0)) == pytest.approx(1.0) and abs(LP(1j * w0)) == pytest.approx(1.0, rel=1e-9)  # 1/(2 zeta)
    # the shipped attitude hold of one channel: -(K_p e + K_d w)/(tau s + 1) on (e, w), filters in series
    from types import SimpleNamespace

    g = SimpleNamespace(times=np.array([0.0, 10.0]), kp=np.array([[1.0, 2.0, 3.0], [3.0, 4.0, 5.0]]),
                        kd=np.array([[0.5, 0.6, 0.7], [1.5, 1.6, 1.7]]), tau=0.1)
    s = 2.0j
    Kc = attitude_hold_controller(g, 5.0, "yaw", filters=[N])
    assert np.allclose(Kc(s).ravel(), np.array([-3.0, -1.1]) / (0.1 * s + 1) * N(s))
    # a gyro blend 0.25/0.75 of two identical gyros equals one gyro
    lm = rigid_lm(3.0, 1.0, bend=(20.0, 0.005, 40.0, 0.5))
    lm = LinearModel(lm.A, lm.B, np.vstack([lm.C, lm.C[2]]), np.zeros((4, 6)), lm.states, lm.inputs,
                     lm.outputs + ("sensor.gyro2.z",), 0.0)
    a = loop_margins(lm, pd(1.0, 0.5), sensors={"sensor.gyro.z": 1.0})
    b = loop_margins(lm, pd(1.0, 0.5), sensors={"sensor.gyro.z": 0.25, "sensor.gyro2.z": 0.75})
    assert a.to_dict() == b.to_dict()


# ---------------------------------------------------------------------------------------------- LQR
@pytest.mark.parametrize("a, b, q, r", [(0.8, 2.0, 3.0, 0.5), (-1.0, 0.5, 1.0, 4.0)])
def test_scalar_lqr_closed_form(a, b, q, r):
    lm = LinearModel(np.array([[a]]), np.array([[b, 0, 0, 0, 0, 0]]), np.zeros((0, 1)), np.zeros((0, 6)),
                     ("phi.z",), INPUTS, (), 0.0)
    K, poles = lqr_design(lm, {"phi.z": q}, r)
    k_ref = (a + np.sqrt(a * a + b * b * q / r)) / b
    assert K[0, 0] == pytest.approx(k_ref, rel=1e-9)
    assert poles[0].real == pytest.approx(-np.sqrt(a * a + b * b * q / r), rel=1e-9)


# ---------------------------------------------------------------------------------------------- default vehicle
@pytest.fixture(scope="module")
def vehicle_lm(default_full):
    from rocketflex.analysis.linearize import linearize
    from rocketflex.design.hold import attitude_hold

    model = default_full                 # the default vehicle's full model (tests/conftest.py: shared read-only)
    lm = linearize(model, model.trajectory.time_of_max_q)
    return model, lm, attitude_hold(model)


def test_vehicle_margins_at_max_q(vehicle_lm, capsys):
    model, lm, gains = vehicle_lm
    m = loop_margins(lm, gains)
    d = m.to_dict()
    json.dumps(d)                                           # the contract is JSON-serialisable
    assert set(d) == {"time", "rigid", "modes"} and d["time"] == pytest.approx(model.trajectory.time_of_max_q)
    assert set(d["rigid"]) == {"gain_margin_db", "phase_margin_deg", "aero_gain_margin_db"}
    assert d["rigid"]["phase_margin_deg"] > 0
    assert d["rigid"]["gain_margin_db"] > 0
    # rigid short-period closed form of the shipped design: K mu_c/mu_a = (w_c^2 + mu_a)/mu_a > 1, and the
    # lower margin is of that order (the vehicle adds drift and actuator dynamics): 6..30 dB
    assert 6.0 < d["rigid"]["aero_gain_margin_db"] < 30.0
    labels = {mm["label"] for mm in d["modes"]}
    assert any(lab.startswith("bend_y.") for lab in labels) and any(lab.startswith("slosh.") for lab in labels)
    assert not any(lab.startswith("bend_z.") or lab.endswith(".z") for lab in labels)   # pitch plane only
    for mm in d["modes"]:
        assert set(mm) == {"label", "gain_margin_db", "phase_margin_deg", "stabilisation"}
        assert mm["stabilisation"] in ("gain", "phase")
        assert (mm["gain_margin_db"] > 0) == (mm["stabilisation"] == "gain")
    # the rigid-output attitude hold is stable in closed loop (rocketflex.analysis.stability.closed_loop)
    from rocketflex.analysis.stability import closed_loop

    ev = np.linalg.eigvals(closed_loop(lm, model, gains).A)
    assert np.max(ev.real) < 1e-3
    # independent check of the aero gain margin: closed-loop eigenvalues (state space, no frequency response) with
    # the pitch gains scaled by the margin factor g_low: a complex pair at the -180 deg crossing frequency moves
    # from the right (0.97 g_low) to the left (1.03 g_low) half plane and the whole loop is stable above g_low
    w_low = m.crossings["phase"][0]
    g_low = 10 ** (-d["rigid"]["aero_gain_margin_db"] / 20)
    for f, unstable in ((0.97, True), (1.03, False)):
        kp, kd = gains.kp.copy(), gains.kd.copy()
        kp[:, 0] *= g_low * f
        kd[:, 0] *= g_low * f
        ev = np.linalg.eigvals(closed_loop(lm, model, dc.replace(gains, kp=kp, kd=kd)).A)
        near = ev[np.abs(np.abs(ev.imag) - w_low) < 0.1 * w_low]
        assert len(near) == 2 and (np.all(near.real > 0) if unstable else np.all(near.real < 0))
        assert unstable or np.max(ev.real) < 1e-3
    # gyro feedback + computation delay, with a bending notch: still runs; figures are built
    m2 = loop_margins(lm, gains, sensors={"sensor.gyro_iu.z": 0.5, "sensor.gyro_aft.z": 0.5}, delay=0.02,
                      filters=[notch(2.78, 15.0, 0.3)])
    assert m2.rigid["phase_margin_deg"] > 0
    fig1, fig2 = nichols(m), bode(m2)
    assert fig1.axes[0].get_xlabel() == "open-loop phase [deg]" and fig1.axes[0].get_legend() is not None
    assert "[Hz]" in fig2.axes[1].get_xlabel()
    with capsys.disabled():
        print("\n" + m.table() + "\n\ngyro blend 0.5/0.5, 20 ms delay, 2.78 Hz notch:\n" + m2.table())


def test_vehicle_lqr_pitch_plane(vehicle_lm):
    _, lm, _ = vehicle_lm
    st = pitch_plane_states(lm)
    assert "phi.z" in st and "omega_b.z" in st and not any(s.endswith(".yaw") for s in st)
    Q = state_weights(lm, {"phi.z": 10.0, "omega_b.z": 1.0, "alpha": 1.0}, st)
    K, poles = lqr_design(lm, Q, 1.0, states=st)
    assert np.all(poles.real < 0)
    # applied to the full coupled model, the pitch-plane gain leaves no pitch-labelled mode unstable
    Acl = apply_gain(lm, K, st)
    ev = np.linalg.eigvals(Acl)
    # the open-loop rigid instability (positive real root ~ sqrt(mu_a)) of the pitch plane is removed: the only
    # remaining unstable roots are the (uncontrolled) yaw/roll/axial ones, as many as open-loop minus one
    n_open = np.sum(np.linalg.eigvals(lm.A).real > 1e-6)
    assert np.sum(ev.real > 1e-6) < n_open


def test_cli_margins_json_keys(capsys, shared_models):
    """`rocketflex margins --json` prints exactly the issue's JSON contract (rigid variant: fast)."""
    import json

    from rocketflex.cli import main

    assert main(["margins", "--json", "--variant", "rigid", "--time", "40"]) == 0
    out = json.loads(capsys.readouterr().out)
    # the contract's keys, extended by the vehicle's requirement checks (docs/requirements.md)
    assert set(out) == {"time", "rigid", "modes", "requirements"} and out["time"] == 40.0
    assert set(out["rigid"]) == {"gain_margin_db", "phase_margin_deg", "aero_gain_margin_db"}
    assert out["rigid"]["phase_margin_deg"] > 0
    for m in out["modes"]:
        assert set(m) == {"label", "gain_margin_db", "phase_margin_deg", "stabilisation"}
        assert m["stabilisation"] in ("gain", "phase")


def test_cli_margins_classical_design_same_contract(capsys, default_model, shared_models):
    """`--design classical` keeps the JSON keys; its rigid margins are those of the reference design built directly
    (rigid-slosh variant: fast); an unknown design is a one-line error."""
    import json

    from rocketflex.analysis.linearize import linearize
    from rocketflex.cli import main
    from rocketflex.design.classical import reference_design

    assert main(["margins", "--json", "--variant", "rigid-slosh", "--time", "60", "--design", "classical"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"time", "rigid", "modes", "requirements"}
    assert all(set(m) == {"label", "gain_margin_db", "phase_margin_deg", "stabilisation"} for m in out["modes"])
    model = default_model("rigid-slosh")           # tests/conftest.py: shared read-only
    t_end = float(model.trajectory.times[-1])
    lms = [linearize(model, x) for x in (10.0, 60.0, t_end - 10.0)]
    direct = reference_design(model, lms).margins(lms[1], channel="pitch").to_dict()
    assert out["rigid"] == pytest.approx(direct["rigid"], rel=1e-9)
    assert main(["margins", "--design", "pid"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--design" in err[0]
