"""Physics acceptance tests of the coupled rigid-elastic-slosh equations of motion (rocketflex.eom.model).

Every reference value here is computed independently of the equations of motion: closed forms derived in
docs/theory.md (pendulum on a thrusting body, tail-wags-dog zero, rigid aerodynamic instability root),
mass properties from ``MassModel`` with each liquid replaced by its slosh analog, a hand-written 6-DOF
integration with SciPy, a hand-written Euler-Bernoulli finite-element solution of Beal's follower-thrust
problem (tests/problems.py, with the vehicles shared with other files), finite differences, the particle-sum
reference kinetic energy and the modal basis. The tolerances are the ones of the acceptance brief; none was
widened to make a test pass.

Measured on the reference machine (2 cores):

* conservation (beam-with-tank, 2 modes per family, slosh stiffness at 1000 m/s^2, slowest oscillation
  28.7 rad/s, period 0.219 s): over 100 periods at rtol 1e-10 the relative drifts are 3.8e-11 (T + V),
  2.0e-13 (angular momentum), 2.3e-13 (linear momentum); over 5 periods the energy drift falls 7.2e-11,
  1.5e-11, 1.1e-12, 3.0e-13 for rtol 1e-8 ... 1e-11; the momenta sit at 1e-12 .. 1e-11 (not monotone in rtol
  at that level) and reach 1e-14 at rtol 1e-11;
* production (invariants) against reference (particles): residual and Jacobians within ~5e-12 (block-relative);
  on a second stack 1.3e-11 on the test's 6 states and 8.2e-11 worst of 50 random states, all in the moment/v
  block, whose entries (~45) are a cancellation of terms of the moment row's size (1.5e6): round-off of 1.2e-14
  of the row, hence the round-off floor of test_production_matches_particle_reference_two_slices;
* free vibration (uniform-beam): simulated frequencies within 1e-13 (bending), 2e-12 (torsion), 1e-10 (axial)
  of the modal basis, linearised ones within 1e-15;
* pendulum slosh on a thrusting body: closed form 4.765303 rad/s, linearised within 2e-16, simulated within
  7e-8; tail-wags-dog zero 20.936417 rad/s within 5e-15; aerodynamic divergence root 0.565531 1/s within 2e-10;
* Beal's follower-thrust flutter, P_cr L^2/EI with 4, 6, 8, 10 bending modes: 109.954, 109.770, 109.710,
  109.690 (independent 80-element finite-element value 109.689; Beal 1965: 109.9);
* rigid model against an independent 6-DOF integration: 4e-10 relative;
* residual Jacobians against central differences: 2e-8 (row-relative), 3e-8 (entry-wise);
  linear model against differences of the nonlinear model 8e-11, against python-control's linearize 3e-7.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import least_squares

from rocketflex.aero.atmosphere import us76
from rocketflex.aero.strips import aero_strips
from rocketflex.analysis.linearize import assemble, linear_function, linearize, operating_point, state_labels
from rocketflex.analysis.simulate import simulate
from rocketflex.eom.model import build_model
from rocketflex.slosh.tanks import tank_states
from rocketflex.structure.build import modes_at
from rocketflex.vehicle.io import load_vehicle
from rocketflex.vehicle.mass import MassModel, Part, combine, radial_position

from problems import (
    BEAL_PUBLISHED,
    beal_fe_reference,
    beal_vehicle,
    conservative,
    flexible_tank_vehicle,
    pendulum_vehicle,
    rep,
    windless,
)

LIN_OUT = ("alpha",)          # linearize() needs some output; the validation vehicles have no sensors


# ------------------------------------------------------------------------------------------------ helpers
def state(model, values: dict[str, float], base: np.ndarray | None = None) -> np.ndarray:
    """A state vector from named values (identity attitude, everything else zero unless given)."""
    x = np.zeros(model.n_x) if base is None else np.array(base, dtype=float)
    if base is None:
        x[3] = 1.0
    names = model.layout.states.names
    for name, value in values.items():
        x[names.index(name)] = value
    return x


def analog_mass_properties(vehicle, t: float):
    """Rigid mass properties as the dynamic model sees them, built independently of the EOM code.

    ``MassModel`` parts (segments, point masses, boosters, engines) with every liquid's frozen column replaced by
    its slosh analog (docs/slosh.md): the fixed mass m0 with its pitch inertia I0 and no spin inertia, and the
    slosh masses as points at their rest stations. Returns (MassProperties of everything, list of analog parts).
    """
    mm = MassModel(vehicle)
    parts = [p for p in mm.at(t).parts if p.kind != "liquid"]
    analog = []
    for ts in tank_states(vehicle, t, 0.0, mm):
        y, z = ts.position_yz
        s = ts.model
        analog.append(Part(ts.name, "fixed", s.fixed_mass, (ts.fixed_station, y, z),
                           (0.0, s.fixed_inertia, s.fixed_inertia)))
        for k, (mn, st) in enumerate(zip(s.slosh_masses, ts.slosh_stations, strict=True)):
            analog.append(Part(f"{ts.name}.{k + 1}", "slosh", float(mn), (float(st), y, z), (0.0, 0.0, 0.0)))
    return combine(tuple(parts + analog), t), parts, analog


def fit_frequency(t: np.ndarray, y: np.ndarray, omega_guess: float) -> tuple[float, float]:
    """Least-squares fit y ~ a cos(w t) + b sin(w t) + c: (w, largest residual / amplitude)."""
    amp = float(np.max(np.abs(y - np.mean(y))))

    def res(p):
        return (p[0] * np.cos(p[1] * t) + p[2] * np.sin(p[1] * t) + p[3] - y) / amp

    sol = least_squares(res, [y[0], omega_guess, 0.0, 0.0], x_scale=[amp, omega_guess, amp, amp],
                        xtol=1e-15, ftol=1e-15, gtol=1e-15)
    return float(sol.x[1]), float(np.max(np.abs(sol.fun)))


def dcm(q: np.ndarray) -> np.ndarray:
    """Body -> launch rotation matrix of a scalar-first unit quaternion (written out here, not imported)."""
    q0, q1, q2, q3 = q
    return np.array([[q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3, 2 * (q1 * q2 - q0 * q3), 2 * (q1 * q3 + q0 * q2)],
                     [2 * (q1 * q2 + q0 * q3), q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3, 2 * (q2 * q3 - q0 * q1)],
                     [2 * (q1 * q3 - q0 * q2), 2 * (q2 * q3 + q0 * q1), q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3]])


def residual_jacobians(model) -> ca.Function:
    """(t, x, a, u, p) -> (R, dR/dx, dR/da, dR/du) of the model's SX residual, by CasADi AD."""
    t, x = ca.SX.sym("t"), ca.SX.sym("x", model.n_x)
    a, u = ca.SX.sym("a", model.n_a), ca.SX.sym("u", model.n_u)
    p = ca.SX.sym("p", model.packer.size)
    r = model.residual_p(t, x, a, u, p)
    return ca.Function("residual_jac", [t, x, a, u, p], [r, ca.jacobian(r, x), ca.jacobian(r, a), ca.jacobian(r, u)])


