r"""Horizontal wind against altitude: tabulated profile, linear shear layer and 1-cosine discrete gust.

Frame
-----
Launch frame L: :math:`x_L` up (local vertical at the pad), :math:`y_L` downrange,
:math:`z_L = x_L \times y_L` (cross-range). The wind is horizontal (zero :math:`x_L` component).
Directions are those the wind blows **toward**, in degrees from :math:`+y_L` toward :math:`+z_L`:
a wind of speed :math:`V` and direction :math:`\theta` is :math:`(0, V\cos\theta, V\sin\theta)`.
So 0 deg is a tail wind for a vehicle flying downrange, 180 deg a head wind.

Model
-----
.. math::

   \mathbf{w}(z) = \mathbf{w}_{prof}(z) + \Delta V_s\, r\!\left(\tfrac{z - z_s}{\Delta_s}\right)
   \mathbf{e}(\theta_s) + g(z)\, \mathbf{e}(\theta_g), \qquad
   \mathbf{e}(\theta) = (0, \cos\theta, \sin\theta).

* **Profile** :math:`\mathbf{w}_{prof}`: the tabulated speeds/directions are converted to components
  :math:`(u_y, u_z)` at the nodes and each component is interpolated (not speed and direction, which
  would need angle unwrapping and misbehaves where the speed passes through zero). Interpolation is
  the monotone cubic Hermite (PCHIP, no overshoot between nodes) of :class:`rocketflex.aero.tables.SmoothTable`,
  with zero slope at the end nodes and the end values held outside the table: C1 in altitude.
* **Shear layer**: the speed increment :math:`\Delta V_s` is added along :math:`\theta_s` over the layer
  :math:`z_s \le z \le z_s + \Delta_s`, linearly in the middle of the layer, with the two corners
  rounded by quadratic blends over a fraction :math:`\beta` (default 0.1) of the thickness so that
  the profile is C1 (:math:`r'` is a trapezoid):

  .. math::

     r(\zeta) = \frac{Q(\zeta) - Q(\zeta - \beta) - Q(\zeta - 1 + \beta) + Q(\zeta - 1)}
                     {\beta (1 - \beta)},

  with :math:`\zeta = (z - z_s)/\Delta_s`,
  :math:`Q(x) = \max(x, 0)^2 / 2`; :math:`r = 0` below the layer, 1 above, and the mean shear over the
  layer is exactly :math:`\Delta V_s / \Delta_s`.
* **Discrete gust** (1-cosine): with start altitude :math:`z_0`, gust gradient (half-wavelength,
  "thickness") :math:`H` and peak :math:`V_g`,

  .. math:: g(z) = \frac{V_g}{2}\left[1 - \cos\frac{\pi (z - z_0)}{H}\right], \quad z_0 \le z \le z_0 + 2H,

  and 0 elsewhere: the gust builds up over :math:`H` to :math:`V_g` at :math:`z_0 + H` and decays over
  :math:`H`, total length :math:`2H`. This is the discrete-gust shape of 14 CFR 25.341(a)(2) (H "the
  distance for the gust to reach its peak velocity", :math:`0 \le s \le 2H`) and of the NASA launch
  vehicle discrete gust (Leahy, "Discrete Gust Model for Launch Vehicle Assessments", NASA MSFC, AMS
  2008, NTRS 20080014847, parameterised by the gust half-wavelength; NASA-HDBK-1001 ch. 2). It is
  C1 (value and slope vanish at both ends); its curvature jumps at the ends.

The CasADi version uses the same B-spline coefficients and the same closed-form shear and gust terms
(``fmax``/``fmin`` in place of NumPy's), so NumPy and CasADi agree to rounding.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from rocketflex.aero.tables import SmoothTable

__all__ = ["WindModel"]

_CASADI_TYPES = (ca.SX, ca.MX, ca.DM)


def _ops(x):
    """(maximum, minimum, cos) for NumPy or CasADi operands."""
    if isinstance(x, _CASADI_TYPES):
        return ca.fmax, ca.fmin, ca.cos
    return np.maximum, np.minimum, np.cos


def _shear_ramp(zeta, blend: float):
    """C1 unit ramp: 0 for zeta <= 0, 1 for zeta >= 1, linear with quadratic corners of width blend."""
    fmax, _, _ = _ops(zeta)

    def q(x):
        return 0.5 * fmax(x, 0.0) ** 2

    return (q(zeta) - q(zeta - blend) - q(zeta - 1.0 + blend) + q(zeta - 1.0)) / (blend * (1.0 - blend))


def _one_minus_cosine(z, z0: float, half_wavelength: float, peak: float):
    """(peak/2)(1 - cos(pi (z - z0)/H)) on [z0, z0 + 2H], 0 elsewhere (argument clipped: C1)."""
    fmax, fmin, cos = _ops(z)
    zeta = fmin(fmax((z - z0) / half_wavelength, 0.0), 2.0)
    return 0.5 * peak * (1.0 - cos(math.pi * zeta))


@dataclass(frozen=True, eq=False)
class WindModel:
    """Horizontal wind profile with optional linear shear layer and 1-cosine discrete gust.

    Parameters
    ----------
    altitudes : array_like, shape (n,)
        Strictly increasing profile altitudes [m] (n >= 1; one node = uniform wind).
    speeds : array_like, shape (n,)
        Horizontal wind speed at the nodes [m/s] (>= 0).
    directions_deg : array_like, shape (n,)
        Direction the wind blows toward [deg], from launch-frame +y (downrange) toward +z.
    gust_altitude : float or None
        Altitude z0 where the gust starts [m]; None disables the gust.
    gust_thickness : float
        Gust gradient H (half-wavelength) [m]; the gust spans [z0, z0 + 2H] and peaks at z0 + H.
    gust_speed : float
        Peak gust speed V_g [m/s] (may be negative).
    gust_direction_deg : float
        Direction of the gust velocity [deg], same convention.
    shear_altitude : float or None
        Bottom z_s of the shear layer [m]; None disables it.
    shear_thickness : float
        Thickness of the shear layer [m] (> 0 when enabled).
    shear_speed_change : float
        Speed added across the layer [m/s] (held above the layer).
    shear_direction_deg : float
        Direction of the added velocity [deg], same convention (default downrange).
    shear_blend_fraction : float
        Fraction of the layer thickness rounded at each corner, in (0, 0.5].
    """

    altitudes: np.ndarray
    speeds: np.ndarray
    directions_deg: np.ndarray
    gust_altitude: float | None = None
    gust_thickness: float = 0.0
    gust_speed: float = 0.0
    gust_direction_deg: float = 0.0
    shear_altitude: float | None = None
    shear_thickness: float = 0.0
    shear_speed_change: float = 0.0
    shear_direction_deg: float = 0.0
    shear_blend_fraction: float = 0.1
    _profile: SmoothTable = field(init=False, repr=False)

    def __post_init__(self) -> None:
        alt = np.asarray(self.altitudes, dtype=float).reshape(-1)
        spd = np.asarray(self.speeds, dtype=float).reshape(-1)
        dirs = np.asarray(self.directions_deg, dtype=float).reshape(-1)
        if not (alt.size == spd.size == dirs.size) or alt.size < 1:
            raise ValueError("altitudes, speeds and directions_deg must have the same length >= 1")
        if np.any(spd < 0.0):
            raise ValueError("speeds must be non-negative (use the direction to reverse a wind)")
        if self.gust_altitude is not None and not self.gust_thickness > 0.0:
            raise ValueError("gust_thickness must be > 0 when the gust is enabled")
        if self.shear_altitude is not None and not self.shear_thickness > 0.0:
            raise ValueError("shear_thickness must be > 0 when the shear layer is enabled")
        if not 0.0 < self.shear_blend_fraction <= 0.5:
            raise ValueError("shear_blend_fraction must be in (0, 0.5]")
        for name, value in (("altitudes", alt), ("speeds", spd), ("directions_deg", dirs)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        theta = np.deg2rad(dirs)
        components = np.column_stack([spd * np.cos(theta), spd * np.sin(theta)])
        # validates the altitudes (strictly increasing, finite)
        object.__setattr__(self, "_profile", SmoothTable(alt, components, "pchip", "wind_profile"))

    def _increments(self, z):
        """(u_y, u_z) of shear + gust at altitude z (NumPy array or CasADi scalar)."""
        du_y = 0.0 * z
        du_z = 0.0 * z
        if self.shear_altitude is not None:
            ramp = _shear_ramp((z - self.shear_altitude) / self.shear_thickness, self.shear_blend_fraction)
            th = math.radians(self.shear_direction_deg)
            du_y = du_y + self.shear_speed_change * math.cos(th) * ramp
            du_z = du_z + self.shear_speed_change * math.sin(th) * ramp
        if self.gust_altitude is not None:
            gust = _one_minus_cosine(z, self.gust_altitude, self.gust_thickness, self.gust_speed)
            th = math.radians(self.gust_direction_deg)
            du_y = du_y + math.cos(th) * gust
            du_z = du_z + math.sin(th) * gust
        return du_y, du_z

    def velocity(self, altitude) -> np.ndarray:
        """Wind velocity in the launch frame [x_up, y_downrange, z_cross] [m/s] (NumPy).

        Parameters
        ----------
        altitude : float or array_like
            Altitude [m].

        Returns
        -------
        numpy.ndarray
            Shape ``np.shape(altitude) + (3,)``; the vertical component is zero.
        """
        z = np.asarray(altitude, dtype=float)
        uv = self._profile.evaluate(z)
        du_y, du_z = self._increments(z)
        out = np.zeros(z.shape + (3,))
        out[..., 1] = uv[..., 0] + du_y
        out[..., 2] = uv[..., 1] + du_z
        return out

    @functools.cached_property
    def casadi_function(self) -> ca.Function:
        """CasADi SX function ``altitude -> wind velocity (3x1)``, built once per model."""
        z = ca.SX.sym("altitude")
        uv = self._profile.casadi(z)
        du_y, du_z = self._increments(z)
        w = ca.vertcat(ca.SX(0.0), uv[0] + du_y, uv[1] + du_z)
        return ca.Function("wind_velocity", [z], [w], ["altitude"], ["wind"])

    def casadi(self, altitude):
        """Wind velocity (3-by-1, launch frame) as a CasADi expression of a scalar altitude (SX/MX/DM).

        C1 in altitude; contains no symbols other than ``altitude``.

        Parameters
        ----------
        altitude : casadi.SX, casadi.MX, casadi.DM or float
            Altitude [m] (a scalar).

        Returns
        -------
        casadi.SX, casadi.MX or casadi.DM
            The wind velocity [m/s], 3-by-1, launch frame.
        """
        if not isinstance(altitude, _CASADI_TYPES):
            altitude = ca.DM(float(altitude))
        return self.casadi_function(altitude)


def wind_model(vehicle) -> WindModel:
    """The wind of a vehicle's flight data (profile, shear and gust) as a :class:`WindModel`.

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle; its ``flight.wind`` table is used.

    Returns
    -------
    WindModel
        Wind velocity in the launch frame against altitude.
    """
    w = vehicle.flight.wind
    kw = {}
    if w.gust is not None:
        kw.update(gust_altitude=w.gust.altitude, gust_thickness=w.gust.thickness, gust_speed=w.gust.speed,
                  gust_direction_deg=w.gust.direction_deg)
    if w.shear is not None:
        kw.update(shear_altitude=w.shear.altitude, shear_thickness=w.shear.thickness,
                  shear_speed_change=w.shear.speed_change)
    return WindModel(np.array(w.altitude), np.array(w.speed), np.array(w.direction_deg), **kw)
