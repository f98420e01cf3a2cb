r"""Aerodynamic data of a slender launch vehicle: slender-body normal force, smooth Mach tables.

Frames and conventions
----------------------
Body stations :math:`s` [m] are measured aft from the nose tip (:math:`s = 0` at the nose). Normal-force
coefficients are referred to a reference area :math:`S_{ref}` [m²] and are per radian of angle of
attack; a positive :math:`C_{N\alpha}` produces a normal force in the direction of the cross-flow
component of the relative wind's angle of attack (the usual destabilising sense for a nose).

Slender-body (Munk) theory
--------------------------
For a slender body of revolution with cross-section area :math:`S(s) = \pi d(s)^2/4` the local normal
force per unit length and angle of attack is (Munk, NACA Report 184, 1924; Nielsen, *Missile
Aerodynamics*, 1960, slender-body theory)

.. math::

   \frac{dC_N}{ds} = \frac{2}{S_{ref}} \frac{dS}{ds} = \frac{\pi}{S_{ref}}\, d \frac{dd}{ds}
   \qquad [1/(\mathrm{m\,rad})],

non-zero only where the diameter changes (nose, flares, boat-tails). It integrates to
:math:`C_{N\alpha} = 2 (S_{base} - S_{nose})/S_{ref}` and is, to this order, independent of Mach
number. Classical consequences used in the tests: a pointed cone-cylinder referred to its base area
has :math:`C_{N\alpha} = 2`/rad; the centre of pressure of a cone of length :math:`L_n` is at
:math:`\int s\,dS / \int dS = 2 L_n / 3` from the tip.

Discretisation (choices made here)
----------------------------------
The diameter profile is piecewise linear between the given stations; a step (flare or shoulder of
zero length) is given as two entries at the same station. Then :math:`dC_N/ds` is piecewise linear
and a step is a concentrated load :math:`2 \Delta S / S_{ref}` at its station.

* :func:`slender_body_cn_alpha_per_length` returns *consistent nodal* values: the load of hat
  function :math:`\phi_i` (linear interpolation basis on the stations),
  :math:`L_i = \int \phi_i\, (dC_N/ds)\, ds`, divided by its trapezoidal weight
  :math:`w_i = \int \phi_i\, ds`. A step is thus spread over the tributary width of its station.
  With the weights of :func:`trapezoid_weights`, :math:`\sum_i f_i w_i` equals the exact total and
  :math:`\sum_i f_i w_i s_i` the exact first moment (because :math:`\sum_i \phi_i = 1` and
  :math:`\sum_i s_i \phi_i = s`), so force and centre of pressure are exact on any grid. At interior
  stations of a uniform grid where :math:`dC_N/ds` is linear on both sides, :math:`f_i` equals the
  pointwise value.
* :func:`strip_cn_alpha` integrates exactly over strips: strip :math:`k` receives
  :math:`2 [S(e_{k+1}) - S(e_k)] / S_{ref}`; telescoping makes the strips sum exactly to the total.

Smooth tables
-------------
:class:`SmoothTable` interpolates tabulated data with a cubic B-spline that CasADi evaluates on
SX/MX symbols (``casadi.bspline`` node) and SciPy evaluates in NumPy with identical knots and
coefficients, so the two agree to rounding. ``method="pchip"`` (default) is the shape-preserving
Fritsch-Carlson monotone cubic Hermite interpolant (C1, no overshoot at transonic peaks; double
interior knots); ``method="cubic"`` is the C2 interpolating spline. Both have zero slope at the end
nodes and hold the end values outside the table, so the result is C1 on the whole real line.
:class:`NormalForceTable` and :class:`AxialForceTable` are Mach tables built on it.

Compressibility
---------------
:func:`prandtl_glauert_factor` gives a regularised :math:`1/\sqrt{|1 - M^2|}`. It is *not* applied to
slender-body results (Mach-independent to first order); it is offered for lifting surfaces (fins),
whose subsonic lift-curve slope scales with :math:`1/\beta` (Prandtl-Glauert) and whose supersonic
2-D slope is :math:`4/\beta` (Ackeret).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Literal

import casadi as ca
import numpy as np
from scipy.interpolate import BSpline, PchipInterpolator, make_interp_spline

__all__ = [
    "SmoothTable",
    "NormalForceTable",
    "AxialForceTable",
    "trapezoid_weights",
    "cross_section_area",
    "slender_body_cn_alpha_per_length",
    "slender_body_cn_alpha_total",
    "slender_body_center_of_pressure",
    "strip_cn_alpha",
    "prandtl_glauert_factor",
]

_CASADI_TYPES = (ca.SX, ca.MX, ca.DM)


# ================================================================================================
# smooth 1-D tables
# ================================================================================================
def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float, copy=True)
    a.setflags(write=False)
    return a


def _pchip_bspline(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Monotone cubic Hermite interpolant (zero end slopes) as a C1 B-spline with double knots.

    On interval [x_i, x_{i+1}] of width h_i the Hermite cubic has Bezier control points
    y_i, y_i + m_i h_i/3, y_{i+1} - m_{i+1} h_i/3, y_{i+1}; with every interior knot doubled these
    inner control points are exactly the B-spline coefficients.
    """
    slopes = PchipInterpolator(x, y, axis=0).derivative()(x)
    slopes[0] = 0.0
    slopes[-1] = 0.0
    h = np.diff(x)[:, None]
    n, m = y.shape
    coeffs = np.empty((2 * n, m))
    coeffs[0] = y[0]
    coeffs[-1] = y[-1]
    coeffs[1:-1:2] = y[:-1] + slopes[:-1] * h / 3.0  # right-hand control point of node i
    coeffs[2:-1:2] = y[1:] - slopes[1:] * h / 3.0  # left-hand control point of node i+1
    knots = np.concatenate([np.full(4, x[0]), np.repeat(x[1:-1], 2), np.full(4, x[-1])])
    return knots, coeffs