def row_groups(model) -> dict[str, slice]:
    L = model.layout
    n, ns, ng = L.n_modes, L.n_slosh, L.n_gimbal
    return {"force": slice(0, 3), "moment": slice(3, 6), "modal": slice(6, 6 + n),
            "slosh": slice(6 + n, 6 + n + ns), "gimbal": slice(6 + n + ns, 6 + n + ns + ng)}


def state_groups(model) -> dict[str, slice]:
    L = model.layout
    nc = len(L.coords)
    out = {"r_L": slice(0, 3), "q": slice(3, 7), "eta": L.sl_eta, "sigma": L.sl_slosh, "delta": L.sl_delta,
           "v": slice(nc, nc + 3), "omega": slice(nc + 3, nc + 6)}
    n, ns = L.n_modes, L.n_slosh
    out.update({"eta_dot": slice(nc + 6, nc + 6 + n), "sigma_dot": slice(nc + 6 + n, nc + 6 + n + ns),
                "delta_dot": slice(nc + 6 + n + ns, model.n_x)})
    return {k: s for k, s in out.items() if s.stop > s.start}


def blockwise_error(ref: np.ndarray, other: np.ndarray, rows: dict, cols: dict | None,
                    row_floor: float = 0.0) -> tuple[float, str]:
    """Largest block-relative difference max|other - ref| / max|ref| over row (x column) groups.

    ``row_floor`` > 0 measures a block against at least that fraction of its row group's largest entry (all
    columns): a block that is a cancellation of larger terms (each entry a sum over particles of terms of the
    row's size) has a round-off floor of the row's size, not of its own."""
    worst, where = 0.0, ""
    col_items = cols.items() if cols is not None else [("", slice(0, ref.shape[1] if ref.ndim > 1 else 1))]
    for rn, rs in rows.items():
        if rs.stop <= rs.start:
            continue
        row_max = np.max(np.abs(ref[rs])) if ref[rs].size else 0.0
        for cn, cs in col_items:
            r = ref[rs, cs] if ref.ndim > 1 else ref[rs]
            o = other[rs, cs] if other.ndim > 1 else other[rs]
            scale = max(np.max(np.abs(r)) if r.size else 0.0, row_floor * row_max)
            diff = np.max(np.abs(o - r)) if r.size else 0.0
            if scale == 0.0:
                err = 0.0 if diff == 0.0 else np.inf
            else:
                err = diff / scale
            if err > worst:
                worst, where = err, f"{rn}/{cn}"
    return worst, where


def random_state(model, rng, *, eta=0.05, sigma=0.05, delta=0.0, speed=30.0, rate=0.5, t=0.0):
    """A random state around the nominal one: random attitude, elastic, slosh, gimbal and rates."""
    L = model.layout
    x = model.initial_state(t)
    nc = len(L.coords)
    q = rng.normal(size=4)
    x[3:7] = q / np.linalg.norm(q)
    x[L.sl_eta] = eta * rng.uniform(-1, 1, L.n_modes)
    x[L.sl_slosh] = sigma * rng.uniform(-1, 1, L.n_slosh)
    x[L.sl_delta] = delta * rng.uniform(-1, 1, L.n_gimbal)
    x[nc:nc + 3] += speed * rng.normal(size=3)
    x[nc + 3:nc + 6] = rate * rng.normal(size=3)
    x[nc + 6:] = rng.uniform(-1, 1, model.n_x - nc - 6) * np.concatenate(
        [np.full(L.n_modes, 20 * eta), np.full(L.n_slosh, 5 * sigma), np.full(L.n_gimbal, 10 * delta)])
    return x


# ------------------------------------------------------------------------------------------------ 1 conservation
CONSERVATIVE_ACCEL = 1000.0    # m/s^2: slosh spring stiffness k = (k/a) a; slosh 45 rad/s, slowest mode 28.7 rad/s
TUMBLE = {"v_b.x": 3.0, "v_b.y": -2.0, "v_b.z": 1.0, "omega_b.x": 0.4, "omega_b.y": 0.6, "omega_b.z": -0.8,
          "eta.bend_y.1": 0.02, "eta.bend_z.1": -0.015, "eta.bend_y.2": 0.005, "eta.torsion.1": 0.002,
          "eta.axial.1": 1e-4, "slosh.tank.1.y": 0.05, "slosh.tank.1.z": -0.03, "eta_dot.bend_z.2": 0.1,
          "slosh_dot.tank.1.z": 0.2}


@pytest.fixture(scope="module")
def conservative_model():
    v = conservative(load_vehicle("beam-with-tank"))
    nm = {"bend_y": 2, "bend_z": 2, "torsion": 2, "axial": 2}
    model = build_model(v, "rigid-elastic-slosh", n_modes=nm, times=[0.0], slosh_axial_accel=CONSERVATIVE_ACCEL)
    lm = linearize(model, operating_point(model, 0.0, trim=False), outputs=LIN_OUT)
    ev = np.linalg.eigvals(lm.A)
    slowest = float(np.min(np.abs(ev.imag[ev.imag > 1e-6])))
    return model, 2 * np.pi / slowest


def invariant_drift(model, t_final: float, rtol: float) -> dict[str, float]:
    """Relative drift of T + V, H_L and P_L (launch frame) over a free tumble (``energy_p``)."""
    x0 = state(model, TUMBLE)
    res = simulate(model, t_final, x0=x0, dt=t_final / 200, rtol=rtol, atol=1e-4 * rtol)
    assert res.ok, res.status
    energy = model.energy_p
    p = model.parameters_at(0.0)
    u = np.zeros(model.n_u)
    vals = [energy(t, x, u, p) for t, x in zip(res.times, res.states, strict=True)]
    E = np.array([float(v[0]) + float(v[1]) for v in vals])
    H = np.array([np.array(v[2]).ravel() for v in vals])
    P = np.array([np.array(v[3]).ravel() for v in vals])
    assert np.linalg.norm(H[0]) > 1e5 and np.linalg.norm(P[0]) > 1e5     # a real tumble, both momenta non-zero
    return {"energy": float(np.max(np.abs(E - E[0])) / abs(E[0])),
            "angular": float(np.max(np.linalg.norm(H - H[0], axis=1)) / np.linalg.norm(H[0])),
            "linear": float(np.max(np.linalg.norm(P - P[0], axis=1)) / np.linalg.norm(P[0]))}


def test_conservation_of_energy_and_momentum(conservative_model):
    """Conservative configuration (vacuum, no gravity, no damping, fixed slosh stiffness): T + V, the angular
    momentum about the launch origin and the linear momentum are invariants of the free motion (Meirovitch,
    *Methods of Analytical Dynamics*, 1970, ch. 4; docs/theory.md). From a tumble with elastic and slosh
    deflection, their relative drift stays below 1e-7 over 100 periods of the slowest oscillation (21.9 s) at
    rtol 1e-10. Measured: 3.8e-11 (T + V), 2.0e-13 (H_L), 2.3e-13 (P_L); ~35 s."""
    model, period = conservative_model
    assert period < 0.25
    drift = invariant_drift(model, 100 * period, 1e-10)
    print(f"\n100 periods of {period:.4f} s: drift {drift}")
    for name, value in drift.items():
        assert value < 1e-7, (name, value)


