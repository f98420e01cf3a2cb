"""Tests of rocketflex.aero.tables: slender-body normal force, strip integration and smooth Mach tables.

Tolerances (measured values and margins in docs/testing.md):

* rel 1e-14 / 1e-13 on slender-body totals and centres of pressure: each is a sum of at most 40 terms of size
  O(1) (strip areas, nodal values times trapezoid weights) divided by another such sum; the rounding error of
  an n-term sum is at most (n - 1) u sum|x_i| (u = 1.1e-16; Higham, *Accuracy and Stability of Numerical
  Algorithms*, 2002, sec. 4.2), at most 4e-15 relative for n = 40 and sum|x_i| <= 2 |sum x_i| (the boat-tail
  and flare profiles have terms of both signs); measured <= 4.4e-16 (2 ulp), so 1e-13 leaves 25x on the
  bound and 1e-14 leaves 2.8x (used only where n <= 17: bound 3.5e-15);
* atol 1e-14 / 1e-13, rtol 1e-12 on spline evaluations at nodes and CasADi-vs-NumPy: a cubic of values
  <= 0.62 evaluated by a different sequence of a dozen operations differs by a few ulp (measured
  1.1e-16 absolute, 4.9e-15 relative on the smallest values); the bounds are 12 eps |c| and 100 eps |c|.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rocketflex.aero import tables as aero

D = 3.0  # cylinder diameter [m]
S_CYL = np.pi * D**2 / 4.0


def _integral(stations, per_length):
    return float(per_length @ aero.trapezoid_weights(stations))


# --- slender-body totals -------------------------------------------------------------------------
@pytest.mark.parametrize("nose_length", [2.0, 7.5])
def test_cone_cylinder_cn_alpha_is_two_per_rad(nose_length):
    s, d = [0.0, nose_length, 40.0], [0.0, D, D]
    f = aero.slender_body_cn_alpha_per_length(s, d, S_CYL)
    assert _integral(s, f) == pytest.approx(2.0, rel=1e-14)
    assert aero.slender_body_cn_alpha_total(s, d, S_CYL) == pytest.approx(2.0, rel=1e-14)
    assert aero.strip_cn_alpha(np.linspace(0.0, 40.0, 17), s, d, S_CYL).sum() == pytest.approx(2.0, rel=1e-14)
    # dCN/ds vanishes on the cylinder away from the shoulder
    assert f[-1] == 0.0


@pytest.mark.parametrize("flare_length", [0.0, 1.5])  # 0: a step (station repeated)
def test_cone_cylinder_flare_cn_alpha(flare_length):
    d_base = 4.2
    s = [0.0, 6.0, 30.0, 30.0 + flare_length, 33.0]
    d = [0.0, D, D, d_base, d_base]
    expected = 2.0 * (np.pi * d_base**2 / 4.0) / S_CYL
    f = aero.slender_body_cn_alpha_per_length(s, d, S_CYL)
    assert _integral(s, f) == pytest.approx(expected, rel=1e-13)
    assert aero.slender_body_cn_alpha_total(s, d, S_CYL) == pytest.approx(expected, rel=1e-14)
    strips = aero.strip_cn_alpha(np.linspace(0.0, 33.0, 12), s, d, S_CYL)
    assert strips.sum() == pytest.approx(expected, rel=1e-13)
    # flare contribution 2 (S_base - S_cyl)/S_ref, nose contribution 2
    assert aero.strip_cn_alpha([0.0, 10.0, 33.0], s, d, S_CYL) == pytest.approx([2.0, expected - 2.0])


def test_boat_tail_gives_negative_load():
    s, d = [0.0, 5.0, 20.0, 23.0], [0.0, D, D, 0.8 * D]
    f = aero.slender_body_cn_alpha_per_length(s, d, S_CYL)
    assert f[-1] < 0.0
    assert _integral(s, f) == pytest.approx(2.0 * 0.64, rel=1e-13)


# --- centre of pressure --------------------------------------------------------------------------
@pytest.mark.parametrize("n_stations", [2, 3, 11, 40])
def test_cone_center_of_pressure_two_thirds(n_stations):
    ln = 4.0
    s = np.linspace(0.0, ln, n_stations)
    d = D * s / ln
    f = aero.slender_body_cn_alpha_per_length(s, d, S_CYL)
    w = aero.trapezoid_weights(s)
    assert float(f @ (w * s)) / float(f @ w) == pytest.approx(2.0 * ln / 3.0, rel=1e-13)
    assert aero.slender_body_center_of_pressure(s, d) == pytest.approx(2.0 * ln / 3.0, rel=1e-13)
    table = aero.NormalForceTable.from_slender_body([0.5, 2.0], s, d, S_CYL)
    np.testing.assert_allclose(table.center_of_pressure([0.7, 1.5]), 2.0 * ln / 3.0, rtol=1e-13)


def test_cone_cylinder_center_of_pressure_and_strip_convergence():
    ln = 6.0
    s, d = [0.0, ln, 30.0], [0.0, D, D]
    assert aero.slender_body_center_of_pressure(s, d) == pytest.approx(2.0 * ln / 3.0, rel=1e-14)
    edges = np.linspace(0.0, 30.0, 301)
    strips = aero.strip_cn_alpha(edges, s, d, S_CYL)
    mid = 0.5 * (edges[1:] + edges[:-1])
    # Derived bound: the nose load is linear in s, and a strip [a, a + h] of it moves its moment by c h^3/12
    # when lumped at its midpoint; over ln/h strips the CP moves by h^2/(6 ln), i.e. h^2/(4 ln^2) = 6.94e-5
    # relative for h = 0.1 m (measured 6.944e-5: this exact discretisation error, platform independent). rel 1e-4
    # is 1.44x that value; a strip load off by 0.01 % of the nose's share would fail.
    assert float(strips @ mid / strips.sum()) == pytest.approx(2.0 * ln / 3.0, rel=1e-4)


def test_per_length_equals_pointwise_value_at_interior_nodes():
    """On a uniform grid over a cone, dCN/ds = (pi/S_ref) d d' is linear, so nodal = pointwise."""
    ln = 5.0
    s = np.linspace(0.0, ln, 26)
    d = D * s / ln
    f = aero.slender_body_cn_alpha_per_length(s, d, S_CYL)
    exact = np.pi / S_CYL * d * (D / ln)
    np.testing.assert_allclose(f[1:-1], exact[1:-1], rtol=1e-12)


