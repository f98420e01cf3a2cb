"""The reduced bending/torsion/slosh flutter model (rocketflex.models.flutter4, docs/flutter4.md).

Independent references used here:

* free-free uniform beam: ``cosh(bL) cos(bL) = 1``, ``beta_1 L = 4.7300``, ``beta_2 L = 7.8532``, mode
  ``cosh + cos - sigma (sinh + sin)`` (Blevins, *Formulas for Natural Frequency and Mode Shape*, 1979, table 8-1;
  Meirovitch, *Elements of Vibration Analysis*, 1986, sec. 5.10), re-implemented below;
* divergence of one elastic mode under slope-dependent strip loads: the closed form derived in docs/flutter4.md
  sec. 5, ``q_D = -(m w^2 + K_G + K_T) / (S sum_j CN_j phi_j phi'_j)``, evaluated here with scipy quadrature;
* flutter of a free uniform beam under a constant follower end thrust with inertial relief: critical thrust
  ~109.9 EI/L^2 (Beal, "Dynamic stability of a flexible missile under constant and pulsating thrusts", AIAA J.
  3(3), 1965, 486-494; quoted from the follower-force literature, e.g. Park & Mote, J. Sound Vib. 98, 1985 -
  the value was not re-read in the original through the search tool);
* the full coupled model of the repo (rocketflex.eom.model), linearised with CasADi AD at the same condition.

Tolerances: rel 1e-12 compares closed forms of <= 10 operations, or roots of a pencil made diagonal or scaled to
cond 1 (see ``frequencies``): <= 10 u (measured 4.3e-16, 1.3e-15 with generic BLAS kernels); the one-mode
estimates and the full-model comparison are reasoned at their assertions (docs/testing.md).
"""

from __future__ import annotations

import dataclasses
import math

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp
from scipy.linalg import eig
from scipy.optimize import brentq

from rocketflex.analysis.flutter import dense_check
from rocketflex.models.flutter4 import (
    Flutter4Params,
    flutter4_matrices,
    flutter4_model,
    flutter4_speed,
    params_from_vehicle,
    restrict,
    single_mode_divergence_q,
    synthetic_params,
    time_response,
)

BETA_L = (4.730040744862704, 7.853204624095838)


def beam_mode(k, L, s):
    """Free-free uniform beam mode k, normalised to 1 at s = 0 (independent of the module's version)."""
    bl = BETA_L[k - 1]
    b = bl / L
    sig = (np.cosh(bl) - np.cos(bl)) / (np.sinh(bl) - np.sin(bl))
    x = b * np.asarray(s, dtype=float)
    phi = 0.5 * (np.cosh(x) + np.cos(x) - sig * (np.sinh(x) + np.sin(x)))
    dphi = 0.5 * b * (np.sinh(x) - np.sin(x) - sig * (np.cosh(x) + np.cos(x)))
    return phi, dphi


def frequencies(M, K):
    """Undamped frequencies of (M, K), solved as the diagonally scaled pencil D K D, D M D with D = diag(M)^-1/2
    (the same roots): a slosh mass of 1e-6 kg beside generalized masses of 1e5 kg makes cond(M) = 1.2e11, and
    the unscaled pencil's rounding error u cond(M) = 1.3e-5 (measured 1.7e-6 here, 3.7e-6 on a second BLAS);
    scaled, cond = 1 and the error is 3e-13 on both."""
    d = np.diag(1.0 / np.sqrt(np.diag(M)))
    w2 = eig(d @ K @ d, d @ M @ d, right=False)
    assert np.allclose(w2.imag, 0, atol=1e-9 * np.abs(w2).max())
    return np.sort(np.sqrt(w2.real))


@pytest.fixture(scope="module")
def synthetic():
    return synthetic_params()


@pytest.fixture(scope="module")
def synthetic_result(synthetic):
    return {s: flutter4_speed(synthetic, slosh=s, v_max=3000.0, n=300) for s in (False, True)}