def test_conservation_drift_shrinks_with_tolerance(conservative_model):
    """The invariant drift is integration error, not a modelling error (5 periods of the slowest oscillation).

    Measured on two stacks, rtol 1e-8, 1e-9, 1e-10, 1e-11:

    - energy  7.2e-11, 1.5e-11, 1.1e-12, 3e-13   and  3.3e-11, 1.1e-11, 2.3e-12, 3.3e-13;
    - angular 1.6e-12, 1.2e-11, 1.1e-12, 1e-14   and  1.2e-10, 5.7e-12, 8.8e-15, 8.5e-15;
    - linear  (not recorded)                     and  1.6e-10, 1.8e-11, 7.3e-15, 8.4e-15.

    At this level the momentum error follows the integrator's step sequence, which differs between stacks
    (1.2e-10 on one, 1.6e-12 on the other at rtol 1e-8), so no absolute threshold near it is asserted. Instead:

    - bound: every drift is below the relative tolerance asked of IDAS (its error control keeps the state, and so
      any smooth invariant of it, to the order of rtol); the largest measured ratio is 0.033 (energy at 1e-11), a
      30x margin. A non-conservative term in the equations leaves a drift that does not shrink with rtol and
      breaks this bound at the tight end;
    - trend: the energy drift falls with the tolerance, a least-squares slope of log(drift) against log(rtol)
      of 0.82 and 0.67 measured; asserted > 0.3 (a tolerance-independent drift has slope 0);
    - the momenta fall by more than a decade from the loosest tolerances to the tightest (measured 1000x and
      10^4x).
    """
    model, period = conservative_model
    tols = (1e-8, 1e-9, 1e-10, 1e-11)
    drifts = {rtol: invariant_drift(model, 5 * period, rtol) for rtol in tols}
    print("\n" + "\n".join(f"rtol {k:g}: {v}" for k, v in drifts.items()))
    for rtol in tols:
        for name, value in drifts[rtol].items():
            assert value < rtol, (rtol, name, value)
    e = np.array([drifts[r]["energy"] for r in tols])
    slope = np.polyfit(np.log10(tols), np.log10(e), 1)[0]
    assert slope > 0.3, (slope, e)
    for name in ("angular", "linear"):
        d = [drifts[r][name] for r in tols]
        assert d[3] < 0.1 * max(d[0], d[1]), (name, d)


# ------------------------------------------------------------------------------------------------ 2 invariants
def test_production_matches_particle_reference_two_slices():
    """The production kinetic energy from the inertia invariants (rocketflex.eom.data, docs/eom.md) equals the
    particle-by-particle sum (``reference=True``) exactly: residual, dR/dx and dR/da agree to 1e-10 relative (per
    row/column block) on random states at both modal slices of a draining, flexible vehicle with a pendulum tank;
    the kinetic energy itself to 1e-12.

    Round-off floor of dR/dx: the moment/v block (entries ~45, m r_cg x omega-like) is a cancellation of particle
    terms of the moment row's size (~1.5e6), so its block-relative round-off reaches 8.2e-11 over 50 random
    states (1.3e-11 on these 6; ~5e-12 on the reference machine), against 1.2e-14 of the row: 1e-10 block-relative
    had 1.2x left. Each block is therefore measured against at least 1e-2 of its row's largest entry (a floor of
    1e-12 of the row, 80x the measured 1.2e-14); an error of 3e-8 of the moment/v block itself still fails.
    Kinetic energy: a sum over ~1e3 particles, <= 1e3 u = 1.1e-13 (measured 2.5e-16): 1e-12 is 9x that bound."""
    v = flexible_tank_vehicle()
    nm = {"bend_y": 2, "bend_z": 2, "torsion": 1, "axial": 1}
    times = [0.0, 20.0]
    prod = build_model(v, "rigid-elastic-slosh", n_modes=nm, times=times)
    assert abs(prod.slices[0].arrays["m_total"][0] - prod.slices[1].arrays["m_total"][0]) > 1e3
    jp = residual_jacobians(prod)
    rows, cols = row_groups(prod), state_groups(prod)
    rng = np.random.default_rng(2024)
    for k, tk in enumerate(times):
        ref = build_model(v, "rigid-elastic-slosh", n_modes=nm, times=times, reference=True, slice_index=k)
        jr = residual_jacobians(ref)
        p_prod, p_ref = prod.parameters_at(tk), ref.parameters_at(tk)
        np.testing.assert_array_equal(p_prod, p_ref)
        for _ in range(3):
            x = random_state(prod, rng, eta=0.05, sigma=0.1, t=tk)
            a = 10.0 * rng.normal(size=prod.n_a)
            u = np.zeros(prod.n_u)
            op = [np.array(o) for o in jp(tk, x, a, u, p_prod)]
            orf = [np.array(o) for o in jr(tk, x, a, u, p_ref)]
            err_r, at_r = blockwise_error(orf[0].ravel(), op[0].ravel(), rows, None)
            err_x, at_x = blockwise_error(orf[1], op[1], rows, cols, row_floor=1e-2)
            err_a, at_a = blockwise_error(orf[2], op[2], rows, {"a": slice(0, prod.n_a)})
            assert err_r < 1e-10, (tk, "R", at_r, err_r)
            assert err_x < 1e-10, (tk, "dR/dx", at_x, err_x)
            assert err_a < 1e-10, (tk, "dR/da", at_a, err_a)
            t_prod = float(prod.energy_p(tk, x, u, p_prod)[0])
            t_ref = float(ref.energy_p(tk, x, u, p_ref)[0])
            assert abs(t_prod - t_ref) < 1e-12 * abs(t_ref)


