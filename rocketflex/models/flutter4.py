r"""Reduced flutter model of a liquid rocket: bending y, bending z, torsion and slosh (docs/flutter4.md, "flutter4").

A consistent reduction of the seed paper's four-degree-of-freedom model (sec. IV, eqs. 27-35). Taken
literally those equations have no flutter (their plunges are orthogonal, no generalized force depends on a
displacement, and an axisymmetric strip gives no torsion moment); this model keeps their intent (bending in
two planes, torsion, slosh, strip aerodynamics) with enough freedom for a coalescence to exist. The
derivation, the mechanism and the departures from the seed are in ``docs/flutter4.md``.

Coordinates ``q = (eta, sigma)``: the first ``n_b`` free-free bending modes per plane (``eta.bend_y.k``,
``eta.bend_z.k``), the first torsion mode (``eta.torsion.1``) of the vehicle with its liquid frozen, and the
lateral displacements ``sigma = (slosh.<tank>.1.y, slosh.<tank>.1.z)`` of one tank's first slosh mass relative
to the tank wall. Per unit coordinate, ``D`` (2 x n) is the lateral (y, z) displacement of the tank wall at the
slosh mass, ``H`` that at the pendulum hinge, ``d_j, t_j`` (2 x n) the lateral displacement and the slope
``(du_y/ds, du_z/ds)`` of aerodynamic strip ``j``, ``d_e, t_e`` those of the thrust point of engine ``e``::

    M = [[diag(m),  m_s D^T],      K(V) = [[diag(m w^2) + K_G + K_T + q(V) K_a + k_s L^T L,  -k_s L^T],
         [m_s D,    m_s I2 ]]              [-k_s L,                                           k_s I2  ]]

    C(V) = [[diag(2 zeta w m) + (rho V / 2) C_a,  0        ],     q(V) = rho V^2 / 2,   L = H - D,
            [0,                                   c_s I2   ]]     k_s = m_s w_s^2,  c_s = 2 zeta_s w_s m_s

    K_a = S sum_j CN_j d_j^T t_j    (aerodynamic stiffness: local angle of attack from the elastic slope)
    C_a = S sum_j CN_j d_j^T d_j    (aerodynamic damping: local angle of attack from the lateral velocity / V)
    K_T = sum_e T_e d_e^T t_e       (follower thrust: the thrust turns with the local slope)
    K_G = -int N(s) (u_y'^T u_y' + u_z'^T u_z') ds   (geometric stiffness of the axial load N, compression > 0)

The strip load is the quasi-steady ``F_j = -q S CN_j (u'(s_j) + du/dt(s_j) / V)`` of the full model
(:mod:`rocketflex.eom.model`), with ``u' = du/ds`` (s aft). ``V`` is the flight speed at the frozen density,
Mach, axial acceleration and thrust of a time of flight; the axial load (and so ``K_G``) is frozen at its
flight value. The slosh mass rides on the wall at its rest station; its restoring force acts at the hinge
(``docs/slosh.md``: the mode's force acts at the hinge height, the same as the spring-mass analog with the
axial load ``m_s a`` at the displaced mass). ``slosh=False`` freezes the liquid (``sigma = 0``), which leaves
the frozen-liquid modes of the basis. Torsion is coupled only through asymmetry: an off-axis slosh mass
(``D`` and ``H`` have torsion columns ``(-z, y) th_x``), off-axis strips or thrust points, or mode shapes of an
asymmetric structure with lateral content. On an axisymmetric vehicle with a core tank it is decoupled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.linalg import expm

from rocketflex.analysis.eigen import coordinate_shares, eig_first_order
from rocketflex.analysis.flutter import FlutterModel, FlutterSweep, flutter_sweep
from rocketflex.eom import layout as lay

__all__ = ["Flutter4Params", "params_from_vehicle", "synthetic_params", "flutter4_model", "flutter4_matrices",
           "flutter4_speed", "time_response", "single_mode_divergence_q", "restrict", "free_free_beam_mode",
           "slender_body_strips", "branch_labels", "FREE_FREE_BETA_L"]

#: beta_n L of the first free-free bending modes of a uniform Euler-Bernoulli beam (cosh x cos x = 1).
FREE_FREE_BETA_L = (4.730040744862704, 7.853204624095838, 10.995607838001671, 14.137165491257464)

_ARRAY_FIELDS = ("generalized_mass", "omega", "damping_ratio", "strip_stations", "strip_cn_alpha", "strip_disp",
                 "strip_slope", "geometric_stiffness", "thrust", "thrust_disp", "thrust_slope", "tank_disp",
                 "hinge_disp")


def _readonly(a) -> np.ndarray:
    a = np.array(a, dtype=float, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Flutter4Params:
    """Every number the reduced model uses (SI units; coordinates per unit modal amplitude).

    Elastic coordinates are modal amplitudes: bending modes are normalised to a largest core translation of
    1 m (coordinate in m, generalized mass in kg), the torsion mode to a largest twist of 1 rad (coordinate in
    rad, generalized mass in kg m^2). "Per unit coordinate" below means per m or per rad accordingly.

    Attributes
    ----------
    coordinate_names : tuple of str
        The ``n`` elastic coordinates, e.g. ``eta.bend_y.1``, ``eta.bend_z.1``, ``eta.torsion.1``.
    generalized_mass : (n,) ndarray
        Modal masses of the frozen-liquid modes [kg; kg m^2 for torsion] (the chosen slosh mass included,
        rigidly at its station).
    omega : (n,) ndarray
        Frozen-liquid modal circular frequencies [rad/s].
    damping_ratio : (n,) ndarray
        Structural modal damping ratios [-].
    strip_stations : (ns,) ndarray
        Aerodynamic strip load points [m] (aft from the nose).
    strip_cn_alpha : (ns,) ndarray
        Normal-force slope of each strip [1/rad], referred to ``reference_area``, at the frozen Mach.
    reference_area : float
        Aerodynamic reference area [m^2].
    strip_disp : (ns, 2, n) ndarray
        Lateral (y, z) displacement of each strip's load point [m per unit coordinate].
    strip_slope : (ns, 2, n) ndarray
        Slope ``(du_y/ds, du_z/ds) = (-th_z, th_y)`` of the strip axis (s aft) [rad per unit coordinate].
    density : float
        Frozen air density [kg/m^3].
    geometric_stiffness : (n, n) ndarray
        ``K_G = -int N(s) (u_y' u_y' + u_z' u_z') ds`` for the frozen axial compression ``N(s)`` [N/m; N m/rad,
        N for mixed entries].
    thrust : (ne,) ndarray
        Thrust of each burning engine (follower force) [N].
    thrust_disp, thrust_slope : (ne, 2, n) ndarray
        Lateral displacement [m] and slope [rad] per unit coordinate of each engine's thrust point/axis.
    tank : str
        Tank whose first slosh mode is modelled.
    tank_station : float
        Rest station of the slosh mass [m].
    tank_disp : (2, n) ndarray
        Lateral displacement of the tank wall at the slosh mass (``D``) [m per unit coordinate].
    hinge_disp : (2, n) ndarray
        Lateral displacement of the wall at the pendulum hinge, ``pendulum_length`` forward (``H``) [m per unit
        coordinate].
    slosh_mass : float
        Slosh mass [kg].
    slosh_frequency : float
        ``sqrt(k_s / m_s)`` under ``axial_accel`` [rad/s].
    slosh_damping_ratio : float
        Slosh damping ratio [-].
    axial_accel : float
        Frozen axial specific force [m/s^2] (documentation: it set the slosh frequency, ``K_G`` and ``thrust``).
    mach : float
        Frozen Mach number of ``strip_cn_alpha`` [-].
    pendulum_length : float
        ``axial_accel / slosh_frequency^2`` [m] (hinge above the mass).
    time : float or None, optional
        Time of flight of the frozen condition [s].
    reference_speed : float
        Flight speed at ``time`` [m/s] (default ``v_max`` = 3x this).
    reference_dynamic_pressure : float
        Dynamic pressure at ``time`` [Pa].
    description : str
        Where the numbers come from, in words.
    extras : dict
        Further data of the frozen condition, for documentation (e.g. ``altitude`` [m], ``axial_force`` [N]).
    """

    coordinate_names: tuple[str, ...]
    generalized_mass: np.ndarray
    omega: np.ndarray
    damping_ratio: np.ndarray
    strip_stations: np.ndarray
    strip_cn_alpha: np.ndarray
    reference_area: float
    strip_disp: np.ndarray
    strip_slope: np.ndarray
    density: float
    geometric_stiffness: np.ndarray
    thrust: np.ndarray
    thrust_disp: np.ndarray
    thrust_slope: np.ndarray
    tank: str
    tank_station: float
    tank_disp: np.ndarray
    hinge_disp: np.ndarray
    slosh_mass: float
    slosh_frequency: float
    slosh_damping_ratio: float
    axial_accel: float = 0.0
    mach: float = 0.0
    pendulum_length: float = 0.0
    time: float | None = None
    reference_speed: float = float("nan")
    reference_dynamic_pressure: float = float("nan")
    description: str = ""
    extras: dict = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        for name in _ARRAY_FIELDS:
            object.__setattr__(self, name, _readonly(getattr(self, name)))
        object.__setattr__(self, "coordinate_names", tuple(str(c) for c in self.coordinate_names))
        n = len(self.coordinate_names)
        ns = self.strip_stations.size
        ne = self.thrust.size
        expect = {"generalized_mass": (n,), "omega": (n,), "damping_ratio": (n,), "strip_stations": (ns,),
                  "strip_cn_alpha": (ns,), "strip_disp": (ns, 2, n), "strip_slope": (ns, 2, n),
                  "geometric_stiffness": (n, n), "thrust": (ne,), "thrust_disp": (ne, 2, n),
                  "thrust_slope": (ne, 2, n), "tank_disp": (2, n), "hinge_disp": (2, n)}
        for name, shape in expect.items():
            if getattr(self, name).shape != shape:
                raise ValueError(f"Flutter4Params.{name}: shape {getattr(self, name).shape}, expected {shape}")
        for name in ("reference_area", "density", "slosh_mass", "slosh_frequency", "slosh_damping_ratio"):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"Flutter4Params.{name} = {value!r}: expected a finite value >= 0")
            object.__setattr__(self, name, value)
        if np.any(self.generalized_mass <= 0) or np.any(self.omega < 0):
            raise ValueError("Flutter4Params: generalized masses must be > 0 and frequencies >= 0")
        # the frozen-liquid modal mass contains the slosh mass: what is left without it must stay positive
        rest = np.diag(self.generalized_mass) - self.slosh_mass * self.tank_disp.T @ self.tank_disp
        if np.min(np.linalg.eigvalsh(0.5 * (rest + rest.T))) <= 0:
            raise ValueError("Flutter4Params: diag(generalized_mass) - slosh_mass D^T D is not positive definite; "
                             "the generalized masses must include the (frozen) slosh mass")

    # ------------------------------------------------------------------ derived quantities
    @property
    def n(self) -> int:
        """Number of elastic coordinates."""
        return len(self.coordinate_names)

    @property
    def slosh_names(self) -> tuple[str, str]:
        """Names of the two slosh coordinates, ``slosh.<tank>.1.y`` and ``slosh.<tank>.1.z``."""
        return tuple(lay.slosh_name(lay.slosh_mode_name(self.tank, 1), d) for d in lay.LATERAL)

    def names(self, slosh: bool = True) -> tuple[str, ...]:
        """Coordinate names of :func:`flutter4_model` (elastic, then the two slosh coordinates).

        Parameters
        ----------
        slosh : bool
            With the slosh coordinates (when the slosh mass is positive).

        Returns
        -------
        tuple of str
            :attr:`coordinate_names`, then :attr:`slosh_names` if modelled.
        """
        return self.coordinate_names + (self.slosh_names if _has_slosh(self, slosh) else ())

    def dynamic_pressure(self, speed: float) -> float:
        """Dynamic pressure ``rho V^2 / 2`` at the frozen density.

        Parameters
        ----------
        speed : float
            Flight speed [m/s].

        Returns
        -------
        float
            Dynamic pressure [Pa].
        """
        return 0.5 * self.density * float(speed) ** 2

    @property
    def aero_stiffness_per_q(self) -> np.ndarray:
        """``K_a = S sum_j CN_j d_j^T t_j`` [m^2 per unit coordinates]: ``q K_a`` is the aerodynamic stiffness."""
        return self.reference_area * np.einsum("j,jci,jck->ik", self.strip_cn_alpha, self.strip_disp,
                                               self.strip_slope)

    @property
    def aero_damping_per_rho_v(self) -> np.ndarray:
        """``C_a = S sum_j CN_j d_j^T d_j``: ``(rho V / 2) C_a`` is the aerodynamic damping."""
        return self.reference_area * np.einsum("j,jci,jck->ik", self.strip_cn_alpha, self.strip_disp,
                                               self.strip_disp)

    @property
    def thrust_stiffness(self) -> np.ndarray:
        """``K_T = sum_e T_e d_e^T t_e`` [N/m]: the follower thrust (non-symmetric)."""
        return np.einsum("e,eci,eck->ik", self.thrust, self.thrust_disp, self.thrust_slope)

    def summary(self) -> dict:
        """Scalar summary (frequencies in Hz, masses, flight condition).

        Returns
        -------
        dict
            ``time_s`` [s], ``tank``, ``frequencies_hz`` (coordinate -> [Hz]), ``slosh_frequency_hz`` [Hz],
            ``slosh_mass_kg`` [kg], ``density`` [kg/m^3], ``mach`` [-], ``axial_accel`` [m/s^2],
            ``reference_speed_mps`` [m/s], ``total_thrust_n`` [N], ``total_cn_alpha`` [1/rad].
        """
        return {"time_s": self.time, "tank": self.tank, "frequencies_hz": dict(zip(
            self.coordinate_names, (self.omega / (2 * np.pi)).round(4).tolist(), strict=True)),
            "slosh_frequency_hz": self.slosh_frequency / (2 * np.pi), "slosh_mass_kg": self.slosh_mass,
            "density": self.density, "mach": self.mach, "axial_accel": self.axial_accel,
            "reference_speed_mps": self.reference_speed, "total_thrust_n": float(self.thrust.sum()),
            "total_cn_alpha": float(self.strip_cn_alpha.sum())}


def _has_slosh(params: Flutter4Params, slosh: bool) -> bool:
    return bool(slosh) and params.slosh_mass > 0


# ---------------------------------------------------------------------------------------------- the model
@dataclass(frozen=True, eq=False)
class _Matrices:
    """``M``, ``C(V) = C0 + V C1``, ``K(V) = K0 + V^2 K2`` (picklable: methods of a module-level class)."""

    M0: np.ndarray
    C0: np.ndarray
    C1: np.ndarray
    K0: np.ndarray
    K2: np.ndarray

    def mass(self, speed) -> np.ndarray:
        return self.M0

    def damping(self, speed) -> np.ndarray:
        return self.C0 + float(speed) * self.C1

    def stiffness(self, speed) -> np.ndarray:
        return self.K0 + float(speed) ** 2 * self.K2


def _assemble(params: Flutter4Params, slosh: bool = True) -> _Matrices:
    p = params
    n = p.n
    m, w, z = p.generalized_mass, p.omega, p.damping_ratio
    Ks = np.diag(m * w**2) + p.geometric_stiffness + p.thrust_stiffness
    Cs = np.diag(2 * z * w * m)
    K2 = 0.5 * p.density * p.aero_stiffness_per_q
    C1 = 0.5 * p.density * p.aero_damping_per_rho_v
    if not _has_slosh(p, slosh):
        return _Matrices(np.diag(m), Cs, C1, Ks, K2)
    ms, ws = p.slosh_mass, p.slosh_frequency
    ks, cs = ms * ws**2, 2 * p.slosh_damping_ratio * ws * ms
    D = p.tank_disp
    lever = p.hinge_disp - p.tank_disp
    N = n + 2
    M = np.zeros((N, N))
    M[:n, :n] = np.diag(m)
    M[:n, n:] = ms * D.T
    M[n:, :n] = ms * D
    M[n:, n:] = ms * np.eye(2)
    K0 = np.zeros((N, N))
    K0[:n, :n] = Ks + ks * lever.T @ lever
    K0[:n, n:] = -ks * lever.T
    K0[n:, :n] = -ks * lever
    K0[n:, n:] = ks * np.eye(2)
    C0 = np.zeros((N, N))
    C0[:n, :n] = Cs
    C0[n:, n:] = cs * np.eye(2)
    pad = np.zeros((N, N))
    C1p, K2p = pad.copy(), pad.copy()
    C1p[:n, :n] = C1
    K2p[:n, :n] = K2
    return _Matrices(M, C0, C1p, K0, K2p)


def flutter4_model(params: Flutter4Params, slosh: bool = True) -> FlutterModel:
    """``M(V) q'' + C(V) q' + K(V) q = 0`` of the reduced model (module docstring) as a :class:`FlutterModel`.

    ``slosh=False`` freezes the liquid (no slosh coordinates; the basis already holds the frozen mass). A
    zero ``slosh_mass`` also gives the model without slosh coordinates.
    """
    mats = _assemble(params, slosh)
    return FlutterModel(mats.mass, mats.damping, mats.stiffness, params.names(slosh))


def flutter4_matrices(params: Flutter4Params, speed: float, slosh: bool = True
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(M, C, K)`` at flight speed ``speed`` [m/s]."""
    return flutter4_model(params, slosh).matrices(speed)