@dataclass(frozen=True, eq=False)
class SmoothTable:
    """Smooth interpolation of vector-valued data y(x), evaluable in NumPy and CasADi.

    Parameters
    ----------
    x : array_like, shape (n,)
        Strictly increasing abscissae.
    y : array_like, shape (n,) or (n, m)
        Values at the abscissae (``m`` outputs).
    method : {"pchip", "cubic"}
        ``"pchip"``: monotone (Fritsch-Carlson) cubic Hermite, C1, no overshoot. ``"cubic"``: C2
        interpolating cubic spline with zero end slopes. Both reproduce the nodes exactly, have zero
        slope at the end nodes and hold the end values outside ``[x[0], x[-1]]`` (C1 overall).
    name : str
        Name of the CasADi functions.
    """

    x: np.ndarray
    y: np.ndarray
    method: Literal["pchip", "cubic"] = "pchip"
    name: str = "table"

    def __post_init__(self) -> None:
        x = np.asarray(self.x, dtype=float).reshape(-1)
        y = np.asarray(self.y, dtype=float)
        y = y.reshape(-1, 1) if y.ndim == 1 else y
        if y.ndim != 2 or y.shape[0] != x.size:
            raise ValueError(f"y must have shape (n,) or (n, m) with n = {x.size}, got {y.shape}")
        if x.size < 1 or not np.all(np.isfinite(x)) or not np.all(np.isfinite(y)):
            raise ValueError("x and y must be finite and non-empty")
        if np.any(np.diff(x) <= 0.0):
            raise ValueError("x must be strictly increasing")
        if self.method not in ("pchip", "cubic"):
            raise ValueError(f"unknown method {self.method!r}")
        object.__setattr__(self, "x", _readonly(x))
        object.__setattr__(self, "y", _readonly(y))

    @property
    def n_outputs(self) -> int:
        """Number of outputs m."""
        return self.y.shape[1]

    @functools.cached_property
    def _bspline(self) -> tuple[np.ndarray, np.ndarray] | None:
        if self.x.size == 1:
            return None
        if self.method == "pchip":
            return _pchip_bspline(self.x, self.y)
        spl = make_interp_spline(self.x, self.y, k=3, bc_type="clamped")
        return np.asarray(spl.t), np.asarray(spl.c)

    def evaluate(self, x) -> np.ndarray:
        """Evaluate in NumPy.

        Parameters
        ----------
        x : float or array_like
            Abscissa(e).

        Returns
        -------
        numpy.ndarray
            Shape ``np.shape(x) + (m,)``.
        """
        xq = np.asarray(x, dtype=float)
        if self._bspline is None:
            return np.broadcast_to(self.y[0], xq.shape + (self.n_outputs,)).copy()
        knots, coeffs = self._bspline
        xc = np.clip(xq, self.x[0], self.x[-1])
        return np.asarray(BSpline(knots, coeffs, 3, extrapolate=False)(xc))

    @functools.cached_property
    def casadi_function(self) -> ca.Function:
        """CasADi SX function ``x -> y`` (m-by-1), built once per table."""
        xs = ca.SX.sym("x")
        if self._bspline is None:
            return ca.Function(self.name, [xs], [ca.DM(self.y[0]) + 0.0 * xs])
        knots, coeffs = self._bspline
        xm = ca.MX.sym("x")
        node = ca.bspline(xm, ca.DM(coeffs.reshape(-1)), [list(knots)], [3], self.n_outputs, {})
        inner = ca.Function(f"{self.name}_bspline", [xm], [node], {"never_inline": True})
        lo, hi = float(self.x[0]), float(self.x[-1])
        out = ca.if_else(xs < lo, ca.DM(self.y[0]), ca.if_else(xs >= hi, ca.DM(self.y[-1]), inner(xs)))
        return ca.Function(self.name, [xs], [out])

    def casadi(self, x):
        """Evaluate on a CasADi scalar (SX, MX or DM); returns an m-by-1 expression of the same type."""
        if not isinstance(x, _CASADI_TYPES):
            x = ca.DM(float(x))
        return self.casadi_function(x)