def test_production_matches_particle_reference_default_vehicle():
    """The same identity on the default vehicle (boosters, spring-mass tanks, gimballed engines, gravity on the
    particles), one mode per family, at t = 40 s: residual, Jacobian-vector products dR/dx dx, dR/da da (random
    directions, forward mode) and lam^T dR/dx (reverse mode) agree to 1e-10 per row (state) group. (The full
    reference Jacobian of this 514-particle model takes ~20 s to build; random directions test it as well.)"""
    v = load_vehicle("default")
    nm = {"bend_y": 1, "bend_z": 1, "torsion": 1, "axial": 1, "booster": 1}
    t = 40.0
    models = [build_model(v, "rigid-elastic-slosh", n_modes=nm, times=[t], reference=r) for r in (False, True)]
    fns = []
    for m in models:
        ts, x, a = ca.SX.sym("t"), ca.SX.sym("x", m.n_x), ca.SX.sym("a", m.n_a)
        u, p = ca.SX.sym("u", m.n_u), ca.SX.sym("p", m.packer.size)
        dx, da, lam = ca.SX.sym("dx", m.n_x), ca.SX.sym("da", m.n_a), ca.SX.sym("lam", m.n_a)
        r = m.residual_p(ts, x, a, u, p)
        fns.append(ca.Function("f", [ts, x, a, u, p, dx, da, lam],
                               [r, ca.jtimes(r, x, dx), ca.jtimes(r, a, da), ca.jtimes(r, x, lam, True)]))
    prod, ref = models
    rows = row_groups(prod)
    cols = state_groups(prod)
    rng = np.random.default_rng(7)
    for _ in range(3):
        x = random_state(prod, rng, eta=0.02, sigma=0.05, delta=0.01, t=t)
        a = 5.0 * rng.normal(size=prod.n_a)
        u = np.concatenate([0.01 * rng.normal(size=3), rng.normal(size=3)])
        seeds = (rng.normal(size=prod.n_x), rng.normal(size=prod.n_a), rng.normal(size=prod.n_a))
        out = [[np.array(o).ravel() for o in f(t, x, a, u, m.parameters_at(t), *seeds)]
               for f, m in zip(fns, models, strict=True)]
        for i, name in enumerate(("R", "dR/dx dx", "dR/da da")):
            err, at = blockwise_error(out[1][i], out[0][i], rows, None)
            assert err < 1e-10, (name, at, err)
        err, at = blockwise_error(out[1][3], out[0][3], cols, None)      # lam^T dR/dx, per state group
        assert err < 1e-10, ("lam^T dR/dx", at, err)


# ------------------------------------------------------------------------------------------------ 3 free vibration
def test_free_vibration_frequencies_equal_modal_basis():
    """Small free vibration in vacuum (uniform-beam, rigid-elastic, no damping): each excited modal coordinate
    oscillates at its ModalBasis frequency (free-free modes are mass-orthogonal to the rigid-body motion, so they
    decouple; Meirovitch, *Fundamentals of Vibrations*, 2001, ch. 7). Frequencies fitted by least squares to the
    simulated history of bend_y.1, bend_z.2, torsion.1 and axial.1 agree within 1e-4; the imaginary parts of the
    linearised eigenvalues within 1e-8. Measured: 8e-14, 7e-13, 2e-12, 1e-10 (simulated), < 1e-15 (linear)."""
    v = conservative(load_vehicle("uniform-beam"))
    nm = {"bend_y": 2, "bend_z": 2, "torsion": 1, "axial": 1}
    model = build_model(v, "rigid-elastic", n_modes=nm, times=[0.0])
    basis = modes_at(v, 0.0, nm, slosh=False)
    omega = {f"{m.family}.{m.index}": m.omega for m in basis.modes}
    # linearised eigenvalues: the elastic ones are +-i omega, the rigid ones zero
    lm = linearize(model, operating_point(model, 0.0, trim=False), outputs=LIN_OUT)
    ev = np.linalg.eigvals(lm.A)
    lin = np.sort(ev.imag[ev.imag > 1e-3]) / (2 * np.pi)
    ref = np.sort(list(omega.values())) / (2 * np.pi)
    np.testing.assert_allclose(lin, ref, rtol=1e-8, atol=0)
    assert np.max(np.abs(ev.real)) < 1e-8 * np.max(np.abs(ev))
    # simulated: several modes at once, each a pure sinusoid at its own frequency
    amp = {"bend_y.1": 1e-3, "bend_z.2": 1e-3, "torsion.1": 1e-4, "axial.1": 1e-5}
    x0 = state(model, {f"eta.{k}": a for k, a in amp.items()})
    res = simulate(model, 1.0, x0=x0, dt=0.002, rtol=1e-10, atol=1e-16)
    assert res.ok, res.status
    for k in amp:
        w, misfit = fit_frequency(res.times, res.signal(f"eta.{k}"), omega[k])
        print(f"\n{k}: simulated {w:.10f} rad/s, modal {omega[k]:.10f}, rel {(w - omega[k]) / omega[k]:.2e}")
        assert misfit < 1e-5, (k, misfit)
        assert abs(w - omega[k]) < 1e-4 * omega[k], (k, w, omega[k])


# ------------------------------------------------------------------------------------------------ 4 symmetry
def test_pitch_plane_motion_stays_in_plane():
    """Mirror symmetry of an axisymmetric vehicle in vacuum: the x-y plane is invariant, so a pitch-plane initial
    condition (v_b.x, v_b.y, omega_b.z, bend_y, axial, slosh y) leaves every out-of-plane state (z translation,
    roll and yaw, bend_z, torsion, slosh z) below 1e-9 of the in-plane amplitude of its kind for 10 s."""
    v = load_vehicle("beam-with-tank")
    nm = {"bend_y": 2, "bend_z": 2, "torsion": 1, "axial": 1}
    model = build_model(v, "rigid-elastic-slosh", n_modes=nm, times=[0.0], slosh_axial_accel=200.0)
    x0 = state(model, {"v_b.x": 5.0, "v_b.y": -3.0, "omega_b.z": 0.8, "eta.bend_y.1": 0.02, "eta.bend_y.2": -0.005,
                       "eta.axial.1": 1e-4, "slosh.tank.1.y": 0.05, "eta_dot.bend_y.1": 0.3})
    res = simulate(model, 10.0, x0=x0, dt=0.05, rtol=1e-8, atol=1e-10)
    assert res.ok, res.status
    assert res.t_end == pytest.approx(10.0)

    def peak(*names):
        return max(float(np.max(np.abs(res.signal(n)))) for n in names)

    pairs = {  # out-of-plane states: the in-plane states of the same kind that set the scale
        ("r_L.z",): ("r_L.x", "r_L.y"),
        ("v_b.z",): ("v_b.x", "v_b.y"),
        ("q.1", "q.2"): ("q.3",),
        ("omega_b.x", "omega_b.y"): ("omega_b.z",),
        ("eta.bend_z.1", "eta.bend_z.2", "eta.torsion.1"): ("eta.bend_y.1", "eta.bend_y.2"),
        ("eta_dot.bend_z.1", "eta_dot.bend_z.2", "eta_dot.torsion.1"): ("eta_dot.bend_y.1", "eta_dot.bend_y.2"),
        ("slosh.tank.1.z",): ("slosh.tank.1.y",),
        ("slosh_dot.tank.1.z",): ("slosh_dot.tank.1.y",),
    }
    for out, inp in pairs.items():
        ratio = peak(*out) / peak(*inp)
        assert ratio < 1e-9, (out, ratio)