def single_mode_divergence_q(params: Flutter4Params, index: int) -> float:
    """Closed-form divergence dynamic pressure [Pa] of elastic coordinate ``index`` alone (inf if none).

    ``k_eff + q_D K_a,ii = 0``, ``k_eff = m w^2 + K_G,ii + K_T,ii``, ``K_a,ii = S sum_j CN_j d_j . t_j``.
    """
    i = int(index)
    k_eff = params.generalized_mass[i] * params.omega[i] ** 2 + params.geometric_stiffness[i, i] \
        + params.thrust_stiffness[i, i]
    ka = params.aero_stiffness_per_q[i, i]
    return float(-k_eff / ka) if ka < 0 and k_eff > 0 else math.inf


# ---------------------------------------------------------------------------------------------- flutter speed
def branch_labels(sweep: FlutterSweep) -> tuple[str, ...]:
    """One coordinate per mode at the first speed, each used once (conjugates share theirs).

    :attr:`FlutterSweep.labels` names each root after the coordinate with the largest share of its eigenvector,
    so two modes may get the same name (a bending mode carrying a large slosh motion is called "slosh"). Here
    the modes (conjugate pairs, or single real roots) are assigned to distinct coordinates by maximising the
    summed share (``scipy.optimize.linear_sum_assignment``).
    """
    from scipy.optimize import linear_sum_assignment

    lam = sweep.eigenvalues[0]
    vec = sweep.eigenvectors[0][:sweep.n_q]
    names = list(sweep.coordinate_names[:sweep.n_q])
    groups: list[list[int]] = []
    used: set[int] = set()
    for j in np.argsort(-lam.imag, kind="stable"):
        j = int(j)
        if j in used:
            continue
        members = [j]
        if lam[j].imag > 0:
            rest = [c for c in range(lam.size) if c not in used and c != j and lam[c].imag < 0]
            if rest:
                members.append(min(rest, key=lambda c: abs(lam[c] - np.conj(lam[j]))))
        used.update(members)
        groups.append(members)
    _, shares = coordinate_shares(vec[:, [g[0] for g in groups]], names)
    rows, cols = linear_sum_assignment(-shares.T)
    label = {}
    for gi, ci in zip(rows, cols, strict=True):
        for j in groups[gi]:
            label[j] = names[ci]
    return tuple(label.get(j, sweep.labels[j]) for j in range(lam.size))


