"""Acceptance tests of the linearisation and stability tools: ``rocketflex.analysis.linearize`` (operating
points, trim, exact Jacobians, export), ``rocketflex.analysis.stability`` (labelled eigenmodes, sweeps,
boundaries, closed loop), ``rocketflex.analysis.flutter`` (root finder, dense check) and the ``linearize``,
``flutter`` and ``sweep`` commands.

References are independent of the code under test: finite differences of the nonlinear equations (central,
ours; one-sided, python-control's ``nlsys.linearize``), closed forms derived in ``docs/theory-linear.md`` from
the vehicle data (``MassModel``, ``aero_strips``, ``tank_states``, ``modes_at``), a nonlinear simulation of the
same manoeuvre, and dense parameter grids without root finding or mode tracking.

Library bugs found while writing these tests were fixed; their tests now pass as regression tests.

Tolerances: rel 1e-12 checks (closed-form bookkeeping, JSON values against their eigenvalues) are a handful of
rounded operations, <= 10 u = 1.1e-15 (measured <= 1.7e-16); the Jacobian checks (1e-6 against central
differences, measured <= 1.1e-8) and the closed forms (1e-9 .. 1e-6) are >= 30x above their measured values;
the three within 10x are reasoned at their assertions and in docs/testing.md.
"""

from __future__ import annotations

import dataclasses as dc
import json

import casadi as ca
import control
import numpy as np
import pytest
import scipy.linalg
from scipy.special import jnp_zeros

from rocketflex.aero.strips import aero_strips
from rocketflex.analysis.flutter import dense_check
from rocketflex.analysis.linearize import (
    DEFAULT_OUTPUTS,
    LinearModel,
    OperatingPoint,
    linearize,
    operating_point,
)
from rocketflex.analysis.simulate import simulate
from rocketflex.analysis.stability import closed_loop, eigenmodes, sweep
from rocketflex.cli import main
from rocketflex.design.hold import attitude_hold
from rocketflex.eom.model import build_model
from rocketflex.errors import ArgumentError, VehicleError
from rocketflex.slosh.tanks import tank_states
from rocketflex.structure.build import modes_at
from rocketflex.vehicle.io import load_vehicle
from rocketflex.vehicle.mass import MassModel, liquid_height
from rocketflex.vehicle.schema import G0, Engine, Tank

from problems import pendulum_vehicle, windless

RIGID_OUTPUTS = ("alpha", "beta", "att_err.", "omega_b.")   # outputs every vehicle has (no sensors needed)
T_MAXQ = 63.5                                                # time of maximum dynamic pressure, default vehicle


# ------------------------------------------------------------------------------------------------ helpers
def qmul(a, b):
    """Hamilton product of scalar-first quaternions (numpy; independent of rocketflex.casadi_tools)."""
    a0, a1, a2, a3 = a
    b0, b1, b2, b3 = b
    return np.array([a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3, a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
                     a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1, a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0])


class ReducedDynamics:
    """The nonlinear equations in the linear model's perturbation coordinates z (docs/theory-linear.md sec. 1).

    z = (phi, eta, sigma, delta, v, omega, eta_dot, sigma_dot, delta_dot) - reference; the attitude goes through
    q = q_ref (x) [sqrt(1 - |phi|^2/4), phi/2], the accelerations are solved with ``model.accelerations`` and
    phi_dot = 2 vec(q_ref* (x) q_dot) at frozen time and frozen q_ref (the linear model's convention).
    """

    def __init__(self, model, op, out_idx):
        self.model, self.op, self.out_idx = model, op, list(out_idx)
        self.nc = len(model.layout.coords)
        self.nq = 3 + self.nc - 7
        self.q_ref = op.x[3:7]
        self.q_ref_conj = self.q_ref * np.array([1.0, -1.0, -1.0, -1.0])

    def state(self, z):
        phi = z[:3]
        x = self.op.x.copy()
        x[3:7] = qmul(self.q_ref, np.concatenate([[np.sqrt(1.0 - phi @ phi / 4.0)], phi / 2.0]))
        x[7:self.nc] += z[3:self.nq]
        x[self.nc:] += z[self.nq:]
        return x

    def zdot(self, z, u):
        m, t = self.model, self.op.time
        x = self.state(z)
        a = m.accelerations(t, x, u)
        xd = np.array(m.xdot(t, x, a, u)).ravel()
        return np.concatenate([2.0 * qmul(self.q_ref_conj, xd[3:7])[1:], xd[7:self.nc], a])

    def output(self, z, u):
        m, t = self.model, self.op.time
        x = self.state(z)
        a = m.accelerations(t, x, u)
        return np.array(m.outputs(t, x, a, u)).ravel()[self.out_idx]


def central_jacobians(rd: ReducedDynamics, n: int, h_rel: float = 1e-4):
    """Central differences of zdot and y in z and u; step h_rel * max(1, |reference value|) per variable."""
    u0 = rd.op.u
    ref = np.concatenate([np.zeros(rd.nq), rd.op.x[rd.nc:]])          # reference magnitudes of z
    cols = []
    for j in range(n + len(u0)):
        h = h_rel * max(1.0, abs(ref[j])) if j < n else h_rel
        dz, du = np.zeros(n), np.zeros(len(u0))
        (dz if j < n else du)[j if j < n else j - n] = h
        f = [(rd.zdot(s * dz, u0 + s * du), rd.output(s * dz, u0 + s * du)) for s in (1.0, -1.0)]
        cols.append([(f[0][k] - f[1][k]) / (2 * h) for k in range(2)])
    J = np.array([c[0] for c in cols]).T
    Y = np.array([c[1] for c in cols]).T
    return J[:, :n], J[:, n:], Y[:, :n], Y[:, n:]


