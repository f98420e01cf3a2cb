"""Tests of the core-beam finite elements, boosters and free-free modes (rocketflex.structure: model, mesh,
elements, assembly, lanczos, freefree, families).

Closed forms are cited in each test's docstring.  References:

* [Blevins] R. D. Blevins, *Formulas for Natural Frequency and Mode Shape*, Van Nostrand Reinhold
  1979 (reprint Krieger 2001): Table 8-1, free-free Euler-Bernoulli beam, ``lambda_i = beta_i L`` roots
  of ``cos(lambda) cosh(lambda) = 1``; uniform free-free bar/shaft ``omega_n = n pi/L sqrt(k/mu)``.
* [Rao] S. S. Rao, *Vibration of Continuous Systems*, Wiley 2007: longitudinal vibration of bars,
  torsional vibration of shafts, transverse vibration of Euler-Bernoulli beams (free end with a
  concentrated mass: shear boundary condition ``EI w''' = -M_t omega^2 w``).
* [Strang-Fix] G. Strang, G. Fix, *An Analysis of the Finite Element Method*, Prentice-Hall 1973,
  Ch. 6: eigenvalue error ``O(h^{2(k+1-m)})`` for elements of degree ``k`` and an operator of order ``2m``:
  ``h^4`` for cubic Hermite beams (k=3, m=2), ``h^2`` for linear bars (k=1, m=1).
* [Przemieniecki] J. S. Przemieniecki, *Theory of Matrix Structural Analysis*, McGraw-Hill 1968,
  Ch. 11: consistent mass and rotary-inertia matrices of the Hermite beam element.

Tolerances: rtol 1e-12 on mass matrices, generalized masses and spring energies compares sums of <= 100 products
(6-point Gauss is exact for the degree-6 integrands): <= 100 u = 1.1e-14 (measured <= 1.1e-15); the frequency
tolerances are the elements' own discretisation errors, derived at the assertions (docs/testing.md).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.optimize import brentq

from rocketflex.structure import (
    FAMILIES,
    AttachmentFE,
    BeamFE,
    PointMassFE,
    RigidBodyFE,
    assemble,
    free_free_modes,
    hermite_element,
    refine_beam,
    refine_nodes,
    shape_functions,
)

BETA_L = np.array([4.730040745, 7.853204624, 10.99560784, 14.13716549, 17.27875966])


def uniform_beam(n_el=40, length=10.0, m=10.0, ei_y=1.0e6, ei_z=2.0e6, gj=5.0e5, ea=1.0e8, ip=0.5,
                 rot=0.0, **kw) -> BeamFE:
    return BeamFE(nodes=np.linspace(0.0, length, n_el + 1), mass_per_length=m, ei_y=ei_y, ei_z=ei_z, gj=gj,
                  ea=ea, rotary_inertia_per_length=rot, polar_inertia_per_length=ip, **kw)


def booster(name="b", az=30.0, cg=5.0, r_off=1.6, att=(2.0, 8.0), radius=0.8, k=(2e6, 3e6, 4e6),
            krot=(1e6, 0.0, 0.0), mass=200.0, inertia=(30.0, 900.0, 950.0)) -> RigidBodyFE:
    a = tuple(AttachmentFE(s, k, radius, krot if i == 0 else (0.0, 0.0, 0.0)) for i, s in enumerate(att))
    return RigidBodyFE(name, mass, inertia, cg, r_off, az, a)


def full_vectors(basis) -> np.ndarray:
    return basis.dof_vectors().T


# --------------------------------------------------------------------------------------------------
# Element level
# --------------------------------------------------------------------------------------------------
def test_element_matrices_match_quadrature_of_shape_functions():
    """Hermite element K, M equal Gauss quadrature of the energies with the interpolation of
    ``shape_functions`` (``K = int EI N''^T N''``, ``M = int m N^T N + r N'^T N'``) [Przemieniecki, Ch. 11]."""
    L, ei, m, r = 1.7, 3.0e5, 12.0, 0.9
    nodes = np.array([0.0, L])
    g, w = np.polynomial.legendre.leggauss(6)
    s = 0.5 * L * (g + 1.0)
    w = 0.5 * L * w
    _, N = shape_functions(nodes, s)
    # x-z plane uses (u_z, th_y) = DOFs (2, 4, 8, 10) with w' = +th_y: exactly the local (w, w') basis.
    idx = [2, 4, 8, 10]
    Nw = N[:, 2, idx]          # w(s)
    Nd = N[:, 4, idx]          # w'(s) = th_y
    h = 1e-5                   # w'' by central difference of the exact cubic's derivative
    _, Np = shape_functions(nodes, np.clip(s + h, 0, L))
    _, Nm = shape_functions(nodes, np.clip(s - h, 0, L))
    Ndd = (Np[:, 4, idx] - Nm[:, 4, idx]) / (2 * h)
    Kq = ei * np.einsum("q,qi,qj->ij", w, Ndd, Ndd)
    Mq = m * np.einsum("q,qi,qj->ij", w, Nw, Nw) + r * np.einsum("q,qi,qj->ij", w, Nd, Nd)
    K, M = hermite_element(L, ei, m, r)
    np.testing.assert_allclose(K, Kq, rtol=1e-7, atol=1e-9 * abs(K).max())
    np.testing.assert_allclose(M, Mq, rtol=1e-12, atol=1e-14 * abs(M).max())


def test_shape_functions_reproduce_cubics_and_sign_convention():
    """Hermite interpolation reproduces any cubic exactly; ``th_y = du_z/ds`` and ``th_z = -du_y/ds``."""
    rng = np.random.default_rng(3)
    nodes = np.array([1.0, 1.4, 2.5])
    cy, cz = rng.normal(size=4), rng.normal(size=4)
    P = np.polynomial.Polynomial
    uy, uz = P(cy), P(cz)
    q = np.zeros((3, 6))
    q[:, 1], q[:, 5] = uy(nodes), -uy.deriv()(nodes)
    q[:, 2], q[:, 4] = uz(nodes), uz.deriv()(nodes)
    s = np.linspace(1.0, 2.5, 37)
    e, N = shape_functions(nodes, s)
    vals = np.einsum("sij,sj->si", N, np.concatenate([q[e], q[e + 1]], axis=1))
    np.testing.assert_allclose(vals[:, 1], uy(s), atol=1e-12)
    np.testing.assert_allclose(vals[:, 2], uz(s), atol=1e-12)
    np.testing.assert_allclose(vals[:, 5], -uy.deriv()(s), atol=1e-11)
    np.testing.assert_allclose(vals[:, 4], uz.deriv()(s), atol=1e-11)
    with pytest.raises(ValueError, match="outside"):
        shape_functions(nodes, [0.5])


# --------------------------------------------------------------------------------------------------
# Rigid-body modes, mass properties, validation
# --------------------------------------------------------------------------------------------------
def _rich_model(n_el=30) -> BeamFE:
    pms = (
        PointMassFE(0.37, 40.0, 55.0, 3.0, 1.0, (0.2, -0.1, 0.3)),   # off-node, offset
        PointMassFE(9.0, 25.0, 25.0),
        PointMassFE(6.123, 0.0, 80.0),                                # axial-only (liquid)
    )
    return uniform_beam(n_el, rot=0.2, point_masses=pms, s_ref=4.0,
                        boosters=(booster("b1", 30.0), booster("b2", 210.0, att=(2.3, 7.7))))


def test_rigid_modes_are_exact_null_vectors_and_mass_properties():
    """``K R = 0`` for the analytic rigid modes (checks the slope signs th_z = du_y/dx, th_y = -du_z/dx and
    the rigid arms), and ``R^T M R`` holds the total masses and first moments computed by hand."""
    beam = _rich_model()
    K, M, info = assemble(beam)
    R = info.rigid_modes
    assert np.abs(K @ R).max() <= 1e-12 * abs(K).max()
    MR = R.T @ (M @ R)
    L = beam.nodes[-1] - beam.nodes[0]
    m_beam = 10.0 * L
    m_b = sum(b.mass for b in beam.boosters)
    m_ax = m_beam + sum(p.mass_axial for p in beam.point_masses) + m_b
    m_lat = m_beam + sum(p.mass_lateral for p in beam.point_masses) + m_b
    np.testing.assert_allclose(np.diag(MR)[:3], [m_ax, m_lat, m_lat], rtol=1e-12)
    # Static moment about the origin: M_yz-coupling of translation y with rotation z = sum m_lat x_cg.
    x_pm = [beam.s_ref - p.station + p.offset[0] for p in beam.point_masses]
    xs = m_beam * (beam.s_ref - 0.5 * L) + sum(p.mass_lateral * x for p, x in zip(beam.point_masses, x_pm,
                                                                                   strict=True))
    xs += sum(b.mass * (beam.s_ref - b.cg_station) for b in beam.boosters)
    assert MR[1, 5] == pytest.approx(xs, rel=1e-12)
    # Dense eigen solution: exactly six near-zero eigenvalues.
    lam = sla.eigh(K.toarray(), M.toarray(), eigvals_only=True, subset_by_index=[0, 7])
    assert np.all(np.abs(lam[:6]) < 1e-8 * lam[6]) and lam[6] > 0


@pytest.mark.parametrize("method", ["dense", "lanczos"])
def test_elastic_modes_m_orthogonal_to_rigid_modes(method):
    """Elastic modes are M-orthogonal to the six rigid modes to 1e-10 (relative), and to each other."""
    beam = _rich_model()
    K, M, info = assemble(beam)
    mb = free_free_modes(beam, 4, method=method)
    X, R = full_vectors(mb), info.rigid_modes
    cross = X.T @ (M @ R)
    nx = np.sqrt(np.einsum("ij,ij->j", X, M @ X))
    nr = np.sqrt(np.einsum("ij,ij->j", R, M @ R))
    assert np.abs(cross / np.outer(nx, nr)).max() < 1e-10
    G = X.T @ (M @ X) / np.outer(nx, nx)
    assert np.abs(G - np.eye(G.shape[0])).max() < 1e-8
    np.testing.assert_allclose(mb.generalized_masses, nx**2, rtol=1e-12)
    # eigen-residual
    lam = mb.omegas**2
    res = np.linalg.norm(K @ X - (M @ X) * lam, axis=0) / np.linalg.norm(K @ X, axis=0)
    assert res.max() < 1e-5


def test_lanczos_and_dense_agree_with_boosters():
    """The two eigen solvers give the same frequencies and shapes (MAC ~ 1)."""
    beam = _rich_model(40)
    a = free_free_modes(beam, 5, method="dense")
    b = free_free_modes(beam, 5, method="lanczos")
    assert [m.label for m in a.modes] == [m.label for m in b.modes]
    np.testing.assert_allclose(a.omegas, b.omegas, rtol=1e-6)
    va, vb = a.dof_vectors(), b.dof_vectors()
    cos = np.einsum("ij,ij->i", va, vb) / np.linalg.norm(va, axis=1) / np.linalg.norm(vb, axis=1)
    np.testing.assert_allclose(cos, 1.0, atol=1e-6)   # same sign rule -> same sign


def test_input_validation():
    with pytest.raises(ValueError, match="one value per element"):
        BeamFE(nodes=np.linspace(0, 1, 5), mass_per_length=np.ones(5), ei_y=1, ei_z=1, gj=1, ea=1,
               rotary_inertia_per_length=0, polar_inertia_per_length=1)
    with pytest.raises(ValueError, match="strictly increasing"):
        uniform_beam().__class__(nodes=np.array([0.0, 2.0, 1.0]), mass_per_length=1, ei_y=1, ei_z=1, gj=1,
                                 ea=1, rotary_inertia_per_length=0, polar_inertia_per_length=1)
    with pytest.raises(ValueError, match="outside"):
        uniform_beam(point_masses=(PointMassFE(11.0, 1.0, 1.0),))
    with pytest.raises(ValueError, match="unknown family"):
        free_free_modes(uniform_beam(8), {"bending": 2})
    with pytest.raises(ValueError, match="no boosters"):
        free_free_modes(uniform_beam(8), {"booster": 2})
    with pytest.raises(ValueError, match="damping"):
        free_free_modes(uniform_beam(8), 1, damping={"bend": 0.01})


# --------------------------------------------------------------------------------------------------
# Uniform free-free beam: accuracy and convergence
# --------------------------------------------------------------------------------------------------
def test_uniform_free_free_beam_frequencies():
    """First five bending frequencies per plane, axial and torsion frequencies within 0.1 %.

    Bending [Blevins, Table 8-1]: ``omega_n = (beta_n L)^2 sqrt(EI/(m L^4))``, ``beta_n L`` = 4.730040745,
    7.853204624, 10.99560784, 14.13716549, 17.27875966.  Axial and torsion [Blevins; Rao]:
    ``omega_n = n pi/L sqrt(EA/m)`` and ``n pi/L sqrt(GJ/I_p)``.  EI_y != EI_z separates the planes (EI_z
    governs u_y, i.e. ``bend_y``).  120 linear elements are needed for 0.1 % on the 5th axial mode
    (error ~ (5 pi/N)^2/24).

    Both tolerances sit on the elements' own (platform-independent) discretisation error, derived: the linear
    consistent-mass bar's (n pi/N)^2/24 = 7.14e-4 for n = 5 (measured 7.14e-4; rtol 1e-3: 1.4x), the Hermite
    beam's (beta h)^4/1440 = 2.98e-7 for the 5th bending mode (measured 2.98e-7; rtol 1e-6: 3.4x)."""
    L, m, ei_y, ei_z, ea, gj, ip = 12.0, 20.0, 3.0e6, 5.0e6, 4.0e8, 2.0e6, 1.5
    beam = uniform_beam(120, L, m, ei_y, ei_z, gj, ea, ip)
    mb = free_free_modes(beam, 5, damping={"bend_y": 0.01, "axial": 0.02})
    n = np.arange(1, 6)
    expected = {
        "bend_y": BETA_L**2 * math.sqrt(ei_z / (m * L**4)),
        "bend_z": BETA_L**2 * math.sqrt(ei_y / (m * L**4)),
        "axial": n * math.pi / L * math.sqrt(ea / m),
        "torsion": n * math.pi / L * math.sqrt(gj / ip),
    }
    for fam, w in expected.items():
        got = mb.omegas[mb.family(fam)]
        assert got.size == 5
        np.testing.assert_allclose(got, w, rtol=1e-3, err_msg=fam)
        assert [mb.modes[j].index for j in mb.family(fam)] == [1, 2, 3, 4, 5]
        for j in mb.family(fam):
            assert mb.modes[j].energy_shares[fam] > 0.999999
    # bending is much more accurate than the bar elements (h^4 vs h^2)
    np.testing.assert_allclose(mb.omegas[mb.family("bend_z")], expected["bend_z"], rtol=1e-6)
    assert mb.modes[mb.family("bend_y")[0]].damping_ratio == 0.01
    assert mb.modes[mb.family("bend_z")[0]].damping_ratio == 0.0
    assert mb.modes[mb.family("axial")[0]].damping_ratio == 0.02