# ================================================================================================
# slender-body theory
# ================================================================================================
def cross_section_area(diameter):
    """Cross-section area S = pi d^2 / 4 [m^2] of a diameter d [m]."""
    return np.pi * np.asarray(diameter, dtype=float) ** 2 / 4.0


def _check_profile(stations, diameters) -> tuple[np.ndarray, np.ndarray]:
    s = np.asarray(stations, dtype=float).reshape(-1)
    d = np.asarray(diameters, dtype=float).reshape(-1)
    if s.size != d.size or s.size < 2:
        raise ValueError("stations and diameters must have the same length >= 2")
    if np.any(np.diff(s) < 0.0):
        raise ValueError("stations must be non-decreasing (repeat a station to model a step)")
    if np.unique(s).size < 2:
        raise ValueError("the profile needs at least two distinct stations")
    if np.any(d < 0.0) or not np.all(np.isfinite(d)) or not np.all(np.isfinite(s)):
        raise ValueError("diameters must be finite and non-negative")
    return s, d


def trapezoid_weights(stations) -> np.ndarray:
    """Trapezoidal-rule weights w_i = integral of the hat function of station i [m].

    Parameters
    ----------
    stations : array_like, shape (n,)
        Non-decreasing stations [m]; repeated stations share their tributary width.

    Returns
    -------
    numpy.ndarray, shape (n,)
        ``sum(w * f)`` is the trapezoidal integral of nodal values f.
    """
    s = np.asarray(stations, dtype=float).reshape(-1)
    w = np.zeros_like(s)
    ds = np.diff(s)
    w[:-1] += 0.5 * ds
    w[1:] += 0.5 * ds
    return w


def _segment_loads(s: np.ndarray, d: np.ndarray, reference_area: float) -> tuple[np.ndarray, np.ndarray]:
    """Hat-function loads of every profile segment on its left and right station.

    On a linear segment d = d_j + (dd/ds) u, dCN/ds = (pi/S_ref) d dd/ds, and with Delta d the
    diameter change: left load (pi Delta d/S_ref)(d_j/2 + Delta d/6), right load
    (pi Delta d/S_ref)(d_j/2 + Delta d/3). They do not depend on the segment length, so a step
    (zero length) is handled by the same formula.
    """
    dd = np.diff(d)
    scale = np.pi * dd / reference_area
    left = scale * (0.5 * d[:-1] + dd / 6.0)
    right = scale * (0.5 * d[:-1] + dd / 3.0)
    return left, right


def slender_body_cn_alpha_per_length(stations, diameters, reference_area) -> np.ndarray:
    """Slender-body normal-force slope per unit length dCN/ds at the profile stations [1/(m rad)].

    Parameters
    ----------
    stations : array_like, shape (n,)
        Non-decreasing stations s [m] from the nose tip; a station given twice is a diameter step.
    diameters : array_like, shape (n,)
        Body diameter at the stations [m]; the profile is linear between stations.
    reference_area : float
        Reference area S_ref [m^2].

    Returns
    -------
    numpy.ndarray, shape (n,)
        Consistent nodal values f_i = L_i / w_i (see module docstring): integrated with
        :func:`trapezoid_weights` they give exactly ``2 (S_base - S_nose) / S_ref`` and the exact
        first moment. Repeated stations carry the same value.
    """
    s, d = _check_profile(stations, diameters)
    left, right = _segment_loads(s, d, float(reference_area))
    loads = np.zeros_like(s)
    loads[:-1] += left
    loads[1:] += right
    unique_s, inverse = np.unique(s, return_inverse=True)
    unique_loads = np.bincount(inverse, weights=loads, minlength=unique_s.size)
    unique_w = trapezoid_weights(unique_s)
    return (unique_loads / unique_w)[inverse]