def row_relative_error(approx: np.ndarray, exact: np.ndarray) -> float:
    """max_i max_j |approx - exact|_ij / max_j |exact|_ij: each equation against its own largest coefficient."""
    scale = np.abs(exact).max(axis=1)
    err = np.abs(approx - exact).max(axis=1)
    keep = scale > 0
    assert np.all(err[~keep] == 0.0), "a row that is exactly zero must be reproduced exactly"
    return float(np.max(err[keep] / scale[keep], initial=0.0))


def col_relative_error(approx: np.ndarray, exact: np.ndarray) -> float:
    return row_relative_error(approx.T, exact.T)


def scaled_error(approx: np.ndarray, exact: np.ndarray) -> float:
    """max_ij |approx - exact|_ij / sqrt(rowmax_i colmax_j): entrywise against the geometric mean of the
    entry's row and column scales (insensitive to the units of states, inputs and outputs), so that a wrong
    small entry (e.g. a gust input of a row dominated by the gimbal) cannot hide behind a large one."""
    scale = np.sqrt(np.outer(np.abs(exact).max(axis=1), np.abs(exact).max(axis=0)))
    err = np.abs(approx - exact)
    assert np.all(err[scale == 0] == 0.0)
    return float(np.max(err[scale > 0] / scale[scale > 0], initial=0.0))


XI = jnp_zeros(1, 4000)     # roots of J1'(xi) = 0 (Abramowitz & Stegun 9.5)


def liquid_inertia_deficit(tank: Tank, mass: float) -> float:
    """I_solid - J of a settled liquid column (docs/slosh.md): the frozen-liquid budget of ``MassModel`` minus
    the pitch inertia that the dynamic model carries for it (slosh analog with its masses at rest).

    I_solid = m (R^2/4 + h^2/12), J = m [h^2/12 - 3R^2/4 + 16 R^3/h sum tanh(q_n/2)/(xi_n^3 (xi_n^2 - 1))].
    """
    R, h = tank.radius, liquid_height(tank, mass)
    q = XI * h / R
    return mass * (R**2 - 16.0 * R**3 / h * np.sum(np.tanh(q / 2) / (XI**3 * (XI**2 - 1))))


def model_pitch_inertia(vehicle, t: float) -> tuple[float, object]:
    """Pitch inertia about the CG that the rigid dynamic model should carry, from ``MassModel`` (sec. 2)."""
    mm = MassModel(vehicle)
    mp = mm.at(t)
    deficit = sum(liquid_inertia_deficit(tk, m) for tk, m in zip(vehicle.tanks, mm.timeline.tank_masses(t),
                                                                  strict=True) if m > 0)
    return float(mp.inertia[2, 2] - deficit), mp


def nearest(values: np.ndarray, target: complex) -> complex:
    values = np.asarray(values)
    return complex(values[np.argmin(np.abs(values - target))])


# ------------------------------------------------------------------------------------------------ fixtures
# default_vehicle, default_rigid: tests/conftest.py
@pytest.fixture(scope="module")
def default_rigid_lm(default_rigid):
    return linearize(default_rigid, operating_point(default_rigid, T_MAXQ))


@pytest.fixture(scope="module")
def hold(default_rigid):
    return attitude_hold(default_rigid)


# =============================================================== 1. exact Jacobians against finite differences
def test_jacobians_match_central_differences(default_vehicle):
    """A, B, C, D of the full coupled model (aero, wind, gravity, elastic, slosh, gimbals) at the trimmed max-q
    point equal central differences of the nonlinear equations to 1e-6: row-relative and entrywise scaled
    (``scaled_error``) for all four, column-relative for A and B."""
    model = build_model(default_vehicle, "rigid-elastic-slosh",
                        n_modes={"bend_y": 2, "bend_z": 1, "torsion": 1, "axial": 1, "booster": 1})
    op = operating_point(model, T_MAXQ)
    lm = linearize(model, op)
    rd = ReducedDynamics(model, op, [model.output_names.index(n) for n in lm.outputs])
    n = lm.A.shape[0]
    assert np.allclose(rd.zdot(np.zeros(n), op.u)[rd.nq:], op.a, rtol=0, atol=1e-12)
    A, B, C, D = central_jacobians(rd, n)
    errors = {"A_col": col_relative_error(A, lm.A), "B_col": col_relative_error(B, lm.B)}
    for k, approx in zip("ABCD", (A, B, C, D), strict=True):
        errors[f"{k}_row"] = row_relative_error(approx, getattr(lm, k))
        errors[f"{k}_scaled"] = scaled_error(approx, getattr(lm, k))
    print(f"\ncentral differences, {n} states, {len(lm.outputs)} outputs:",
          ", ".join(f"{k} {v:.2e}" for k, v in errors.items()))
    assert all(v < 1e-6 for v in errors.values()), errors