def _coalescence_partner(sweep: FlutterSweep, j: int, speed: float) -> int | None:
    """The branch that merges with column ``j`` at ``speed``: nearest frequency just above, having closed a gap."""
    f = sweep.frequencies_hz
    k = int(np.clip(np.searchsorted(sweep.speeds, speed), 0, sweep.speeds.size - 1))
    window = (sweep.speeds >= speed) & (sweep.speeds <= 1.1 * speed)
    window[k] = True
    lam = sweep.eigenvalues
    best, best_gap = None, math.inf
    for c in range(lam.shape[1]):
        if c == j or lam[k, c].imag * lam[k, j].imag <= 0 or lam[0, c].imag * lam[0, j].imag <= 0:
            continue
        gap = np.min(np.abs(f[window, c] - f[window, j]) / np.maximum(0.5 * (f[window, c] + f[window, j]), 1e-300))
        if gap < best_gap:
            best, best_gap = c, gap
    if best is None or best_gap > 0.05:
        return None
    gap0 = abs(f[0, best] - f[0, j]) / max(0.5 * (f[0, best] + f[0, j]), 1e-300)
    return best if gap0 > 0.1 else None


def _trends(sweep: FlutterSweep, labels: tuple[str, ...]) -> list[dict]:
    f, zeta = sweep.frequencies_hz, sweep.damping_ratios
    out = []
    for j in sweep.distinct_modes:
        if sweep.eigenvalues[0, j].imag < 0:
            continue
        k = int(np.argmin(zeta[:, j]))
        out.append({"label": labels[j], "tracked_label": sweep.labels[j], "column": j,
                    "frequency_hz_0": float(f[0, j]), "frequency_hz_vmax": float(f[-1, j]),
                    "damping_ratio_0": float(zeta[0, j]), "damping_ratio_vmax": float(zeta[-1, j]),
                    "min_damping_ratio": float(zeta[k, j]), "speed_of_min_mps": float(sweep.speeds[k])})
    return out