def slender_body_cn_alpha_total(stations, diameters, reference_area) -> float:
    """Total slender-body normal-force slope 2 (S_last - S_first) / S_ref [1/rad]."""
    s, d = _check_profile(stations, diameters)
    area = cross_section_area(d)
    return float(2.0 * (area[-1] - area[0]) / reference_area)


def slender_body_center_of_pressure(stations, diameters) -> float:
    """Exact slender-body centre of pressure of a piecewise-linear profile [m from the nose].

    Returns ``integral(s dS) / integral(dS)``; NaN if the net normal force vanishes (e.g. a body
    ending with zero base area).
    """
    s, d = _check_profile(stations, diameters)
    left, right = _segment_loads(s, d, 1.0)
    total = np.sum(left + right)
    moment = np.sum(left * s[:-1] + right * s[1:])
    if total == 0.0:
        return float("nan")
    return float(moment / total)


def _area_left_limit(query: np.ndarray, s: np.ndarray, d: np.ndarray) -> np.ndarray:
    """S(q^-): area just ahead of q (a step at q is not yet included); constant outside the body."""
    # np.interp with repeated abscissae returns the value of the *last* repeat; use the reversed
    # profile of -s to get the first repeat (the left limit).
    dq = np.interp(-query, -s[::-1], d[::-1])
    return cross_section_area(dq)


def strip_cn_alpha(strip_edges, profile_stations, profile_diameters, reference_area) -> np.ndarray:
    """Slender-body normal-force slope of each strip, integrated exactly [1/rad].

    Parameters
    ----------
    strip_edges : array_like, shape (k + 1,)
        Strictly increasing strip edges [m]. Strip j is ``[e_j, e_{j+1})``: a step located exactly
        on an edge belongs to the strip aft of it, except at the last edge, which is closed.
    profile_stations, profile_diameters : array_like
        Piecewise-linear diameter profile as in :func:`slender_body_cn_alpha_per_length`.
    reference_area : float
        Reference area S_ref [m^2].

    Returns
    -------
    numpy.ndarray, shape (k,)
        ``2 [S(e_{j+1}) - S(e_j)] / S_ref``; sums exactly to the total when the edges span the body.
    """
    s, d = _check_profile(profile_stations, profile_diameters)
    e = np.asarray(strip_edges, dtype=float).reshape(-1)
    if e.size < 2 or np.any(np.diff(e) <= 0.0):
        raise ValueError("strip_edges must be strictly increasing with at least two entries")
    area = _area_left_limit(e, s, d)
    area[-1] = cross_section_area(np.interp(e[-1], s, d))  # right limit at the closed last edge
    return 2.0 * np.diff(area) / float(reference_area)