@pytest.fixture(scope="module")
def default_vehicle():
    from rocketflex.vehicle.io import load_vehicle
    from rocketflex.vehicle.schema import Wind

    v = load_vehicle("default")
    # no wind: the reduced model is linearised at the nominal (windless) trajectory; the full-model check below
    # uses the same condition
    return dataclasses.replace(v, flight=dataclasses.replace(v.flight, wind=Wind()))


@pytest.fixture(scope="module")
def default_params(default_vehicle):
    return params_from_vehicle(default_vehicle)


# ------------------------------------------------------------------------------------------- limits
def test_zero_speed_frequencies_are_modal_when_couplings_vanish(synthetic):
    """V = 0, no axial load (K_G = K_T = 0), slosh mass -> 0: the roots are the modal and slosh frequencies."""
    p = synthetic_params(axial_accel=0.0, thrust=0.0, slosh_mass=1e-6)
    M, C, K = flutter4_matrices(p, 0.0, slosh=True)
    expect = np.sort(np.concatenate([p.omega, [p.slosh_frequency] * 2]))
    assert frequencies(M, K) == pytest.approx(expect, rel=1e-8)
    # the frozen model is the frozen-liquid basis: its frequencies are the modal ones for any slosh mass
    q = synthetic_params(axial_accel=0.0, thrust=0.0)
    M, C, K = flutter4_matrices(q, 0.0, slosh=False)
    assert frequencies(M, K) == pytest.approx(np.sort(q.omega), rel=1e-12)
    assert np.allclose(C, np.diag(2 * q.damping_ratio * q.omega * q.generalized_mass))
    # with the finite slosh mass the coupling moves the bending frequencies: the limit is not trivial
    M, C, K = flutter4_matrices(q, 0.0, slosh=True)
    assert not np.allclose(frequencies(M, K)[2:], np.sort(q.omega), rtol=1e-3)


def test_zero_speed_frequencies_of_the_default_vehicle(default_vehicle, default_params):
    """Same limit on the vehicle: the modal data equal an independent modes_at call and the tank's slosh model."""
    from rocketflex.slosh.tanks import tank_states
    from rocketflex.structure.build import clear_modal_cache, modes_at

    p = default_params
    clear_modal_cache()          # flutter4_params shares modes_at's basis: solve again, independently
    basis = modes_at(default_vehicle, p.time, {"bend_y": 2, "bend_z": 2, "torsion": 1}, slosh=False,
                     axial_accel=p.axial_accel)
    assert np.sort(p.omega) == pytest.approx(np.sort(basis.omegas), rel=1e-9)
    ts = next(t for t in tank_states(default_vehicle, p.time, p.axial_accel) if t.name == p.tank)
    assert p.tank == "core_lox"
    assert p.slosh_frequency == pytest.approx(ts.model.frequencies[0], rel=1e-12)
    q = dataclasses.replace(p, geometric_stiffness=np.zeros_like(p.geometric_stiffness), thrust=np.zeros(0),
                            thrust_disp=np.zeros((0, 2, p.n)), thrust_slope=np.zeros((0, 2, p.n)), slosh_mass=1e-6)
    M, C, K = flutter4_matrices(q, 0.0, slosh=True)
    expect = np.sort(np.concatenate([p.omega, [p.slosh_frequency] * 2]))
    # measured 3.3e-12 (both stacks; the coupling of a 1e-6 kg slosh mass is ~1e-11): 300x. Was rel 1e-5 on the
    # unscaled pencil, at its rounding bound u cond(M) = 1.3e-5 (measured 1.7e-6 and 3.7e-6: 2.7x on stack B)
    assert frequencies(M, K) == pytest.approx(expect, rel=1e-9)