def test_axial_fe_frequencies_equal_discrete_dispersion_relation():
    """On a uniform mesh the linear consistent-mass bar has the exact discrete eigenvalues
    ``lambda_n = (6 EA/(m h^2)) (1 - cos k h)/(2 + cos k h)``, ``k = n pi/L`` (derived here: nodal modes
    ``u_j = cos(k j h)`` satisfy the interior rows ``EA/h (2 - 2 cos kh) = lambda m h/6 (4 + 2 cos kh)`` and,
    by symmetric extension, the free-end rows).  The FE code must match to rounding."""
    N, L, m, ea = 37, 8.0, 3.0, 2.0e7
    beam = uniform_beam(N, L, m, ea=ea, gj=ea, ip=m)
    mb = free_free_modes(beam, {"axial": 6}, method="dense")
    kh = np.arange(1, 7) * math.pi / N
    lam = 6 * ea / (m * (L / N) ** 2) * (1 - np.cos(kh)) / (2 + np.cos(kh))
    np.testing.assert_allclose(mb.omegas[mb.family("axial")], np.sqrt(lam), rtol=1e-9)


def _observed_rate(ns, errs) -> float:
    return -np.polyfit(np.log(ns), np.log(errs), 1)[0]


def test_convergence_rates():
    """Observed convergence of the frequency error: ``~h^4`` for Hermite bending and ``~h^2`` for linear
    bars and shafts [Strang-Fix, Ch. 6], fitted on 8, 16, 32 elements (3rd mode)."""
    L, m, ei, ea, gj, ip = 10.0, 10.0, 1.0e6, 1.0e8, 1.0e7, 2.0
    ns = np.array([8, 16, 32])
    eb, ea_, et = [], [], []
    for N in ns:
        mb = free_free_modes(uniform_beam(N, L, m, ei, 2 * ei, gj, ea, ip), {"bend_z": 3, "axial": 3,
                                                                              "torsion": 3})
        eb.append(mb.omegas[mb.family("bend_z")[2]] / (BETA_L[2] ** 2 * math.sqrt(ei / (m * L**4))) - 1)
        ea_.append(mb.omegas[mb.family("axial")[2]] / (3 * math.pi / L * math.sqrt(ea / m)) - 1)
        et.append(mb.omegas[mb.family("torsion")[2]] / (3 * math.pi / L * math.sqrt(gj / ip)) - 1)
    assert min(eb) > 0 and min(ea_) > 0          # consistent mass: upper bounds
    # fitted rates, +-10 % around the theory's 4 and 2 (measured 3.89, 2.01, 2.01: deterministic, the 3rd bending
    # mode on 8 elements is not yet asymptotic); a wrong element order would give 2 or 0
    p_b, p_a, p_t = _observed_rate(ns, eb), _observed_rate(ns, ea_), _observed_rate(ns, et)
    assert 3.6 < p_b < 4.4, p_b
    assert 1.8 < p_a < 2.2, p_a
    assert 1.8 < p_t < 2.2, p_t