def test_step_is_concentrated_at_its_station():
    s, d = [0.0, 2.0, 10.0, 10.0, 12.0], [0.0, D, D, 2 * D, 2 * D]
    strips = aero.strip_cn_alpha([0.0, 5.0, 10.0, 12.0], s, d, S_CYL)
    assert strips == pytest.approx([2.0, 0.0, 6.0])  # step on an edge goes to the aft strip
    strips = aero.strip_cn_alpha([0.0, 5.0, 9.999, 10.001, 12.0], s, d, S_CYL)
    assert strips == pytest.approx([2.0, 0.0, 6.0, 0.0])
    f = aero.slender_body_cn_alpha_per_length(s, d, S_CYL)
    assert f[2] == f[3] > 0.0  # repeated station: one value, spread over its tributary width
    assert aero.slender_body_center_of_pressure(s, d) == pytest.approx((2.0 * 4.0 / 3.0 + 6.0 * 10.0) / 8.0)


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.floats(0.1, 5.0), min_size=2, max_size=7),
    st.lists(st.floats(0.0, 6.0), min_size=8, max_size=8),
    st.integers(2, 30),
)
def test_strips_and_nodal_values_sum_to_total(lengths, diameters, n_strips):
    s = np.concatenate([[0.0], np.cumsum(lengths)])
    d = np.array(diameters[: s.size])
    total = 2.0 * (np.pi * d[-1] ** 2 / 4.0 - np.pi * d[0] ** 2 / 4.0) / S_CYL
    edges = np.linspace(s[0], s[-1], n_strips + 1)
    assert aero.strip_cn_alpha(edges, s, d, S_CYL).sum() == pytest.approx(total, rel=1e-9, abs=1e-12)
    f = aero.slender_body_cn_alpha_per_length(s, d, S_CYL)
    assert _integral(s, f) == pytest.approx(total, rel=1e-9, abs=1e-12)