def flutter4_speed(params: Flutter4Params, slosh: bool = True, v_max: float | None = None, n: int = 400) -> dict:
    """First stability boundary of the reduced model on ``[0, v_max]`` (bracketing root finder).

    Parameters
    ----------
    params : Flutter4Params
        Every number of the reduced model (:func:`params_from_vehicle` builds them from a vehicle).
    slosh : bool
        With the slosh coordinates (True) or the liquid frozen (False).
    v_max : float, optional
        Largest flight speed [m/s]; default 3 x ``params.reference_speed``.
    n : int
        Sweep points on ``[0, v_max]``.

    Returns
    -------
    dict
        ``flutter_speed_mps``
            Speed of the first onset (flutter or divergence); None if there is none up to ``v_max``.
        ``frequency_hz``, ``dynamic_pressure_pa``
            Of that boundary.
        ``kind``
            ``"flutter"``, ``"divergence"``, ``"unstable at zero speed"`` or ``"none"``.
        ``label``
            Coordinate with the largest share of the unstable eigenvector at the boundary (what moves).
        ``branch``, ``partner``, ``coalescing_modes``
            The mode that goes unstable, named by :func:`branch_labels` at V = 0, and (for a coalescence) the
            mode it merges with; ``coalescing_modes = (branch, partner)`` or None.
        ``tracked_label``
            The solver's label of the unstable column (:attr:`FlutterSweep.labels`).
        ``mechanism``, ``message``
            Text.
        ``shares``
            Coordinate shares of the unstable eigenvector at the boundary.
        ``damping_trends``
            Per mode (one per conjugate pair): label, frequency and damping ratio at 0 and ``v_max``, least
            damping ratio and its speed.
        ``v_max``, ``slosh``, ``boundaries``, ``sweep``, ``labels``
            Inputs, every boundary found, the :class:`FlutterSweep`, the branch label of every column.
    """
    if v_max is None:
        if not (math.isfinite(params.reference_speed) and params.reference_speed > 0):
            raise ValueError("v_max is required: params.reference_speed is not a positive speed")
        v_max = 3.0 * params.reference_speed
    v_max = float(v_max)
    if not v_max > 0:
        raise ValueError(f"v_max = {v_max!r}: expected a positive speed")
    model = flutter4_model(params, slosh)
    names = params.names(slosh)
    sweep = flutter_sweep(model, np.linspace(0.0, v_max, int(n)), coordinate_names=names)
    labels = branch_labels(sweep)
    boundaries = sweep.boundaries()
    trends = _trends(sweep, labels)
    out = {"v_max": v_max, "slosh": _has_slosh(params, slosh), "boundaries": boundaries, "damping_trends": trends,
           "sweep": sweep, "labels": labels, "flutter_speed_mps": None, "frequency_hz": None, "label": None,
           "kind": "none", "dynamic_pressure_pa": None, "branch": None, "partner": None, "coalescing_modes": None,
           "tracked_label": None, "mechanism": None, "shares": {}}
    if np.any(sweep.damping_ratios[0] < -sweep.tol):
        j = int(np.argmin(sweep.damping_ratios[0]))
        out.update(kind="unstable at zero speed", label=labels[j], branch=labels[j], tracked_label=sweep.labels[j],
                   flutter_speed_mps=0.0, frequency_hz=float(sweep.frequencies_hz[0, j]), dynamic_pressure_pa=0.0,
                   message=f"mode {labels[j]} is unstable at V = 0 (structural or follower-thrust instability)")
        return out
    onsets = [b for b in boundaries if b.onset]
    if not onsets:
        least = min(trends, key=lambda r: r["min_damping_ratio"]) if trends else None
        msg = f"no flutter or divergence up to v_max = {v_max:.6g} m/s"
        if least is not None:
            msg += (f"; least damped mode {least['label']}: damping ratio {least['min_damping_ratio']:.4g} "
                    f"at {least['speed_of_min_mps']:.4g} m/s ({least['damping_ratio_0']:.4g} at V = 0, "
                    f"{least['damping_ratio_vmax']:.4g} at v_max)")
        out["message"] = msg
        return out
    b = onsets[0]
    M, C, K = model.matrices(b.speed)
    lam, vec = eig_first_order(M, C, K)
    i = int(np.argmin(np.abs(lam - b.eigenvalue)))
    groups, shares = coordinate_shares(vec[:, i], names, None, len(names))
    share = {g: float(s) for g, s in zip(groups, shares[:, 0], strict=True)}
    branch = labels[b.mode_index]
    out.update(flutter_speed_mps=float(b.speed), frequency_hz=float(b.frequency_hz), kind=b.kind,
               label=max(share, key=share.get), branch=branch, tracked_label=b.label,
               dynamic_pressure_pa=params.dynamic_pressure(b.speed), shares=share)
    where = f"at {b.speed:.6g} m/s, q = {out['dynamic_pressure_pa']:.4g} Pa"
    if b.kind == "flutter":
        fb = b.frequency_hz
        pj = _coalescence_partner(sweep, b.mode_index, b.speed)
        if pj is None:
            mech = f"single-mode flutter of {branch} at {fb:.4g} Hz"
        else:
            f0 = sweep.frequencies_hz[0]
            out.update(partner=labels[pj], coalescing_modes=(branch, labels[pj]))
            mech = (f"coalescence of {branch} ({f0[b.mode_index]:.4g} Hz at V = 0) and {labels[pj]} "
                    f"({f0[pj]:.4g} Hz) at {fb:.4g} Hz")
        out["mechanism"] = mech
        out["message"] = f"flutter ({mech}) {where}"
    else:
        out["mechanism"] = f"divergence of {out['label']} (det K(V) = 0; branch {branch})"
        out["message"] = f"divergence of {out['label']} {where}"
    return out