# ------------------------------------------------------------------------------------------------ 5 rigid 6-DOF
def test_rigid_variant_matches_independent_six_dof():
    """The ``rigid`` variant against a 6-DOF integration written here (SciPy DOP853, rtol 1e-13): Newton for the
    CG in the launch frame, Euler's equations I w' + w x I w = M about the CG, quaternion kinematics, with the mass
    properties from MassModel (liquid replaced by its slosh analog, analog_mass_properties) and the engine thrust
    T e_x at the engine's point. rigid-with-tank with its engine moved 0.25 m off the axis (thrust moment,
    products of inertia, CG off the axis) and the body origin s_ref = 4 m away from the CG, tumbling and
    thrusting for 5 s; huge Isp and one slice (frozen mass). All states agree to 1e-6 relative (measured 4e-10)."""
    v0 = load_vehicle("rigid-with-tank")
    eng = rep(v0.engines[0], radial_offset=0.25, azimuth_deg=30.0)
    v = rep(v0, engines=(eng,), s_ref=4.0)
    mp, _, _ = analog_mass_properties(v, 0.0)
    model = build_model(v, "rigid", times=[0.0])
    assert model.slices[0].arrays["m_total"][0] == pytest.approx(mp.mass, rel=1e-14)
    r_cg = np.array([v.s_ref - mp.cg_station, mp.cg_offset[0], mp.cg_offset[1]])
    ey, ez = radial_position(eng.radial_offset, eng.azimuth_deg)
    arm = np.array([v.s_ref - eng.station, ey, ez]) - r_cg
    thrust = np.array([eng.thrust_vac, 0.0, 0.0])
    inertia, mass = mp.inertia, mp.mass
    assert abs(inertia[0, 1]) > 100.0                      # the off-axis engine makes products of inertia

    def rhs(t, y):
        q, w = y[6:10], y[10:13]
        qdot = 0.5 * np.array([-q[1] * w[0] - q[2] * w[1] - q[3] * w[2], q[0] * w[0] + q[2] * w[2] - q[3] * w[1],
                               q[0] * w[1] - q[1] * w[2] + q[3] * w[0], q[0] * w[2] + q[1] * w[1] - q[2] * w[0]])
        wdot = np.linalg.solve(inertia, np.cross(arm, thrust) - np.cross(w, inertia @ w))
        return np.concatenate([y[3:6], dcm(q) @ thrust / mass, qdot, wdot])

    r0, vb0, w0 = np.array([10.0, -5.0, 2.0]), np.array([20.0, 3.0, -2.0]), np.array([0.3, -0.5, 0.4])
    q0 = np.array([math.cos(0.2), 0.6 * math.sin(0.2), 0.0, 0.8 * math.sin(0.2)])
    c0 = dcm(q0)
    y0 = np.concatenate([r0 + c0 @ r_cg, c0 @ (vb0 + np.cross(w0, r_cg)), q0, w0])
    t_final = 5.0
    res = simulate(model, t_final, x0=state(model, {}, np.concatenate([r0, q0, vb0, w0])), dt=0.1,
                   rtol=1e-11, atol=1e-10)
    assert res.ok, res.status
    sol = solve_ivp(rhs, (0.0, t_final), y0, method="DOP853", rtol=1e-13, atol=1e-12, t_eval=res.times)
    nc = len(model.layout.coords)
    ref = {"r_L": [], "q": sol.y[6:10].T, "v_b": [], "omega_b": sol.y[10:13].T}
    for y in sol.y.T:                                       # CG states -> body-origin states of the model
        c = dcm(y[6:10])
        ref["r_L"].append(y[0:3] - c @ r_cg)
        ref["v_b"].append(c.T @ y[3:6] - np.cross(y[10:13], r_cg))
    got = {"r_L": res.states[:, 0:3], "q": res.states[:, 3:7], "v_b": res.states[:, nc:nc + 3],
           "omega_b": res.states[:, nc + 3:nc + 6]}
    assert np.max(np.abs(ref["omega_b"][:, 2])) > 1.0       # the thrust moment spins it up
    for k, g in got.items():
        r = np.array(ref[k])
        err = np.max(np.abs(g - r)) / np.max(np.abs(r))
        print(f"\n{k}: rel {err:.2e}")
        assert err < 1e-6, (k, err)


# ------------------------------------------------------------------------------------------------ 6 pendulum slosh
def pendulum_closed_form(vehicle, t: float = 0.0) -> dict[str, float]:
    """Lateral frequency of a pendulum on a free rigid body under thrust T along its axis (docs/theory.md):
    omega^2 = (a / L) [1 + m/M_b + m x_h (x_h - L) / I_b], a = T / (M_b + m)."""
    _, parts, analog = analog_mass_properties(vehicle, t)
    bob = [p for p in analog if p.kind == "slosh"]
    assert len(bob) == 1
    body = combine(tuple(parts + [p for p in analog if p.kind != "slosh"]))
    ts = tank_states(vehicle, t, 0.0)[0]
    m, length = float(ts.model.slosh_masses[0]), float(ts.model.pendulum_lengths[0])
    a = sum(e.thrust_vac for e in vehicle.engines) / (body.mass + m)
    x_h = body.cg_station - float(ts.hinge_stations[0])       # hinge position forward of the body CG
    inertia = body.inertia[2, 2]
    w2 = a / length * (1 + m / body.mass + m * x_h * (x_h - length) / inertia)
    return {"omega": math.sqrt(w2), "naive": math.sqrt(a / length),
            "free_point": math.sqrt(a / length * (1 + m / body.mass)), "L": length, "m": m}


def test_pendulum_slosh_frequency_on_thrusting_body():
    """A pendulum slosh mass on a free rigid body accelerating at a = T/m in vacuum (rigid-with-tank, rigid-slosh,
    no damping) oscillates at the closed-form frequency of docs/theory.md, which includes the reduced-mass effect
    (m/M_b) and the hinge offset from the body CG with the body's pitch inertia. Linearised frequency to 1e-6
    (measured 2e-16), simulated (least-squares fit over 10 periods, amplitude 1e-3 L) to 1e-6 (measured 6e-8).
    The test separates the exact form from the textbook sqrt(a/L) (4 %) and from the point-body form (0.12 %)."""
    v = pendulum_vehicle()
    cf = pendulum_closed_form(v)
    w = cf["omega"]
    assert abs(cf["free_point"] - w) > 1e-3 * w and abs(cf["naive"] - w) > 1e-2 * w
    model = build_model(v, "rigid-slosh", times=[0.0])
    op = operating_point(model, 0.0, trim=False)
    ev = np.linalg.eigvals(linearize(model, op, outputs=LIN_OUT).A)
    lin = ev.imag[ev.imag > 1e-6]
    assert len(lin) == 2                                    # slosh y and z
    np.testing.assert_allclose(lin, w, rtol=1e-6, atol=0)
    amp = 1e-3 * cf["L"]
    period = 2 * np.pi / w
    res = simulate(model, 10 * period, x0=state(model, {"slosh.tank.1.y": amp}, op.x), dt=period / 100,
                   rtol=1e-11, atol=1e-13)
    assert res.ok, res.status
    w_sim, misfit = fit_frequency(res.times, res.signal("slosh.tank.1.y"), w * (1 + 1e-3))
    print(f"\nclosed form {w:.9f}, linear {lin[0]:.9f}, simulated {w_sim:.9f} rad/s (misfit {misfit:.1e})")
    assert abs(w_sim - w) < 1e-6 * w


# ------------------------------------------------------------------------------------------------ 7 Beal
# the vehicle, the published value and the independent finite-element reference: tests/problems.py