def test_matrix_structure(synthetic):
    M, C, K = flutter4_matrices(synthetic, 1500.0)
    assert np.allclose(M, M.T) and np.allclose(C, C.T)
    assert np.all(np.linalg.eigvalsh(M) > 0)
    # the non-symmetric part of K is exactly the aerodynamic and follower-thrust circulatory part
    q = synthetic.dynamic_pressure(1500.0)
    circ = q * synthetic.aero_stiffness_per_q + synthetic.thrust_stiffness
    n = synthetic.n
    assert np.allclose(K - K.T, np.pad(circ - circ.T, ((0, 2), (0, 2))), atol=1e-6 * np.abs(K).max())
    # aerodynamic damping is positive semidefinite and grows linearly with V
    Ca = flutter4_matrices(synthetic, 1000.0)[1] - flutter4_matrices(synthetic, 0.0)[1]
    assert np.linalg.eigvalsh(Ca[:n, :n]).min() > -1e-9
    assert flutter4_matrices(synthetic, 2000.0)[1] - flutter4_matrices(synthetic, 0.0)[1] == pytest.approx(2 * Ca)
    with pytest.raises(ValueError, match="positive definite"):
        dataclasses.replace(synthetic, slosh_mass=1e6)
    with pytest.raises(ValueError, match="shape"):
        dataclasses.replace(synthetic, omega=np.ones(3))


# ------------------------------------------------------------------------------------------- divergence
def test_divergence_of_one_mode_matches_closed_form_nose_load():
    """One bending mode, one strip at the nose tip: q_D = (beta_1 L)^3 EI / (4 sigma_1 S CN L^2)."""
    L, EI, cn, rho = 40.0, 2.0e8, 2.0, 0.4
    p = restrict(synthetic_params(strips=([0.0], [cn]), axial_accel=0.0, thrust=0.0, ei=(EI, EI), density=rho),
                 ["eta.bend_y.1"])
    bl = BETA_L[0]
    sigma = (math.cosh(bl) - math.cos(bl)) / (math.sinh(bl) - math.sin(bl))
    q_d = bl**3 * EI / (4 * sigma * p.reference_area * cn * L**2)
    assert single_mode_divergence_q(p, 0) == pytest.approx(q_d, rel=1e-12)
    v_d = math.sqrt(2 * q_d / rho)
    for slosh in (False, True):      # the slosh mass has no static stiffness: same divergence (docs sec. 5)
        r = flutter4_speed(p, slosh=slosh, v_max=2 * v_d, n=50)
        assert r["kind"] == "divergence" and r["label"] == "eta.bend_y.1"
        assert r["flutter_speed_mps"] == pytest.approx(v_d, rel=1e-9)
        assert r["dynamic_pressure_pa"] == pytest.approx(q_d, rel=1e-9)
        assert r["frequency_hz"] == 0.0


def test_divergence_of_one_mode_with_distributed_strips_and_axial_load():
    """Slender-body strips of the flared vehicle, inertial relief and follower thrust (closed form by quadrature)."""
    L, mp, a, EI, rho = 40.0, 1000.0, 20.0, 2.0e8, 0.4
    p = restrict(synthetic_params(axial_accel=a, ei=(EI, EI), density=rho), ["eta.bend_y.1"])
    phi, dphi = beam_mode(1, L, p.strip_stations)
    ka = p.reference_area * np.sum(p.strip_cn_alpha * phi * dphi)        # dK/dq [m^2]
    kg = -quad(lambda s: mp * a * s * beam_mode(1, L, s)[1] ** 2, 0.0, L, epsabs=0, epsrel=1e-13)[0]
    phil, dphil = beam_mode(1, L, L)
    kt = mp * L * a * phil * dphil                                        # follower thrust at the tail
    k = mp * L / 4 * BETA_L[0] ** 4 * EI / (mp * L**4)
    assert ka < 0 and kg < 0 < kt
    q_d = -(k + kg + kt) / ka
    r = flutter4_speed(p, slosh=False, v_max=1.5 * math.sqrt(2 * q_d / rho), n=60)
    assert r["kind"] == "divergence"
    assert r["dynamic_pressure_pa"] == pytest.approx(q_d, rel=1e-7)


