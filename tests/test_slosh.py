"""Tests of rocketflex.slosh.analogs against independent closed forms, series identities and hand values.

Notation: R radius, h fill height, xi_n roots of J1', q_n = xi_n h / R, m liquid mass. The reference
values below are recomputed here from the formulas (roots found by brentq on scipy's jvp, not by the
module), so an error in the module's algebra or in its root finder makes these tests fail.

Tolerances: rel 1e-12 .. 1e-15 on the closed forms are a few rounded operations per value (tanh, a quotient)
with at most 10x cancellation (h - 2R/xi tanh(q/2) in a shallow tank): <= 50 u = 5.5e-15 (measured <= 4.4e-15);
the published-form and series checks are reasoned at their assertions (docs/testing.md).
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate, optimize, special

from rocketflex.slosh.analogs import SloshModel, bessel_roots, cylinder_slosh, smooth_wall_damping

FILLS = (0.3, 1.0, 2.0, 4.0)  # h/R


def _roots_by_brentq(n):
    """Roots of J1' bracketed between the McMahon-spaced points (s - 1/4) pi +- 1.2."""
    f = lambda x: special.jvp(1, x, 1)  # noqa: E731
    return np.array([optimize.brentq(f, max(0.5, (s - 0.25) * np.pi - 1.2), (s - 0.25) * np.pi + 0.6,
                                     xtol=1e-15) for s in range(1, n + 1)])


def _impulsive_series(h_over_r, terms=400_000):
    """Exact impulsive (high-frequency) response from the vertical cosine / modified-Bessel expansion.

    The impulsive potential (zero pressure on the free surface z = h, rigid walls) is expanded in
    cos(lam z) I1(lam r) cos(psi), lam_k = (2k - 1) pi / (2h): an expansion independent of the
    J1(xi_n r/R) sloshing-mode series used by the module. Returns, for R = 1 and per unit liquid
    mass: impulsive mass m_imp/m, its moment about the bottom (m h0)_imp/m under lateral
    translation, and the pitch inertia about the bottom centre I_imp/m.
    """
    h = h_over_r
    k = np.arange(1, terms + 1)
    lam = (2 * k - 1) * np.pi / (2 * h)
    s = (-1.0) ** (k + 1)  # sin(lam h)
    i1, i2 = special.ive(1, lam), special.ive(2, lam)
    i1p = special.ive(0, lam) - i1 / lam  # I1'(lam), same exponential scaling
    z_moment = h * s / lam - 1 / lam**2  # int_0^h z cos(lam z) dz
    a = 2 * s / (lam**2 * h)  # translation: d/dr = 1 on the wall
    mass = np.sum(a * (i1 / i1p) * s / lam)
    moment = np.sum(a * ((i1 / i1p) * z_moment + (i2 / i1p) / lam))
    g = (2 * s / lam - 4 / (h * lam**2)) / lam  # pitch: F = r (h - z) + sum g I1 cos
    inertia = h**3 / 6 + h / 4 + np.sum(g * ((i1 / i1p) * z_moment + (i2 / i1p) / lam))
    m = np.pi * h
    return np.pi * mass / m, np.pi * moment / m, np.pi * inertia / m


def test_bessel_roots_tabulated():
    """Abramowitz & Stegun Table 9.5, zeros j'_{1,s} of J1' (printed to 6 decimals: <= 5e-7, measured 3.7e-7;
    atol 1e-6 is 2x the rounding). rtol 1e-13 against brentq (xtol 1e-15) on roots <= 125: 8e-16 relative."""
    np.testing.assert_allclose(bessel_roots(5), [1.841184, 5.331443, 8.536316, 11.706005, 14.863589],
                               atol=1e-6)
    roots = bessel_roots(3000)
    assert np.max(np.abs(special.jvp(1, roots, 1))) < 1e-12 and np.all(np.diff(roots) > 3.0)
    np.testing.assert_allclose(bessel_roots(40), _roots_by_brentq(40), rtol=1e-13)