def _free_free_slope_ratio(n: int, L: float) -> float:
    """int phi'^2 ds / int phi^2 ds of the free-free Euler-Bernoulli mode n [1/m^2] (mode shape [Blevins,
    Table 8-1]: cosh + cos - sigma (sinh + sin)), by the trapezoidal rule on 20001 points."""
    bl = BETA_L[n - 1]
    b = bl / L
    sig = (math.cosh(bl) - math.cos(bl)) / (math.sinh(bl) - math.sin(bl))
    x = b * np.linspace(0.0, L, 20001)
    phi = np.cosh(x) + np.cos(x) - sig * (np.sinh(x) + np.sin(x))
    dphi = b * (np.sinh(x) - np.sin(x) - sig * (np.cosh(x) + np.cos(x)))
    return float(np.trapezoid(dphi**2) / np.trapezoid(phi**2))


def test_rotary_inertia_lowers_frequencies_by_rayleigh_correction():
    """Rotary inertia lowers the bending frequencies by the Rayleigh correction ([Rao], Rayleigh beam): the
    Rayleigh quotient with the free-free mode shape gives omega_r^2 = omega^2 / (1 + (r/m) int phi'^2/int phi^2),
    a drop of 1.2e-3, 2.7e-3, 4.6e-3 for the first three modes here. Checked to 1 % on each mode, and monotonic in
    the mode number. The quotient is stationary, so its error is second order in the shape change, O(drop) <= 4.6e-3
    relative to the drop (measured <= 1.5e-4, platform independent: FE and quadrature only).

    (This replaces a band 0.8 .. 2.5 times (1/2) (r/m) beta_n^2, an interior-wavelength estimate whose
    coefficient is 2.2 for the free-free first mode: the measured drop sat 1.14x below the band's top.)"""
    L, m, r = 10.0, 10.0, 0.05
    a = free_free_modes(uniform_beam(40, L, m), {"bend_z": 3})
    b = free_free_modes(uniform_beam(40, L, m, rot=r), {"bend_z": 3})
    drop = 1 - b.omegas / a.omegas
    assert np.all(np.diff(drop) > 0)
    rayleigh = np.array([1 - (1 + r / m * _free_free_slope_ratio(n, L)) ** -0.5 for n in (1, 2, 3)])
    np.testing.assert_allclose(drop, rayleigh, rtol=1e-2)


