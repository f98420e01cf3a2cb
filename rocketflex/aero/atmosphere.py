r"""U.S. Standard Atmosphere 1976 (geometric altitude), exact in NumPy and smooth in CasADi.

Model
-----
Below 86 km geometric altitude the model is exactly the U.S. Standard Atmosphere, 1976
(NOAA-S/T 76-1562, NASA-TM-X-74335; "US76" below), section 1.2 and Table 4:

* geopotential altitude :math:`H = r_0 Z / (r_0 + Z)`, :math:`r_0 = 6\,356\,766` m (eq. 18);
* molecular-scale temperature, linear in :math:`H` in seven layers (eq. 23),
  :math:`T_M = T_{M,b} + L_{M,b} (H - H_b)` with
  :math:`H_b = 0, 11, 20, 32, 47, 51, 71, 84.852` km and
  :math:`L_{M,b} = -6.5, 0, 1, 2.8, 0, -2.8, -2` K/km;
* hydrostatic pressure (eq. 33a, 33b), with :math:`G = g_0' M_0 / R^*`,

  .. math::

     p = p_b \left[\frac{T_{M,b}}{T_M}\right]^{G / L_{M,b}} \quad (L_{M,b} \neq 0), \qquad
     p = p_b \exp\!\left[-\frac{G (H - H_b)}{T_{M,b}}\right] \quad (L_{M,b} = 0);

  the layer-base pressures :math:`p_b` are propagated from :math:`p_0 = 101\,325` Pa (not taken from
  the rounded Table 4 entries);
* density :math:`\rho = p M_0 / (R^* T_M)` (eq. 42), speed of sound
  :math:`a = \sqrt{\gamma R^* T_M / M_0}` (eq. 50), :math:`\gamma = 1.4`;
* kinetic temperature :math:`T = T_M\,(M/M_0)` (eq. 22). The molecular-weight ratio
  :math:`M/M_0` is 1 below 80 km and is taken from US76 Table 8 (0.5 km steps, 1.000000 at 80 km to
  0.999579 at 86 km, linearly interpolated) between 80 and 86 km. Its effect on :math:`T` is at most
  0.042 % (at 86 km); it does not enter :math:`p`, :math:`\rho` or :math:`a`, which depend on
  :math:`T_M` only. It is included so that :math:`T` is continuous at 86 km (186.8673 K).

Defining constants (US76 Table 2/3): :math:`g_0' = 9.80665` m/s², :math:`R^* = 8314.32` J/(kmol K),
:math:`M_0 = 28.9644` kg/kmol, :math:`T_0 = 288.15` K, :math:`p_0 = 101\,325` Pa.

Extensions (not part of US76)
-----------------------------
* **Above 86 km** the isothermal layer that US76 uses between 84.852 km geopotential (86 km geometric)
  and 91 km is continued upward: :math:`T_M = 186.946` K, :math:`T = 186.8673` K held constant and the
  composition frozen (:math:`M/M_0 = 0.999579`), so :math:`p` and :math:`\rho` decay exponentially in
  geopotential altitude with scale height :math:`R^* T_M / (g_0' M_0) \approx 5.47` km. As at every US76
  layer boundary, :math:`p` is C1 and :math:`T_M`, :math:`\rho`, :math:`a` are C0 at 86 km. Intended
  for use up to 150 km, where the dynamic pressure of a launch vehicle is negligible. Measured
  deviation of the density from the US76 tables (which model the thermosphere heating to 634 K at
  150 km): +0.02 % at 90 km, +3.4 % at 100 km, +1.9 % at 110 km, -24 % at 120 km, -64 % at 130 km,
  -96 % at 150 km; pressure -0.1 %, -2.8 %, -25 %, -64 %, -87 %, -99 % (see ``docs/aero.md``).
* **Below -5 km** (the lower limit of the US76 tables) the NumPy model clamps the altitude to -5 km.

Smooth CasADi version
---------------------
:func:`us76_casadi` evaluates interpolating cubic B-splines of :math:`\ln p`, :math:`\ln\rho` and
:math:`\ln a` against geometric altitude, with natural end conditions (zero second derivative) on
``[-5 km, 200 km]`` and linear extrapolation (in the logarithms) outside, which makes the result C2
everywhere and strictly positive for any real input. Nodes are spaced 500 m apart, with the layer
boundaries (where :math:`T_M` has slope discontinuities that a C2 fit must round off) refined to
50 m within +-1.5 km. The maximum relative error against :func:`us76` on a 1 m grid between -5 km
and 150 km is asserted < 0.1 % in the tests; see :data:`CASADI_SPLINE_SPACING_M` and ``docs/aero.md``
for the measured value.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.interpolate import make_interp_spline

__all__ = [
    "AtmosphereState",
    "us76",
    "us76_casadi",
    "us76_casadi_function",
    "geopotential_altitude",
    "G0",
    "R_EARTH",
    "R_STAR",
    "M0",
    "GAMMA",
    "T0",
    "P0",
    "Z_MIN",
    "Z_86KM",
    "CASADI_SPLINE_RANGE_M",
    "CASADI_SPLINE_SPACING_M",
    "CASADI_SPLINE_FINE_SPACING_M",
    "CASADI_SPLINE_FINE_HALF_WIDTH_M",
]

# --- US76 defining constants (Table 2 / Table 3) -------------------------------------------------
G0 = 9.80665  #: sea-level gravity g0' [m/s^2] (geopotential metre definition)
R_EARTH = 6_356_766.0  #: effective Earth radius r0 [m]
R_STAR = 8_314.32  #: universal gas constant R* [J/(kmol K)] (US76 value)
M0 = 28.9644  #: sea-level mean molecular weight [kg/kmol]
GAMMA = 1.4  #: ratio of specific heats
T0 = 288.15  #: sea-level temperature [K]
P0 = 101_325.0  #: sea-level pressure [Pa]

Z_MIN = -5_000.0  #: lowest geometric altitude of the US76 tables [m]; NumPy model clamps below
Z_86KM = 86_000.0  #: top of the US76 "lower atmosphere" [m]

# Layer bases in geopotential metres and molecular-scale temperature gradients [K/m] (Table 4).
# The last layer (84.852 km -> infinity) is the isothermal extension described in the docstring.
_H_BASE = (0.0, 11_000.0, 20_000.0, 32_000.0, 47_000.0, 51_000.0, 71_000.0, 84_852.0)
_LAPSE = (-0.0065, 0.0, 0.001, 0.0028, 0.0, -0.0028, -0.002, 0.0)
_G_OVER_R = G0 * M0 / R_STAR  # [K/m]

# US76 Table 8: molecular-weight ratio M/M0 at 80.0, 80.5, ..., 86.0 km geometric altitude.
_MW_RATIO_Z = tuple(80_000.0 + 500.0 * i for i in range(13))
_MW_RATIO = (
    1.000000, 0.999996, 0.999989, 0.999971, 0.999941, 0.999909, 0.999870,
    0.999829, 0.999786, 0.999741, 0.999694, 0.999641, 0.999579,
)  # fmt: skip


def _layer_bases() -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Propagate T_M and p from sea level to every layer base (eq. 23, 33a, 33b)."""
    tb, pb = [T0], [P0]
    for i in range(len(_H_BASE) - 1):
        dh = _H_BASE[i + 1] - _H_BASE[i]
        lapse = _LAPSE[i]
        t_next = tb[i] + lapse * dh
        if lapse == 0.0:
            p_next = pb[i] * math.exp(-_G_OVER_R * dh / tb[i])
        else:
            p_next = pb[i] * (tb[i] / t_next) ** (_G_OVER_R / lapse)
        tb.append(t_next)
        pb.append(p_next)
    return tuple(tb), tuple(pb)