@pytest.mark.parametrize("h_over_r", FILLS)
@pytest.mark.parametrize("kind", ["spring-mass", "pendulum"])
def test_closed_forms(h_over_r, kind):
    R, rho, a = 1.7, 1140.0, 23.0
    h = h_over_r * R
    model = cylinder_slosh(R, h, rho, a, n_modes=4, kind=kind)
    xi = _roots_by_brentq(4)
    q = xi * h / R
    m = rho * np.pi * R**2 * h
    assert model.liquid_mass == pytest.approx(m, rel=1e-14)
    np.testing.assert_allclose(model.frequencies**2, a * xi / R * np.tanh(q), rtol=1e-12)
    np.testing.assert_allclose(model.slosh_masses, m * 2 * R * np.tanh(q) / (xi * (xi**2 - 1) * h),
                               rtol=1e-12)
    np.testing.assert_allclose(model.slosh_heights, h - 2 * R / xi * np.tanh(q / 2), rtol=1e-12)
    np.testing.assert_allclose(model.pendulum_lengths, R / (xi * np.tanh(q)), rtol=1e-12)
    # hinge from the wall + bottom pressure moment of mode n, in its own form: h - (1 - 2/cosh q)/(k tanh q)
    hinge = h - (1 - 2 / np.cosh(q)) / (xi / R * np.tanh(q))
    np.testing.assert_allclose(model.hinge_heights, hinge, rtol=1e-12)
    np.testing.assert_allclose(model.spring_stiffness_per_accel * a,
                               model.slosh_masses * model.frequencies**2, rtol=1e-12)
    np.testing.assert_allclose(model.frequencies_hz, model.frequencies / (2 * np.pi), rtol=1e-15)


def test_published_rounded_forms():
    """NASA SP-8009 (1968) / Dodge (2000) first-mode forms with rounded constants, d = 2R:
    m1/m = (d / 4.4 h) tanh(3.68 h/d) and omega1^2 = (3.68 a / d) tanh(3.68 h/d). At h/R = 2 they
    give m1/m = 0.2270 and omega1^2 R / a = 1.838; agreement to the rounding (1e-3) is expected.
    Deep-tank limit: L1 -> R / 1.841 = 0.5431 R.

    Derived tolerances: 0.2270 is printed to 4 decimals (abs 5e-5 is its rounding; measured 3.3e-5); 3.68 rounds
    2 j'_11 = 3.68237, so omega1^2 is off by 6.4e-4 (measured 6.5e-4, rel 1e-3: 1.5x); 0.5431 to 4 decimals (abs 1e-4:
    2x; measured 2.9e-5)."""
    R, a = 1.0, 9.80665
    d, h = 2 * R, 2 * R
    model = cylinder_slosh(R, h, 1000.0, a)
    assert model.slosh_masses[0] / model.liquid_mass == pytest.approx(d / (4.4 * h) * np.tanh(3.68 * h / d),
                                                                      rel=1e-3)
    assert model.slosh_masses[0] / model.liquid_mass == pytest.approx(0.2270, abs=5e-5)
    assert model.frequencies[0] ** 2 == pytest.approx(3.68 * a / d * np.tanh(3.68 * h / d), rel=1e-3)
    assert cylinder_slosh(R, 20 * R, 1000.0, a).pendulum_lengths[0] == pytest.approx(0.5431 * R, abs=1e-4)


def test_pendulum_and_spring_mass_agree_and_scale_with_accel():
    kw = dict(radius=2.1, fill_height=3.0, density=70.8, n_modes=3)
    spring = cylinder_slosh(axial_accel=12.0, kind="spring-mass", **kw)
    pend = cylinder_slosh(axial_accel=12.0, kind="pendulum", **kw)
    for name in ("frequencies", "slosh_masses", "slosh_heights", "hinge_heights", "pendulum_lengths"):
        np.testing.assert_array_equal(getattr(spring, name), getattr(pend, name))
    assert (spring.fixed_mass, spring.fixed_height, spring.fixed_inertia) == (
        pend.fixed_mass, pend.fixed_height, pend.fixed_inertia)
    np.testing.assert_allclose(pend.pendulum_lengths, 12.0 / pend.frequencies**2, rtol=1e-13)
    np.testing.assert_allclose(pend.hinge_heights - pend.pendulum_lengths, pend.slosh_heights, rtol=1e-13)
    fast = cylinder_slosh(axial_accel=48.0, kind="pendulum", **kw)
    np.testing.assert_allclose(fast.frequencies, 2 * pend.frequencies, rtol=1e-13)
    np.testing.assert_allclose(fast.pendulum_lengths, pend.pendulum_lengths, rtol=1e-13)
    np.testing.assert_allclose(fast.spring_stiffness_per_accel, pend.spring_stiffness_per_accel, rtol=1e-13)
    zero_g = cylinder_slosh(axial_accel=0.0, **kw)
    assert np.all(zero_g.frequencies == 0.0)
    np.testing.assert_allclose(zero_g.spring_stiffness_per_accel, pend.spring_stiffness_per_accel, rtol=1e-13)
    np.testing.assert_allclose(zero_g.pendulum_lengths, pend.pendulum_lengths, rtol=1e-13)