def test_jacobians_match_python_control_linearize(default_rigid, default_rigid_lm):
    """python-control's own numerical linearisation of the nonlinear reduced dynamics (``nlsys(updfcn, outfcn)
    .linearize(x0, u0)``) agrees with the exact A, B, C, D to 1e-6, row-relative and entrywise scaled (rigid
    default vehicle at max q: aero, wind, gravity, gimbals; all default outputs, sensors and loads included).

    python-control differences one-sidedly, with a truncation error eps |f''|/2 that at its default eps = 1e-6
    is far above the tolerance on C (measured 5e-5: the accelerometers' centripetal terms), so
    its linearisations at eps and eps/2 are combined by Richardson extrapolation, 2 L(eps/2) - L(eps), which
    cancels that term exactly (eps = 1e-4; docs/theory-linear.md sec. 1)."""
    lm = default_rigid_lm
    rd = ReducedDynamics(default_rigid, lm.op, [default_rigid.output_names.index(n) for n in lm.outputs])
    n = lm.A.shape[0]
    # python-control forbids '.' in signal names, so the nonlinear system is built from sizes
    nl = control.nlsys(lambda t, z, u, params: rd.zdot(z, u), lambda t, z, u, params: rd.output(z, u),
                       states=n, inputs=len(lm.inputs), outputs=len(lm.outputs), name="rocketflex_nl")
    eps = 1e-4
    coarse, fine = (nl.linearize(np.zeros(n), lm.op.u, eps=e) for e in (eps, eps / 2))
    errors = {}
    for k in "ABCD":
        approx = 2 * getattr(fine, k) - getattr(coarse, k)
        errors[f"{k}_row"] = row_relative_error(approx, getattr(lm, k))
        errors[f"{k}_scaled"] = scaled_error(approx, getattr(lm, k))
    errors["C_row_eps_1e-6_one_sided"] = row_relative_error(nl.linearize(np.zeros(n), lm.op.u).C, lm.C)
    print("\npython-control nlsys.linearize:", ", ".join(f"{k} {v:.2e}" for k, v in errors.items()))
    del errors["C_row_eps_1e-6_one_sided"]          # informative only: the plain one-sided truncation error
    assert all(v < 1e-6 for v in errors.values()), errors


# =============================================================== 2. closed forms (docs/theory-linear.md sec. 2-5)
def pitch_plane_matrix(vehicle, model, op, gravity: bool) -> np.ndarray:
    """(w, r, theta) rigid pitch-plane matrix from the vehicle data (docs/theory-linear.md sec. 2)."""
    t, c = op.time, op.conditions
    inertia, mp = model_pitch_inertia(vehicle, t)
    strips = aero_strips(vehicle)
    cn = strips.cn_alpha_at(c["mach"])
    d = mp.cg_station - strips.stations                   # strip ahead of the CG: d > 0
    qS_V = c["dynamic_pressure"] * strips.reference_area / c["airspeed"]
    c0, c1, c2 = cn.sum(), cn @ d, cn @ (d * d)          # C_N_alpha, C_N_alpha (s_cg - s_cp), second moment
    assert c1 == pytest.approx(c0 * (mp.cg_station - strips.center_of_pressure(c["mach"])), rel=1e-12)
    theta = float(model.trajectory.at(t)["pitch"])
    g = G0 * np.cos(theta) if gravity else 0.0
    m = mp.mass
    return np.array([[-qS_V * c0 / m, -qS_V * c1 / m - c["airspeed"], g],
                     [-qS_V * c1 / inertia, -qS_V * c2 / inertia, 0.0],
                     [0.0, 1.0, 0.0]])


def test_rigid_aerodynamic_instability_root_closed_form(default_vehicle):
    """Statically unstable rigid vehicle, gimbals held: the pitch-plane roots of the linear model equal the
    roots of the closed-form (w, r) quadratic built from C_N_alpha, CP, CG, mass, inertia, q and V.

    Exact case: the default vehicle without gravity and wind at t = 63.5 s (the reference angle of attack has
    relaxed to 5e-8 rad, so nothing couples the pitch plane to the axial and yaw motion): 1e-9.
    Nominal case (gravity, wind; alpha_ref = -4.7 deg): the (w, r, theta) cubic with the gravity term; the
    dropped couplings through alpha_ref and beta_ref are second order in the angles (alpha_ref^2 = 0.7 %): 1 %.
    Measured 2.7e-11 (exact case: 1e-9 is 37x) and 2.0e-3 (nominal: 1e-2 is 5x, 1.5x over the alpha_ref^2 bound).
    """
    times = [0.0, T_MAXQ, 145.0]     # a modal/mass slice at the test time: no interpolation of the inertia
    exact = windless(default_vehicle, gravity=False)
    for vehicle, gravity, rtol in ((exact, False, 1e-9), (default_vehicle, True, 1e-2)):
        model = build_model(vehicle, "rigid", times=times)
        op = operating_point(model, T_MAXQ)
        lm = linearize(model, op, outputs=RIGID_OUTPUTS)
        modes = eigenmodes(lm)
        lam = np.array([e.eigenvalue for e in modes])
        Acf = pitch_plane_matrix(vehicle, model, op, gravity)
        roots = np.linalg.eigvals(Acf if gravity else Acf[:2, :2])
        unstable = float(roots.real.max())
        got = nearest(lam, unstable)
        a_x = op.conditions["axial_accel"]
        Aalpha = Acf.copy()
        Aalpha[0, 0] -= a_x / op.conditions["airspeed"]
        alpha_form = float(np.linalg.eigvals(Aalpha if gravity else Aalpha[:2, :2]).real.max())
        print(f"\n{'nominal' if gravity else 'no gravity, no wind'}: alpha_ref {op.conditions['alpha']:.2e} rad, "
              f"model {got.real:.10f}, closed form {unstable:.10f} (rel {abs(got - unstable) / unstable:.2e}); "
              f"alpha-form with the thrust term -(T-D)/(mV): {alpha_form:.6f}")
        assert abs(got.imag) == 0.0
        assert abs(got - unstable) <= rtol * unstable
        if not gravity:
            for r in roots:                               # the stable root of the quadratic too
                assert abs(nearest(lam, r) - r) <= rtol * abs(r)
            # the degenerate pitch/yaw pair is split into one pitch-plane and one yaw-plane mode
            pair = sorted(modes, key=lambda e: abs(e.eigenvalue - unstable))[:2]
            assert {e.label for e in pair} == {"rigid.pitch", "rigid.yaw"}
            assert all(e.damping_ratio == -1.0 and e.frequency_hz == 0.0 for e in pair)