_TM_BASE, _P_BASE = _layer_bases()


@dataclass(frozen=True, eq=False)
class AtmosphereState:
    """Atmospheric state at one or more geometric altitudes.

    Attributes
    ----------
    temperature : numpy.ndarray
        Kinetic temperature T [K].
    pressure : numpy.ndarray
        Static pressure p [Pa].
    density : numpy.ndarray
        Density rho [kg/m^3].
    speed_of_sound : numpy.ndarray
        Speed of sound a [m/s].
    """

    temperature: np.ndarray
    pressure: np.ndarray
    density: np.ndarray
    speed_of_sound: np.ndarray


def geopotential_altitude(altitude_m):
    """Geopotential altitude H = r0 Z / (r0 + Z) [m'] of a geometric altitude Z [m] (US76 eq. 18).

    Parameters
    ----------
    altitude_m : float, array_like or casadi.SX/MX/DM
        Geometric altitude Z [m].

    Returns
    -------
    same type as input
        Geopotential altitude H [m].
    """
    if isinstance(altitude_m, (ca.SX, ca.MX, ca.DM)):
        return R_EARTH * altitude_m / (R_EARTH + altitude_m)
    z = np.asarray(altitude_m, dtype=float)
    return R_EARTH * z / (R_EARTH + z)


