"""The lean linearisation (rocketflex.analysis.linearize: lean_function, linearize_points; issue 14 item 4).

* it equals the previous linearisation (the eleven block Jacobians of ``linear_function`` and ``assemble``) to
  round-off: A, B, C, D of every variant of the default vehicle at lift-off, max q and burnout, with the
  second-order matrices M, C, K;
* the factorise-once detection: the mass matrix depends structurally on the coordinates, time and data, not on
  the speeds or the inputs (``mass_depends_on``), and numerically so: the entries it reports as independent do
  not change M by a bit, those it reports as dependent do; a speed or stiffness sweep factorises M once, a time
  or fill sweep (another operating point at every value) does not; the sweep's state matrices equal those of the
  previous per-point path to round-off either way;
* the compiled lean Jacobian equals the VM's on the rigid model (the full model takes minutes to compile,
  docs/performance.md; the rest of this file runs on the VM, tests/conftest.py).

Round-off bound: each row of the new matrices within 64 eps of the largest term of that row of the previous
ones (``_term_scales``: Skeel's componentwise bound of the solve, then the magnitudes of the sums' terms). The
row scale, not the matrix scale, because the rows of A span 12 orders of magnitude (attitude kinematics against
the modal accelerations), and a matrix-scaled test would not see an error in the small rows.
"""

from __future__ import annotations

import numpy as np
import pytest

from rocketflex import casadi_tools as ct
from rocketflex.analysis import stability as st
from rocketflex.analysis.linearize import (
    DEFAULT_OUTPUTS,
    accelerations,
    assemble,
    lean_evaluators,
    lean_function,
    linear_function,
    linearize,
    linearize_points,
    mass_depends_on,
    operating_point,
    select_outputs,
)
from rocketflex.eom.model import VARIANTS

EPS = np.finfo(float).eps
ROW_TOL = 64 * EPS


def _row_close(got, want, what, terms=None):
    """|got - want| <= ROW_TOL * (largest |want| of the row, or of the row's terms), row by row (module
    docstring)."""
    got, want = np.asarray(got), np.asarray(want)
    assert got.shape == want.shape, what
    scale = np.max(np.abs(want) if terms is None else terms, axis=-1, keepdims=True)
    err = np.abs(got - want)
    bad = err > ROW_TOL * scale + np.finfo(float).tiny
    worst = float(np.max(err / np.where(scale > 0, scale, 1.0)))
    where = [(int(i), int(j), float(got[i, j]), float(want[i, j]), float(scale[i, 0]))
             for i, j in zip(*np.nonzero(bad), strict=True)]
    assert not bad.any(), f"{what}: {bad.sum()} entries beyond 64 eps of their row, worst {worst:.2e}: {where[:4]}"
    return worst


def _term_scales(blocks):
    """The magnitudes that set the round-off of each entry of (A, B, C, D) from the blocks. The blocks carry
    round-off of their residual row's scale r_i (largest |dR_i/d(z, a, u)|: AD sums terms of that size, and the
    two Functions sum them in different orders; the mass matrix mixes 1e7 and 1e-11 entries, the small ones being
    such residues); through the solve da/dz = -R_a^-1 R_z that is the componentwise bound
    |R_a^-1| r (1 + sum_k |da_k/dz_j|) (Skeel); then |Y_z| + |Y_a| s_z for C = Y_z + Y_a da/dz (an acceleration
    output cancels), and so on."""
    Ra, Rz, Ru, Kz, Ka, Ku, Yz, Ya, Yu = (np.abs(b) for b in blocks[:9])
    inv = np.abs(np.linalg.inv(blocks[0]))
    r = np.max(np.hstack([Ra, Rz, Ru]), axis=1)
    dz, du = (np.abs(np.linalg.solve(blocks[0], blocks[i])) for i in (1, 2))
    sz, su = (d + (inv @ r)[:, None] * (1 + np.sum(d, axis=0))[None, :] for d in (dz, du))    # |da/d.| + bound
    return (np.vstack([Kz + Ka @ sz, sz]), np.vstack([Ku + Ka @ su, su]), Yz + Ya @ sz, Yu + Ya @ su)