# --------------------------------------------------------------------------------------------------
# Degenerate pairs, normalisation
# --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("method", ["dense", "lanczos"])
def test_degenerate_pairs_rotated_into_planes(method):
    """EI_y = EI_z: each bending frequency is double; after the rotation each mode has its plane share
    > 0.999 and every pair contains one ``bend_y`` and one ``bend_z`` mode (x-y first)."""
    beam = uniform_beam(60 if method == "lanczos" else 30, ei_y=2e6, ei_z=2e6)
    mb = free_free_modes(beam, {"bend_y": 4, "bend_z": 4}, method=method)
    ys, zs = mb.family("bend_y"), mb.family("bend_z")
    assert len(ys) == len(zs) == 4
    for jy, jz in zip(ys, zs, strict=True):
        # the members of a pair are split only by the eigensolver's rounding, ~ u lambda_max/lambda_j (measured
        # <= 8.7e-11 here, 1.8e-14 with generic BLAS kernels; docs/testing.md): 1e-9 is 11x the worst
        assert abs(mb.modes[jy].omega / mb.modes[jz].omega - 1) < 1e-9
        assert jy < jz                                      # x-y member first within the pair
        assert mb.modes[jy].energy_shares["bend_y"] > 0.999
        assert mb.modes[jz].energy_shares["bend_z"] > 0.999
        assert np.abs(mb.shapes[jy][:, [2, 4]]).max() < 1e-3
        assert np.abs(mb.shapes[jz][:, [1, 5]]).max() < 1e-3