@pytest.mark.parametrize("kind", ["spring-mass", "pendulum"])
@pytest.mark.parametrize("n_modes", [1, 3, 20])
@pytest.mark.parametrize("h_over_r", (0.02,) + FILLS + (12.0,))
def test_mass_and_centre_of_mass_conserved(kind, n_modes, h_over_r):
    model = cylinder_slosh(0.8, 0.8 * h_over_r, 423.0, 30.0, n_modes=n_modes, kind=kind)
    m, h = model.liquid_mass, model.fill_height
    total = model.fixed_mass + model.slosh_masses.sum()
    first = model.fixed_mass * model.fixed_height + model.slosh_masses @ model.slosh_heights
    assert total == pytest.approx(m, rel=1e-12)
    assert first == pytest.approx(m * h / 2, rel=1e-12)
    assert model.fixed_mass > 0 and 0 < model.fixed_inertia < m * (0.8**2 / 4 + h**2 / 12)


def test_series_identities():
    """Identities of the J1 (Dini) expansion r = sum b_n J1(xi_n r/R), b_n = 2R / ((xi_n^2-1) J1(xi_n)):

    * at the wall r = R:       sum 2/(xi_n^2 - 1) = 1          (shallow limit: sum m_n -> m)
    * Parseval, int r^3 dr:    sum 1/(xi_n^2 (xi_n^2 - 1)) = 1/8 (equivalently sum m_n L_n = m R^2/(4h),
      which makes the hinge-moment balance m0 h0 + sum m_n H_n = m (h/2 + R^2/(4h)) the same as
      centre-of-mass conservation m0 h0 + sum m_n h_n = m h/2).
    The first converges like 1/N: with xi_n ~ (n - 1/4) pi, 1 - S_N ~ 2 / (pi^2 (N + 1/4)).
    """
    xi = bessel_roots(20_000)
    s1 = np.sum(2 / (xi**2 - 1))
    assert 1 - s1 == pytest.approx(2 / (np.pi**2 * (20_000 + 0.25)), rel=1e-3)
    assert np.sum(1 / (xi**2 * (xi**2 - 1))) == pytest.approx(1 / 8, rel=1e-13)
    for h_over_r in FILLS:
        model = cylinder_slosh(1.0, h_over_r, 1.0, 9.0, n_modes=20_000)
        masses, h = model.slosh_masses, model.fill_height
        hinge_balance = model.fixed_mass * model.fixed_height + masses @ model.hinge_heights
        assert hinge_balance == pytest.approx(model.liquid_mass * (h / 2 + 1 / (4 * h)), rel=1e-7)


def test_shallow_limit_all_liquid_sloshes():
    """h/R = 0.02, 50 modes. Exact fixed mass from the impulsive cosine series tends to
    m0/m = 2 (h/R) sum_k 1/mu_k^3 = 14 zeta(3)/pi^3 (h/R) = 0.5428 h/R (I1/I1' -> 1), i.e. 1.09 %;
    the 50-mode truncation adds about (R/h)/(pi^3 N^2) = 6e-4. So sum m_n/m = 0.9885 +- 0.0005."""
    model = cylinder_slosh(1.0, 0.02, 1000.0, 9.81, n_modes=50)
    deficit = 1 - model.slosh_masses.sum() / model.liquid_mass
    assert deficit == pytest.approx(14 * special.zeta(3) / np.pi**3 * 0.02 + 6e-4, abs=5e-4)
    thinner = cylinder_slosh(1.0, 0.005, 1000.0, 9.81, n_modes=200)
    # the same two terms give 2.87e-3 here (measured 2.88e-3) against deficit/3 = 3.85e-3: the deficit falls with h/R
    assert 1 - thinner.slosh_masses.sum() / thinner.liquid_mass < deficit / 3


@pytest.mark.parametrize("h_over_r", FILLS)
def test_exact_moment_identity(h_over_r):
    """With (nearly) all modes the analog reproduces the exact impulsive force, moment and pitch inertia
    computed from the independent cosine/modified-Bessel expansion (see _impulsive_series):
    m0 = m_imp, m0 h0 = (m h0)_imp (translation moment about the bottom), I0 + m0 h0^2 = I_imp
    (pitch about the bottom). The modes beyond N are frozen at h_n; their share is
    ~ (R/h)/(pi^3 N^2) = 1e-8 of m at N = 3000 (3.6e-8 at h/R = 0.3: abs 1e-7 is 2.8x that derived bound; measured
    <= 1.4e-8)."""
    model = cylinder_slosh(1.0, h_over_r, 1.0, 9.81, n_modes=3000)
    m = model.liquid_mass
    m_imp, moment_imp, inertia_imp = _impulsive_series(h_over_r)
    assert model.fixed_mass / m == pytest.approx(m_imp, abs=1e-7)
    assert model.fixed_mass * model.fixed_height / m == pytest.approx(moment_imp, abs=1e-7)
    pitch = model.fixed_inertia + model.fixed_mass * model.fixed_height**2
    assert pitch / m == pytest.approx(inertia_imp, abs=1e-7)