def beal_growth(load: float, n_modes: int) -> float:
    """Largest Re(lambda)/|lambda| over the elastic eigenvalues of the linearised model (bend_y modes only)."""
    model = build_model(beal_vehicle(load), "rigid-elastic", times=[0.0],
                        n_modes={"bend_y": n_modes, "bend_z": 0, "torsion": 0, "axial": 0})
    lm = linearize(model, operating_point(model, 0.0, trim=False), outputs=LIN_OUT)
    ev = np.linalg.eigvals(lm.A)
    ev = ev[np.abs(ev) > 1.0]                 # the rigid-body roots are 0 (Jordan blocks: ~1e-8 numerically)
    return float(np.max(ev.real / np.abs(ev)))


def beal_critical(n_modes: int, lo: float, hi: float, iterations: int) -> float:
    """Bisection on the thrust for the loss of stability of the linearised model (growth > 1e-9)."""
    assert beal_growth(lo, n_modes) < 1e-9, "stable at the lower bound"
    assert beal_growth(hi, n_modes) > 1e-9, "unstable at the upper bound"
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if beal_growth(mid, n_modes) > 1e-9 else (mid, hi)
    return 0.5 * (lo + hi)


def test_beal_follower_thrust_flutter():
    """Geometric stiffness and follower thrust: a free-free uniform beam under constant end thrust that follows
    the tail's rotation loses stability by flutter (coalescence of the first two bending modes) at
    P_cr L^2/EI = 109.9 (Beal, T. R., "Dynamic stability of a flexible missile under constant and pulsating
    thrusts", AIAA Journal 3(3), 1965). Found here by bisection on the thrust from the linearised
    eigenvalues with 10 bending modes in one plane; within 0.5 % of Beal's value (the band edges themselves are
    checked stable/unstable), and within 1e-4 of the independent finite-element value (109.689,
    beal_fe_reference). Convergence with 4, 6, 8, 10 modes: 109.954, 109.770, 109.710, 109.690
    (test_beal_convergence).

    Tolerances: 0.5 % covers Beal's printed 109.9 against the converged 109.689 (0.19 %: 2.6x; Beal's own
    discretisation); 1e-4 against the finite-element value is derived: 10-mode truncation (+9.7e-4, the
    convergence sequence) plus the bisection half-width 1.1/2^11 = 5.4e-4, <= 1.4e-5 relative (measured 8.8e-6):
    7x on that bound. The finite-element value itself is converged to 1.7e-5 (80 elements 109.689214, 160
    elements 109.689198)."""
    p10 = beal_critical(10, BEAL_PUBLISHED * 0.995, BEAL_PUBLISHED * 1.005, 10)
    p_fe = beal_fe_reference()
    print(f"\nP_cr L^2/EI: 10 modes {p10:.4f}, finite elements {p_fe:.4f}, Beal (1965) {BEAL_PUBLISHED}")
    assert abs(p10 - BEAL_PUBLISHED) < 0.005 * BEAL_PUBLISHED
    assert abs(p10 - p_fe) < 1e-4 * p_fe


@pytest.mark.slow
def test_beal_convergence():
    """Modal convergence of the Beal flutter thrust (see test_beal_follower_thrust_flutter): monotone, from
    above, toward the finite-element value; 4, 6, 8, 10 modes give 109.954, 109.770, 109.710, 109.690.

    "From above" allows 1e-4 below the finite-element value (109.6892): the bisection half-width 10/2^17 = 7.6e-5
    plus the reference's own discretisation error 1.7e-5 (80 against 160 elements) is derived 9.3e-5; the
    10-mode value is 1.3e-3 above it (109.6905). (Was 1e-3: a 10-mode value below the reference passed.)"""
    values = {n: beal_critical(n, 105.0, 115.0, 16) for n in (4, 6, 8, 10)}
    print("\n" + ", ".join(f"{n} modes: {p:.4f}" for n, p in values.items()))
    p = list(values.values())
    assert p[0] > p[1] > p[2] > p[3] > beal_fe_reference() - 1e-4


# ------------------------------------------------------------------------------------------------ 8 divergence
def test_divergent_run_returns_failure_and_partial_history(default_rigid):
    """The default vehicle flies open loop (no attitude control; statically unstable, centre of pressure ahead of
    the CG): its attitude error diverges. With a stop condition |att_err.z| > 0.2 rad the simulation ends early with
    a clear failure status and the history up to the failure time, identical to an unstopped run up to there."""
    model = default_rigid
    t0, t_final = 30.0, 60.0
    res = simulate(model, t_final, t0=t0, dt=0.1, stop={"att_err.z": 0.2})
    assert not res.ok
    assert res.status.startswith("failed: stop condition |att_err.z| > 0.2 at t = ")
    t_fail = float(res.status.rsplit("t = ", 1)[1].split()[0])
    assert res.t_end == pytest.approx(t_fail, abs=1e-3) and t0 < res.t_end < t_final
    n = len(res.times)
    assert res.states.shape == (n, model.n_x) and res.outputs.shape == (n, len(model.output_names))
    assert res.accelerations.shape == (n, model.n_a) and res.inputs.shape == (n, model.n_u)
    np.testing.assert_allclose(np.diff(res.times), 0.1, rtol=0, atol=1e-9)
    err = np.abs(res.signal("att_err.z"))
    assert err[-1] > 0.2 and np.all(err[:-1] <= 0.2)
    assert np.all(np.diff(err[-10:]) > 0)                        # diverging, not a glitch
    assert np.all(np.isfinite(res.states))
    assert res.summary()["status"] == res.status and len(res.to_dataframe()) == n
    free = simulate(model, res.t_end, t0=t0, dt=0.1)
    assert free.ok and len(free.times) == n
    np.testing.assert_allclose(free.states, res.states, rtol=1e-9, atol=1e-9)