def test_normalisation_and_sign_rule():
    """Largest core translation amplitude = 1 m (torsion: max |th_x| = 1 rad), positive largest component at
    the most forward node with non-negligible motion, generalized mass = phi^T M phi."""
    beam = _rich_model()
    K, M, info = assemble(beam)
    mb = free_free_modes(beam, 3)
    for j, mode in enumerate(mb.modes):
        sh = mb.shapes[j]
        if mode.family == "torsion":
            assert np.abs(sh[:, 3]).max() == pytest.approx(1.0)
            i = np.argmax(np.abs(sh[:, 3]) >= 1e-2)
            assert sh[i, 3] > 0
        else:
            amp = np.linalg.norm(sh[:, :3], axis=1)
            assert amp.max() == pytest.approx(1.0)
            i = np.argmax(amp >= 1e-2)
            assert sh[i, np.argmax(np.abs(sh[i, :3]))] > 0
        v = mb.dof_vectors()[j]
        assert mode.generalized_mass == pytest.approx(v @ (M @ v), rel=1e-12)
        assert sum(mode.energy_shares.values()) == pytest.approx(1.0)
        assert mode.family == max(mode.energy_shares, key=mode.energy_shares.get)
        assert set(mode.energy_shares) == set(FAMILIES)


# --------------------------------------------------------------------------------------------------
# Tip mass: transcendental frequency equation
# --------------------------------------------------------------------------------------------------
def _tip_mass_roots(mu: float, n: int) -> np.ndarray:
    """Roots ``lambda = beta L`` of the free-free beam with a tip mass ``M_t = mu m L`` at x = L.

    ``w = A cos bx + B sin bx + C cosh bx + D sinh bx``, ``EI w'''' = m omega^2 w``, ``b^4 = m omega^2/EI``;
    BCs [Rao, transverse vibration of beams, end with concentrated mass]: ``w''(0) = w'''(0) = 0``,
    ``w''(L) = 0``, ``EI w'''(L) = -M_t omega^2 w(L)`` i.e. ``w'''(L) = -mu L b^4 w(L)``.  Dividing the rows
    by ``b^2``, ``b^3`` gives the determinant below (``mu = 0`` reduces to ``cos l cosh l = 1``).
    """
    def det(lam):
        c, s, ch, sh = math.cos(lam), math.sin(lam), math.cosh(lam), math.sinh(lam)
        A = np.array([
            [-1.0, 0.0, 1.0, 0.0],
            [0.0, -1.0, 0.0, 1.0],
            [-c, -s, ch, sh],
            [s + mu * lam * c, -c + mu * lam * s, sh + mu * lam * ch, ch + mu * lam * sh],
        ])
        return np.linalg.det(A) / ch**2

    grid = np.linspace(0.5, 25.0, 4000)
    vals = [det(x) for x in grid]
    roots = [brentq(det, a, b, xtol=1e-14) for a, b, fa, fb in zip(grid[:-1], grid[1:], vals[:-1], vals[1:],
                                                                    strict=True) if fa * fb < 0]
    return np.array(roots[:n])