def test_follower_thrust_flutter_of_free_beam_matches_beal():
    """No aerodynamics: free uniform beam, end follower thrust T with N(s) = T s / L, flutter at ~109.9 EI/L^2."""
    L, mp, EI = 40.0, 1000.0, 2.0e8
    names = [f"eta.bend_y.{k}" for k in range(1, 5)]

    t_ref = 100.0                                       # T = t_ref EI/L^2, a = T / (m' L): K_G and K_T scale with T
    p = restrict(synthetic_params(strips=([10.0], [0.0]), axial_accel=t_ref * EI / L**2 / (mp * L), ei=(EI, EI),
                                  n_bending=4, slosh_mass=0.0, damping_ratio=0.0), names)
    M, _, K_ref = flutter4_matrices(p, 0.0, slosh=False)
    Ks = np.diag(p.generalized_mass * p.omega**2)
    assert np.allclose(K_ref - Ks, p.geometric_stiffness + p.thrust_stiffness)

    def complexity(t_ratio):
        lam = np.linalg.eigvals(np.linalg.solve(M, Ks + t_ratio / t_ref * (K_ref - Ks)))
        return np.max(np.abs(lam.imag)) / np.max(np.abs(lam)) - 1e-7

    assert complexity(100.0) < 0 < complexity(115.0)
    critical = brentq(complexity, 100.0, 115.0, xtol=1e-6)
    assert critical == pytest.approx(109.9, rel=0.01)


# ------------------------------------------------------------------------------------------- synthetic flutter
def test_synthetic_flutter_root_finder_and_dense_grid_agree(synthetic, synthetic_result):
    for slosh in (False, True):
        r = synthetic_result[slosh]
        assert r["kind"] == "flutter", r["message"]
        b = next(b for b in r["boundaries"] if b.onset)
        model = flutter4_model(synthetic, slosh)
        chk = dense_check(model, b, 0.0, 3000.0, n=1000)
        assert chk.contains and chk.within_spacing
        # direct check without tracking: stable just below, one unstable pair just above
        for factor, unstable in ((1 - 1e-6, False), (1 + 1e-6, True)):
            M, C, K = model.matrices(b.speed * factor)
            lam = np.linalg.eigvals(np.block([[np.zeros_like(M), np.eye(len(M))],
                                              [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]]))
            assert (lam.real.max() > 0) == unstable
    # numbers of the documented case (docs/flutter4.md sec. 6), printed to 1 m/s: measured 2231.9 and 2176.4, the
    # rounding of the printed value (<= 0.5) plus 1.5 m/s for a different root-finder bracket
    assert synthetic_result[False]["flutter_speed_mps"] == pytest.approx(2232, abs=2)
    assert synthetic_result[True]["flutter_speed_mps"] == pytest.approx(2176, abs=2)


def test_synthetic_flutter_is_a_coalescence_of_the_first_two_y_bending_modes(synthetic_result):
    for slosh in (False, True):
        r = synthetic_result[slosh]
        assert set(r["coalescing_modes"]) == {"eta.bend_y.1", "eta.bend_y.2"}
        assert r["mechanism"].startswith("coalescence")
        assert r["tracked_label"] in ("eta.bend_y.1", "eta.bend_y.2")
        f0 = {d["label"]: d["frequency_hz_0"] for d in r["damping_trends"]}
        assert f0["eta.bend_y.1"] < r["frequency_hz"] < f0["eta.bend_y.2"]
        # the z plane (stiffer) and torsion take no part in the y-plane flutter mode
        assert r["shares"]["eta.bend_z.1"] < 1e-12 and r["shares"]["eta.torsion.1"] < 1e-12
    assert synthetic_result[True]["shares"]["slosh.tank.1.y"] > 0.05      # the liquid moves in the flutter mode


