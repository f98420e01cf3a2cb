r"""Equivalent mechanical models of lateral slosh in an upright, flat-bottomed circular cylinder.

Frame and conventions
---------------------
Tank radius :math:`R`, fill height :math:`h`, liquid mass :math:`m = \rho \pi R^2 h`. Heights are
measured along the tank axis from the tank bottom (the aft end of an upright tank accelerating
forward), positive toward the free surface. :math:`a \ge 0` is the apparent axial acceleration
(specific force) pressing the liquid onto the bottom. One model describes one lateral direction; the
same numbers hold in y and z. SI units throughout.

Linear potential theory (Abramson ed., NASA SP-106, 1966, ch. 6; Dodge, *The New "Dynamic Behavior
of Liquids in Moving Containers"*, SwRI 2000, ch. 3 and Table 3.1), with :math:`\xi_n` the roots of
:math:`J_1'(\xi) = 0`, :math:`q_n = \xi_n h / R`:

* frequency        :math:`\omega_n^2 = (a \xi_n / R) \tanh q_n`
* slosh mass       :math:`m_n = m \, 2 R \tanh q_n / [\xi_n (\xi_n^2 - 1) h]`
* pendulum length  :math:`L_n = a / \omega_n^2 = R / (\xi_n \tanh q_n)`; spring :math:`k_n = m_n \omega_n^2`
* mass (bob) height :math:`h_n = h - (2R/\xi_n) \tanh(q_n / 2)`
* hinge height      :math:`H_n = h_n + L_n = h - (R/\xi_n)(\cosh q_n - 2)/\sinh q_n`
* fixed mass        :math:`m_0 = m - \sum m_n`, at :math:`h_0` from
  :math:`m_0 h_0 + \sum m_n h_n = m h / 2` (liquid mass and centre of mass conserved)
* fixed inertia (pitch, about its own CG, :math:`l = \text{height} - h/2`)

  .. math::

     I_0 = m\Big[\frac{h^2}{12} - \frac{3R^2}{4}
           + \frac{16 R^3}{h}\sum_{n=1}^{\infty}\frac{\tanh(q_n/2)}{\xi_n^3(\xi_n^2-1)}\Big]
           - m_0 l_0^2 - \sum_{n=1}^{N} m_n l_n^2 .

:math:`H_n` is where the hydrodynamic force of mode n acts (wall and bottom pressure); :math:`h_n` is
where the pendulum bob hangs at rest. The spring-mass analog puts :math:`m_n` at :math:`h_n` and
assumes, as the usual vehicle equations do, that the load :math:`m_n a` acts on the tank at the
mass's displaced lateral position (the :math:`m_n a\,u_n` moment); the two analogs are then exactly
equivalent and share :math:`m_0, h_0, I_0`. The bracket in :math:`I_0` (:math:`= I_{solid} - 4\sum m_n
L_n h_n` over all modes) is the pitch inertia about the liquid CG of the analog with every slosh mass
frozen at rest. With all modes retained, :math:`I_0 + m_0 h_0^2` is the exact impulsive pitch inertia
about the bottom (free surface at zero pressure) and the analog gives the exact force and moment of
the potential solution in translation and pitch; modes beyond ``n_modes`` stay frozen at
:math:`h_n` inside :math:`m_0, h_0, I_0` (derivation and checks: docs/slosh.md).

Smooth-wall damping ratio of mode 1 (Mikishev & Dorozhkin 1961; SP-106 ch. 4; Dodge 2000 eq. 3.5;
:math:`\zeta = \delta / 2\pi`, with log decrement :math:`\delta = 4.98 \sqrt{\dots}`):

.. math::

   \zeta_1 = 0.79 \sqrt{\nu / \sqrt{a R^3}}\,\Big[1 + \frac{0.318}{\sinh(1.84 h/R)}
             \Big(1 + \frac{1 - h/R}{\cosh(1.84 h/R)}\Big)\Big].

Higher modes (not covered by the correlation) are scaled by the laminar Stokes-layer ratio
:math:`\zeta_n^{BL} / \zeta_1^{BL}` (wall + bottom layers, clean surface), with
:math:`\zeta_n^{BL} \propto (\xi_n \tanh q_n)^{-1/4}[(\xi_n^2+1)/(\xi_n^2-1) + 2\xi_n (1 - h/R)/\sinh 2q_n]`.
"""

from dataclasses import dataclass, fields
from functools import lru_cache

import numpy as np
from scipy import special

KINDS = ("spring-mass", "pendulum")
_SERIES_TERMS = 2000  # terms of the fixed-inertia series; they fall off as xi_n**-5


