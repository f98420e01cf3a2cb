"""Tests of rocketflex.aero.atmosphere against the published U.S. Standard Atmosphere 1976 tables.

Reference values are *printed* values of U.S. Standard Atmosphere, 1976 (NOAA-S/T 76-1562,
NASA-TM-X-74335, NOAA/NASA/USAF, Washington DC, October 1976), not values computed by this code:

* ``TABLE_I``: Part 4, Table I (geometric altitude, metric units), pp. 53-68: temperature T [K],
  pressure [mb, converted here to Pa by the exact factor 100] and density [kg/m^3].
* ``TABLE_III_SOUND``: Part 4, Table III (geometric altitude, metric units): speed of sound [m/s].
* ``TABLE_4``: Part 1, Table 4 (reference levels of the lower atmosphere): layer-base geopotential
  altitude H_b [km'], molecular-scale temperature T_M,b [K], pressure p_b and density rho_b.

The values were taken from public transcriptions of those tables and cross-checked between at least
two independent transcriptions per value.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from rocketflex.aero import atmosphere as atm

# 0.1 %: the design requirement on the atmosphere (docs/aero.md). Largest measured deviations from the printed
# tables, identical here and in docs/aero.md (a deterministic function): T 3.1e-4 at 85 km (the transcription note
# of docs/aero.md: 3.3x), p 7.0e-5 (14x), rho 4.6e-5 (22x); the tables print 5 significant digits (<= 5e-5).
REL_TOL = 1e-3

# (geometric altitude [m], T [K], p [Pa], rho [kg/m^3]) -- US76 Table I
TABLE_I = [
    (0.0, 288.150, 1.01325e5, 1.2250e0),
    (1000.0, 281.651, 8.9876e4, 1.1117e0),
    (2000.0, 275.154, 7.9501e4, 1.0066e0),
    (5000.0, 255.676, 5.4048e4, 7.3643e-1),
    (10000.0, 223.252, 2.6499e4, 4.1351e-1),
    (11000.0, 216.774, 2.2699e4, 3.6480e-1),
    (15000.0, 216.650, 1.2111e4, 1.9476e-1),
    (20000.0, 216.650, 5.5293e3, 8.8910e-2),
    (25000.0, 221.552, 2.5492e3, 4.0084e-2),
    (30000.0, 226.509, 1.1970e3, 1.8410e-2),
    (32000.0, 228.490, 8.8906e2, 1.3555e-2),
    (36000.0, 239.282, 4.9852e2, 7.2579e-3),
    (40000.0, 250.350, 2.8714e2, 3.9957e-3),
    (45000.0, 264.164, 1.4910e2, 1.9663e-3),
    (47400.0, 270.650, 1.1022e2, 1.4187e-3),
    (50000.0, 270.650, 7.9779e1, 1.0269e-3),
    (55000.0, 260.771, 4.2525e1, 5.6810e-4),
    (60000.0, 247.021, 2.1958e1, 3.0968e-4),
    (65000.0, 233.292, 1.0929e1, 1.6321e-4),
    (70000.0, 219.585, 5.2209e0, 8.2829e-5),
    (75000.0, 208.399, 2.3881e0, 3.9921e-5),
    (80000.0, 198.639, 1.0524e0, 1.8458e-5),
    (82000.0, 194.739, 7.5009e-1, 1.3418e-5),
    (84000.0, 190.841, 5.3105e-1, 9.6940e-6),
    (85000.0, 188.893, 4.4568e-1, 8.2196e-6),
    (86000.0, 186.87, 3.7338e-1, 6.958e-6),
]

# (geometric altitude [m], speed of sound [m/s]) -- US76 Table III
TABLE_III_SOUND = [
    (0.0, 340.29),
    (1000.0, 336.43),
    (2000.0, 332.53),
    (5000.0, 320.55),
    (10000.0, 299.53),
    (15000.0, 295.07),
    (47400.0, 329.80),
    (86000.0, 274.10),
]

# (H_b [m'], T_M,b [K], p_b [Pa], rho_b [kg/m^3]) -- US76 Table 4
TABLE_4 = [
    (11000.0, 216.65, 2.2632e4, 3.6392e-1),
    (20000.0, 216.65, 5.4748e3, 8.8035e-2),
    (32000.0, 228.65, 8.6801e2, 1.3225e-2),
    (47000.0, 270.65, 1.1090e2, 1.4275e-3),
    (51000.0, 270.65, 6.6938e1, 8.6160e-4),
    (71000.0, 214.65, 3.9564e0, 6.4211e-5),
    (84852.0, 186.946, 3.7338e-1, 6.958e-6),
]


def _rel(a, b):
    return abs(float(a) / float(b) - 1.0)


@pytest.mark.parametrize(("z", "t_ref", "p_ref", "rho_ref"), TABLE_I)
def test_us76_matches_table_i(z, t_ref, p_ref, rho_ref):
    s = atm.us76(z)
    assert _rel(s.temperature, t_ref) < REL_TOL
    assert _rel(s.pressure, p_ref) < REL_TOL
    assert _rel(s.density, rho_ref) < REL_TOL


@pytest.mark.parametrize(("z", "a_ref"), TABLE_III_SOUND)
def test_us76_speed_of_sound_matches_table_iii(z, a_ref):
    assert _rel(atm.us76(z).speed_of_sound, a_ref) < REL_TOL


@pytest.mark.parametrize(("h_b", "tm_ref", "p_ref", "rho_ref"), TABLE_4)
def test_us76_layer_bases_match_table_4(h_b, tm_ref, p_ref, rho_ref):
    z_b = atm.R_EARTH * h_b / (atm.R_EARTH - h_b)  # inverse of eq. 18
    assert float(atm.geopotential_altitude(z_b)) == pytest.approx(h_b, abs=1e-6)
    s = atm.us76(z_b)
    tm = s.speed_of_sound**2 * atm.M0 / (atm.GAMMA * atm.R_STAR)
    assert _rel(tm, tm_ref) < 1e-5
    assert _rel(s.pressure, p_ref) < REL_TOL
    assert _rel(s.density, rho_ref) < REL_TOL


def test_us76_sea_level_exact():
    s = atm.us76(0.0)
    assert float(s.temperature) == atm.T0
    assert float(s.pressure) == atm.P0
    assert float(s.density) == pytest.approx(1.2250, rel=1e-4)
    assert float(s.speed_of_sound) == pytest.approx(340.294, abs=1e-3)


def test_us76_shapes_and_clamp():
    assert atm.us76(1000.0).density.shape == ()
    z = np.linspace(-6000.0, 150000.0, 7).reshape(7, 1)
    s = atm.us76(z)
    for v in (s.temperature, s.pressure, s.density, s.speed_of_sound):
        assert v.shape == (7, 1)
        assert np.all(np.isfinite(v)) and np.all(v > 0.0)
    below = atm.us76(-20000.0)
    at_min = atm.us76(atm.Z_MIN)
    assert float(below.pressure) == float(at_min.pressure)


def test_us76_continuity_at_layer_boundaries_and_86_km():
    """T, p, rho and a are continuous at every layer boundary and at 80 and 86 km."""
    hb = np.array([11, 20, 32, 47, 51, 71, 84.852]) * 1e3
    zb = np.concatenate([atm.R_EARTH * hb / (atm.R_EARTH - hb), [80000.0, 86000.0]])
    lo, hi = atm.us76(zb - 1e-6), atm.us76(zb + 1e-6)
    # Derived bound: a continuous profile changes by 2e-6 m / H over the step, H >= 5.47 km the smallest scale
    # height (the isothermal layer above 84.852 km'): <= 3.7e-10 (measured 3.56e-10: 2.8x); a jump at a layer
    # boundary of more than 1e-9 relative fails.
    for f in ("temperature", "pressure", "density", "speed_of_sound"):
        np.testing.assert_allclose(getattr(lo, f), getattr(hi, f), rtol=1e-9)
    # temperature at 86 km is the US76 value T7 = 186.8673 K and is then held constant
    assert float(atm.us76(86000.0).temperature) == pytest.approx(186.8673, abs=1e-3)
    np.testing.assert_allclose(atm.us76([90e3, 120e3, 150e3]).temperature, 186.8673, atol=1e-3)


def test_molecular_weight_correction_is_small():
    """Neglecting M/M0 in 80-86 km would change T by < 0.05 % (here it is included)."""
    z = np.linspace(80e3, 86e3, 601)
    s = atm.us76(z)
    tm = s.speed_of_sound**2 * atm.M0 / (atm.GAMMA * atm.R_STAR)
    assert np.max(np.abs(s.temperature / tm - 1.0)) == pytest.approx(1.0 - 0.999579, rel=1e-6)


def test_density_above_86_km_decays_exponentially():
    z = np.linspace(86e3, 150e3, 65)
    rho = atm.us76(z).density
    assert np.all(np.diff(rho) < 0.0)
    # within 0.3 % of the US76 table at 90 km (isothermal layer of US76 up to 91 km)
    assert _rel(atm.us76(90e3).density, 3.416e-6) < 3e-3


# --- smooth CasADi version -----------------------------------------------------------------------
@pytest.fixture(scope="module")
def dense():
    z = np.arange(-5000.0, 150000.0 + 0.5, 1.0)
    rho, p, a = atm.us76_casadi_function().map(z.size)(z[None, :])
    return z, np.asarray(rho).ravel(), np.asarray(p).ravel(), np.asarray(a).ravel()


def test_casadi_max_relative_error_below_design_limit(dense):
    z, rho, p, a = dense
    s = atm.us76(z)
    errors = {
        "rho": np.max(np.abs(rho / s.density - 1.0)),
        "p": np.max(np.abs(p / s.pressure - 1.0)),
        "a": np.max(np.abs(a / s.speed_of_sound - 1.0)),
    }
    assert max(errors.values()) < REL_TOL, errors
    # measured (docs/aero.md, and the same here: the spline fit and the 1 m grid are deterministic, so the two stacks
    # differ only by round-off, ~1e-15): rho 1.8e-4, p 2.6e-5, a 9.1e-5 -- a regression guard with 1.4x, 1.9x, 1.6x
    assert errors["rho"] < 2.5e-4 and errors["p"] < 5e-5 and errors["a"] < 1.5e-4, errors


def test_casadi_types_and_no_free_symbols():
    for sym in (ca.SX.sym("z"), ca.MX.sym("z")):
        rho, p, a = atm.us76_casadi(sym)
        for e in (rho, p, a):
            assert isinstance(e, type(sym))
            f = ca.Function("f", [sym], [e])  # raises if e had other free symbols
            assert not f.has_free()
        assert [str(s) for s in ca.symvar(ca.vertcat(rho, p, a))] == ["z"]
    rho, p, a = atm.us76_casadi(11000.0)
    assert isinstance(rho, ca.DM)
    assert _rel(rho, atm.us76(11000.0).density) < REL_TOL


def test_casadi_jacobian_matches_finite_difference():
    z = ca.SX.sym("z")
    rho, p, a = atm.us76_casadi(z)
    out = ca.vertcat(rho, p, a)
    jac = ca.Function("dz_us76", [z], [ca.jacobian(out, z)])
    for z0 in (500.0, 6000.0, 15000.0, 40000.0, 60000.0, 100000.0):  # away from layer boundaries
        h = 1.0
        sp, sm = atm.us76(z0 + h), atm.us76(z0 - h)
        fd = np.array(
            [
                (sp.density - sm.density) / (2 * h),
                (sp.pressure - sm.pressure) / (2 * h),
                (sp.speed_of_sound - sm.speed_of_sound) / (2 * h),
            ]
        )
        j = np.asarray(jac(z0)).ravel()
        np.testing.assert_allclose(j[:2], fd[:2], rtol=2e-3)
        assert abs(j[2] - fd[2]) < 2e-3 * 1e-2 + 2e-3 * abs(fd[2])  # da/dz ~ 0 in isothermal layers


def test_casadi_is_c2_across_knots_and_range_ends():
    """Value, slope and curvature of ln(rho, p, a) do not jump across nodes or the range ends."""
    z = ca.SX.sym("z")
    logs = ca.log(ca.vertcat(*atm.us76_casadi(z)))
    d1 = ca.jacobian(logs, z)
    d2 = ca.jacobian(d1, z)
    f = ca.Function("f", [z], [ca.horzcat(logs, d1, d2)]).map(21)
    lo, hi = atm.CASADI_SPLINE_RANGE_M
    eps = 1e-4
    for z0 in (lo, hi, 11000.0, atm.R_EARTH * 11e3 / (atm.R_EARTH - 11e3), 50000.0, 86000.0, 150000.0):
        around = np.asarray(f(np.linspace(z0 - 1000.0, z0 + 1000.0, 21)[None, :])).reshape(3, 21, 3)
        scale = np.max(np.abs(around), axis=1)  # (output, derivative order)
        both = np.asarray(f(np.r_[z0 - eps, z0 + eps, np.zeros(19)][None, :])).reshape(3, 21, 3)
        jump = np.abs(both[:, 0, :] - both[:, 1, :])
        assert np.all(jump <= 1e-3 * scale + 1e-15), (z0, jump, scale)  # 1e-15: rounding floor
    # far outside the fitted range: positive and finite
    vals = np.asarray(atm.us76_casadi_function().map(2)(np.array([[-50000.0, 400000.0]])))
    assert np.all(np.isfinite(vals)) and np.all(vals > 0.0)