def test_slosh_effect_sign_follows_the_frequency_gap(synthetic, synthetic_result):
    """Above its own frequency the sloshing liquid is (more than) removed from the modes in proportion to
    phi_k(s_tank)^2, raising their frequencies: a tank at the node of bend 2 (mid-body) raises only w_1, closes the
    gap w_2 - w_1 and lowers the flutter speed; a tank at the node of bend 1 raises w_2 and raises it."""
    v_frozen = synthetic_result[False]["flutter_speed_mps"]
    v_slosh = synthetic_result[True]["flutter_speed_mps"]
    assert v_slosh < v_frozen                                          # tank at L/2, node of bend 2
    # dynamic-mass estimate of the zero-speed frequency shift of bend_y.1 (docs sec. 7)
    p = synthetic
    f = {s: {d["label"]: d["frequency_hz_0"] for d in synthetic_result[s]["damping_trends"]} for s in (False, True)}
    w0 = 2 * np.pi * f[False]["eta.bend_y.1"]        # frozen liquid, V = 0 (axial load included)
    w = 2 * np.pi * f[True]["eta.bend_y.1"]
    phi = p.tank_disp[0, 0]
    r = p.slosh_frequency**2 / (w**2 - p.slosh_frequency**2)
    predicted = w0 / math.sqrt(1 - p.slosh_mass * phi**2 * (1 + r) / p.generalized_mass[0])
    # one-mode dynamic-mass estimate, neglecting the coupling through the other modes: measured 1.8e-3 off
    # (deterministic: eigenvalues of 7 x 7 matrices), rel 5e-3 is 2.8x; the node check below measures 4.8e-4
    # (the slosh coupling through the tank's slope at the node), rel 2e-3 is 4x
    assert w == pytest.approx(predicted, rel=0.005)
    assert w > 1.05 * w0
    assert f[True]["eta.bend_y.2"] == pytest.approx(f[False]["eta.bend_y.2"], rel=2e-3)   # node: unchanged
    # tank at the node of bend 1 (s = 0.2242 L): the opposite sign
    s1 = brentq(lambda s: beam_mode(1, 40.0, s)[0], 5.0, 12.0)
    q = synthetic_params(tank_station=s1)
    lo = flutter4_speed(q, slosh=False, v_max=3000.0, n=300)["flutter_speed_mps"]
    hi = flutter4_speed(q, slosh=True, v_max=3000.0, n=300)["flutter_speed_mps"]
    assert hi > lo


def test_slosh_between_the_bending_frequencies_coalesces_with_bend_2(synthetic_result):
    """A slosh frequency between w_1 and w_2 (2 Hz): bend_y.2, softened by the aerodynamic stiffness, meets the
    slosh mode first - a bending-slosh coalescence well below the bending-bending one (docs sec. 7)."""
    r = flutter4_speed(synthetic_params(slosh_frequency_hz=2.0), slosh=True, v_max=3000.0, n=300)
    assert r["kind"] == "flutter"
    assert r["coalescing_modes"] == ("slosh.tank.1.y", "eta.bend_y.2")
    assert r["label"] == "slosh.tank.1.y" and r["shares"]["slosh.tank.1.y"] > 0.5
    assert r["flutter_speed_mps"] < 0.75 * synthetic_result[False]["flutter_speed_mps"]
    assert 2.0 < r["frequency_hz"] < 2.69