def test_profile_validation():
    with pytest.raises(ValueError):
        aero.slender_body_cn_alpha_per_length([0.0, 2.0, 1.0], [0.0, 1.0, 1.0], 1.0)
    with pytest.raises(ValueError):
        aero.slender_body_cn_alpha_per_length([0.0, 0.0], [0.0, 1.0], 1.0)
    with pytest.raises(ValueError):
        aero.strip_cn_alpha([0.0, 0.0, 1.0], [0.0, 1.0], [0.0, 1.0], 1.0)


# --- Mach tables ---------------------------------------------------------------------------------
MACH = np.array([0.0, 0.6, 0.8, 0.95, 1.05, 1.2, 1.5, 2.0, 3.0, 5.0])
CA = np.array([0.30, 0.30, 0.33, 0.45, 0.62, 0.58, 0.50, 0.42, 0.33, 0.26])


def _normal_table(method):
    s = np.linspace(0.0, 40.0, 9)
    rng = np.random.default_rng(1)
    values = rng.uniform(-0.1, 0.5, size=(MACH.size, s.size))
    return aero.NormalForceTable(MACH, s, values, method)


@pytest.mark.parametrize("method", ["pchip", "cubic"])
def test_tables_reproduce_nodes(method):
    table = _normal_table(method)
    np.testing.assert_allclose(table.evaluate(MACH), table.cn_alpha_per_length, rtol=0, atol=1e-14)
    axial = aero.AxialForceTable(MACH, CA, method)
    np.testing.assert_allclose(axial.evaluate(MACH), CA, rtol=0, atol=1e-14)
    dm_nodes = np.hstack([np.asarray(table.casadi(m)) for m in MACH]).T
    np.testing.assert_allclose(dm_nodes, table.cn_alpha_per_length, rtol=0, atol=1e-13)


@pytest.mark.parametrize("method", ["pchip", "cubic"])
def test_casadi_equals_numpy_at_random_mach(method):
    table = _normal_table(method)
    axial = aero.AxialForceTable(MACH, CA, method)
    m = ca.SX.sym("mach")
    f = ca.Function("f", [m], [table.casadi(m), axial.casadi(m)])
    assert not f.has_free()
    machs = np.random.default_rng(2).uniform(-0.5, 6.0, 50)  # includes the held ranges
    for mach in machs:
        cn, cax = f(mach)
        np.testing.assert_allclose(np.asarray(cn).ravel(), table.evaluate(mach), rtol=1e-12, atol=1e-14)
        assert float(cax) == pytest.approx(float(axial.evaluate(mach)), rel=1e-12, abs=1e-14)
    assert table.evaluate(machs).shape == (50, table.stations.size)
    assert axial.evaluate(machs).shape == (50,)