# ================================================================================================
# Mach tables
# ================================================================================================
@dataclass(frozen=True, eq=False)
class NormalForceTable:
    """Normal-force slope per unit length dCN/ds(Mach, s), tabulated against Mach.

    Parameters
    ----------
    mach : array_like, shape (nm,)
        Strictly increasing Mach numbers.
    stations : array_like, shape (ns,)
        Body stations [m] from the nose tip (non-decreasing).
    cn_alpha_per_length : array_like, shape (nm, ns)
        dCN/ds [1/(m rad)] (consistent nodal values: integrate with :func:`trapezoid_weights`).
    method : {"pchip", "cubic"}
        Interpolation in Mach, see :class:`SmoothTable`. Outside the Mach range the end rows are held.
    """

    mach: np.ndarray
    stations: np.ndarray
    cn_alpha_per_length: np.ndarray
    method: Literal["pchip", "cubic"] = "pchip"
    _table: SmoothTable = field(init=False, repr=False)

    def __post_init__(self) -> None:
        mach = np.asarray(self.mach, dtype=float).reshape(-1)
        stations = np.asarray(self.stations, dtype=float).reshape(-1)
        values = np.asarray(self.cn_alpha_per_length, dtype=float)
        if values.ndim == 1 and mach.size == 1:
            values = values[None, :]
        if values.shape != (mach.size, stations.size):
            raise ValueError(f"cn_alpha_per_length must have shape {(mach.size, stations.size)}")
        if np.any(np.diff(stations) < 0.0):
            raise ValueError("stations must be non-decreasing")
        object.__setattr__(self, "mach", _readonly(mach))
        object.__setattr__(self, "stations", _readonly(stations))
        object.__setattr__(self, "cn_alpha_per_length", _readonly(values))
        object.__setattr__(self, "_table", SmoothTable(mach, values, self.method, "cn_alpha_per_length"))

    @classmethod
    def from_slender_body(cls, mach, stations, diameters, reference_area, method="pchip"):
        """Mach-independent table from slender-body theory on the profile stations."""
        mach = np.atleast_1d(np.asarray(mach, dtype=float))
        row = slender_body_cn_alpha_per_length(stations, diameters, reference_area)
        return cls(mach, np.asarray(stations, dtype=float), np.tile(row, (mach.size, 1)), method)

    def evaluate(self, mach) -> np.ndarray:
        """dCN/ds at the stations, shape ``np.shape(mach) + (ns,)`` [1/(m rad)]."""
        return self._table.evaluate(mach)

    def casadi(self, mach):
        """dCN/ds at the stations as an ns-by-1 CasADi expression of a scalar Mach (SX/MX/DM)."""
        return self._table.casadi(mach)

    def total(self, mach) -> np.ndarray:
        """Total CN_alpha [1/rad] (trapezoidal integral over the stations)."""
        return self.evaluate(mach) @ trapezoid_weights(self.stations)

    def center_of_pressure(self, mach) -> np.ndarray:
        """Centre of pressure [m from the nose] (NaN where the total vanishes)."""
        w = trapezoid_weights(self.stations)
        f = self.evaluate(mach)
        with np.errstate(invalid="ignore", divide="ignore"):
            return (f @ (w * self.stations)) / (f @ w)


@dataclass(frozen=True, eq=False)
class AxialForceTable:
    """Axial-force coefficient CA(Mach) (referred to the same S_ref), smooth in Mach.

    Parameters
    ----------
    mach : array_like, shape (n,)
        Strictly increasing Mach numbers.
    ca : array_like, shape (n,)
        Axial-force coefficient [-].
    method : {"pchip", "cubic"}
        Interpolation, see :class:`SmoothTable`; end values are held outside the table.
    """

    mach: np.ndarray
    ca: np.ndarray
    method: Literal["pchip", "cubic"] = "pchip"
    _table: SmoothTable = field(init=False, repr=False)

    def __post_init__(self) -> None:
        mach = np.asarray(self.mach, dtype=float).reshape(-1)
        coef = np.asarray(self.ca, dtype=float).reshape(-1)
        if coef.shape != mach.shape:
            raise ValueError("mach and ca must have the same length")
        object.__setattr__(self, "mach", _readonly(mach))
        object.__setattr__(self, "ca", _readonly(coef))
        object.__setattr__(self, "_table", SmoothTable(mach, coef, self.method, "axial_force"))

    def evaluate(self, mach) -> np.ndarray:
        """CA at the given Mach number(s), shape ``np.shape(mach)``."""
        return self._table.evaluate(mach)[..., 0]

    def casadi(self, mach):
        """CA as a 1-by-1 CasADi expression of a scalar Mach (SX/MX/DM)."""
        return self._table.casadi(mach)


def prandtl_glauert_factor(mach, epsilon: float = 0.05):
    r"""Regularised compressibility factor :math:`[(1 - M^2)^2 + \epsilon^2]^{-1/4}`.

    Equals the Prandtl-Glauert factor :math:`1/\sqrt{|1 - M^2|}` within 1 % for
    :math:`|1 - M^2| > 5 \epsilon` (M < 0.86 or M > 1.12 for the default) and is smooth, with maximum
    :math:`\epsilon^{-1/2}` (4.47) at M = 1, where linear theory is invalid. For lifting surfaces only;
    slender-body normal force is Mach-independent to first order.

    Parameters
    ----------
    mach : float, array_like or casadi.SX/MX/DM
        Mach number.
    epsilon : float
        Regularisation (> 0).

    Returns
    -------
    same type as ``mach``
    """
    if isinstance(mach, _CASADI_TYPES):
        return ((1.0 - mach**2) ** 2 + epsilon**2) ** (-0.25)
    m = np.asarray(mach, dtype=float)
    return ((1.0 - m**2) ** 2 + epsilon**2) ** (-0.25)