@pytest.mark.parametrize("h_over_r", FILLS)
def test_frozen_inertia_independent_of_truncation(h_over_r):
    """I0 + m0 l0^2 + sum m_n l_n^2 (about the liquid CG) is the inertia of the analog with all slosh
    masses frozen; it must not depend on n_modes, and is below the solid-body m (R^2/4 + h^2/12)."""
    frozen = []
    for n in (1, 2, 5, 20):
        mdl = cylinder_slosh(0.6, 0.6 * h_over_r, 800.0, 5.0, n_modes=n)
        cg = mdl.fill_height / 2
        frozen.append(mdl.fixed_inertia + mdl.fixed_mass * (mdl.fixed_height - cg) ** 2
                      + mdl.slosh_masses @ (mdl.slosh_heights - cg) ** 2)
    np.testing.assert_allclose(frozen, frozen[0], rtol=1e-12)
    assert frozen[0] < mdl.liquid_mass * (0.6**2 / 4 + mdl.fill_height**2 / 12)


def test_smooth_wall_damping_hand_values():
    """Mikishev-Dorozhkin / Dodge (2000) eq. 3.5, by hand. R = 0.5 m, a = 9.81 m/s^2, nu = 1.0e-6 m^2/s
    (water): sqrt(a R^3) = sqrt(1.22625) = 1.107362; sqrt(nu / 1.107362) = 9.502880e-4;
    0.79 x 9.502880e-4 = 7.507275e-4 (deep tank, depth factor 1 + O(e^-18)).
    h = 0.5 m (h/R = 1): sinh 1.84 = 3.068860, 0.318/3.068860 = 0.103622, (1 - h/R) = 0
    -> factor 1.103622 -> zeta = 8.285191e-4.
    h = 0.25 m (h/R = 0.5): sinh 0.92 = 1.055386, cosh 0.92 = 1.453905; 0.318/1.055386 = 0.301312;
    1 + 0.5/1.453905 = 1.343902 -> factor 1 + 0.301312 x 1.343902 = 1.404933 -> zeta = 1.054722e-3.
    """
    assert smooth_wall_damping(0.5, 5.0, 9.81, 1.0e-6) == pytest.approx(7.507275e-4, rel=1e-6)
    assert smooth_wall_damping(0.5, 0.5, 9.81, 1.0e-6) == pytest.approx(8.285191e-4, rel=1e-6)
    assert smooth_wall_damping(0.5, 0.25, 9.81, 1.0e-6) == pytest.approx(1.054722e-3, rel=1e-6)
    # scaling: zeta ~ nu^(1/2) a^(-1/4) R^(-3/4) at fixed h/R
    base = smooth_wall_damping(1.0, 1.3, 9.81, 2e-7)
    assert smooth_wall_damping(1.0, 1.3, 9.81 * 16, 2e-7 * 4) == pytest.approx(base, rel=1e-12)
    assert smooth_wall_damping(16.0, 16 * 1.3, 9.81, 2e-7) == pytest.approx(base / 8, rel=1e-12)


@pytest.mark.parametrize("h_over_r", [0.4, 1.0, 2.5])
def test_higher_mode_damping_is_boundary_layer_ratio(h_over_r):
    """Mode n >= 2: zeta_n = zeta_1(correlation) x zeta_n^BL / zeta_1^BL. Here zeta^BL = D / (2 omega E)
    is evaluated by quadrature: D = sqrt(nu omega / 2)/2 x int |u_slip|^2 over wall and bottom, E = KE
    (both with rho = 1, unit amplitude of phi = J1(k r) cos(psi) cosh(k z)/cosh(k h), R = 1)."""
    def zeta_bl(xi):
        h, k = h_over_r, xi
        c = np.cosh(k * h)
        wall = np.pi * special.j1(xi) ** 2 * integrate.quad(
            lambda z: (k * np.sinh(k * z)) ** 2 + np.cosh(k * z) ** 2, 0, h)[0] / c**2
        bottom = np.pi * integrate.quad(
            lambda r: (k * special.jvp(1, k * r)) ** 2 * r + special.j1(k * r) ** 2 / r, 1e-12, 1)[0] / c**2
        surface = integrate.quad(lambda r: special.j1(k * r) ** 2 * r, 0, 1)[0]
        energy = 0.5 * k * np.tanh(k * h) * np.pi * surface  # (1/2) int phi dphi/dz over the surface
        omega = np.sqrt(xi * np.tanh(xi * h))  # a = 1
        return np.sqrt(omega / 2) / 2 * (wall + bottom) / (2 * omega * energy)

    xi = bessel_roots(3)
    zeta1 = smooth_wall_damping(1.0, h_over_r, 1.0, 1e-6)
    for n in (2, 3):
        expected = zeta1 * zeta_bl(xi[n - 1]) / zeta_bl(xi[0])
        assert smooth_wall_damping(1.0, h_over_r, 1.0, 1e-6, mode=n) == pytest.approx(expected, rel=1e-8)