# ------------------------------------------------------------------------------------------------ 9 Jacobians
def typical_scales(model, x: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Physical scales of states, accelerations and inputs: finite-difference steps and Jacobian column scaling."""
    g = state_groups(model)
    sx = np.ones(model.n_x)
    for k, s in {"r_L": 100.0, "q": 1.0, "eta": 0.01, "sigma": 0.01, "delta": 0.01, "omega": 0.1, "eta_dot": 0.1,
                 "sigma_dot": 0.1, "delta_dot": 0.1, "v": max(1.0, float(np.linalg.norm(x[g["v"]])))}.items():
        if k in g:
            sx[g[k]] = s
    sa = np.full(model.n_a, max(1.0, float(np.max(np.abs(a)))))
    su = np.array([0.01, 0.01, 0.01, 1.0, 1.0, 1.0])          # gimbal commands [rad], gusts [m/s]
    return sx, sa, su


def test_residual_jacobians_match_central_differences():
    """Every exact (CasADi AD) Jacobian of the residual of the default vehicle's full model (rigid-elastic-slosh,
    default modes: 4 + 4 bending, 2 torsion, 2 axial, 2 booster, 10 tanks, 4 gimbals) at t = 40 s agrees with
    central differences (step 1e-4 of each variable's physical scale): in each row, relative to the row's largest
    scaled entry of [dR/dx, dR/da, dR/du], within 1e-6; and entry by entry within 1e-6 for every entry above 1e-3
    of that scale (smaller ones are below the differencing round-off of the row's 1e7 N terms). Measured: 2e-8
    row-wise, 3e-8 entry-wise. The state is generic: random attitude, elastic, slosh and gimbal deflections and
    rates, inside the linear ranges of the actuator limits (the rate and angle clips are not differentiable)."""
    model = build_model(load_vehicle("default"), "rigid-elastic-slosh", times=[0.0, 40.0, 80.0])
    t = 40.0
    rng = np.random.default_rng(3)
    x = random_state(model, rng, eta=0.01, sigma=0.05, delta=0.004, t=t)
    x[3:7] = model.initial_state(t)[3:7]
    u = np.concatenate([0.003 * rng.normal(size=3), 2.0 * rng.normal(size=3)])
    p = model.parameters_at(t)
    a = model.accelerations(t, x, u) + 0.1 * rng.normal(size=model.n_a)
    _, jx, ja, ju = (np.array(o) for o in residual_jacobians(model)(t, x, a, u, p))
    f = model.residual_p
    args = {"x": x, "a": a, "u": u}
    scales = dict(zip("xau", typical_scales(model, x, a), strict=True))

    def central(var):
        cols = []
        for j, s in enumerate(scales[var]):
            h = 1e-4 * s
            plus, minus = dict(args), dict(args)
            plus[var], minus[var] = args[var].copy(), args[var].copy()
            plus[var][j] += h
            minus[var][j] -= h
            cols.append((np.array(f(t, plus["x"], plus["a"], plus["u"], p)).ravel()
                         - np.array(f(t, minus["x"], minus["a"], minus["u"], p)).ravel()) / (2 * h))
        return np.array(cols).T

    exact = {"x": jx, "a": ja, "u": ju}
    row_scale = np.max(np.hstack([np.abs(exact[k]) * scales[k] for k in "xau"]), axis=1)
    assert np.all(row_scale > 0)
    for var in "xau":
        diff = np.abs(central(var) - exact[var])
        rowwise = np.max(diff * scales[var] / row_scale[:, None])
        big = np.abs(exact[var]) * scales[var] > 1e-3 * row_scale[:, None]
        entrywise = float(np.max(diff[big] / np.abs(exact[var][big]))) if big.any() else 0.0
        print(f"\ndR/d{var}: row-wise {rowwise:.1e}, entry-wise {entrywise:.1e} ({big.sum()} entries)")
        assert rowwise < 1e-6, (var, rowwise)
        assert entrywise < 1e-6, (var, entrywise)


def quat_product(a, b):
    a0, a1, a2, a3 = a
    b0, b1, b2, b3 = b
    return np.array([a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3, a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
                     a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1, a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0])


def test_linear_model_matches_nonlinear_model():
    """The exact linear model (linearize: implicit-function elimination of the accelerations, attitude error phi)
    of the default vehicle (rigid, trimmed at t = 60 s: Mach 1.5, q = 44 kPa) against (a) central differences of
    the nonlinear model written here: z -> (phi', coordinate rates, model.accelerations) with
    q = q_ref (x) [sqrt(1 - |phi|^2/4), phi/2] and phi' = Im(dq (x) (0, omega)), within 1e-6 per row (measured 8e-11),
    and (b) python-control's own NonlinearIOSystem.linearize of the same function (one-sided differences, step
    1e-6: accurate to ~1e-6), within 1e-5 (measured 3e-7)."""
    control = pytest.importorskip("control")
    model = build_model(load_vehicle("default"), "rigid", times=[40.0, 60.0, 80.0])
    t = 60.0
    op = operating_point(model, t)
    assert op.trimmed and abs(op.conditions["mach"] - 1.5) < 0.1
    lm = linearize(model, op, outputs=LIN_OUT)
    assert lm.states == state_labels(model)
    nc = len(model.layout.coords)
    nq = 3 + nc - 7
    nz, nu = lm.A.shape[0], model.n_u

    def f(z, du):
        phi = z[:3]
        dq = np.concatenate([[math.sqrt(1 - phi @ phi / 4)], phi / 2])
        x = op.x.copy()
        x[3:7] = quat_product(op.x[3:7], dq)
        x[7:nc] = op.x[7:nc] + z[3:nq]
        x[nc:] = op.x[nc:] + z[nq:]
        phidot = quat_product(dq, np.concatenate([[0.0], x[nc + 3:nc + 6]]))[1:]
        return np.concatenate([phidot, x[nc + 6:], model.accelerations(t, x, op.u + du)])

    h = 1e-5
    A = np.array([(f(h * e, np.zeros(nu)) - f(-h * e, np.zeros(nu))) / (2 * h) for e in np.eye(nz)]).T
    B = np.array([(f(np.zeros(nz), h * e) - f(np.zeros(nz), -h * e)) / (2 * h) for e in np.eye(nu)]).T
    scale = np.max(np.hstack([np.abs(lm.A), np.abs(lm.B)]), axis=1)
    scale[scale == 0] = 1.0
    assert np.max(np.abs(lm.B[:, 3:])) > 0                    # the gusts act (atmosphere), the gimbals too
    err_a = np.max(np.abs(A - lm.A) / scale[:, None])
    err_b = np.max(np.abs(B - lm.B) / scale[:, None])
    sys_nl = control.nlsys(lambda t_, z, u, params: f(z, u), None, states=nz, inputs=nu, outputs=nz)
    pc = sys_nl.linearize(np.zeros(nz), np.zeros(nu))
    err_pc_a = np.max(np.abs(pc.A - lm.A) / scale[:, None])
    err_pc_b = np.max(np.abs(pc.B - lm.B) / scale[:, None])
    print(f"\nA, B vs central differences {err_a:.1e} {err_b:.1e}; vs python-control {err_pc_a:.1e} {err_pc_b:.1e}")
    assert err_a < 1e-6 and err_b < 1e-6
    assert err_pc_a < 1e-5 and err_pc_b < 1e-5
    # and linear_function's blocks assemble to the same model: bit for bit while linearize assembled them, and
    # since the lean linearisation (one Jacobian, the mass matrix apart) within its round-off bound, 64 eps of each
    # row's term scale (tests/test_lean_linearize.py)
    from test_lean_linearize import _row_close, _term_scales

    blocks = [np.array(b) for b in linear_function(model, [model.output_names.index("alpha")])(
        op.time, op.x, op.a, op.u, op.p)]
    _row_close(lm.A, assemble(blocks)[0], "A", _term_scales(blocks)[0])


# ------------------------------------------------------------------------------------------------ closed forms
def test_tail_wags_dog_zero():
    """Gimbal-to-pitch-rate transfer function of a rigid body with a massive gimballed engine in vacuum
    (rigid-with-engine, rigid): its zeros are at s = +-i omega_twd, omega_twd^2 = T (l_g + m_e l_a / m) /
    (I_g + m_e l_a l_g) (docs/theory.md), with l_g the gimbal's distance aft of the CG, l_a the engine CG's aft of
    the gimbal, I_g the engine inertia about the gimbal, m the total mass. Within 1e-6 (measured 5e-15); the
    textbook T l_g / (I_g + m_e l_a l_g) is 1.1e-3 off, so the test resolves the CG-shift term."""
    control = pytest.importorskip("control")
    v = load_vehicle("rigid-with-engine")
    e = v.engines[0]
    mp, _, _ = analog_mass_properties(v, 0.0)
    l_g = e.station - mp.cg_station
    w_twd = math.sqrt(e.thrust_vac * (l_g + e.mass * e.arm / mp.mass) / (e.inertia_gimbal + e.mass * e.arm * l_g))
    w_book = math.sqrt(e.thrust_vac * l_g / (e.inertia_gimbal + e.mass * e.arm * l_g))
    assert abs(w_book - w_twd) > 1e-4 * w_twd
    model = build_model(v, "rigid", times=[0.0])
    lm = linearize(model, operating_point(model, 0.0, trim=False), outputs=("omega_b.z",))
    iu = lm.inputs.index("delta_cmd.pitch")
    zeros = control.zeros(control.ss(lm.A, lm.B[:, [iu]], lm.C, lm.D[:, [iu]]))
    # the pair on the imaginary axis (the others: the uncontrollable yaw actuator, and s = 0)
    axis = zeros[(np.abs(zeros.real) < 1e-6 * np.abs(zeros)) & (np.abs(zeros.imag) > 1.0)]
    print(f"\ntail-wags-dog zeros {axis}, closed form {w_twd:.9f}, textbook {w_book:.9f}")
    assert len(axis) == 2
    np.testing.assert_allclose(np.sort(axis.imag), [-w_twd, w_twd], rtol=1e-6)


def test_rigid_aerodynamic_instability_root():
    """Rigid pitch dynamics at a frozen flight condition (default vehicle, rigid, t = 60 s mass properties,
    10 km, 400 m/s along the axis, no gravity, no wind): with the strip normal forces N_j = -q S C_N_alpha,j
    (w + q_r d_j)/V, the lateral velocity w of the CG and the pitch rate q_r obey a 2 x 2 system whose unstable
    root (docs/theory.md) the linear model reproduces within 1e-6 (the static approximation sqrt(M_alpha/I) is
    3.6 % off; measured 1.5e-10). Mass properties from analog_mass_properties, strips from aero_strips, density
    from us76."""
    v = windless(load_vehicle("default"), gravity=False)
    t, speed, altitude = 60.0, 400.0, 10_000.0
    mp, _, _ = analog_mass_properties(v, t)
    model = build_model(v, "rigid", times=[t])
    nc = len(model.layout.coords)
    x = state(model, {"r_L.x": altitude})
    x[nc] = speed
    lm = linearize(model, operating_point(model, t, trim=False, x=x), outputs=LIN_OUT)
    ev = np.linalg.eigvals(lm.A)
    strips = aero_strips(v)
    cn = strips.cn_alpha_at(0.0)
    d = mp.cg_station - strips.stations                      # strip positions forward of the CG
    k = 0.5 * float(us76(altitude).density) * speed * strips.reference_area
    c0, c1, c2 = cn.sum(), cn @ d, cn @ (d * d)
    m, inertia = mp.mass, mp.inertia[2, 2]
    tr = -k * (c0 / m + c2 / inertia)
    det = k * k * (c0 * c2 - c1 * c1) / (m * inertia) - speed * k * c1 / inertia
    root = 0.5 * (tr + math.sqrt(tr * tr - 4 * det))
    static = math.sqrt(k * speed * c1 / inertia)
    unstable = ev[ev.real > 1e-6].real
    print(f"\nunstable roots {unstable}, closed form {root:.9f}, static approximation {static:.6f}")
    assert len(unstable) == 2                                 # pitch and yaw planes
    np.testing.assert_allclose(unstable, root, rtol=1e-6)
    assert abs(static - root) > 1e-2 * root


# ------------------------------------------------------------------------------------------------ diagnostic outputs
def test_aero_damping_and_slosh_elastic_outputs():
    """The diagnostic outputs are what their names say: force.aero_damping is the aerodynamic force minus the
    same force with the rotation rates and elastic velocities set to zero, force.aero_elastic_damping the same
    with only the elastic velocities zeroed (both re-evaluated through force.aero at the modified state), and
    slosh_elastic (at zero elastic velocities) is the mass-matrix coupling M[slosh, eta] times the elastic
    accelerations (mass_matrix is dR/da, a different route through the same kinetic energy)."""
    model = build_model(load_vehicle("default"), "rigid-elastic-slosh",
                        n_modes={"bend_y": 2, "bend_z": 2, "torsion": 1, "axial": 1, "booster": 1}, times=[60.0])
    L, nc = model.layout, len(model.layout.coords)
    n, ns = L.n_modes, L.n_slosh
    names = model.output_names
    rng = np.random.default_rng(7)
    x = random_state(model, rng, speed=20.0, t=60.0)
    a = rng.normal(size=model.n_a)
    u = np.zeros(model.n_u)

    def y(xx):
        return np.array(model.outputs(60.0, xx, a, u)).ravel()

    def pick(vals, prefix):
        return np.array([vals[names.index(f"{prefix}.{ax}")] for ax in "xyz"])

    x_static = x.copy()
    x_static[nc + 3:nc + 6 + n] = 0.0                       # omega_b and eta_dot
    x_noel = x.copy()
    x_noel[nc + 6:nc + 6 + n] = 0.0                         # eta_dot only
    yx, ys, yn = y(x), y(x_static), y(x_noel)
    for kind in ("force", "moment"):
        full = pick(yx, f"{kind}.aero")
        scale = np.abs(full).max()
        damping = pick(yx, f"{kind}.aero_damping")
        assert np.abs(damping).max() > 1e-4 * scale          # the state has rates: the part is not zero
        np.testing.assert_allclose(damping, full - pick(ys, f"{kind}.aero"), atol=1e-9 * scale)
        np.testing.assert_allclose(pick(yx, f"{kind}.aero_elastic_damping"), full - pick(yn, f"{kind}.aero"),
                                   atol=1e-9 * scale)
    # total excludes the diagnostic parts: it is the sum of the physical sources
    sources = ("aero", "thrust", "gravity", "engine_inertia", "slosh_inertia")
    np.testing.assert_allclose(pick(yx, "force.total"), sum(pick(yx, f"force.{s}") for s in sources), rtol=1e-12)

    M = np.array(model.mass_matrix(60.0, x_noel, u, model.parameters_at(60.0))[0])
    coupling = M[6 + n:6 + n + ns, 6:6 + n] @ a[6:6 + n]
    el = np.array([yn[names.index(f"slosh_elastic.{s}.{ax}")] for s in L.slosh for ax in "yz"])
    assert np.abs(coupling).max() > 0.0
    np.testing.assert_allclose(el, coupling, rtol=1e-10, atol=1e-10 * np.abs(coupling).max())