@dataclass(frozen=True)
class SloshModel:
    """Equivalent mechanical model of one tank, for one lateral direction (identical in y and z).

    Attributes
    ----------
    kind : str
        ``"spring-mass"`` or ``"pendulum"``.
    liquid_mass, fill_height, radius, axial_accel : float
        Inputs: kg, m (h), m (R), m/s^2 (a).
    frequencies : ndarray, shape (n,)
        Natural frequencies omega_n [rad/s].
    slosh_masses : ndarray, shape (n,)
        m_n [kg].
    slosh_heights : ndarray, shape (n,)
        Height above the bottom [m] of m_n (spring-mass) or of the bob at rest (pendulum); the two agree.
    pendulum_lengths : ndarray, shape (n,)
        L_n = a / omega_n^2 = R / (xi_n tanh(xi_n h/R)) [m], reported for both kinds.
    hinge_heights : ndarray, shape (n,)
        Pendulum hinge (point of action of the mode force) above the bottom [m], slosh_heights + L_n.
    spring_stiffness_per_accel : ndarray, shape (n,)
        k_n / a = m_n omega_n^2 / a [kg/m]; depends on the fill only, multiply by the current a.
    damping_ratios : ndarray, shape (n,)
        Modal damping ratios (fraction of critical).
    fixed_mass, fixed_height, fixed_inertia : float
        m_0 [kg], h_0 above the bottom [m] and pitch inertia of m_0 about its own CG [kg m^2].
    """

    kind: str
    liquid_mass: float
    fill_height: float
    radius: float
    axial_accel: float
    frequencies: np.ndarray
    slosh_masses: np.ndarray
    slosh_heights: np.ndarray
    pendulum_lengths: np.ndarray
    hinge_heights: np.ndarray
    spring_stiffness_per_accel: np.ndarray
    damping_ratios: np.ndarray
    fixed_mass: float
    fixed_height: float
    fixed_inertia: float

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, np.ndarray):
                value = np.array(value, dtype=float)
                value.setflags(write=False)
                object.__setattr__(self, f.name, value)

    @property
    def frequencies_hz(self) -> np.ndarray:
        """Natural frequencies in Hz, omega_n / (2 pi)."""
        return self.frequencies / (2.0 * np.pi)


def _number(name, value, expected, ok):
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r}: expected a real number {expected}") from None
    if not (np.isfinite(x) and ok(x)):
        raise ValueError(f"{name} = {value!r}: expected a finite number {expected}")
    return x


def _positive(name, value, unit):
    return _number(name, value, f"> 0 [{unit}]", lambda x: x > 0.0)


def _count(name, value):
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ValueError(f"{name} = {value!r}: expected an integer >= 1")
    return int(value)


@lru_cache(maxsize=8)
def _roots(n):
    roots = special.jnp_zeros(1, n)
    roots.setflags(write=False)
    return roots


def bessel_roots(n) -> np.ndarray:
    """First ``n`` positive roots of J1'(x) = 0 (1.84118, 5.33144, 8.53632, ...).

    Parameters
    ----------
    n : int
        Number of roots, >= 1.

    Returns
    -------
    ndarray, shape (n,)
        The roots xi_1 < xi_2 < ... (Abramowitz & Stegun Table 9.5, j'_{1,s}).
    """
    return _roots(_count("n", n)).copy()


def _csch(q):
    """1/sinh(q) for q > 0 without overflow."""
    return 2.0 * np.exp(-q) / -np.expm1(-2.0 * q)


def _boundary_layer_shape(xi, h_over_r):
    """Laminar Stokes-layer damping of mode xi without the factor sqrt(nu/sqrt(a R^3))/2."""
    q = xi * h_over_r
    bracket = (xi**2 + 1.0) / (xi**2 - 1.0) + 2.0 * xi * (1.0 - h_over_r) * _csch(2.0 * q)
    return bracket / np.sqrt(2.0 * np.sqrt(xi * np.tanh(q)))


def smooth_wall_damping(radius, fill_height, axial_accel, kinematic_viscosity, mode=1) -> float:
    """Viscous damping ratio of lateral slosh in a smooth-walled cylinder (no baffles).

    Mode 1 is the Mikishev & Dorozhkin (1961) correlation as given in Dodge (2000) eq. 3.5 and
    NASA SP-106 ch. 4 (a damping ratio, i.e. the log decrement divided by 2 pi). Modes >= 2 are not
    covered by the correlation; they are scaled from mode 1 by the ratio of the laminar Stokes
    boundary-layer damping of the two modes (docs/slosh.md), an extrapolation.

    Parameters
    ----------
    radius : float
        Tank radius R [m], > 0.
    fill_height : float
        Fill height h [m], > 0.
    axial_accel : float
        Apparent axial acceleration a [m/s^2], > 0 (the correlation diverges at a = 0).
    kinematic_viscosity : float
        nu [m^2/s], > 0.
    mode : int, optional
        Mode number n >= 1.

    Returns
    -------
    float
        Damping ratio zeta_n (fraction of critical).

    Notes
    -----
    An empirical fit for clean tanks (scatter of tens of percent). The depth factor grows as R/h for
    very shallow fills, where the fit is extrapolated far beyond its data.
    """
    r = _positive("radius", radius, "m")
    h = _positive("fill_height", fill_height, "m")
    a = _number("axial_accel", axial_accel, "> 0 [m/s^2] (the correlation diverges at zero g)",
                lambda x: x > 0.0)
    nu = _positive("kinematic_viscosity", kinematic_viscosity, "m^2/s")
    n = _count("mode", mode)
    x = h / r
    sech = 2.0 * np.exp(-1.84 * x) / (1.0 + np.exp(-3.68 * x))
    depth = 1.0 + 0.318 * _csch(1.84 * x) * (1.0 + (1.0 - x) * sech)
    zeta = 0.79 * np.sqrt(nu / np.sqrt(a * r**3)) * depth
    if n > 1:
        xi = _roots(n)
        zeta *= _boundary_layer_shape(xi[n - 1], x) / _boundary_layer_shape(xi[0], x)
    return float(zeta)