def _previous(model, op, outputs):
    """The previous linearisation: the block Jacobians of ``linear_function``, eliminated by ``assemble``."""
    blocks = [np.array(b) for b in linear_function(model, select_outputs(model, outputs))(op.time, op.x, op.a,
                                                                                         op.u, op.p)]
    return assemble(blocks), blocks


@pytest.fixture(scope="module")
def full(default_full):
    """The default vehicle's full model (tests/conftest.py: shared read-only with the other files of the worker)."""
    return default_full


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_lean_linearisation_equals_the_previous_one(default_model, variant):
    """A, B, C, D (default outputs) and M, C, K of every variant at lift-off, max q and burnout: the lean
    linearisation against the previous block Jacobians, row by row within 64 eps (module docstring)."""
    model = default_model(variant)
    worst = 0.0
    for time in (0.0, model.trajectory.time_of_max_q, float(model.trajectory.times[-1])):
        op = operating_point(model, time)
        lm = linearize(model, op, second_order=True)
        (A, B, C, D), blocks = _previous(model, op, DEFAULT_OUTPUTS)
        for name, got, want, terms in zip("ABCD", (lm.A, lm.B, lm.C, lm.D), (A, B, C, D), _term_scales(blocks),
                                          strict=True):
            worst = max(worst, _row_close(got, want, f"{variant} t={time:g} {name}", terms))
        # M, and C and K as the speed and coordinate columns of the previous R_z (the one A was made of; its
        # separate C block, another AD graph of the same derivative, differs from R_z by up to 1e-9 of the row
        # in the rigid model's roll row at burnout, q = 89 Pa: cancellation inside the aerodynamic damping)
        nq = lm.second_order["K"].shape[1]
        for name, want in (("M", blocks[0]), ("C", blocks[1][:, nq:]), ("K", blocks[1][:, :nq])):
            worst = max(worst, _row_close(lm.second_order[name], want, f"{variant} t={time:g} {name}"))
    print(f"\n{variant}: largest row-relative difference {worst:.1e} ({worst / EPS:.1f} eps)")


def test_mass_matrix_dependencies_are_structural_and_true(full):
    """mass_depends_on: M depends on the coordinates (eta) and the data, not on the speeds, the inputs or the time
    itself;
    the entries reported independent leave M unchanged bit for bit, a reported dependency changes it."""
    L = full.layout
    nc = len(L.coords)
    speeds = np.arange(nc, full.n_x)
    assert not mass_depends_on(full, x=speeds)
    assert not mass_depends_on(full, u=np.arange(full.n_u))
    assert not mass_depends_on(full, t=True)         # time enters through the data p(t) only
    eta = np.arange(L.sl_eta.start, L.sl_eta.stop)
    assert mass_depends_on(full, x=eta)
    masses = [i for i, n in enumerate(full.packer.names) if n == "m"]
    k = full.packer.offsets[masses[0]]
    assert mass_depends_on(full, p=[k])
    op = operating_point(full)
    M0 = np.array(full.mass_matrix(op.time, op.x, op.u, op.p)[0])
    x, u = op.x.copy(), op.u + 0.3
    x[speeds] = 3.0 * x[speeds] + 1.0
    np.testing.assert_array_equal(np.array(full.mass_matrix(op.time, x, u, op.p)[0]), M0)
    x = op.x.copy()
    x[eta] += 0.1
    assert np.max(np.abs(np.array(full.mass_matrix(op.time, x, op.u, op.p)[0]) - M0)) > 1e-6 * np.max(np.abs(M0))
    assert np.max(np.abs(np.array(full.mass_matrix(op.time + 20.0, op.x, op.u, full.parameters_at(op.time + 20.0))[0])
                         - M0)) > 1e-6 * np.max(np.abs(M0))