# ---------------------------------------------------------------------------------------------- time response
def time_response(params: Flutter4Params, speed: float, q0, t_final: float, slosh: bool = True,
                  n_points: int = 1001) -> tuple[np.ndarray, np.ndarray]:
    """Free linear response of the reduced model at flight speed ``speed`` (exact: ``scipy.linalg.expm``).

    Parameters
    ----------
    q0 : array_like, (N,) or (2N,)
        Initial coordinates (zero rates), or coordinates and rates, in the order of ``params.names(slosh)``.
    t_final : float
        End time [s].
    n_points : int
        Output times, uniform on ``[0, t_final]``.

    Returns
    -------
    t : (n_points,) ndarray
    q : (n_points, N) ndarray
        Coordinates (rates are not returned).
    """
    M, C, K = flutter4_matrices(params, speed, slosh)
    N = M.shape[0]
    x0 = np.asarray(q0, dtype=float).ravel()
    if x0.size == N:
        x0 = np.concatenate([x0, np.zeros(N)])
    if x0.size != 2 * N:
        raise ValueError(f"q0 has {x0.size} entries: expected {N} (coordinates) or {2 * N} (and rates)")
    A = np.zeros((2 * N, 2 * N))
    A[:N, N:] = np.eye(N)
    A[N:, :N] = -np.linalg.solve(M, K)
    A[N:, N:] = -np.linalg.solve(M, C)
    t = np.linspace(0.0, float(t_final), int(n_points))
    step = expm(A * (t[1] - t[0])) if t.size > 1 else np.eye(2 * N)
    X = np.empty((t.size, 2 * N))
    X[0] = x0
    for k in range(1, t.size):
        X[k] = step @ X[k - 1]
    return t, X[:, :N]