def _molecular_scale_temperature_and_pressure(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    h = R_EARTH * z / (R_EARTH + z)
    idx = np.clip(np.searchsorted(np.asarray(_H_BASE), h, side="right") - 1, 0, len(_H_BASE) - 1)
    hb = np.asarray(_H_BASE)[idx]
    tb = np.asarray(_TM_BASE)[idx]
    pb = np.asarray(_P_BASE)[idx]
    lapse = np.asarray(_LAPSE)[idx]
    dh = h - hb
    tm = tb + lapse * dh
    iso = lapse == 0.0
    safe_lapse = np.where(iso, 1.0, lapse)
    p_grad = pb * (tb / tm) ** (_G_OVER_R / safe_lapse)
    p_iso = pb * np.exp(-_G_OVER_R * dh / tb)
    return tm, np.where(iso, p_iso, p_grad)


def us76(altitude_m) -> AtmosphereState:
    """Evaluate the U.S. Standard Atmosphere 1976 exactly at geometric altitude(s).

    Parameters
    ----------
    altitude_m : float or array_like
        Geometric altitude Z above mean sea level [m]. Values below :data:`Z_MIN` (-5 km) are
        clamped; above 86 km the isothermal extension described in the module docstring is used.

    Returns
    -------
    AtmosphereState
        Temperature [K], pressure [Pa], density [kg/m^3] and speed of sound [m/s], each with the
        shape of ``altitude_m`` (0-d arrays for scalar input).

    Examples
    --------
    >>> s = us76(11_000.0)
    >>> round(float(s.temperature), 3), round(float(s.pressure), 0)
    (216.774, 22700.0)
    """
    z = np.maximum(np.asarray(altitude_m, dtype=float), Z_MIN)
    tm, p = _molecular_scale_temperature_and_pressure(z)
    rho = p * M0 / (R_STAR * tm)
    a = np.sqrt(GAMMA * R_STAR * tm / M0)
    mw_ratio = np.interp(z, _MW_RATIO_Z, _MW_RATIO)  # 1 below 80 km, 0.999579 above 86 km
    return AtmosphereState(temperature=tm * mw_ratio, pressure=p, density=rho, speed_of_sound=a)


# --- smooth CasADi version -----------------------------------------------------------------------
CASADI_SPLINE_RANGE_M = (Z_MIN, 200_000.0)  #: fit interval of the CasADi splines [m]
CASADI_SPLINE_SPACING_M = 500.0  #: node spacing of the CasADi splines away from layer boundaries [m]
CASADI_SPLINE_FINE_SPACING_M = 50.0  #: node spacing near the layer boundaries [m]
CASADI_SPLINE_FINE_HALF_WIDTH_M = 1_500.0  #: half-width of the refined zone around each boundary [m]


def _spline_nodes() -> np.ndarray:
    """Spline nodes: uniform grid, refined around the layer boundaries (kinks of T_M)."""
    lo, hi = CASADI_SPLINE_RANGE_M
    h, hf, w = CASADI_SPLINE_SPACING_M, CASADI_SPLINE_FINE_SPACING_M, CASADI_SPLINE_FINE_HALF_WIDTH_M
    hb = np.asarray(_H_BASE[1:])
    kinks = R_EARTH * hb / (R_EARTH - hb)  # geometric altitudes of the layer boundaries
    fine = np.concatenate([k + np.arange(-w, w + 0.5 * hf, hf) for k in kinks])
    special = fine  # the 84.852 km' boundary is 86 km geometric (to 5 cm)
    uniform = np.arange(lo, hi + 0.5 * h, h)
    # drop uniform nodes too close to a special node to keep the interpolation well conditioned
    keep = np.min(np.abs(uniform[:, None] - special[None, :]), axis=1) > 0.25 * hf
    return np.unique(np.concatenate([uniform[keep], special]))


@functools.lru_cache(maxsize=1)
def us76_casadi_function() -> ca.Function:
    """Build (once) the smooth CasADi function ``altitude -> (rho, p, a)``.

    Returns
    -------
    casadi.Function
        SX function ``us76_smooth(z) -> (rho, p, a)`` with scalar input geometric altitude [m] and
        outputs density [kg/m^3], pressure [Pa] and speed of sound [m/s]. It calls one cubic
        B-spline node (``casadi.bspline``) that returns ``(ln p, ln rho, ln a)``.
    """
    nodes = _spline_nodes()
    state = us76(nodes)
    values = np.column_stack([np.log(state.pressure), np.log(state.density), np.log(state.speed_of_sound)])
    spline = make_interp_spline(nodes, values, k=3, bc_type="natural")
    knots, coeffs = spline.t, spline.c  # coeffs: (n_basis, 3)
    lo, hi = float(nodes[0]), float(nodes[-1])
    dspline = spline.derivative()
    y_lo, y_hi = spline(lo), spline(hi)
    dy_lo, dy_hi = dspline(lo), dspline(hi)

    zmx = ca.MX.sym("z")
    bs = ca.bspline(zmx, ca.DM(coeffs.reshape(-1)), [list(knots)], [3], 3, {})
    inner = ca.Function("us76_log_bspline", [zmx], [bs], {"never_inline": True})

    z = ca.SX.sym("z")
    inside = inner(z)
    below = ca.DM(y_lo) + ca.DM(dy_lo) * (z - lo)
    above = ca.DM(y_hi) + ca.DM(dy_hi) * (z - hi)
    logs = ca.if_else(z < lo, below, ca.if_else(z >= hi, above, inside))
    p, rho, a = ca.exp(logs[0]), ca.exp(logs[1]), ca.exp(logs[2])
    return ca.Function("us76_smooth", [z], [rho, p, a], ["altitude"], ["rho", "p", "a"])


def us76_casadi(altitude):
    """Smooth (C2) CasADi approximation of :func:`us76`.

    Parameters
    ----------
    altitude : casadi.SX, casadi.MX, casadi.DM or float
        Scalar geometric altitude [m].

    Returns
    -------
    rho, p, a : same CasADi type as ``altitude`` (DM for a float)
        Density [kg/m^3], pressure [Pa] and speed of sound [m/s]. Relative error against
        :func:`us76` below 0.1 % (measured 1.8e-4 for rho) for -5 km <= z <= 150 km; the expressions
        contain no symbols other than ``altitude``. Below -5 km the logarithms are extrapolated
        linearly (whereas :func:`us76` clamps), above 200 km likewise.
    """
    if not isinstance(altitude, (ca.SX, ca.MX, ca.DM)):
        altitude = ca.DM(float(altitude))
    rho, p, a = us76_casadi_function()(altitude)
    return rho, p, a
