"""Tests of rocketflex.aero.wind: profile interpolation, linear shear layer, 1-cosine gust, CasADi parity."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from rocketflex.aero.wind import WindModel

ALT = np.array([0.0, 1000.0, 3000.0, 8000.0, 12000.0, 20000.0])
SPD = np.array([4.0, 8.0, 15.0, 45.0, 60.0, 20.0])
DIR = np.array([0.0, 30.0, 90.0, 170.0, 200.0, 350.0])


def _components(speed, direction_deg):
    th = np.deg2rad(direction_deg)
    return np.stack([np.zeros_like(speed), speed * np.cos(th), speed * np.sin(th)], axis=-1)


def test_profile_equals_table_at_nodes():
    w = WindModel(ALT, SPD, DIR)
    np.testing.assert_allclose(w.velocity(ALT), _components(SPD, DIR), atol=1e-12)
    for z, v in zip(ALT, _components(SPD, DIR), strict=True):
        np.testing.assert_allclose(np.asarray(w.casadi(z)).ravel(), v, atol=1e-12)


def test_frame_convention_and_shapes():
    w = WindModel([0.0], [10.0], [90.0])  # blows toward +z (cross-range)
    np.testing.assert_allclose(w.velocity(5000.0), [0.0, 0.0, 10.0], atol=1e-12)
    assert w.velocity(5000.0).shape == (3,)
    assert w.velocity(np.zeros((4, 2))).shape == (4, 2, 3)
    w = WindModel([0.0, 1.0e4], [10.0, 10.0], [180.0, 180.0])  # head wind for a downrange ascent
    np.testing.assert_allclose(w.velocity([-100.0, 5e3, 2e4]), [[0.0, -10.0, 0.0]] * 3, atol=1e-12)
    assert np.all(WindModel(ALT, SPD, DIR).velocity(np.linspace(-1e3, 3e4, 101))[:, 0] == 0.0)


def test_component_interpolation_does_not_overshoot():
    w = WindModel(ALT, SPD, DIR)
    z = np.linspace(ALT[0], ALT[-1], 4001)
    v = w.velocity(z)
    nodes = _components(SPD, DIR)
    seg = np.searchsorted(ALT, z, side="right").clip(1, ALT.size - 1)
    for k in (1, 2):
        lo = np.minimum(nodes[seg - 1, k], nodes[seg, k])
        hi = np.maximum(nodes[seg - 1, k], nodes[seg, k])
        assert np.all(v[:, k] >= lo - 1e-12) and np.all(v[:, k] <= hi + 1e-12)
    # end values held outside the table
    np.testing.assert_allclose(w.velocity(-500.0), nodes[0], atol=1e-12)
    np.testing.assert_allclose(w.velocity(30000.0), nodes[-1], atol=1e-12)


def test_one_minus_cosine_gust_peak_location_and_support():
    z0, h, vg = 9000.0, 150.0, 9.0
    calm = WindModel([0.0], [0.0], [0.0], gust_altitude=z0, gust_thickness=h, gust_speed=vg,
                     gust_direction_deg=90.0)  # fmt: skip
    v = calm.velocity(np.array([z0 + h]))[0]
    np.testing.assert_allclose(v, [0.0, 0.0, vg], atol=1e-12)  # peak V_g at z0 + H
    z = np.linspace(z0 - 500.0, z0 + 2 * h + 500.0, 20001)
    g = calm.velocity(z)[:, 2]
    assert z[np.argmax(g)] == pytest.approx(z0 + h, abs=0.1)
    assert np.max(g) == pytest.approx(vg, rel=1e-9)
    outside = (z < z0) | (z > z0 + 2 * h)
    assert np.all(g[outside] == 0.0)
    inside = (z > z0) & (z < z0 + 2 * h)
    assert np.all(g[inside] > 0.0)
    np.testing.assert_allclose(g, 0.5 * vg * (1 - np.cos(np.pi * np.clip((z - z0) / h, 0, 2))), atol=1e-12)
    # half amplitude at a quarter of the wavelength, symmetric about the peak
    assert calm.velocity(z0 + 0.5 * h)[2] == pytest.approx(0.5 * vg, rel=1e-12)
    assert calm.velocity(z0 + 0.3 * h)[2] == pytest.approx(calm.velocity(z0 + 1.7 * h)[2], rel=1e-12)


def test_gust_and_shear_are_c1():
    w = WindModel(ALT, SPD, DIR, gust_altitude=5000.0, gust_thickness=200.0, gust_speed=-7.0,
                  gust_direction_deg=45.0, shear_altitude=10000.0, shear_thickness=1000.0,
                  shear_speed_change=12.0, shear_direction_deg=-90.0)  # fmt: skip
    z = ca.SX.sym("z")
    expr = w.casadi(z)
    f = ca.Function("f", [z], [expr, ca.jacobian(expr, z)])
    kinks = [5000.0, 5400.0, 10000.0, 10100.0, 10900.0, 11000.0, *ALT]
    # A C1 profile changes by 2 delta |u'| in value and 2 delta |u''| in slope across a kink. With delta = 1e-7 the
    # value change was 9.4e-10 (|u'| = 4.7e-3 1/s) against atol 1e-9: the step, not a jump, filled the tolerance.
    # delta = 1e-9 (still 550 ulp of z at 11 km) bounds it by 2e-9 x 0.014 1/s (steepest: the shear) = 2.8e-11,
    # 36x below atol 1e-9 (measured 9.4e-12), and the slope change by 2e-9 x 8.6e-4 1/(m s) (the gust's curvature)
    # = 1.7e-12, 6000x below atol 1e-8 (measured 6.1e-13): what remains is a jump of the value or of the slope.
    # rtol = 0: the default rtol 1e-7 would allow 4e-6 m/s on the 40 m/s components.
    delta = 1e-9
    for zk in kinks:
        left, right = f(zk - delta), f(zk + delta)
        np.testing.assert_allclose(np.asarray(left[0]), np.asarray(right[0]), rtol=0, atol=1e-9)
        np.testing.assert_allclose(np.asarray(left[1]), np.asarray(right[1]), rtol=0, atol=1e-8)


def test_linear_shear_layer():
    zs, dz, dv = 2000.0, 1000.0, 10.0
    w = WindModel([0.0], [5.0], [0.0], shear_altitude=zs, shear_thickness=dz, shear_speed_change=dv)
    assert w.velocity(zs - 1.0)[1] == pytest.approx(5.0, abs=1e-12)
    assert w.velocity(zs)[1] == pytest.approx(5.0, abs=1e-12)
    assert w.velocity(zs + dz)[1] == pytest.approx(15.0, abs=1e-12)
    # above the layer the ramp is Q(zeta) - Q(zeta - b) - ... = b (1 - b) from terms of size zeta^2/2: a rounding
    # error ~ 4 u (zeta^2/2)/(b (1 - b)) dv = 6e-13 at zeta = 5 (measured 2.2e-13), derived bound 1.6x below abs 1e-12
    assert w.velocity(zs + 5 * dz)[1] == pytest.approx(15.0, abs=1e-12)
    assert w.velocity(zs + 0.5 * dz)[1] == pytest.approx(10.0, abs=1e-12)  # symmetric ramp
    # exactly linear in the middle of the layer (outside the 10 % corner blends)
    z = np.linspace(zs + 0.1 * dz, zs + 0.9 * dz, 9)
    slope = np.diff(w.velocity(z)[:, 1]) / np.diff(z)
    np.testing.assert_allclose(slope, dv / dz / 0.9, rtol=1e-10)
    assert np.all(np.diff(w.velocity(np.linspace(zs - 10, zs + dz + 10, 1001))[:, 1]) >= -1e-12)


def test_casadi_equals_numpy_and_has_no_free_symbols():
    w = WindModel(ALT, SPD, DIR, gust_altitude=5000.0, gust_thickness=200.0, gust_speed=9.0,
                  gust_direction_deg=120.0, shear_altitude=10000.0, shear_thickness=1000.0,
                  shear_speed_change=12.0)  # fmt: skip
    z = ca.SX.sym("z")
    expr = w.casadi(z)
    assert isinstance(expr, ca.SX) and expr.shape == (3, 1)
    f = ca.Function("f", [z], [expr])
    assert not f.has_free()
    zs = np.random.default_rng(3).uniform(-2000.0, 25000.0, 200)
    got = np.asarray(f.map(zs.size)(zs[None, :])).T
    np.testing.assert_allclose(got, w.velocity(zs), rtol=1e-12, atol=1e-12)
    zm = ca.MX.sym("z")
    g = ca.Function("g", [zm], [w.casadi(zm)])
    np.testing.assert_allclose(np.asarray(g(5100.0)).ravel(), w.velocity(5100.0), atol=1e-12)
    np.testing.assert_allclose(np.asarray(w.casadi(5100.0)).ravel(), w.velocity(5100.0), atol=1e-12)


def test_casadi_jacobian_matches_finite_difference():
    w = WindModel(ALT, SPD, DIR, gust_altitude=5000.0, gust_thickness=200.0, gust_speed=9.0)
    z = ca.SX.sym("z")
    df = ca.Function("df", [z], [ca.jacobian(w.casadi(z), z)])
    for z0 in (500.0, 2500.0, 5100.0, 5250.0, 9000.0, 15000.0):
        h = 1e-3
        fd = (w.velocity(z0 + h) - w.velocity(z0 - h)) / (2 * h)
        np.testing.assert_allclose(np.asarray(df(z0)).ravel(), fd, rtol=1e-6, atol=1e-9)


def test_validation():
    with pytest.raises(ValueError):
        WindModel([0.0, 1.0], [1.0], [0.0, 0.0])
    with pytest.raises(ValueError):
        WindModel([0.0, 0.0], [1.0, 1.0], [0.0, 0.0])
    with pytest.raises(ValueError):
        WindModel([0.0], [1.0], [0.0], gust_altitude=100.0)  # thickness missing
    with pytest.raises(ValueError):
        WindModel([0.0], [-1.0], [0.0])