# ---------------------------------------------------------------------------------------------- from a vehicle
def _choose_tank(tanks, tank: str | None):
    if tank is not None:
        for ts in tanks:
            if ts.name == tank:
                return ts
        raise ValueError(f"tank {tank!r}: not one of {[ts.name for ts in tanks]}")
    core = [ts for ts in tanks if ts.tank.body == "core"] or list(tanks)
    return max(core, key=lambda ts: ts.liquid_mass) if core else None


def params_from_vehicle(vehicle, time: float | None = None, tank: str | None = None, n_bending: int = 2
                        ) -> Flutter4Params:
    """Reduced-model parameters of ``vehicle`` at a time of flight (default: the time of max q).

    The first ``n_bending`` bending modes per plane and the first torsion mode of the frozen-liquid vehicle
    (:func:`rocketflex.structure.build.beam_model` with ``slosh=False``, axial acceleration of the time), the
    strip C_N_alpha at the flight Mach, the density of the flight altitude, the geometric stiffness of the
    flight axial load (:func:`rocketflex.eom.data.geometric_stiffness`, drag at the flight dynamic pressure), the
    thrust of every burning engine at the flight ambient pressure, and the first slosh mode of ``tank`` (default
    the core tank with the most liquid at that time).
    """
    from rocketflex.aero.strips import aero_strips
    from rocketflex.eom.data import body_point_shapes, geometric_stiffness
    from rocketflex.guidance.trajectory import environment, nominal_trajectory
    from rocketflex.slosh.tanks import tank_states
    from rocketflex.structure.build import beam_model, modes_at
    from rocketflex.vehicle.mass import MassModel, radial_position

    if int(n_bending) < 1:
        raise ValueError(f"n_bending = {n_bending!r}: expected at least 1")
    mm = MassModel(vehicle)
    traj = nominal_trajectory(vehicle, mass_model=mm)
    t = float(traj.time_of_max_q if time is None else time)
    cond = traj.at(t)
    env = environment(vehicle, cond["altitude"])
    a_x = float(cond["axial_accel"])
    tanks = tank_states(vehicle, t, a_x, mm)
    beam = beam_model(vehicle, t, a_x, slosh=False, mass_model=mm, tanks=tanks)
    counts = {"bend_y": int(n_bending), "bend_z": int(n_bending), "torsion": 1}
    # the same basis as modes_at gives any other caller at this time (shared, see its cache)
    basis = modes_at(vehicle, t, counts, slosh=False, mass_model=mm, axial_accel=a_x)
    order = basis.family("bend_y") + basis.family("bend_z") + basis.family("torsion")
    modes = [basis.modes[i] for i in order]
    names = tuple(lay.eta_name(lay.mode_name(m.family, m.index)) for m in modes)
    s_ref = beam.s_ref

    def lateral(stations):
        d = basis.displacement(stations)[order]          # (n, ns, 3)
        r = basis.rotation(stations)[order]
        disp = np.transpose(d[:, :, 1:3], (1, 2, 0))      # (ns, 2, n)
        slope = np.transpose(np.stack([-r[:, :, 2], r[:, :, 1]], axis=-1), (1, 2, 0))
        return disp, slope

    def point(body, station, y, z):
        A, B = body_point_shapes(vehicle, beam, basis, body, np.array([s_ref - station, y, z]))
        return A[1:3, order], np.stack([-B[2, order], B[1, order]])

    strips = aero_strips(vehicle)
    cn = np.asarray(strips.cn_alpha_at(cond["mach"]), dtype=float).ravel()
    sdisp, sslope = lateral(strips.stations)
    # geometric stiffness of the frozen axial load (full-model pieces, same sign convention)
    q_ref = 0.5 * env.density * cond["speed"] ** 2
    f_ax = -q_ref * strips.reference_area * float(strips.axial.evaluate(cond["mach"]))
    kg = geometric_stiffness(vehicle, beam, basis, tanks)
    burning = vehicle.burning_engines(t)
    thrusts = {e.name: e.thrust(env.pressure) for e in burning}
    KG = -(a_x * kg["Kg_m"] - f_ax * kg["Kg_1"] - sum(thrusts[e.name] * kg[f"Kg_e.{e.name}"] for e in burning))
    KG = KG[np.ix_(order, order)]
    tdisp, tslope = [], []
    for e in burning:
        y, z = radial_position(e.radial_offset, e.azimuth_deg)
        if e.body != "core":
            b = next(b for b in vehicle.boosters if b.name == e.body)
            by, bz = radial_position(b.radial_offset, b.azimuth_deg)
            y, z = y + by, z + bz
        d, s = point(e.body, e.station, y, z)
        tdisp.append(d)
        tslope.append(s)
    n = len(order)
    ts = _choose_tank(tanks, tank)
    if ts is None:
        tank_name, station, D, H, ms, ws, zs, lp = "none", 0.0, np.zeros((2, n)), np.zeros((2, n)), 0.0, 0.0, 0.0, 0.0
    else:
        sm = ts.model
        tank_name = ts.name
        station = float(ts.slosh_stations[0])
        y, z = ts.position_yz
        ms, ws, zs = float(sm.slosh_masses[0]), float(sm.frequencies[0]), float(sm.damping_ratios[0])
        lp = float(sm.pendulum_lengths[0])
        D, _ = point(ts.tank.body, station, y, z)
        H, _ = point(ts.tank.body, max(float(ts.hinge_stations[0]), 0.0), y, z)
    return Flutter4Params(
        coordinate_names=names, generalized_mass=[m.generalized_mass for m in modes],
        omega=[m.omega for m in modes], damping_ratio=[m.damping_ratio for m in modes],
        strip_stations=strips.stations, strip_cn_alpha=cn, reference_area=strips.reference_area,
        strip_disp=sdisp, strip_slope=sslope, density=env.density, geometric_stiffness=KG,
        thrust=[thrusts[e.name] for e in burning], thrust_disp=np.array(tdisp).reshape(len(burning), 2, n),
        thrust_slope=np.array(tslope).reshape(len(burning), 2, n), tank=tank_name, tank_station=station,
        tank_disp=D, hinge_disp=H, slosh_mass=ms, slosh_frequency=ws, slosh_damping_ratio=zs, axial_accel=a_x,
        mach=float(cond["mach"]), pendulum_length=lp, time=t, reference_speed=float(cond["speed"]),
        reference_dynamic_pressure=float(cond["dynamic_pressure"]),
        description=f"{vehicle.name} at t = {t:.4g} s (altitude {cond['altitude']:.0f} m, Mach {cond['mach']:.3g})",
        extras={"altitude": float(cond["altitude"]), "axial_force": f_ax,
                "families": tuple(m.family for m in modes)})