def test_torsion_couples_only_through_asymmetry():
    """On-axis tank and strips: torsion is decoupled (its root is the structural one at every speed); an off-axis
    tank couples it through the slosh mass (lever (-z, y) th_x) and raises its frequency as the liquid decouples."""
    p = synthetic_params(tank_station=5.0)
    for V in (0.0, 1500.0):
        M, C, K = flutter4_matrices(p, V)
        t = p.coordinate_names.index("eta.torsion.1")
        others = [i for i in range(len(M)) if i != t]
        for X in (M, C, K):
            assert np.all(X[t, others] == 0) and np.all(X[others, t] == 0)
    q = synthetic_params(tank_station=5.0, tank_offset=(0.0, 0.5))
    assert q.tank_disp[0, -1] == pytest.approx(-0.5 * math.cos(math.pi * 5.0 / 40.0))
    w_frozen = frequencies(*flutter4_matrices(q, 0.0, slosh=False)[::2])
    w_slosh = frequencies(*flutter4_matrices(q, 0.0, slosh=True)[::2])
    assert w_frozen[-1] == pytest.approx(q.omega[-1], rel=1e-12)
    wt, ws = q.omega[-1], q.slosh_frequency
    e2 = q.tank_disp[0, -1] ** 2
    predicted = wt / math.sqrt(1 - q.slosh_mass * e2 * (1 + ws**2 / (wt**2 - ws**2)) / q.generalized_mass[-1])
    assert w_slosh[-1] == pytest.approx(predicted, rel=0.01)       # one-mode estimate: measured 1.9e-3, 5x
    assert w_slosh[-1] > 1.02 * wt


# ------------------------------------------------------------------------------------------- time response
def test_time_response_single_mode_free_decay_is_analytic(synthetic):
    p = restrict(synthetic, ["eta.bend_y.1"])
    t, q = time_response(p, 0.0, [0.01], 10.0, slosh=False, n_points=501)
    K0 = p.generalized_mass[0] * p.omega[0] ** 2 + p.geometric_stiffness[0, 0] + p.thrust_stiffness[0, 0]
    w = math.sqrt(K0 / p.generalized_mass[0])
    z = p.damping_ratio[0] * p.omega[0] / w
    wd = w * math.sqrt(1 - z**2)
    exact = 0.01 * np.exp(-z * w * t) * (np.cos(wd * t) + z / math.sqrt(1 - z**2) * np.sin(wd * t))
    assert q[:, 0] == pytest.approx(exact, abs=1e-12)


def test_time_response_above_flutter_grows_and_matches_ode_solver(synthetic, synthetic_result):
    v = 1.05 * synthetic_result[True]["flutter_speed_mps"]
    q0 = np.zeros(synthetic.n + 2)
    q0[0] = 0.01
    t, q = time_response(synthetic, v, q0, 20.0, n_points=401)
    M, C, K = flutter4_matrices(synthetic, v)
    N = len(M)

    def rhs(_, x):
        return np.concatenate([x[N:], -np.linalg.solve(M, K @ x[:N] + C @ x[N:])])

    ref = solve_ivp(rhs, (0, 20.0), np.concatenate([q0, np.zeros(N)]), t_eval=t, rtol=1e-10, atol=1e-13)
    assert q == pytest.approx(ref.y[:N].T, abs=1e-7 * np.abs(q).max())
    assert np.abs(q[-50:, 0]).max() > 5 * np.abs(q[:50, 0]).max()        # flutter: the response grows


# ------------------------------------------------------------------------------------------- default vehicle
def test_default_vehicle_runs_and_reports(default_params):
    p = default_params
    assert p.reference_speed > 300 and p.density > 0 and p.strip_cn_alpha.sum() > 1
    for slosh in (True, False):
        r = flutter4_speed(p, slosh=slosh)          # v_max = 3 x the max-q speed
        assert r["v_max"] == pytest.approx(3 * p.reference_speed)
        assert r["kind"] in ("none", "flutter", "divergence")
        if r["kind"] == "none":
            assert r["flutter_speed_mps"] is None and r["message"].startswith("no flutter")
        else:
            assert 0 < r["flutter_speed_mps"] <= r["v_max"]
        trends = {d["label"]: d for d in r["damping_trends"]}
        # strip aerodynamics damps the bending modes; the decoupled torsion mode keeps its structural damping
        for name in ("eta.bend_y.1", "eta.bend_y.2"):
            assert trends[name]["damping_ratio_vmax"] > 1.5 * trends[name]["damping_ratio_0"]
        tors = trends["eta.torsion.1"]
        assert tors["damping_ratio_vmax"] == pytest.approx(tors["damping_ratio_0"], rel=1e-9)
        assert tors["frequency_hz_vmax"] == pytest.approx(tors["frequency_hz_0"], rel=1e-12)