def test_tail_wags_dog_zero_closed_form():
    """Zeros of omega_b.z / delta_cmd.pitch of rigid-with-engine (rigid) at +-i w_twd,
    w_twd^2 = T (l_g + m_e l / m) / (I_e + m_e l l_g + m_e l^2)  (docs/theory-linear.md sec. 3), to 1e-6.

    The actuator has no zeros, so the zeros of the command-to-rate transfer function (computed with the actuator
    states, as the finite generalized eigenvalues of the Rosenbrock pencil) are those of gimbal-to-rate."""
    v = load_vehicle("rigid-with-engine")
    t = 1.0
    model = build_model(v, "rigid", times=[0.0, t, 10.0])
    op = operating_point(model, t, trim=False)   # already in equilibrium (trim works too: test below)
    assert np.max(np.abs(op.a[3:6])) < 1e-12      # vacuum, no gravity, gimbal centred: already in equilibrium
    lm = linearize(model, op, outputs=RIGID_OUTPUTS)
    iu, iy = lm.inputs.index("delta_cmd.pitch"), lm.outputs.index("omega_b.z")
    n = lm.A.shape[0]
    pencil = np.block([[lm.A, lm.B[:, [iu]]], [lm.C[[iy]], lm.D[[iy]][:, [iu]]]])
    E = np.zeros_like(pencil)
    E[:n, :n] = np.eye(n)
    zeros = scipy.linalg.eig(pencil, E, right=False)
    zeros = zeros[np.isfinite(zeros)]
    e = v.engines[0]
    mp = MassModel(v).at(t)
    T, m_e, arm = e.thrust_vac, e.mass, e.arm
    i_e = e.inertia_gimbal - m_e * arm**2               # about the engine's own CG
    l_g = e.station - mp.cg_station                     # gimbal aft of the vehicle CG (engine included)
    w2 = T * (l_g + m_e * arm / mp.mass) / (i_e + m_e * arm * l_g + m_e * arm**2)
    w_twd = np.sqrt(w2)
    w_classical = np.sqrt(T * l_g / (i_e + m_e * arm * l_g + m_e * arm**2))
    z = nearest(zeros, 1j * w_twd)
    print(f"\ntail-wags-dog zero: model {z:.10f}, closed form +-{w_twd:.10f}j (classical, without the engine's CG "
          f"shift: {w_classical:.6f}); all finite zeros: {np.sort_complex(zeros[np.abs(zeros) > 1e-6])}")
    assert abs(z - 1j * w_twd) <= 1e-6 * w_twd          # imaginary: a zero pair on the j-axis, not +-real
    assert abs(nearest(zeros, -1j * w_twd) + 1j * w_twd) <= 1e-6 * w_twd
    # nothing else on the real axis or near the closed form (the other finite zeros are at 0 or are the
    # uncontrollable yaw actuator poles)
    others = zeros[(np.abs(zeros) > 1e-6) & (np.abs(np.abs(zeros) - w_twd) > 1e-6 * w_twd)]
    assert np.all(others.real < -1.0), others


def test_slosh_pendulum_frequency_under_thrust_closed_form():
    """rigid-with-tank, rigid-slosh, undamped analog: the slosh eigenvalue of the free vehicle under thrust is
    i w, w^2 = (a/L) [1 + m_p/M + m_p x_h x_p / I]  (docs/theory-linear.md sec. 4), to 1e-6 - the pendulum
    frequency sqrt(a/L) raised by the body's reaction."""
    v = pendulum_vehicle()
    t = 5.0
    model = build_model(v, "rigid-slosh", times=[0.0, t, 20.0])
    op = operating_point(model, t)
    lm = linearize(model, op, outputs=RIGID_OUTPUTS)
    mm = MassModel(v)
    mp = mm.at(t)
    a = v.engines[0].thrust_vac / mp.mass
    assert op.conditions["axial_accel"] == pytest.approx(a, rel=1e-12)
    ts = tank_states(v, t, a, mm)[0]
    assert ts.model.kind == "pendulum" and len(ts.model.slosh_masses) == 1
    m_p, L = float(ts.model.slosh_masses[0]), float(ts.model.pendulum_lengths[0])
    s_bob, s_hinge = float(ts.slosh_stations[0]), float(ts.hinge_stations[0])
    assert s_bob - s_hinge == pytest.approx(L, rel=1e-12)
    inertia, _ = model_pitch_inertia(v, t)              # whole vehicle, slosh mass at rest
    M = mp.mass - m_p
    s_M = (mp.mass * mp.cg_station - m_p * s_bob) / M   # CG of everything but the bob
    I_M = inertia - m_p * (s_bob - mp.cg_station) ** 2 - M * (s_M - mp.cg_station) ** 2
    x_h, x_p = s_M - s_hinge, s_M - s_bob               # hinge and bob ahead of that CG (x forward)
    w = np.sqrt(a / L * (1 + m_p / M + m_p * x_h * x_p / I_M))
    slosh = [e for e in eigenmodes(lm) if e.label.startswith("slosh.") and e.eigenvalue.imag > 0]
    print(f"\nslosh: model {[e.eigenvalue for e in slosh]}, closed form {w:.12f}j, bare pendulum {np.sqrt(a / L):.6f}")
    assert sorted(e.label for e in slosh) == ["slosh.tank.1.y", "slosh.tank.1.z"]
    for e in slosh:
        assert abs(e.eigenvalue - 1j * w) <= 1e-6 * w