@pytest.mark.parametrize(("parameter", "values", "once"), [
    ("speed", [40.0, 300.0, 900.0], True),
    ("dynamic_pressure", [1e4, 4e4], True),
    ("stiffness_scale", [0.5, 2.0], True),
    ("slosh_damping_scale", [0.5, 3.0], True),
    ("time", [30.0, 70.0], False),
    ("fill", [0.6, 0.3], False),
])
def test_sweep_factorises_the_mass_matrix_once_only_where_it_cannot_change(full, parameter, values, once):
    """A sweep holds one factorised mass matrix exactly where its parameter cannot change M (detected from the
    structure), and its state matrices equal the previous per-point linearisation (accelerations by a solve of
    each point's M, the block Jacobians) row by row within 64 eps."""
    op = operating_point(full)
    pts = st._SweepPoints(full, parameter, op, op.time, None)
    assert (pts.mass is not None) is once
    fn = linear_function(full, select_outputs(full, pts.OUTPUTS))
    for v, A in zip(values, pts.linearise(values), strict=True):
        t, x, u, p, a = pts.point(float(v))
        if a is None:                          # the held condition's data give the accelerations
            a = accelerations(full, t, x, u, op.p)
        blocks = [np.array(b) for b in fn(t, x, a, u, p)]
        _row_close(A, assemble(blocks)[0], f"{parameter} = {v:g}", _term_scales(blocks)[0])


def test_points_broadcast_equals_points_repeated(full):
    """Inputs shared by the points are passed once (map reduce_in); repeating them column by column gives the
    same matrices bit for bit, and so do chunks of any size."""
    op = operating_point(full)
    ev = lean_evaluators(full, select_outputs(full, st._SweepPoints.OUTPUTS))
    nc = len(full.layout.coords)
    X = np.repeat(op.x[:, None], 5, axis=1)
    X[nc, :] *= np.linspace(0.5, 2.0, 5)
    shared = linearize_points(ev, op.time, X, op.u, op.p)
    repeated = linearize_points(ev, np.full(5, op.time), X, np.repeat(op.u[:, None], 5, axis=1),
                                np.repeat(op.p[:, None], 5, axis=1), chunk=2)
    for got, want in zip(shared[:5], repeated[:5], strict=True):
        np.testing.assert_array_equal(got, want)


needs_cc = pytest.mark.skipif(ct.c_compiler() is None, reason="no C compiler")


@needs_cc
def test_compiled_lean_jacobian_equals_the_vm(default_rigid, tmp_path, monkeypatch):
    """The rigid model's lean Jacobian, mass matrix and forces compiled (a private cache) against the VM at two
    flight times: within 4 ulp of the largest entry (the same instructions; tests/test_compiled.py)."""
    monkeypatch.setenv(ct.CACHE_ENV, str(tmp_path))
    model = default_rigid
    idx = select_outputs(model, DEFAULT_OUTPUTS)
    comp, vm = lean_evaluators(model, idx, "compiled"), lean_evaluators(model, idx, "vm")
    assert comp.backend == "compiled" and vm.backend == "vm" and vm.jacobian is lean_function(model, idx)
    for time in (10.0, 70.0):
        op = operating_point(model, time)
        pairs = [(comp.jacobian(op.time, op.x, op.a, op.u, op.p), vm.jacobian(op.time, op.x, op.a, op.u, op.p))]
        pairs += list(zip(comp.mass(op.time, op.x, op.u, op.p), vm.mass(op.time, op.x, op.u, op.p), strict=True))
        pairs.append((comp.forces(op.time, op.x, op.u, op.p), vm.forces(op.time, op.x, op.u, op.p)))
        for got, want in pairs:
            got, want = np.array(got), np.array(want)
            np.testing.assert_allclose(got, want, rtol=0, atol=4 * EPS * max(1.0, float(np.max(np.abs(want)))))
        lc, lv = linearize(model, op, backend="compiled"), linearize(model, op, backend="vm")
        for got, want in zip((lc.A, lc.B, lc.C, lc.D), (lv.A, lv.B, lv.C, lv.D), strict=True):
            _row_close(got, want, f"compiled linearize t={time:g}")