@pytest.mark.parametrize("method", ["pchip", "cubic"])
def test_mach_derivative_matches_finite_difference(method):
    table = _normal_table(method)
    axial = aero.AxialForceTable(MACH, CA, method)
    m = ca.SX.sym("mach")
    out = ca.vertcat(table.casadi(m), axial.casadi(m))
    df = ca.Function("df", [m], [ca.jacobian(out, m)])
    for mach in (0.3, 0.7, 0.9, 1.0, 1.1, 1.37, 2.5, 4.2):
        h = 1e-6
        fd = (
            np.r_[table.evaluate(mach + h), axial.evaluate(mach + h)]
            - np.r_[table.evaluate(mach - h), axial.evaluate(mach - h)]
        ) / (2 * h)
        np.testing.assert_allclose(np.asarray(df(mach)).ravel(), fd, rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("method", ["pchip", "cubic"])
def test_tables_are_c1_and_hold_end_values(method):
    axial = aero.AxialForceTable(MACH, CA, method)
    m = ca.SX.sym("mach")
    g = ca.Function("g", [m], [axial.casadi(m), ca.jacobian(axial.casadi(m), m)])
    for node in MACH:
        # a C1 table changes its value by 2e-9 |CA'| and its slope by 2e-9 |CA''| over the +-1e-9 step: |CA'| <= 1.7
        # (largest table slope) gives <= 3.4e-9 (measured 3.3e-9, abs 1e-8: 3x), |CA''| < 100 gives <= 2e-7
        # (measured 8.7e-8, abs 1e-6: 11x); a jump in the value or the slope of 1e-8 / 1e-6 would be caught
        left, right = g(node - 1e-9), g(node + 1e-9)
        assert float(left[0]) == pytest.approx(float(right[0]), abs=1e-8)
        assert float(left[1]) == pytest.approx(float(right[1]), abs=1e-6)
    assert float(g(-1.0)[0]) == CA[0] and float(g(-1.0)[1]) == 0.0
    assert float(g(9.0)[0]) == CA[-1] and float(g(9.0)[1]) == 0.0


def test_pchip_does_not_overshoot():
    axial = aero.AxialForceTable(MACH, CA, "pchip")
    fine = np.linspace(0.0, 5.0, 5001)
    values = axial.evaluate(fine)
    seg = np.searchsorted(MACH, fine, side="right").clip(1, MACH.size - 1)
    lo = np.minimum(CA[seg - 1], CA[seg])
    hi = np.maximum(CA[seg - 1], CA[seg])
    assert np.all(values >= lo - 1e-14) and np.all(values <= hi + 1e-14)


def test_single_mach_table_is_constant_and_mx_works():
    s, d = [0.0, 3.0, 20.0], [0.0, D, D]
    table = aero.NormalForceTable.from_slender_body(0.8, s, d, S_CYL)
    np.testing.assert_allclose(table.evaluate([0.1, 3.0]), np.tile(table.cn_alpha_per_length, (2, 1)))
    assert table.total(2.0) == pytest.approx(2.0, rel=1e-14)
    m = ca.MX.sym("m")
    expr = table.casadi(m)
    assert isinstance(expr, ca.MX) and expr.shape == (3, 1)
    np.testing.assert_allclose(np.asarray(ca.Function("h", [m], [expr])(1.7)).ravel(), table.evaluate(1.7))
    with pytest.raises(ValueError):
        aero.NormalForceTable([0.5, 0.4], s, np.zeros((2, 3)))
    with pytest.raises(ValueError):
        aero.AxialForceTable([0.5, 1.0], [0.3])


def test_prandtl_glauert_factor():
    """The regularised factor is the Prandtl-Glauert one times (1 + r^2)^(-1/4), r = epsilon/|1 - M^2|: a relative
    deviation 1 - (1 + r^2)^(-1/4) ~ r^2/4 (derived bound), 6.2e-4 at M = 0 (r = 0.05; measured 6.24e-4, rel
    2e-3: 3.2x) and at most 1 - 1.04^(-1/4) = 9.8e-3 where the docstring promises 1 % (|1 - M^2| >= 5 epsilon,
    r <= 0.2; worst listed Mach 0.8: 4.77e-3 measured, 4.80e-3 derived); rel 1.01e-2 is that promise."""
    assert aero.prandtl_glauert_factor(0.0) == pytest.approx(1.0, rel=2e-3)
    for mach in (0.3, 0.5, 0.8, 1.2, 2.0, 3.0):
        beta = np.sqrt(abs(1.0 - mach**2))
        assert aero.prandtl_glauert_factor(mach) == pytest.approx(1.0 / beta, rel=1.01e-2)
    assert aero.prandtl_glauert_factor(1.0) == pytest.approx(0.05**-0.5)
    m = ca.SX.sym("m")
    f = ca.Function("f", [m], [aero.prandtl_glauert_factor(m)])
    assert float(f(0.7)) == pytest.approx(float(aero.prandtl_glauert_factor(0.7)), rel=1e-14)