def test_free_free_modal_frequencies_in_vacuum():
    """uniform-beam, rigid-elastic, vacuum: every elastic eigenvalue has |lambda| = omega_n and damping ratio
    zeta_n of ``modes_at`` (the modal equations are uncoupled, docs/theory-linear.md sec. 5), to 1e-8."""
    v = load_vehicle("uniform-beam")
    t = 1.0
    model = build_model(v, "rigid-elastic")
    lm = linearize(model, operating_point(model, t), outputs=RIGID_OUTPUTS)
    modes = {e.label: e for e in eigenmodes(lm) if e.eigenvalue.imag > 0}
    basis = modes_at(v, t)
    assert sorted(modes) == sorted(f"{m.family}.{m.index}" for m in basis.modes)
    worst = 0.0
    for m in basis.modes:
        e = modes[f"{m.family}.{m.index}"]
        worst = max(worst, abs(abs(e.eigenvalue) - m.omega) / m.omega)
        assert abs(abs(e.eigenvalue) - m.omega) <= 1e-8 * m.omega, (m.family, m.index)
        assert abs(-e.eigenvalue.real / abs(e.eigenvalue) - m.damping_ratio) <= 1e-8
    lam = np.linalg.eigvals(lm.A)      # free body: 9 zero roots (attitude, velocity, rates; no position state)
    assert np.sum(np.abs(lam) < 1e-6 * max(m.omega for m in basis.modes)) == 9
    print(f"\nfree-free modes: worst relative frequency difference {worst:.1e}")


# =============================================================== 3. linear vs nonlinear closed-loop doublet
DOUBLET_T = np.array([0.0, 0.02, 0.23, 0.27, 0.48, 0.50])       # s, piecewise linear (exact for both)
DOUBLET_U = np.array([0.0, 1.0, 1.0, -1.0, -1.0, 0.0]) * np.radians(0.01)


@pytest.mark.parametrize("t_flight", [20.0, T_MAXQ, 100.0])
def test_closed_loop_doublet_linear_matches_nonlinear(default_rigid, hold, t_flight):
    """0.01 deg pitch-command doublet under the attitude hold: the linear closed loop's pitch-rate response
    matches the difference of two nonlinear simulations (with and without the doublet, both from the trimmed
    state with the trim command op.u) to 1 % of the peak over 1 s; the degradation to 5 s is printed."""
    model = default_rigid
    op = operating_point(model, t_flight)
    lm = linearize(model, op)
    cl = closed_loop(lm, model, hold)
    ip, iy = lm.inputs.index("delta_cmd.pitch"), cl.outputs.index("omega_b.z")
    # closed_loop keeps only the gust inputs; the doublet is added to the command like the nonlinear input
    B = np.vstack([lm.B[:, [ip]], np.zeros((3, 1))])
    sys_cl = control.ss(cl.A, B, cl.C[[iy]], lm.D[[iy]][:, [ip]])
    dt, t_end = 0.01, 5.0
    T = np.arange(0.0, t_end + 1e-9, dt)
    linear = control.forced_response(sys_cl, T, np.interp(T, DOUBLET_T, DOUBLET_U)).outputs

    s = ca.SX.sym("t")
    shape = ca.interpolant("doublet", "linear", [np.append(DOUBLET_T, t_end + 10.0)], np.append(DOUBLET_U, 0.0))
    e_pitch = ca.DM(np.eye(model.n_u)[0])
    nominal_in = ca.Function("u_nominal", [s], [ca.DM(op.u) + 0 * s])
    doublet_in = ca.Function("u_doublet", [s], [ca.DM(op.u) + e_pitch * shape(ca.fmax(s - t_flight, 0.0))])
    runs = [simulate(model, t_flight + t_end, t0=t_flight, dt=dt, x0=op.x, feedback=hold, inputs=f,
                     rtol=1e-8, atol=1e-12) for f in (nominal_in, doublet_in)]
    assert all(r.ok for r in runs), [r.status for r in runs]
    assert np.allclose(runs[0].times - t_flight, T, atol=1e-9)
    response = runs[1].signal("omega_b.z") - runs[0].signal("omega_b.z")
    peak1 = np.max(np.abs(linear[T <= 1.0 + 1e-9]))
    lines = []
    for w in range(1, int(t_end) + 1):
        k = (T > w - 1 - 1e-9) & (T <= w + 1e-9)
        err = np.max(np.abs(response[k] - linear[k]))
        lines.append(f"  [{w - 1}, {w}] s: max error {err:.2e} rad/s = {err / peak1:.2%} of the 1-s peak, "
                     f"{err / np.max(np.abs(linear[k])):.2%} of the window's own peak")
    print(f"\nt = {t_flight:g} s, peak pitch-rate response {peak1:.3e} rad/s\n" + "\n".join(lines))
    k1 = T <= 1.0 + 1e-9
    # measured 0.17 %, 0.32 %, 0.55 % at 20, 63.5, 100 s (0.2 .. 0.6 % on the reference machine): the frozen-time
    # approximation, linear in the amplitude and independent of the integrator tolerance, and reproduced to 0.014 %
    # by the time-varying linearisation (next test): 1 % is 1.8x at 100 s, on a deterministic quantity
    assert np.max(np.abs(response[k1] - linear[k1])) <= 0.01 * peak1