def test_tip_mass_matches_frequency_equation():
    """Free-free beam with an aft tip mass (mu = M_t/(m L) = 0.5): the first four bending frequencies match
    the roots of the frequency equation (solved independently with brentq) within 0.05 %."""
    L, m, ei, mu = 10.0, 10.0, 1.0e6, 0.5
    assert np.allclose(_tip_mass_roots(0.0, 3), BETA_L[:3], rtol=1e-8)   # sanity: Blevins values
    lam = _tip_mass_roots(mu, 4)
    beam = uniform_beam(60, L, m, ei, ei * 1.7, point_masses=(PointMassFE(L, mu * m * L, mu * m * L),))
    mb = free_free_modes(beam, {"bend_z": 4})
    np.testing.assert_allclose(mb.omegas, lam**2 * math.sqrt(ei / (m * L**4)), rtol=5e-4)
    # The tip mass must matter: the answer differs from the bare-beam values by > 5 %.
    assert np.all(np.abs(lam / BETA_L[:4] - 1) > 0.05)


def test_off_node_point_mass_is_consistent_with_refined_mesh():
    """A point mass between nodes (shape-function distribution) gives the same rigid-body mass matrix as
    the refined mesh with a node at its station, and frequencies converging to it."""
    pm = (PointMassFE(4.321, 60.0, 60.0, 2.0, 0.0),)
    coarse = uniform_beam(30, point_masses=pm)
    fine = refine_beam(coarse)
    assert np.any(np.isclose(fine.nodes, 4.321, rtol=0, atol=1e-12))
    assert fine.nodes.size == coarse.nodes.size + 1
    np.testing.assert_array_equal(fine.mass_per_length, coarse.mass_per_length[0])
    for b in (coarse, fine):
        _, M, info = assemble(b)
        R = info.rigid_modes
        if b is coarse:
            MR0 = R.T @ M @ R
        else:
            np.testing.assert_allclose(R.T @ M @ R, MR0, rtol=1e-12, atol=1e-9)
    wa = free_free_modes(coarse, {"bend_y": 3}).omegas
    wb = free_free_modes(fine, {"bend_y": 3}).omegas
    # the two meshes' discretisation difference (deterministic; measured 2.0e-5): 2e-4 is 10x that; the same point
    # mass lumped at either neighbouring node moves the three frequencies by 2 .. 6 %
    np.testing.assert_allclose(wa, wb, rtol=2e-4)


def test_refine_nodes():
    out = refine_nodes([0.0, 1.0, 3.0], [0.5, 1.0 + 1e-12, 2.2], max_length=0.5)
    assert np.all(np.diff(out) <= 0.5 + 1e-12) and np.all(np.diff(out) > 0)
    for s in (0.0, 0.5, 1.0, 2.2, 3.0):
        assert np.min(np.abs(out - s)) < 1e-15
    with pytest.raises(ValueError):
        refine_nodes([0.0, 1.0], [2.0])


# --------------------------------------------------------------------------------------------------
# Boosters
# --------------------------------------------------------------------------------------------------
def _stiff_core(n_el=10, L=10.0, m=100.0, boosters=()) -> BeamFE:
    return uniform_beam(n_el, L, m, ei_y=1e12, ei_z=1e12, gj=1e12, ea=1e12, ip=20.0, rot=5.0,
                        boosters=boosters)


def test_booster_bounce_matches_two_body_closed_form():
    """Very stiff core + one coaxial booster (attachment radius 0, booster on the axis): the axial bounce is
    the two-mass spring, ``omega^2 = k (1/m_c + 1/m_b)`` with ``k`` the sum of the axial springs, and the roll
    mode is ``omega^2 = k_t (1/J_c + 1/J_b)`` (reduced mass / inertia of two bodies joined by a spring)."""
    L, m = 10.0, 100.0
    ka, kt = 4.0e6, 3.0e5
    b = RigidBodyFE("b", 500.0, (40.0, 900.0, 900.0), 5.0, 0.0, 0.0,
                    (AttachmentFE(2.0, (ka / 2, 1e7, 1e7), 0.0, (kt, 0.0, 0.0)),
                     AttachmentFE(8.0, (ka / 2, 1e7, 1e7), 0.0)))
    beam = _stiff_core(L=L, m=m, boosters=(b,))
    mb = free_free_modes(beam, {"booster": 4})
    m_c, J_c = m * L, 20.0 * L
    w_axial = math.sqrt(ka * (1 / m_c + 1 / b.mass))
    w_roll = math.sqrt(kt * (1 / J_c + 1 / b.inertia[0]))
    got = mb.omegas
    for w in (w_axial, w_roll):
        assert np.min(np.abs(got / w - 1)) < 1e-4, (w, got)
    j = int(np.argmin(np.abs(got / w_axial - 1)))
    assert mb.booster_shapes[j, 0, 0] * mb.shapes[j, 0, 0] < 0          # bodies move in opposition
    assert abs(mb.booster_shapes[j, 0, 0] / mb.shapes[j, 0, 0]) == pytest.approx(m_c / b.mass, rel=1e-4)