def cylinder_slosh(radius, fill_height, density, axial_accel, *, n_modes=1, kind="spring-mass",
                   kinematic_viscosity=None, damping_ratio=None) -> SloshModel:
    """Spring-mass or pendulum slosh analog of an upright flat-bottomed circular cylinder.

    Parameters
    ----------
    radius : float
        Tank radius R [m], > 0.
    fill_height : float
        Liquid fill height h above the flat bottom [m], > 0.
    density : float
        Liquid density [kg/m^3], > 0.
    axial_accel : float
        Apparent axial acceleration a [m/s^2], >= 0. At a = 0 the frequencies are 0; the lengths,
        masses, heights and stiffness per unit acceleration depend on the fill only.
    n_modes : int, optional
        Number of slosh modes n >= 1; higher modes stay frozen inside the fixed mass.
    kind : {"spring-mass", "pendulum"}, optional
        Analog type; the two share all parameters (see the module notes).
    kinematic_viscosity : float, optional
        nu [m^2/s]; damping from :func:`smooth_wall_damping` (requires a > 0).
    damping_ratio : float or array_like, optional
        Damping ratio for every mode or one per mode (e.g. for baffles); overrides the viscosity.
        With neither given, the damping is 0.

    Returns
    -------
    SloshModel
        Heights above the tank bottom; the model conserves liquid mass and centre of mass.
    """
    r = _positive("radius", radius, "m")
    h = _positive("fill_height", fill_height, "m")
    rho = _positive("density", density, "kg/m^3")
    a = _number("axial_accel", axial_accel, ">= 0 [m/s^2]", lambda x: x >= 0.0)
    n = _count("n_modes", n_modes)
    if kinematic_viscosity is not None:
        _positive("kinematic_viscosity", kinematic_viscosity, "m^2/s")
    if kind not in KINDS:
        raise ValueError(f"kind = {kind!r}: expected one of {KINDS}")

    m = rho * np.pi * r**2 * h
    xi = _roots(max(n, _SERIES_TERMS))
    q = xi * h / r
    t = np.tanh(q)
    masses = m * 2.0 * r * t / (xi * (xi**2 - 1.0) * h)
    heights = h - 2.0 * r / xi * np.tanh(0.5 * q)
    lengths = r / (xi * t)
    frozen_inertia = m * (h**2 / 12.0 - 0.75 * r**2
                          + 16.0 * r**3 / h * np.sum(np.tanh(0.5 * q) / (xi**3 * (xi**2 - 1.0))))

    xi, t, masses, heights, lengths = xi[:n], t[:n], masses[:n], heights[:n], lengths[:n]
    m0 = m - masses.sum()
    h0 = (0.5 * m * h - masses @ heights) / m0
    i0 = frozen_inertia - m0 * (h0 - 0.5 * h) ** 2 - masses @ (heights - 0.5 * h) ** 2

    if damping_ratio is not None:
        zeta = np.asarray(damping_ratio, dtype=float)
        if zeta.ndim > 1 or zeta.size not in (1, n) or not np.all(np.isfinite(zeta) & (zeta >= 0.0)):
            raise ValueError(f"damping_ratio = {damping_ratio!r}: expected a finite value >= 0, "
                             f"or {n} of them (one per mode)")
        zeta = np.broadcast_to(zeta.reshape(-1), (n,))
    elif kinematic_viscosity is not None:
        zeta = np.array([smooth_wall_damping(r, h, a, kinematic_viscosity, mode=k) for k in range(1, n + 1)])
    else:
        zeta = np.zeros(n)

    return SloshModel(
        kind=kind, liquid_mass=m, fill_height=h, radius=r, axial_accel=a,
        frequencies=np.sqrt(a * xi * t / r), slosh_masses=masses, slosh_heights=heights,
        pendulum_lengths=lengths, hinge_heights=heights + lengths,
        spring_stiffness_per_accel=masses * xi * t / r, damping_ratios=zeta,
        fixed_mass=float(m0), fixed_height=float(h0), fixed_inertia=float(i0),
    )