# ---------------------------------------------------------------------------------------------- synthetic case
def free_free_beam_mode(k: int, length: float, s) -> tuple[np.ndarray, np.ndarray]:
    """Mode ``k`` (1-based) of a uniform free-free beam, normalised to 1 at the nose: ``(phi(s), dphi/ds)``.

    ``phi = [cosh bs + cos bs - sigma (sinh bs + sin bs)] / 2`` with ``b = beta_k L / L`` and
    ``sigma = (cosh bL - cos bL) / (sinh bL - sin bL)``; ``max |phi| = phi(0) = 1`` and the generalized mass of
    a beam of mass per length ``m'`` is ``m' L / 4``.
    """
    bl = FREE_FREE_BETA_L[k - 1]
    b = bl / length
    sig = (math.cosh(bl) - math.cos(bl)) / (math.sinh(bl) - math.sin(bl))
    x = b * np.asarray(s, dtype=float)
    phi = 0.5 * (np.cosh(x) + np.cos(x) - sig * (np.sinh(x) + np.sin(x)))
    dphi = 0.5 * b * (np.sinh(x) - np.sin(x) - sig * (np.cosh(x) + np.cos(x)))
    return phi, dphi


def slender_body_strips(profile_stations, profile_diameters, n_strips: int, reference_area: float,
                        aero_scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Strip load points and C_N_alpha [1/rad] of a piecewise-linear body of revolution (slender-body theory).

    ``CN_j = 2 [S(e_{j+1}) - S(e_j)] / S_ref`` per strip (no negative lift: a shrinking section carries none),
    applied at the strip's area-weighted centroid, times ``aero_scale``.
    """
    st = np.asarray(profile_stations, dtype=float)
    d = np.asarray(profile_diameters, dtype=float)
    edges = np.linspace(st[0], st[-1], int(n_strips) + 1)
    fine = np.linspace(st[0], st[-1], 40 * int(n_strips) + 1)
    area = np.pi * np.interp(fine, st, d) ** 2 / 4
    dS = np.clip(np.diff(area), 0.0, None)
    mid = 0.5 * (fine[1:] + fine[:-1])
    idx = np.clip(np.searchsorted(edges, mid) - 1, 0, int(n_strips) - 1)
    load = np.bincount(idx, weights=dS, minlength=int(n_strips))
    mom = np.bincount(idx, weights=dS * mid, minlength=int(n_strips))
    centre = 0.5 * (edges[1:] + edges[:-1])
    stations = np.where(load > 0, mom / np.where(load > 0, load, 1.0), centre)
    keep = load > 0
    return stations[keep], aero_scale * 2.0 * load[keep] / reference_area


def synthetic_params(*, length: float = 40.0, diameter: float = 2.0, mass_per_length: float = 1000.0,
                     ei=(2.0e8, 2.6e8), gj: float = 1.5e8, polar_inertia_per_length: float | None = None,
                     damping_ratio: float = 0.005, n_bending: int = 2, nose_length: float = 4.0,
                     flare=(30.0, 33.0, 4.0), n_strips: int = 40, aero_scale: float = 1.0, strips=None,
                     density: float = 0.4, mach: float = 2.0, axial_accel: float = 20.0, thrust: float | None = None,
                     tank_station: float = 20.0, tank_offset=(0.0, 0.0), strip_offset=(0.0, 0.0),
                     slosh_mass: float = 4000.0, slosh_frequency_hz: float = 0.5, slosh_damping_ratio: float = 0.005,
                     reference_speed: float = 1000.0) -> Flutter4Params:
    """A synthetic slender flared vehicle: uniform free-free beam, analytic modes (``docs/flutter4.md``).

    A uniform beam (length ``length``, ``mass_per_length`` including the liquid, bending stiffness ``ei`` =
    (EI about z for u_y, EI about y for u_z)) with a conical nose of ``nose_length`` and a conical flare
    ``flare = (start, end, aft diameter)``. Bending modes ``phi_k(s)`` of :func:`free_free_beam_mode`,
    ``w_k = (beta_k L)^2 sqrt(EI / (m' L^4))``, generalized mass ``m' L / 4``; torsion ``cos(pi s / L)``,
    ``w_t = (pi / L) sqrt(GJ / I_p')``, generalized mass ``I_p' L / 2``. Strip aerodynamics by slender-body
    theory on the profile (:func:`slender_body_strips`, times ``aero_scale``) unless ``strips = (stations,
    cn_alpha)`` is given; ``strip_offset`` = (y, z) of every strip's load point off the axis (couples torsion).
    Thrust ``thrust`` (default ``m' L axial_accel``: no drag) at the tail ``s = L`` as a follower force, axial
    compression ``N(s) = m' axial_accel s`` (inertial relief). The slosh mass ``slosh_mass`` sits at
    ``tank_station`` with a tank axis at ``tank_offset`` = (y, z); its hinge is the pendulum length
    ``axial_accel / w_s^2`` forward. The beam mass is taken to include the liquid, so the analytic modes are the
    frozen-liquid modes (their generalized masses include the slosh mass).
    """
    L, mp = float(length), float(mass_per_length)
    ei_y, ei_z = (float(ei), float(ei)) if np.isscalar(ei) else (float(ei[0]), float(ei[1]))
    ip = mp * (diameter / 2) ** 2 if polar_inertia_per_length is None else float(polar_inertia_per_length)
    sref = math.pi * diameter**2 / 4
    if strips is None:
        f0, f1, df = flare
        prof_s = [0.0, nose_length, f0, f1, L]
        prof_d = [0.0, diameter, diameter, df, df]
        st, cn = slender_body_strips(prof_s, prof_d, n_strips, sref, aero_scale)
    else:
        st, cn = (np.asarray(a, dtype=float).ravel() for a in strips)
    nb = int(n_bending)
    if not 1 <= nb <= len(FREE_FREE_BETA_L):
        raise ValueError(f"n_bending = {n_bending!r}: expected 1 to {len(FREE_FREE_BETA_L)}")
    n = 2 * nb + 1
    ks = range(1, nb + 1)
    names = tuple(lay.eta_name(lay.mode_name(fam, k)) for fam, k in
                  [("bend_y", k) for k in ks] + [("bend_z", k) for k in ks] + [("torsion", 1)])
    omega = [FREE_FREE_BETA_L[k - 1] ** 2 * math.sqrt(ei_y / (mp * L**4)) for k in ks]
    omega += [FREE_FREE_BETA_L[k - 1] ** 2 * math.sqrt(ei_z / (mp * L**4)) for k in ks]
    omega += [math.pi / L * math.sqrt(gj / ip)]
    gmass = [mp * L / 4] * (2 * nb) + [ip * L / 2]

    def lateral(s, offset):
        """(ns, 2, n) displacement and slope of points at stations s, offset (y, z) from the axis."""
        s = np.atleast_1d(np.asarray(s, dtype=float))
        disp = np.zeros((s.size, 2, n))
        slope = np.zeros((s.size, 2, n))
        for k in ks:
            phi, dphi = free_free_beam_mode(k, L, s)
            disp[:, 0, k - 1], slope[:, 0, k - 1] = phi, dphi
            disp[:, 1, nb + k - 1], slope[:, 1, nb + k - 1] = phi, dphi
        th = np.cos(np.pi * s / L)
        disp[:, 0, -1] = -offset[1] * th       # a twist th_x moves the point (y, z) by (-z th_x, y th_x)
        disp[:, 1, -1] = offset[0] * th
        return disp, slope

    sdisp, sslope = lateral(st, strip_offset)
    # geometric stiffness of N(s) = m' a s (compression), Gauss-Legendre on 200 points
    xg, wg = np.polynomial.legendre.leggauss(200)
    sg, wg = 0.5 * L * (xg + 1), 0.5 * L * wg
    _, slope_g = lateral(sg, (0.0, 0.0))
    KG = -np.einsum("g,gci,gck->ik", wg * mp * axial_accel * sg, slope_g, slope_g)
    T = mp * L * axial_accel if thrust is None else float(thrust)
    tdisp, tslope = lateral([L], (0.0, 0.0))
    ws = 2 * math.pi * float(slosh_frequency_hz)
    lp = axial_accel / ws**2 if ws > 0 else 0.0
    D, _ = lateral([tank_station], tank_offset)
    H, _ = lateral([max(tank_station - lp, 0.0)], tank_offset)
    return Flutter4Params(
        coordinate_names=names, generalized_mass=gmass, omega=omega, damping_ratio=[damping_ratio] * n,
        strip_stations=st, strip_cn_alpha=cn, reference_area=sref, strip_disp=sdisp, strip_slope=sslope,
        density=density, geometric_stiffness=KG, thrust=[T], thrust_disp=tdisp, thrust_slope=tslope,
        tank="tank", tank_station=tank_station, tank_disp=D[0], hinge_disp=H[0], slosh_mass=slosh_mass,
        slosh_frequency=ws, slosh_damping_ratio=slosh_damping_ratio, axial_accel=axial_accel, mach=mach,
        pendulum_length=lp, time=None, reference_speed=reference_speed,
        reference_dynamic_pressure=0.5 * density * reference_speed**2,
        description=f"synthetic flared beam L = {L:g} m, d = {diameter:g} m, EI = ({ei_y:.3g}, {ei_z:.3g}) N m^2",
        extras={"families": tuple(lay.group_of(c) for c in names)})


def restrict(params: Flutter4Params, names) -> Flutter4Params:
    """The same parameters with only the elastic coordinates ``names`` (in that order), e.g. a one-mode model."""
    idx = [params.coordinate_names.index(c) for c in names]
    ix = np.ix_(idx, idx)
    return replace(params, coordinate_names=tuple(names), generalized_mass=params.generalized_mass[idx],
                   omega=params.omega[idx], damping_ratio=params.damping_ratio[idx],
                   strip_disp=params.strip_disp[..., idx], strip_slope=params.strip_slope[..., idx],
                   geometric_stiffness=params.geometric_stiffness[ix], thrust_disp=params.thrust_disp[..., idx],
                   thrust_slope=params.thrust_slope[..., idx], tank_disp=params.tank_disp[:, idx],
                   hinge_disp=params.hinge_disp[:, idx])