def _independent_two_body(beam: BeamFE, b: RigidBodyFE) -> np.ndarray:
    """Independent 12-DOF model: rigid core (from the beam data) + rigid booster, springs at the
    attachments written with explicit cross products about the two CGs."""
    L = beam.nodes[-1] - beam.nodes[0]
    m = float(beam.mass_per_length[0]) * L
    s_c = 0.5 * (beam.nodes[0] + beam.nodes[-1])
    I_lat = m * L**2 / 12 + float(beam.rotary_inertia_per_length[0]) * L
    I_ax = float(beam.polar_inertia_per_length[0]) * L
    phi = math.radians(b.azimuth_deg)
    er, et = np.array([0, math.cos(phi), math.sin(phi)]), np.array([0, -math.sin(phi), math.cos(phi)])
    ex = np.array([1.0, 0, 0])
    p_c = np.array([beam.s_ref - s_c, 0, 0])
    p_b = np.array([beam.s_ref - b.cg_station, 0, 0]) + b.radial_offset * er
    Mm = np.diag([m, m, m, I_ax, I_lat, I_lat, b.mass, b.mass, b.mass, *b.inertia])
    Kk = np.zeros((12, 12))
    for a in b.attachments:
        P = np.array([beam.s_ref - a.station, 0, 0]) + a.radius * er
        for k, e in zip(a.stiffness, (ex, er, et), strict=True):
            # d.e = e.(u_b + th_b x (P - p_b)) - e.(u_c + th_c x (P - p_c)); e.(th x r) = th.(r x e)
            row = np.concatenate([-e, -np.cross(P - p_c, e), e, np.cross(P - p_b, e)])
            Kk += k * np.outer(row, row)
        for k, e in zip(a.rotational_stiffness, (ex, er, et), strict=True):
            row = np.concatenate([np.zeros(3), -e, np.zeros(3), e])
            Kk += k * np.outer(row, row)
    lam = sla.eigh(Kk, Mm, eigvals_only=True)
    return np.sqrt(np.clip(lam[6:], 0, None))


@pytest.mark.parametrize("az", [0.0, 37.0, 250.0])
def test_booster_rigid_arms_match_independent_two_body_model(az):
    """Realistic geometry (booster axis at 1.6 m, attachments at the 0.8 m core radius): with a very stiff
    core the six booster modes equal those of an independent rigid two-body model (cross-product
    kinematics), which validates the rigid-arm coupling of core torsion/bending to booster
    tangential/axial motion."""
    b = booster(az=az, k=(2e6, 3e6, 4e6), krot=(1e6, 0.0, 0.0))
    beam = dataclasses.replace(_stiff_core(n_el=10), boosters=(b,), s_ref=3.0)
    ref = _independent_two_body(beam, b)
    mb = free_free_modes(beam, {"booster": 5, "torsion": 2, "axial": 1, "bend_y": 2, "bend_z": 2})
    low = np.sort(mb.omegas)[:6]          # any family label (some are torsion/bending dominated)
    assert np.sort(mb.omegas)[6] > 20 * low[-1]
    np.testing.assert_allclose(low, ref, rtol=2e-4)


def test_attachment_spring_energy_by_hand():
    """Prescribed motions: core twist th_x at an attachment node stretches the tangential spring by
    ``a th_x``; a core rotation th_z stretches the axial spring by ``-a cos(phi) th_z``; a booster
    translation along e_r stretches the radial spring; a booster rotation about its own axis moves the
    attachment point tangentially by ``(a - R) th_x``.  ``q^T K q - q^T K_beam q = sum k d^2``."""
    phi = 40.0
    k = (2e6, 3e6, 4e6)
    a_r, R = 0.8, 1.6
    b = booster(az=phi, k=k, krot=(0.0, 0.0, 0.0), att=(2.0,), radius=a_r, r_off=R)
    bare = uniform_beam(10)
    K, _, info = assemble(dataclasses.replace(bare, boosters=(b,)))
    K0, _, _ = assemble(bare)
    n0 = K0.shape[0]
    node = int(np.argmin(np.abs(bare.nodes - 2.0)))
    c, s = math.cos(math.radians(phi)), math.sin(math.radians(phi))
    th = 1e-3

    def spring_energy(q):
        return q @ K @ q - q[:n0] @ K0 @ q[:n0]

    q = np.zeros(info.n_dof)
    q[info.core_dof(node, 3)] = th
    assert spring_energy(q) == pytest.approx(k[2] * (a_r * th) ** 2, rel=1e-12)
    q = np.zeros(info.n_dof)
    q[info.core_dof(node, 5)] = th
    assert spring_energy(q) == pytest.approx(k[0] * (a_r * c * th) ** 2, rel=1e-12)
    q = np.zeros(info.n_dof)
    q[info.core_dof(node, 4)] = th      # th_y: th x a e_r = a (sin(phi) th_y) e_x
    assert spring_energy(q) == pytest.approx(k[0] * (a_r * s * th) ** 2, rel=1e-12)
    q = np.zeros(info.n_dof)
    q[info.booster_dof(0, 1)], q[info.booster_dof(0, 2)] = 1e-3 * c, 1e-3 * s
    assert spring_energy(q) == pytest.approx(k[1] * 1e-6, rel=1e-12)
    q = np.zeros(info.n_dof)
    q[info.booster_dof(0, 3)] = th
    assert spring_energy(q) == pytest.approx(k[2] * ((a_r - R) * th) ** 2, rel=1e-12)