def test_doublet_frozen_time_error_is_explained_by_time_variation(default_rigid, hold):
    """Diagnostic of the 1-s residual of the test above (0.2-0.6 %, linear in the amplitude, independent of the
    integrator tolerance): linearising along the unperturbed nonlinear run (time-varying A(t), B(t), gains(t))
    with the same ``linearize``/``closed_loop`` and integrating that LTV model (RK4) reproduces the nonlinear
    response to 0.1 % - so the residual is the frozen-time approximation, not an error of A or B."""
    model, t_flight, h = default_rigid, 100.0, 0.005
    op = operating_point(model, t_flight)
    s = ca.SX.sym("t")
    shape = ca.interpolant("doublet", "linear", [np.append(DOUBLET_T, 20.0)], np.append(DOUBLET_U, 0.0))
    e_pitch = ca.DM(np.eye(model.n_u)[0])
    inputs = (ca.Function("u_nominal", [s], [ca.DM(op.u) + 0 * s]),
              ca.Function("u_doublet", [s], [ca.DM(op.u) + e_pitch * shape(ca.fmax(s - t_flight, 0.0))]))
    runs = [simulate(model, t_flight + 1.0, t0=t_flight, dt=h, x0=op.x, feedback=hold, inputs=f, rtol=1e-9,
                     atol=1e-13) for f in inputs]
    response = (runs[1].signal("omega_b.z") - runs[0].signal("omega_b.z"))[::2]
    base = runs[0]
    mats = []
    for k, tk in enumerate(base.times):
        point = OperatingPoint(float(tk), base.states[k][:model.n_x].copy(), base.accelerations[k].copy(),
                               base.inputs[k].copy(), model.parameters_at(float(tk)))
        lm = linearize(model, point)
        cl = closed_loop(lm, model, hold)
        ip, iy = lm.inputs.index("delta_cmd.pitch"), cl.outputs.index("omega_b.z")
        mats.append((cl.A, np.concatenate([lm.B[:, ip], np.zeros(3)]), cl.C[iy]))

    def f(k, z, t):
        return mats[k][0] @ z + mats[k][1] * np.interp(t, DOUBLET_T, DOUBLET_U)

    z = np.zeros(len(mats[0][1]))
    ltv = [mats[0][2] @ z]
    for k in range(0, len(mats) - 2, 2):
        t = base.times[k] - t_flight
        k1 = f(k, z, t)
        k2 = f(k + 1, z + h * k1, t + h)
        k3 = f(k + 1, z + h * k2, t + h)
        k4 = f(k + 2, z + 2 * h * k3, t + 2 * h)
        z = z + h / 3 * (k1 + 2 * k2 + 2 * k3 + k4)
        ltv.append(mats[k + 2][2] @ z)
    ltv = np.array(ltv)
    err = np.max(np.abs(response - ltv)) / np.max(np.abs(ltv))
    print(f"\nt = {t_flight:g} s: LTV linearisation along the nonlinear run, error {err:.3%} of the peak")
    assert err <= 1e-3          # measured 1.4e-4 (RK4 on h = 0.01 s of the sampled A(t), B(t)): 7x


# =============================================================== 4. stability boundaries
def follower_thrust_beam():
    """uniform-beam made into a flying rocket: atmosphere and gravity on, a 3 m slender-body nose cone, a fixed
    engine (follower thrust) fed by a small tank; a bending mode flutters as ``stiffness_scale`` decreases."""
    v = load_vehicle("uniform-beam")
    seg = v.segments[0]
    nose = dc.replace(seg, name="nose", start=0.0, end=3.0, diameter=0.3, diameter_end=2.0)
    body = dc.replace(seg, name="body", start=3.0, end=30.0)
    engine = Engine(name="engine", station=29.5, thrust_vac=6e5, isp_vac=1e5, exit_area=0.0, mass=1000.0,
                    mixture_ratio=1.0, cutoff_time=100.0)
    tank = Tank(name="tank", start=14.0, end=16.0, radius=0.9, role="oxidizer", density=1000.0, fill=0.5,
                engines=("engine",))
    return dc.replace(v, segments=(nose, body), engines=(engine,), tanks=(tank,),
                      flight=dc.replace(v.flight, atmosphere=True, gravity=True, t_final=40.0))


@pytest.fixture(scope="module")
def beam_sweep():
    model = build_model(follower_thrust_beam(), "rigid-elastic",
                        n_modes={"bend_y": 3, "bend_z": 0, "torsion": 0, "axial": 0})
    return model, sweep(model, "stiffness_scale", np.geomspace(1e-3, 1.0, 25), time=30.0)


def unstable_count(A: np.ndarray) -> int:
    lam = np.linalg.eigvals(A)
    return int(np.sum(lam.real > 1e-9 * np.abs(lam).max()))