def test_booster_tank_couples_torsion(default_vehicle, default_params):
    t = default_params.coordinate_names.index("eta.torsion.1")
    assert np.abs(default_params.tank_disp[:, t]).max() < 1e-9        # core tank on the axis
    q = params_from_vehicle(default_vehicle, tank="b1_lox")
    assert np.abs(q.tank_disp[:, t]).max() > 0.1                       # booster tank 2.85 m off the axis
    with pytest.raises(ValueError, match="tank"):
        params_from_vehicle(default_vehicle, tank="no_such_tank")


def _packing_is_transposed(model, params) -> bool:
    """True if the full model reads the strip shapes of its modes wrongly: the lateral displacement it sees at the
    first strip (``ca.reshape(row, 3, n)``, as rocketflex/eom/contributions/aero.py reads it) differs from the
    basis's."""
    row = model.slices[0].arrays["strip.A"][0]
    n = row.size // 3
    seen = np.abs(np.array(ca.reshape(ca.DM(row).T, 3, n))[1:3])            # (2, n), full-model mode order
    order = [params.coordinate_names.index(f"eta.{m}") for m in model.layout.modes]
    return not np.allclose(seen, np.abs(params.strip_disp[0][:, order]), atol=1e-3)


def test_elastic_block_matches_the_full_model(default_vehicle, default_params):
    """The full model's (rocketflex.eom) exact linearisation, elastic rows and columns, at the same condition.

    Modal slices are taken 0.01 s either side of the time so that slice interpolation does not blur the
    comparison; the liquid is frozen ("rigid-elastic"), the point is not trimmed (alpha = theta - gamma).
    """
    import rocketflex.eom.model as em
    from rocketflex.analysis.linearize import linearize, operating_point

    p = default_params
    counts = {"bend_y": 2, "bend_z": 2, "torsion": 1, "axial": 0, "booster": 0}

    def full():
        m = em.build_model(default_vehicle, "rigid-elastic", n_modes=counts, times=[p.time - 0.01, p.time + 0.01])
        return m, linearize(m, operating_point(m, p.time, trim=False), second_order=True)

    model, lm = full()
    assert not _packing_is_transposed(model, p)   # the full model reads its strip shapes as packed
    so = lm.second_order
    coords = list(so["coordinates"])
    speeds = list(so["speeds"])
    ci = [coords.index(c) for c in p.coordinate_names]
    si = [speeds.index(c.replace("eta.", "eta_dot.")) for c in p.coordinate_names]
    M_f, C_f, K_f = so["M"][np.ix_(si, si)], so["C"][np.ix_(si, si)], so["K"][np.ix_(si, ci)]
    M, C, K = flutter4_matrices(p, lm.op.conditions["airspeed"], slosh=False)
    # mode signs agree (same finite-element solver and normalisation rule); M is diagonal in both
    assert np.diag(M_f) == pytest.approx(np.diag(M), rel=1e-6)
    Ks = np.diag(p.generalized_mass * p.omega**2)
    # measured 3.3e-4 (K) and 8.0e-4 (C) of the largest entry, here and in docs/flutter4.md; the C difference is
    # the full model's gyroscopic bend_z-torsion terms from the reference pitch rate (+-50 N s), absent from the
    # reduced model: 2e-3 is 6x and 2.5x. A strip load on the wrong mode (the packing bug) differs by O(1)
    assert np.abs((K_f - Ks) - (K - Ks)).max() < 2e-3 * np.abs(K - Ks).max()
    assert np.abs(C_f - C).max() < 2e-3 * np.abs(C).max()


def test_flutter4_params_is_frozen(synthetic):
    assert isinstance(synthetic, Flutter4Params)
    with pytest.raises(dataclasses.FrozenInstanceError):
        synthetic.density = 1.0
    with pytest.raises(ValueError):
        synthetic.omega[0] = 1.0