@pytest.mark.parametrize("method", ["dense", "lanczos"])
def test_booster_mechanism_detection(method):
    """Two attachments with translational springs only leave a rotation about the line through them."""
    b = booster(krot=(0.0, 0.0, 0.0))
    beam = dataclasses.replace(uniform_beam(20 if method == "dense" else 70), boosters=(b,))
    _, _, info = assemble(beam)
    assert info.mechanisms == (("b", 1),)
    with pytest.raises(ValueError, match="mechanism"):
        free_free_modes(beam, 2)
    mb = free_free_modes(beam, {"bend_y": 2, "bend_z": 2}, mechanisms="drop", method=method)
    assert mb.omegas.min() > 1.0
    K, M, info = assemble(beam)
    X = full_vectors(mb)
    lam = mb.omegas**2
    # relative eigen-residual, measured on two stacks: dense 2.3e-10 / 3.4e-10 (the backward-error level
    # u (|K| + lam |M|) |x| / |K x| = 4.7e-12, times ~100), Lanczos 4.9e-7 / 1.5e-6 (its convergence test is on the
    # preconditioned residual, tol 1e-8, and the elastic vectors are then made M-orthogonal to the Ritz mechanism
    # vector): 1e-5 is 6.7x the worst; a wrong eigenpair has a residual of O(1)
    assert (np.linalg.norm(K @ X - (M @ X) * lam, axis=0) / np.linalg.norm(K @ X, axis=0)).max() < 1e-5
    b3 = dataclasses.replace(b, attachments=b.attachments + (AttachmentFE(5.0, (0.0, 0.0, 1e6), 0.8),))
    _, _, info3 = assemble(dataclasses.replace(beam, boosters=(b3,)))
    assert info3.mechanisms == (("b", 1),)      # third point on the same line: still a mechanism
    b4 = dataclasses.replace(b, attachments=b.attachments + (AttachmentFE(5.0, (0.0, 0.0, 1e6), 0.5),))
    _, _, info4 = assemble(dataclasses.replace(beam, boosters=(b4,)))
    assert info4.mechanisms == ()


def test_symmetric_boosters_give_rotatable_pairs():
    """Four boosters at 45 deg + k 90 deg keep the y/z symmetry: bending-like pairs are degenerate and are
    rotated into the planes (cross-plane share ~ 0)."""
    bs = tuple(booster(f"b{i}", 45.0 + 90.0 * i, inertia=(30.0, 900.0, 900.0)) for i in range(4))
    beam = dataclasses.replace(uniform_beam(40, ei_y=2e6, ei_z=2e6), boosters=bs)
    mb = free_free_modes(beam, 4)
    for j, mode in enumerate(mb.modes):
        sh = mode.energy_shares
        if sh["bend_y"] > 1e-3:
            assert sh["bend_z"] < 1e-8, (j, mode)
    assert len(mb.family("bend_y")) == len(mb.family("bend_z")) == 4
    np.testing.assert_allclose(mb.frequencies_hz("bend_y"), mb.frequencies_hz("bend_z"), rtol=1e-8)


def test_keep_computed_and_cover_frequency():
    """``keep='computed'`` returns at least the requested modes and everything up to ``cover_hz``."""
    beam = uniform_beam(60)
    req = free_free_modes(beam, {"bend_y": 2})
    pool = free_free_modes(beam, {"bend_y": 2}, keep="computed", cover_hz=3.0 * req.frequencies_hz().max())
    assert pool.n_modes > req.n_modes
    np.testing.assert_allclose(pool.frequencies_hz("bend_y")[:2], req.frequencies_hz("bend_y"), rtol=1e-9)
    assert pool.frequencies_hz().max() >= 3.0 * req.frequencies_hz().max()
    assert np.all(np.diff(pool.omegas) >= -1e-9 * pool.omegas[1:])