def test_flutter_boundary_root_finder_matches_dense_grid(beam_sweep):
    """Follower-thrust beam at t = 30 s: the bending-mode flutter boundary in stiffness_scale located by the
    root finder on a 25-point sweep (i) lies in the bracket of the class change of ``dense_check`` on a 901-point
    grid, within one spacing of its estimate, and (ii) agrees with a tracking-free dense grid: the number of
    unstable roots changes across it, and the largest real part of the roots in the flutter frequency band
    crosses zero there (linear interpolation between grid points, within one spacing)."""
    _, sw = beam_sweep
    fs = sw.flutter
    cands = [b for b in fs.boundaries() if b.kind == "flutter" and abs(b.eigenvalue.imag) > 0.5]
    assert len(cands) == 1, cands
    b = cands[0]
    assert not b.onset                                  # stable above the boundary, unstable below it
    w_b = abs(b.eigenvalue.imag)
    assert abs(b.eigenvalue.real) <= 1e-6 * abs(b.eigenvalue)
    lo, hi, n = 1e-3, 1e-2, 901
    dcheck = dense_check(fs.model, b, lo, hi, n)
    assert dcheck.contains and dcheck.within_spacing, dcheck

    grid = np.linspace(lo, hi, n)
    eigs = [np.linalg.eigvals(fs.model.A(x)) for x in grid]
    count = np.array([unstable_count(fs.model.A(x)) for x in grid])
    k = int(np.searchsorted(grid, b.speed)) - 1
    assert count[k] != count[k + 1]

    def band_margin(lam):                               # max Re of the roots near the flutter frequency
        sel = lam[(np.abs(lam.imag) > 0.5 * w_b) & (np.abs(lam.imag) < 2.0 * w_b)]
        return float(sel.real.max())

    g = np.array([band_margin(lam) for lam in eigs])
    flips = np.nonzero(np.sign(g[1:]) != np.sign(g[:-1]))[0]
    assert len(flips) == 1 and flips[0] == k
    est = grid[k] - g[k] * (grid[k + 1] - grid[k]) / (g[k + 1] - g[k])
    print(f"\nflutter boundary: root finder {b.speed:.8f} ({w_b / (2 * np.pi):.4f} Hz, label {b.label!r}), "
          f"dense_check [{dcheck.lower:.6f}, {dcheck.upper:.6f}] est {dcheck.estimate:.8f}, tracking-free est "
          f"{est:.8f}, spacing {grid[1] - grid[0]:.1e}")
    assert abs(est - b.speed) <= grid[1] - grid[0]


def test_sweep_boundaries_report_instability_below_a_stiffness_scale(beam_sweep):
    _, sw = beam_sweep
    flutter = [b for b in sw.flutter.boundaries() if b.kind == "flutter" and abs(b.eigenvalue.imag) > 0.5]
    assert len(flutter) == 1
    reported = [b for b in sw.boundaries() if b["kind"] == "flutter"]
    print("\nStabilitySweep.boundaries():", *sw.boundaries(), sep="\n  ")
    assert any(abs(b["stiffness_scale"] - flutter[0].speed) <= 1e-9 * flutter[0].speed for b in reported)


def test_every_reported_boundary_is_a_change_of_stability(default_rigid, default_model, beam_sweep):
    """Every boundary the root finder reports has its root on the imaginary axis (|Re| <= 1e-6 max(|lambda|,
    1/s)) and separates grid points (its bracket) with different numbers of unstable roots, counted without
    tracking. Cases: the default vehicle, rigid and rigid-elastic, speed 1 to 3 V_nominal in 10 points (the
    `rocketflex flutter` grid), and the follower-thrust beam's stiffness sweep (exactly neutral roll roots,
    +-1e-15 by round-off, must not make boundaries)."""
    bad, checked = [], 0
    elastic = default_model("rigid-elastic")        # tests/conftest.py: shared read-only
    sweeps = [beam_sweep]
    for model in (default_rigid, elastic):
        t = model.trajectory.time_of_max_q
        v_nom = float(np.interp(t, model.trajectory.times, model.trajectory.speed))
        sweeps.append((model, sweep(model, "speed", np.linspace(1.0, 3 * v_nom, 10), time=t)))
    for model, sw in sweeps:
        fs, param = sw.flutter, sw.parameter
        for b in fs.boundaries():
            checked += 1
            lo, hi = (unstable_count(fs.model.A(x)) for x in b.bracket)
            if lo == hi or abs(b.eigenvalue.real) > 1e-6 * max(abs(b.eigenvalue), 1.0):
                bad.append((model.vehicle.name, model.variant, param, b.label, b.kind, b.speed, b.eigenvalue, lo, hi))
    print(f"\n{checked} boundaries checked; without a change of stability:", *bad, sep="\n  ")
    assert not bad


# =============================================================== 5. export
def test_export_mat_and_npz_round_trip(default_rigid_lm, tmp_path):
    lm = default_rigid_lm
    for suffix in ("mat", "npz"):
        path = tmp_path / f"lm.{suffix}"
        lm.save(path)
        back = LinearModel.load(path)
        for k in "ABCD":
            got, ref = getattr(back, k), getattr(lm, k)
            assert got.shape == ref.shape and got.dtype == np.float64 and np.array_equal(got, ref), (suffix, k)
        assert (back.states, back.inputs, back.outputs) == (lm.states, lm.inputs, lm.outputs), suffix
        assert all(isinstance(n, str) for n in back.states + back.inputs + back.outputs)
        assert back.time == lm.time
    with pytest.raises(ArgumentError, match="argument .path. = .*mat or .npz"):
        lm.save(tmp_path / "lm.txt")


def test_to_statespace_has_the_signal_names(default_rigid_lm):
    lm = default_rigid_lm
    sys = lm.to_statespace()
    # python-control reserves '.', so rocketflex names arrive with '_' (LinearModel.to_statespace, control_name)
    assert list(sys.state_labels) == [n.replace(".", "_") for n in lm.states]
    assert list(sys.input_labels) == [n.replace(".", "_") for n in lm.inputs]
    assert list(sys.output_labels) == [n.replace(".", "_") for n in lm.outputs]
    assert len(set(sys.state_labels)) == len(lm.states)
    assert np.array_equal(sys.A, lm.A) and np.array_equal(sys.D, lm.D)


def test_trim_of_a_single_on_axis_gimbal():
    model = build_model(load_vehicle("rigid-with-engine"), "rigid")
    op = operating_point(model, 1.0)
    assert op.trimmed and np.max(np.abs(op.a[3:6])) < 1e-9