def test_damping_selection():
    kw = dict(radius=1.0, fill_height=1.5, density=1000.0, axial_accel=9.81, n_modes=3)
    assert np.all(cylinder_slosh(**kw).damping_ratios == 0.0)
    viscous = cylinder_slosh(**kw, kinematic_viscosity=1e-6)
    np.testing.assert_allclose(viscous.damping_ratios,
                               [smooth_wall_damping(1.0, 1.5, 9.81, 1e-6, mode=n) for n in (1, 2, 3)])
    assert np.all(cylinder_slosh(**kw, kinematic_viscosity=1e-6, damping_ratio=0.02).damping_ratios == 0.02)
    np.testing.assert_array_equal(cylinder_slosh(**kw, damping_ratio=[0.01, 0.02, 0.03]).damping_ratios,
                                  [0.01, 0.02, 0.03])
    model = cylinder_slosh(**kw)
    assert isinstance(model, SloshModel)
    with pytest.raises(ValueError):
        model.frequencies[0] = 1.0  # arrays are read-only, like the frozen dataclass


@pytest.mark.parametrize("change, name", [
    (dict(radius=0.0), "radius"), (dict(radius=-1.0), "radius"), (dict(radius=float("nan")), "radius"),
    (dict(fill_height=0.0), "fill_height"), (dict(fill_height=-0.1), "fill_height"),
    (dict(density=0.0), "density"), (dict(density="heavy"), "density"),
    (dict(axial_accel=-1e-3), "axial_accel"), (dict(n_modes=0), "n_modes"), (dict(n_modes=1.5), "n_modes"),
    (dict(kind="rigid"), "kind"), (dict(kinematic_viscosity=-1e-6), "kinematic_viscosity"),
    (dict(damping_ratio=-0.1), "damping_ratio"), (dict(damping_ratio=[0.1, 0.2]), "damping_ratio"),
    (dict(axial_accel=0.0, kinematic_viscosity=1e-6), "axial_accel"),
])
def test_bad_inputs_name_the_argument(change, name):
    kw = dict(radius=1.0, fill_height=1.0, density=1000.0, axial_accel=9.81, n_modes=3)
    kw.update(change)
    with pytest.raises(ValueError, match=rf"^{name} = "):
        cylinder_slosh(**kw)


def test_bad_inputs_other_functions():
    with pytest.raises(ValueError, match="^n = "):
        bessel_roots(0)
    with pytest.raises(ValueError, match="^mode = "):
        smooth_wall_damping(1.0, 1.0, 9.81, 1e-6, mode=0)
    with pytest.raises(ValueError, match="^kinematic_viscosity = "):
        smooth_wall_damping(1.0, 1.0, 9.81, 0.0)


@settings(max_examples=200, deadline=None)
@given(radius=st.floats(0.05, 10.0), h_over_r=st.floats(0.01, 20.0), density=st.floats(50.0, 2e4),
       accel=st.floats(1e-3, 100.0), n_modes=st.integers(1, 12),
       kind=st.sampled_from(["spring-mass", "pendulum"]))
def test_property_physical_model(radius, h_over_r, density, accel, n_modes, kind):
    model = cylinder_slosh(radius, radius * h_over_r, density, accel, n_modes=n_modes, kind=kind)
    assert model.fixed_mass >= 0.0
    assert np.all(model.slosh_masses > 0.0)
    assert np.all(np.diff(model.frequencies) > 0.0)
    assert np.all(np.diff(model.slosh_masses) < 0.0)
    assert model.fixed_inertia > 0.0
    assert np.all((model.slosh_heights > 0.0) & (model.slosh_heights < model.fill_height))