def test_linearize_default_outputs_without_sensors():
    """The default output list works on a vehicle without sensors (its 'sensor.' prefix then matches nothing;
    this raised VehicleError when these tests were written), but an explicit unknown prefix still fails."""
    model = build_model(load_vehicle("rigid-with-tank"), "rigid-slosh")
    lm = linearize(model, 5.0)
    assert "sensor." in DEFAULT_OUTPUTS and not any(n.startswith("sensor.") for n in lm.outputs)
    assert {"alpha", "beta", "att_err.z", "omega_b.z", "load.Mz.0"} <= set(lm.outputs)
    with pytest.raises(VehicleError):
        linearize(model, lm.op, outputs=("alpha", "sensor."))


# =============================================================== 6. command line
LINEARIZE_KEYS = {"time", "states", "inputs", "outputs", "eigenvalues"}
EIGEN_KEYS = {"label", "real", "imag", "frequency_hz", "damping_ratio"}
FLUTTER_KEYS = {"time", "boundaries", "requirements"}       # requirements: docs/requirements.md
BOUNDARY_KEYS = {"label", "kind", "speed_mps", "dynamic_pressure_pa", "frequency_hz", "unstable_from_start",
                 "unstable_throughout"}
KINDS = ("flutter", "divergence", "rigid-instability")


def run_cli(capsys, argv):
    capsys.readouterr()
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_cli_linearize_json_and_export(capsys, tmp_path, shared_models):
    out_file = tmp_path / "x.mat"
    out = run_cli(capsys, ["linearize", "--json", "--variant", "rigid-elastic", "--out", str(out_file)])
    assert set(out) == LINEARIZE_KEYS
    assert out["time"] == T_MAXQ
    n = len(out["states"])
    assert out["states"][:3] == ["phi.x", "phi.y", "phi.z"] and "eta.bend_y.1" in out["states"]
    assert out["inputs"] == [f"delta_cmd.{a}" for a in ("pitch", "yaw", "roll")] + [f"wind_gust.{a}" for a in "xyz"]
    assert len(out["eigenvalues"]) == n
    for e in out["eigenvalues"]:
        assert set(e) == EIGEN_KEYS
        lam = complex(e["real"], e["imag"])
        if e["imag"] == 0.0:
            assert e["frequency_hz"] == 0.0 and e["damping_ratio"] == -np.sign(e["real"])
        else:
            assert e["frequency_hz"] == pytest.approx(abs(lam.imag) / (2 * np.pi), rel=1e-12)
            assert e["damping_ratio"] == pytest.approx(-lam.real / abs(lam), rel=1e-12, abs=1e-15)
    real = [e for e in out["eigenvalues"] if e["imag"] == 0.0]
    assert any(e["real"] > 0 and e["damping_ratio"] == -1.0 for e in real)
    # the statically unstable rigid pair (pitch and yaw planes, split by the wind): rigid labels, zeta ~ -1
    aero = [e for e in out["eigenvalues"] if e["real"] > 0.1]
    print("\nunstable rigid roots:", aero)
    assert len(aero) == 2 and all(e["label"] in ("rigid.pitch", "rigid.yaw") and e["damping_ratio"] < -0.999
                                  for e in aero)
    lm = LinearModel.load(out_file)
    assert lm.A.shape == (n, n) and list(lm.states) == out["states"] and list(lm.outputs) == out["outputs"]
    lam_json = np.sort_complex(np.array([complex(e["real"], e["imag"]) for e in out["eigenvalues"]]))
    lam_file = np.sort_complex(np.linalg.eigvals(lm.A))
    assert np.allclose(lam_file, lam_json, rtol=1e-9, atol=1e-9)


def test_cli_flutter_json(capsys, default_vehicle, shared_models):
    out = run_cli(capsys, ["flutter", "--json", "--points", "10", "--variant", "rigid-elastic"])
    assert set(out) == FLUTTER_KEYS
    assert out["time"] == T_MAXQ
    from rocketflex.guidance.trajectory import nominal_trajectory

    traj = nominal_trajectory(default_vehicle)
    k = int(np.argmin(np.abs(traj.times - out["time"])))
    q_per_v2 = float(traj.dynamic_pressure[k] / traj.speed[k] ** 2)
    for b in out["boundaries"]:
        assert set(b) == BOUNDARY_KEYS and b["kind"] in KINDS
        assert b["dynamic_pressure_pa"] == pytest.approx(q_per_v2 * b["speed_mps"] ** 2, rel=1e-6)
        if b["label"].startswith("rigid."):
            assert b["kind"] == "rigid-instability", b
    pitch = [b for b in out["boundaries"] if b["label"] == "rigid.pitch"]
    assert pitch and all(b["kind"] == "rigid-instability" for b in pitch)
    for b in out["boundaries"]:             # an entry at the first point is flagged, not a boundary there
        assert b["unstable_from_start"] == (b["speed_mps"] == 1.0) or not b["unstable_from_start"], b
        assert b["unstable_from_start"] or not b["unstable_throughout"], b
    print("\nflutter boundaries:", *out["boundaries"], sep="\n  ")


def test_cli_sweep_json(capsys, shared_models):
    out = run_cli(capsys, ["sweep", "--param", "speed", "--range", "100", "800", "--points", "5", "--json",
                           "--variant", "rigid-elastic"])
    assert out["parameter"] == "speed" and out["values"] == [100.0, 275.0, 450.0, 625.0, 800.0]
    assert out["time"] == T_MAXQ and out["closed_loop"] is False
    for m in out["modes"]:
        assert len(m["real"]) == len(m["imag"]) == len(m["frequency_hz"]) == len(m["damping_ratio"]) == 5
    for b in out["boundaries"]:
        assert b["kind"] in KINDS and 100.0 <= b["speed"] <= 800.0
        if b["label"].startswith("rigid."):
            assert b["kind"] == "rigid-instability", b
