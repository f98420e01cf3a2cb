r"""Finite-element model of the vehicle core beam with lumped masses and rigid strap-on boosters.

Conventions
-----------
* SI units; stations ``s`` measured aft from the nose tip, increasing aft; body ``x = s_ref - s``
  (``x_b`` forward), ``y_b``/``z_b`` lateral, right-handed; ``d/dx = -d/ds``.
* Core node ``i`` has six DOFs in body axes, global indices ``6 i + [0..5]`` =
  ``[u_x, u_y, u_z, th_x, th_y, th_z]``.  Booster ``b`` (rigid body) has six DOFs at its centre of
  gravity, indices ``6 n_nodes + 6 b + [0..5]``, same components.
* x-y bending: ``u_y`` with ``th_z = du_y/dx = -du_y/ds``, stiffness ``EI_z`` (about z).
  x-z bending: ``u_z`` with ``th_y = -du_z/dx = +du_z/ds``, stiffness ``EI_y`` (about y).
* Azimuth ``phi`` from ``+y_b`` toward ``+z_b``: ``e_r = (0, cos phi, sin phi)``,
  ``e_t = (0, -sin phi, cos phi)``.

Elements (element ``e`` from ``s_e`` to ``s_{e+1}``, length ``L``)
------------------------------------------------------------------
Bending (both planes), cubic Hermite in ``s`` with DOFs ``(w_1, w'_1, w_2, w'_2)``, ``w' = dw/ds``::

    K = EI/L^3 [[12, 6L, -12, 6L], [6L, 4L^2, -6L, 2L^2], [-12, -6L, 12, -6L], [6L, 2L^2, -6L, 4L^2]]
    M = m L/420 [[156, 22L, 54, -13L], [22L, 4L^2, 13L, -3L^2], [54, 13L, 156, -22L], [-13L, -3L^2, -22L, 4L^2]]
      + r/(30 L) [[36, 3L, -36, 3L], [3L, 4L^2, -3L, -L^2], [-36, -3L, 36, -3L], [3L, -L^2, -3L, 4L^2]]

(``m`` mass per length, ``r`` rotary inertia per length about a lateral axis).  The element DOFs are
mapped to the nodal DOFs by ``w' = -th_z`` (x-y plane, ``w = u_y``) and ``w' = +th_y`` (x-z plane,
``w = u_z``).  Axial (``u_x``, ``EA``, ``m``) and torsion (``th_x``, ``GJ``, polar inertia per length
``I_p``) use 2-node linear elements with consistent mass: ``K = k/L [[1, -1], [-1, 1]]``,
``M = mu L/6 [[2, 1], [1, 2]]``.  Linear elements were kept (frequency error of axial mode ``n`` on a
uniform mesh of ``N`` elements is ``~ (n pi/N)^2/24``; 0.1 % on five modes needs ``N >= 115``, which
the ~200-element vehicle mesh satisfies).

Lumped items
------------
A point mass at station ``s`` with rigid offset ``r`` contributes ``(T N)^T D (T N)`` where ``N(s)`` is
the element interpolation matrix (:func:`rocketflex.structure.modal.shape_functions`, identity on the
node when ``s`` is a node), ``T = [[I, -[r]x], [0, I]]`` is the rigid-arm transformation
(``u_p = u + th x r``) and ``D = diag(m_ax, m_lat, m_lat, I_roll, I_lat, I_lat)``.  Off-node stations are
thus distributed consistently with the element shape functions; :func:`refine_beam` inserts nodes at
all point-mass and attachment stations (preferred).

A booster attachment at station ``s_a`` joins the core point ``P = (s_ref - s_a) e_x + a e_r``
(``a`` = attachment radius) seen from the core (arm ``r_c = a e_r`` from the axis node) and from the
booster (arm ``r_b = P - p_cg``).  The relative displacement ``d = T_b q_b - T_c N(s_a) q_c``
(``T = [I, -[r]x]``) loads a spring ``K_s = E diag(k_axial, k_radial, k_tangential) E^T`` with
``E = [e_x, e_r, e_t]``; optionally a rotational spring acts on ``th_b - th_c(s_a)``.  Core torsion thus
couples to booster tangential motion (``th_x x a e_r = a th_x e_t``) and core bending to booster axial
motion (``th_z x a e_r = -a cos(phi) th_z e_x``).

Two attachment points with translational springs only leave each booster free to rotate about the
line through them (a zero-energy mechanism).  :func:`assemble` detects it (``DofInfo.mechanisms``);
:func:`free_free_modes` raises unless ``mechanisms='drop'`` (the zero modes are then omitted, which
locks that motion in a truncated modal model) or the attachments carry ``rotational_stiffness``.

Eigenproblem and post-processing
--------------------------------
``K phi = omega^2 M phi`` is solved either densely (``scipy.linalg.eigh`` with ``subset_by_index``) or by
a shift-invert block Lanczos method on ``(K + alpha M)^{-1} M`` with full M-reorthogonalisation and the
six analytic rigid-body modes deflated exactly (sparse LU, block size 6 so that degenerate pairs are
captured; Rayleigh-Ritz with ``K``; converged when ``||K x - lambda M x|| <= tol (lambda + alpha) ||M x||``).
Elastic modes are projected M-orthogonal to the rigid modes, classified by kinetic-energy shares
``e_g = sum_{i in g} phi_i (M phi)_i / phi^T M phi`` over the DOF groups ``axial`` (core ``u_x``),
``bend_y`` (``u_y, th_z``), ``bend_z`` (``u_z, th_y``), ``torsion`` (``th_x``), ``booster`` (all booster DOFs),
degenerate groups are rotated into the body planes, and each mode is normalised (see
:func:`free_free_modes`).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from rocketflex.errors import AnalysisError

from .modal import (
    FAMILIES,
    ModalBasis,
    ModalSlices,
    Mode,
    limit_blas_threads,
    normalisation_factor,
    shape_functions,
    track_modes,
)

__all__ = [
    "PointMassFE",
    "AttachmentFE",
    "RigidBodyFE",
    "BeamFE",
    "DofInfo",
    "MERGE_FRACTION",
    "refine_nodes",
    "refine_beam",
    "booster_mechanisms",
    "hermite_element",
    "assemble",
    "rigid_body_modes",
    "energy_shares",
    "free_free_modes",
    "free_free_slices",
    "solve_count",
]

_EYE3 = np.eye(3)

#: Stations of a vehicle closer than this fraction of its nominal element length (``length / beam_elements``)
#: become one node (:func:`rocketflex.structure.build.beam_model`).  The reason for 1/20 (docs/structure.md,
#: section 2): an element of length ``L`` scales the stiffness matrix as ``1/L^3``, so the dense solver's
#: rounding of the low eigenvalues grows as ``(h/L)^3``; at ``L = h/20`` it stays at its uniform-mesh level
#: (measured 9e-8 relative) while merging moves no mass and changed no frequency by more than 2e-5.
MERGE_FRACTION = 0.05

_SOLVES = [0]   # eigen solves of this process (free_free_modes calls), see solve_count


def solve_count() -> int:
    """Number of free-free eigen solves (:func:`free_free_modes` calls, also those of :func:`free_free_slices`)
    made by this process so far: the measure of what :mod:`rocketflex.structure.build`'s cache saves."""
    return _SOLVES[0]


def _skew(r) -> np.ndarray:
    """Matrix ``[r]x`` with ``[r]x v = r x v``."""
    x, y, z = r
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


# ----------------------------------------------------------------------------------------------------
# Model description
# ----------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PointMassFE:
    """Lumped mass attached to the core axis at ``station`` (optionally through a rigid offset).

    Attributes
    ----------
    station : float
        Station of the attachment point on the axis, m.
    mass_lateral, mass_axial : float
        Mass acting in lateral / axial translation, kg (they may differ, e.g. the fixed part of a slosh
        model laterally but the whole liquid axially).
    inertia_lateral : float
        Moment of inertia about the lateral (pitch/yaw) axes through the mass's CG, kg m^2.
    inertia_roll : float
        Moment of inertia about the axis through the CG, kg m^2 (0 for liquid).
    offset : tuple of float
        Rigid offset ``(dx, dy, dz)`` in body axes from the axis point at ``station`` to the CG, m
        (``dx`` positive forward).  The mass moves as ``u + th x offset``.
    """

    station: float
    mass_lateral: float
    mass_axial: float
    inertia_lateral: float = 0.0
    inertia_roll: float = 0.0
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        vals = (self.station, self.mass_lateral, self.mass_axial, self.inertia_lateral, self.inertia_roll)
        if not all(math.isfinite(v) for v in vals) or len(self.offset) != 3:
            raise ValueError(f"PointMassFE: non-finite value or bad offset in {self}")
        if min(vals[1:]) < 0:
            raise ValueError(f"PointMassFE at s={self.station}: masses and inertias must be >= 0")
        object.__setattr__(self, "offset", tuple(float(v) for v in self.offset))


@dataclass(frozen=True)
class AttachmentFE:
    """Spring connection between the core and a booster.

    Attributes
    ----------
    station : float
        Station of the attachment on core and booster, m.
    stiffness : tuple of float
        ``(axial, radial, tangential)`` translational stiffness at the attachment point, N/m.
    radius : float
        Radial distance of the attachment point from the core axis, m (e.g. the core radius).
    rotational_stiffness : tuple of float
        Optional ``(axial, radial, tangential)`` rotational stiffness, N m/rad, on the relative rotation
        of booster and core (default 0; see the mechanism note in the module docstring).
    """

    station: float
    stiffness: tuple[float, float, float]
    radius: float
    rotational_stiffness: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        k = tuple(float(v) for v in self.stiffness)
        kr = tuple(float(v) for v in self.rotational_stiffness)
        if len(k) != 3 or len(kr) != 3:
            raise ValueError("AttachmentFE: stiffness and rotational_stiffness need 3 components")
        if not all(math.isfinite(v) and v >= 0 for v in k + kr):
            raise ValueError(f"AttachmentFE at s={self.station}: stiffnesses must be finite and >= 0")
        if not (math.isfinite(self.station) and math.isfinite(self.radius) and self.radius >= 0):
            raise ValueError(f"AttachmentFE: bad station/radius ({self.station}, {self.radius})")
        object.__setattr__(self, "stiffness", k)
        object.__setattr__(self, "rotational_stiffness", kr)


@dataclass(frozen=True)
class RigidBodyFE:
    """Strap-on booster modelled as one rigid body with 6 DOFs at its CG.

    Attributes
    ----------
    name : str
    mass : float
        kg.
    inertia : tuple of float
        ``(I_axial, I_lateral, I_lateral)`` about the CG in axes parallel to the body axes, kg m^2
        (used as ``diag(I_xx, I_yy, I_zz)``).
    cg_station : float
        Station of the CG, m.
    radial_offset : float
        Distance of the booster axis (through its CG) from the core axis, m.
    azimuth_deg : float
        Azimuth of the booster, degrees, from ``+y_b`` toward ``+z_b``.
    attachments : tuple of AttachmentFE
        Usually forward and aft.
    """

    name: str
    mass: float
    inertia: tuple[float, float, float]
    cg_station: float
    radial_offset: float
    azimuth_deg: float
    attachments: tuple[AttachmentFE, ...]

    def __post_init__(self) -> None:
        inertia = tuple(float(v) for v in self.inertia)
        if len(inertia) != 3 or not all(math.isfinite(v) and v > 0 for v in inertia):
            raise ValueError(f"booster {self.name!r}: inertia must be 3 positive values")
        if not (math.isfinite(self.mass) and self.mass > 0):
            raise ValueError(f"booster {self.name!r}: mass must be positive")
        if not all(math.isfinite(v) for v in (self.cg_station, self.radial_offset, self.azimuth_deg)):
            raise ValueError(f"booster {self.name!r}: non-finite geometry")
        att = tuple(self.attachments)
        if not att:
            raise ValueError(f"booster {self.name!r}: at least one attachment is required")
        object.__setattr__(self, "inertia", inertia)
        object.__setattr__(self, "attachments", att)

    @property
    def cg_position(self) -> np.ndarray:
        """CG position ``(x, y, z)`` relative to the core axis point at the CG station (x = 0)."""
        phi = math.radians(self.azimuth_deg)
        return np.array([0.0, self.radial_offset * math.cos(phi), self.radial_offset * math.sin(phi)])


_ELEMENT_FIELDS = ("mass_per_length", "ei_y", "ei_z", "gj", "ea", "rotary_inertia_per_length",
                   "polar_inertia_per_length")


@dataclass(frozen=True, eq=False)
class BeamFE:
    """Core beam with its lumped items.

    All per-element arrays have shape ``(n-1,)`` (a scalar is broadcast): element ``e`` spans
    ``nodes[e]`` to ``nodes[e+1]`` with constant properties.

    Attributes
    ----------
    nodes : (n,) ndarray
        Node stations, strictly increasing, m.
    mass_per_length : (n-1,) ndarray
        kg/m (> 0).
    ei_y : (n-1,) ndarray
        Bending stiffness about the y axis, N m^2: governs ``u_z`` (x-z plane).
    ei_z : (n-1,) ndarray
        Bending stiffness about the z axis, N m^2: governs ``u_y`` (x-y plane).
    gj : (n-1,) ndarray
        Torsional stiffness, N m^2.
    ea : (n-1,) ndarray
        Axial stiffness, N.
    rotary_inertia_per_length : (n-1,) ndarray
        Rotary inertia per length about a lateral axis, kg m (>= 0; 0 gives Euler-Bernoulli).
    polar_inertia_per_length : (n-1,) ndarray
        Polar inertia per length about the axis, kg m (> 0).
    point_masses : tuple of PointMassFE
    boosters : tuple of RigidBodyFE
    s_ref : float
        Reference station of the body x axis.
    """

    nodes: np.ndarray
    mass_per_length: np.ndarray
    ei_y: np.ndarray
    ei_z: np.ndarray
    gj: np.ndarray
    ea: np.ndarray
    rotary_inertia_per_length: np.ndarray
    polar_inertia_per_length: np.ndarray
    point_masses: tuple[PointMassFE, ...] = ()
    boosters: tuple[RigidBodyFE, ...] = ()
    s_ref: float = 0.0

    def __post_init__(self) -> None:
        nodes = np.array(self.nodes, dtype=float)
        if nodes.ndim != 1 or nodes.size < 2 or not np.all(np.isfinite(nodes)) or np.any(np.diff(nodes) <= 0):
            raise ValueError("BeamFE.nodes must be a finite, strictly increasing 1-D array (>= 2 nodes)")
        nodes.setflags(write=False)
        object.__setattr__(self, "nodes", nodes)
        ne = nodes.size - 1
        for name in _ELEMENT_FIELDS:
            a = np.array(getattr(self, name), dtype=float)
            if a.ndim == 0:
                a = np.full(ne, float(a))
            if a.shape != (ne,):
                raise ValueError(f"BeamFE.{name} must have shape ({ne},) (one value per element), got {a.shape}")
            if not np.all(np.isfinite(a)):
                raise ValueError(f"BeamFE.{name} must be finite")
            if name == "rotary_inertia_per_length":
                if np.any(a < 0):
                    raise ValueError(f"BeamFE.{name} must be >= 0")
            elif np.any(a <= 0):
                raise ValueError(f"BeamFE.{name} must be > 0")
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        pms = tuple(self.point_masses)
        bst = tuple(self.boosters)
        tol = 1e-9 * (nodes[-1] - nodes[0])
        for p in pms:
            if not nodes[0] - tol <= p.station <= nodes[-1] + tol:
                raise ValueError(f"point mass at s={p.station} outside the beam")
        names = [b.name for b in bst]
        if len(set(names)) != len(names) or "core" in names:
            raise ValueError("booster names must be unique and not 'core'")
        for b in bst:
            for a in b.attachments:
                if not nodes[0] - tol <= a.station <= nodes[-1] + tol:
                    raise ValueError(f"booster {b.name!r}: attachment at s={a.station} outside the beam")
        object.__setattr__(self, "point_masses", pms)
        object.__setattr__(self, "boosters", bst)
        object.__setattr__(self, "s_ref", float(self.s_ref))

    @property
    def n_nodes(self) -> int:
        """Number of core nodes."""
        return self.nodes.size

    @property
    def item_stations(self) -> np.ndarray:
        """Stations of all point masses and booster attachments (sorted, unique)."""
        st = [p.station for p in self.point_masses]
        st += [a.station for b in self.boosters for a in b.attachments]
        return np.unique(np.asarray(st, dtype=float))


# ----------------------------------------------------------------------------------------------------
# Meshing helpers
# ----------------------------------------------------------------------------------------------------
def refine_nodes(nodes, extra_stations: Iterable[float] = (), max_length: float | None = None,
                 merge_tol: float | None = None) -> np.ndarray:
    """Insert stations into a node set and subdivide long elements.

    Parameters
    ----------
    nodes : array_like
        Existing stations (strictly increasing); all are kept exactly.
    extra_stations : iterable of float
        Stations to insert (within ``[nodes[0], nodes[-1]]``), in order of priority: a station closer than
        ``merge_tol`` to an existing node or to an earlier inserted station is not inserted (the two become
        one node; items at the dropped station are then distributed by the element shape functions, see
        :func:`assemble`).
    max_length : float, optional
        Each resulting interval longer than this is split into equal parts.
    merge_tol : float, optional
        Default ``1e-9`` of the span (exact duplicates only).  :func:`rocketflex.structure.build.beam_model`
        passes :data:`MERGE_FRACTION` of the nominal element length (docs/structure.md, section 2).

    Returns
    -------
    ndarray
        New strictly increasing stations; no two inserted stations, and no inserted station and an
        existing node, are closer than ``merge_tol`` (subdivision gives intervals of at least
        ``max_length / 2`` or the interval length).
    """
    nodes = np.asarray(nodes, dtype=float)
    if nodes.ndim != 1 or nodes.size < 2 or np.any(np.diff(nodes) <= 0):
        raise ValueError("nodes must be strictly increasing with at least 2 entries")
    span = nodes[-1] - nodes[0]
    tol = 1e-9 * span if merge_tol is None else float(merge_tol)
    if not (math.isfinite(tol) and tol >= 0):
        raise ValueError(f"merge_tol must be finite and >= 0, got {merge_tol!r}")
    extra = np.asarray(list(extra_stations), dtype=float)
    if extra.size and (np.any(extra < nodes[0] - tol) or np.any(extra > nodes[-1] + tol)):
        raise ValueError(f"extra stations outside [{nodes[0]}, {nodes[-1]}]")
    out = nodes.copy()
    for s in extra:
        if np.min(np.abs(out - s)) > tol:
            out = np.insert(out, np.searchsorted(out, s), s)
    if max_length is not None:
        if max_length <= 0:
            raise ValueError("max_length must be positive")
        pieces = [out[:1]]
        for a, b in zip(out[:-1], out[1:], strict=True):
            n = max(1, math.ceil((b - a) / max_length - 1e-12))
            pieces.append(np.linspace(a, b, n + 1)[1:])
        out = np.concatenate(pieces)
    return out


def refine_beam(beam: BeamFE, extra_stations: Iterable[float] = (), max_length: float | None = None,
                merge_tol: float | None = None) -> BeamFE:
    """Copy of ``beam`` with nodes at every point-mass and attachment station (plus ``extra_stations``).

    Element properties are inherited from the original element containing each new element, so the
    piecewise-constant property distribution is unchanged.

    Parameters
    ----------
    beam : BeamFE
    extra_stations : iterable of float
        Further stations to make nodes (e.g. sensor or force stations).
    max_length : float, optional
        Maximum element length.
    merge_tol : float, optional
        Stations closer than this to a node are not made nodes (see :func:`refine_nodes`).

    Returns
    -------
    BeamFE
    """
    st = list(beam.item_stations) + [float(s) for s in extra_stations]
    nodes = refine_nodes(beam.nodes, st, max_length, merge_tol)
    mid = 0.5 * (nodes[1:] + nodes[:-1])
    src = np.clip(np.searchsorted(beam.nodes, mid) - 1, 0, beam.nodes.size - 2)
    kw = {name: getattr(beam, name)[src] for name in _ELEMENT_FIELDS}
    return replace(beam, nodes=nodes, **kw)


# ----------------------------------------------------------------------------------------------------
# Assembly
# ----------------------------------------------------------------------------------------------------
_KH = np.array([[12.0, 6, -12, 6], [6, 4, -6, 2], [-12, -6, 12, -6], [6, 2, -6, 4]])
_MH = np.array([[156.0, 22, 54, -13], [22, 4, 13, -3], [54, 13, 156, -22], [-13, -3, -22, 4]])
_RH = np.array([[36.0, 3, -36, 3], [3, 4, -3, -1], [-36, -3, 36, -3], [3, -1, -3, 4]])
_LIN_K = np.array([[1.0, -1], [-1, 1]])
_LIN_M = np.array([[2.0, 1], [1, 2]])


def hermite_element(length, ei, mass_per_length, rotary_per_length=0.0) -> tuple[np.ndarray, np.ndarray]:
    """Hermite beam element matrices in the local DOFs ``(w_1, w'_1, w_2, w'_2)``, ``w' = dw/ds``.

    Parameters
    ----------
    length, ei, mass_per_length, rotary_per_length : float or array_like
        Broadcastable element data.

    Returns
    -------
    K, M : ndarray
        Shape ``(..., 4, 4)``: stiffness and consistent mass (translational plus rotary inertia).
    """
    L = np.asarray(length, dtype=float)
    one = np.ones_like(L)
    S = np.stack([one, L, one, L], axis=-1)
    SS = S[..., :, None] * S[..., None, :]
    L = L[..., None, None]
    ei = np.asarray(ei, dtype=float)[..., None, None]
    m = np.asarray(mass_per_length, dtype=float)[..., None, None]
    r = np.asarray(rotary_per_length, dtype=float)[..., None, None]
    K = ei / L**3 * SS * _KH
    M = m * L / 420.0 * SS * _MH + r / (30.0 * L) * SS * _RH
    return K, M


@dataclass(frozen=True, eq=False)
class DofInfo:
    """Bookkeeping of the assembled system.

    Attributes
    ----------
    nodes : ndarray
        Core node stations.
    s_ref : float
    booster_names : tuple of str
    booster_cg : (n_boosters, 3) ndarray
        Booster CG positions in body axes (``x = s_ref - s``).
    booster_stations : (n_boosters,) ndarray
    groups : dict of str to ndarray
        Global DOF indices of the energy groups ``axial, bend_y, bend_z, torsion, booster``.
    rigid_modes : (n_dof, 6) ndarray
        Analytic rigid-body modes: translations along x, y, z and small rotations about the body
        axes through the origin ``x = 0`` (station ``s_ref``).
    mechanisms : tuple of (str, int)
        Boosters whose attachments leave zero-stiffness relative motions, with their count.
    """

    nodes: np.ndarray
    s_ref: float
    booster_names: tuple[str, ...]
    booster_cg: np.ndarray
    booster_stations: np.ndarray
    groups: dict[str, np.ndarray] = field(repr=False)
    rigid_modes: np.ndarray = field(repr=False)
    mechanisms: tuple[tuple[str, int], ...] = ()

    @property
    def n_nodes(self) -> int:
        """Number of core nodes."""
        return self.nodes.size

    @property
    def n_boosters(self) -> int:
        """Number of boosters."""
        return len(self.booster_names)

    @property
    def n_dof(self) -> int:
        """Total number of DOFs."""
        return 6 * (self.n_nodes + self.n_boosters)

    def core_dof(self, node: int, component: int) -> int:
        """Global index of ``component`` (0..5) of core node ``node``."""
        return 6 * node + component

    def booster_dof(self, booster: int, component: int) -> int:
        """Global index of ``component`` (0..5) of booster ``booster``."""
        return 6 * (self.n_nodes + booster) + component


def rigid_body_modes(nodes, s_ref: float, booster_cg: np.ndarray | None = None) -> np.ndarray:
    """Analytic rigid-body modes ``(n_dof, 6)``: ``u = t + theta x p``, ``th = theta`` at every point ``p``.

    Columns: translation along x, y, z; rotation about x, y, z through ``x = 0``.
    """
    nodes = np.asarray(nodes, dtype=float)
    pts = np.zeros((nodes.size, 3))
    pts[:, 0] = s_ref - nodes
    if booster_cg is not None and len(booster_cg):
        pts = np.vstack([pts, np.asarray(booster_cg, dtype=float)])
    R = np.zeros((pts.shape[0], 6, 6))
    for j in range(3):
        e = _EYE3[j]
        R[:, j, j] = 1.0
        R[:, 0:3, 3 + j] = np.cross(e, pts)
        R[:, 3 + j, 3 + j] = 1.0
    return R.reshape(-1, 6)


def _booster_kinematics(beam: BeamFE, b: RigidBodyFE, a: AttachmentFE):
    phi = math.radians(b.azimuth_deg)
    c, s = math.cos(phi), math.sin(phi)
    E = np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])  # columns e_x, e_r, e_t
    p_cg = np.array([beam.s_ref - b.cg_station, b.radial_offset * c, b.radial_offset * s])
    p_att = np.array([beam.s_ref - a.station, a.radius * c, a.radius * s])
    r_c = np.array([0.0, a.radius * c, a.radius * s])
    r_b = p_att - p_cg
    Tc = np.hstack([_EYE3, -_skew(r_c)])
    Tb = np.hstack([_EYE3, -_skew(r_b)])
    return E, Tc, Tb


def booster_mechanisms(beam: BeamFE) -> tuple[tuple[str, int], ...]:
    """Boosters whose attachments leave zero-stiffness motions against a fixed core, with their count.

    The count is the null-space dimension of the booster's 6 x 6 stiffness against a fixed core (rotations
    scaled by the largest arm so that all entries are forces per length; eigenvalues below ``1e-10`` of the
    largest count as zero, and a booster without any stiffness has 6).  Two point joints with translational
    springs only give 1 (the rotation about the line through them).
    """
    out = []
    for b in beam.boosters:
        kbb = np.zeros((6, 6))
        arm = max([1e-3, abs(b.radial_offset)] + [a.radius for a in b.attachments]
                  + [abs(a.station - b.cg_station) for a in b.attachments])
        for a in b.attachments:
            E, _, Tb = _booster_kinematics(beam, b, a)
            kbb += Tb.T @ (E @ np.diag(a.stiffness) @ E.T) @ Tb
            kbb[3:, 3:] += E @ np.diag(a.rotational_stiffness) @ E.T
        sc = np.array([1.0, 1.0, 1.0, 1.0 / arm, 1.0 / arm, 1.0 / arm])
        ev = np.linalg.eigvalsh(sc[:, None] * kbb * sc[None, :])
        n_null = int(np.sum(ev <= 1e-10 * max(ev.max(), 0.0))) if ev.max() > 0 else 6
        if n_null:
            out.append((b.name, n_null))
    return tuple(out)


def assemble(beam: BeamFE) -> tuple[sp.csr_array, sp.csr_array, DofInfo]:
    """Assemble the stiffness and mass matrices.

    Parameters
    ----------
    beam : BeamFE

    Returns
    -------
    K, M : scipy.sparse.csr_array
        Symmetric ``(n_dof, n_dof)`` matrices, ``n_dof = 6 (n_nodes + n_boosters)``.
    info : DofInfo
    """
    nodes = beam.nodes
    nn, ne, nb = nodes.size, nodes.size - 1, len(beam.boosters)
    ndof = 6 * (nn + nb)
    L = np.diff(nodes)
    base = 6 * np.arange(ne)
    rows: list[np.ndarray] = []
    cols: list[np.ndarray] = []
    kdat: list[np.ndarray] = []
    mdat: list[np.ndarray] = []

    def add(idx: np.ndarray, k: np.ndarray | None, m: np.ndarray | None) -> None:
        idx = np.asarray(idx).reshape(-1, idx.shape[-1])
        nloc = idx.shape[1]
        rows.append(np.repeat(idx, nloc, axis=1).ravel())
        cols.append(np.tile(idx, (1, nloc)).ravel())
        z = np.zeros((idx.shape[0], nloc, nloc))
        kdat.append((z if k is None else np.broadcast_to(k, z.shape)).ravel())
        mdat.append((z if m is None else np.broadcast_to(m, z.shape)).ravel())

    # Bending, x-y plane: (u_y, th_z) with w' = -th_z; stiffness EI_z.
    Ky, My = hermite_element(L, beam.ei_z, beam.mass_per_length, beam.rotary_inertia_per_length)
    Kz, Mz = hermite_element(L, beam.ei_y, beam.mass_per_length, beam.rotary_inertia_per_length)
    Ty = np.array([1.0, -1.0, 1.0, -1.0])
    TT = Ty[:, None] * Ty[None, :]
    add(base[:, None] + np.array([1, 5, 7, 11]), Ky * TT, My * TT)
    # Bending, x-z plane: (u_z, th_y) with w' = +th_y; stiffness EI_y.
    add(base[:, None] + np.array([2, 4, 8, 10]), Kz, Mz)
    # Axial and torsion: linear elements, consistent mass.
    add(base[:, None] + np.array([0, 6]), (beam.ea / L)[:, None, None] * _LIN_K,
        (beam.mass_per_length * L / 6.0)[:, None, None] * _LIN_M)
    add(base[:, None] + np.array([3, 9]), (beam.gj / L)[:, None, None] * _LIN_K,
        (beam.polar_inertia_per_length * L / 6.0)[:, None, None] * _LIN_M)

    # Point masses (rigid arm + consistent distribution when off-node).
    for p in beam.point_masses:
        e, N = shape_functions(nodes, p.station)
        T = np.eye(6)
        T[0:3, 3:6] = -_skew(p.offset)
        D = np.diag([p.mass_axial, p.mass_lateral, p.mass_lateral, p.inertia_roll, p.inertia_lateral,
                     p.inertia_lateral])
        TN = T @ N[0]
        add(6 * e[0] + np.arange(12)[None, :], None, TN.T @ D @ TN)

    # Boosters.
    cg = np.zeros((nb, 3))
    for ib, b in enumerate(beam.boosters):
        bdof = 6 * (nn + ib) + np.arange(6)
        phi = math.radians(b.azimuth_deg)
        cg[ib] = [beam.s_ref - b.cg_station, b.radial_offset * math.cos(phi), b.radial_offset * math.sin(phi)]
        add(bdof[None, :], None, np.diag([b.mass, b.mass, b.mass, *b.inertia]))
        for a in b.attachments:
            E, Tc, Tb = _booster_kinematics(beam, b, a)
            e, N = shape_functions(nodes, a.station)
            idx = np.concatenate([6 * e[0] + np.arange(12), bdof])
            Ks = E @ np.diag(a.stiffness) @ E.T
            B = np.hstack([-Tc @ N[0], Tb])
            Kr = E @ np.diag(a.rotational_stiffness) @ E.T
            Br = np.hstack([-N[0][3:6], np.zeros((3, 3)), _EYE3])
            add(idx[None, :], B.T @ Ks @ B + Br.T @ Kr @ Br, None)
    mechanisms = booster_mechanisms(beam)

    r = np.concatenate(rows)
    c = np.concatenate(cols)
    K = sp.csr_array(sp.coo_array((np.concatenate(kdat), (r, c)), shape=(ndof, ndof)))
    M = sp.csr_array(sp.coo_array((np.concatenate(mdat), (r, c)), shape=(ndof, ndof)))
    K.eliminate_zeros()
    core = 6 * np.arange(nn)
    groups = {
        "axial": core + 0,
        "bend_y": np.sort(np.concatenate([core + 1, core + 5])),
        "bend_z": np.sort(np.concatenate([core + 2, core + 4])),
        "torsion": core + 3,
        "booster": np.arange(6 * nn, ndof),
    }
    info = DofInfo(
        nodes=nodes,
        s_ref=beam.s_ref,
        booster_names=tuple(b.name for b in beam.boosters),
        booster_cg=cg,
        booster_stations=np.array([b.cg_station for b in beam.boosters], dtype=float),
        groups=groups,
        rigid_modes=rigid_body_modes(nodes, beam.s_ref, cg),
        mechanisms=mechanisms,
    )
    return K, M, info


def energy_shares(M, X: np.ndarray, groups: Mapping[str, np.ndarray]) -> np.ndarray:
    """Kinetic-energy shares ``e_g = sum_{i in g} x_i (M x)_i / x^T M x`` of the columns of ``X``.

    Returns
    -------
    (len(groups), n_modes) ndarray
        Rows in the order of ``groups``; each column sums to 1.
    """
    X = np.asarray(X, dtype=float)
    P = X * (M @ X)
    tot = P.sum(axis=0)
    return np.stack([P[idx].sum(axis=0) for idx in groups.values()]) / tot


# ----------------------------------------------------------------------------------------------------
# Eigen solvers
# ----------------------------------------------------------------------------------------------------
class _ShiftInvertBlockLanczos:
    """Block Krylov subspace of ``S = (K + alpha M)^{-1} M`` in the M-complement of ``Z`` (deflated modes).

    The basis ``V`` is M-orthonormal (classical Gram-Schmidt twice against ``Z`` and ``V``, i.e. full
    reorthogonalisation).  Ritz pairs are those of the projected shift-inverted operator
    ``T = (M V)^T S V`` (eigenvalues ``mu``, ``lambda = 1/mu - alpha``): unlike ``V^T K V``, whose rounding
    error is ``~ eps lambda_max``, ``T`` is well conditioned, so the low eigenvalues come out to near
    machine precision.  The residual of a Ritz pair is ``S x - mu x = P y`` with
    ``P = S V_last - V T[:, last]`` (only the newest block has components outside the space); convergence
    is ``||P y||_M / mu <= tol`` (the residual ``K x - lambda M x`` preconditioned by ``(K + alpha M)^{-1}``,
    which has no rounding floor from the stiff high modes).
    """

    def __init__(self, K, M, Z: np.ndarray, alpha: float, block: int = 6, seed: int = 0) -> None:
        self.K, self.M = sp.csr_array(K), sp.csr_array(M)
        self.n = K.shape[0]
        self.alpha = alpha
        self.lu = splu(sp.csc_array(self.K + alpha * self.M))
        self.Z = Z
        self.MZ = self.M @ Z
        self.G = sla.cho_factor(Z.T @ self.MZ)
        self.n_free = self.n - Z.shape[1]
        self.block = block
        self.rng = np.random.default_rng(seed)
        cap = min(self.n_free, 96)
        self._V = np.empty((self.n, cap))
        self._MV = np.empty((self.n, cap))
        self._SV = np.empty((self.n, cap))
        self._T = np.empty((cap, cap))
        self.dim = 0
        self._last = 0  # start column of the newest block
        self._pending = self._orthonormalize(self.rng.standard_normal((self.n, block)))

    def _grow(self, need: int) -> None:
        cap = self._V.shape[1]
        if need <= cap:
            return
        new = min(self.n_free, max(need, 2 * cap))
        for name in ("_V", "_MV", "_SV"):
            a = np.empty((self.n, new))
            a[:, : self.dim] = getattr(self, name)[:, : self.dim]
            setattr(self, name, a)
        t = np.empty((new, new))
        t[: self.dim, : self.dim] = self._T[: self.dim, : self.dim]
        self._T = t

    def _orthonormalize(self, W: np.ndarray, local: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """M-orthonormalise ``W`` against ``Z``, ``V`` and itself.

        A first Gram-Schmidt pass against the columns ``local:`` of ``V`` (the Lanczos recurrence: the last
        two blocks) is followed by a full pass against ``Z`` and ``V`` (full reorthogonalisation); with
        ``local = dim`` two full passes are made.  Also returns ``h = (M V)^T W`` of the input, i.e. the
        new block column of ``T`` when ``W = S V_last``.
        """
        room = self.n_free - self.dim
        d = self.dim
        V, MV = self._V[:, :d], self._MV[:, :d]
        h0 = np.zeros((d, W.shape[1]))
        for attempt in range(3):
            scale0 = np.einsum("ij,ij->j", W, self.M @ W).max()
            htot = np.zeros((d, W.shape[1]))
            lo = local if (attempt == 0 and local < d) else 0
            for lo_p in (lo, 0):
                W = W - self.Z @ sla.cho_solve(self.G, self.MZ.T @ W)
                if d:
                    h = MV[:, lo_p:].T @ W
                    W = W - V[:, lo_p:] @ h
                    htot[lo_p:] += h
            if attempt == 0:
                h0 = htot
            MW = self.M @ W
            g = W.T @ MW
            ev, U = np.linalg.eigh(0.5 * (g + g.T))
            keep = ev > 1e-20 * scale0
            ev, U = ev[keep][::-1][:room], U[:, keep][:, ::-1][:, :room]
            T = U / np.sqrt(ev)
            W, MW = W @ T, MW @ T
            need = min(self.block, room)
            if W.shape[1] >= need:
                break
            W = np.hstack([W, self.rng.standard_normal((self.n, need - W.shape[1]))])
        return W, MW, h0

    def expand(self) -> bool:
        """Append the pending block; returns False when the space is complete."""
        W, MW, _ = self._pending
        b = W.shape[1]
        if b == 0:
            return False
        d0, d1 = self.dim, self.dim + b
        self._grow(d1)
        SW = self.lu.solve(MW)
        self._V[:, d0:d1], self._MV[:, d0:d1], self._SV[:, d0:d1] = W, MW, SW
        prev = self._last
        self.dim, self._last = d1, d0
        if self.dim < self.n_free:
            self._pending = self._orthonormalize(SW, local=prev if d0 else 0)
            col = self._pending[2]  # (M V)^T S W: new block column of T (T is symmetric)
        else:
            self._pending = (np.zeros((self.n, 0)), np.zeros((self.n, 0)), np.zeros((0, 0)))
            col = self._MV[:, :d1].T @ SW
        self._T[:d1, d0:d1] = col
        self._T[d0:d1, :d0] = col[:d0].T
        self._T[d0:d1, d0:d1] = 0.5 * (col[d0:] + col[d0:].T)
        return True

    def ritz(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Lowest ``k`` Ritz values, coefficient vectors ``Y`` (``x = V y``) and relative residuals."""
        d, l0 = self.dim, self._last
        mu, Y = sla.eigh(self._T[:d, :d], driver="evd")
        k = min(k, d)
        mu, Y = mu[::-1][:k], Y[:, ::-1][:, :k]
        theta = 1.0 / mu - self.alpha
        P = self._SV[:, l0:d] - self._V[:, :d] @ self._T[:d, l0:d]
        MP = self.M @ P
        PY = Y[l0:d]
        res = np.sqrt(np.abs(np.einsum("ij,ij->j", PY, (P.T @ MP) @ PY))) / mu
        return theta, Y, res

    def vectors(self, Y: np.ndarray) -> np.ndarray:
        """Ritz vectors ``V Y``."""
        return self._V[:, : self.dim] @ Y


def _shift_estimate(beam: BeamFE) -> float:
    """Rough first-eigenvalue scale (rad^2/s^2) for the spectral shift."""
    Lt = beam.nodes[-1] - beam.nodes[0]
    L = np.diff(beam.nodes)
    mbar = float(np.sum(beam.mass_per_length * L)) / Lt
    mean = lambda a: float(np.sum(a * L)) / Lt  # noqa: E731
    est = [
        (4.73 / Lt) ** 4 * min(mean(beam.ei_y), mean(beam.ei_z)) / mbar,
        (math.pi / Lt) ** 2 * mean(beam.ea) / mbar,
        (math.pi / Lt) ** 2 * mean(beam.gj) / mean(beam.polar_inertia_per_length),
    ]
    for b in beam.boosters:
        k = sum(min([v for v in a.stiffness if v > 0], default=0.0) for a in b.attachments)
        if k > 0:
            est.append(k / b.mass)
    return 0.3 * min(est)


# ----------------------------------------------------------------------------------------------------
# Free-free modes
# ----------------------------------------------------------------------------------------------------
def _counts(n_per_family, has_boosters: bool) -> dict[str, int]:
    present = [f for f in FAMILIES if f != "booster" or has_boosters]
    if isinstance(n_per_family, Mapping):
        bad = [k for k in n_per_family if k not in FAMILIES]
        if bad:
            raise ValueError(f"unknown family {bad[0]!r}; expected one of {FAMILIES}")
        counts = {f: int(n_per_family.get(f, 0)) for f in present}
        if not has_boosters and n_per_family.get("booster", 0):
            raise ValueError("booster modes requested but the beam has no boosters")
    else:
        counts = {f: int(n_per_family) for f in present}
    if any(v < 0 for v in counts.values()):
        raise ValueError("mode counts must be >= 0")
    return counts


def _groups_by_frequency(lam: np.ndarray, tol: float) -> list[list[int]]:
    om = np.sqrt(np.maximum(lam, 0.0))
    groups: list[list[int]] = []
    for i in range(lam.size):
        if groups and abs(om[i] - om[groups[-1][-1]]) <= tol * max(om[i], 1e-300):
            groups[-1].append(i)
        else:
            groups.append([i])
    return groups


def _rotate_degenerate(M, lam: np.ndarray, X: np.ndarray, groups_idx: list[list[int]], dof_groups,
                       plane_tol: float):
    """Rotate each degenerate group so modes align with the x-y / x-z planes; returns X, lambda.

    A rotated mode ``x' = sum_k U_ki x_k`` gets ``lambda'_i = sum_k U_ki^2 lambda_k`` (its Rayleigh quotient,
    evaluated without forming ``x'^T K x'``, which would lose accuracy for stiff models).
    """
    X = X.copy()
    lam = np.asarray(lam, dtype=float).copy()
    order: list[int] = []
    gy, gz = dof_groups["bend_y"], dof_groups["bend_z"]
    for g in groups_idx:
        if len(g) > 1:
            Q = X[:, g]
            MQ = M @ Q
            Ay = Q[gy].T @ MQ[gy]
            Az = Q[gz].T @ MQ[gz]
            C = 0.5 * ((Ay - Az) + (Ay - Az).T)
            w, U = np.linalg.eigh(C)
            if w[-1] - w[0] > plane_tol:
                U = U[:, ::-1]  # most x-y-like first
                X[:, g] = Q @ U
                lam[g] = (U**2).T @ lam[g]
        order.extend(g)
    return X[:, order], lam[order]


def _next_mode_count(k: int, lam: np.ndarray, labels: list[str], short: dict[str, tuple[int, int]]) -> int:
    """Number of modes to compute next when families are short.

    A short family with ``h >= 1`` of ``n`` modes found is extrapolated bar-like,
    ``lambda_n ~ lambda_h (n/h)^2``; the total count is extrapolated as ``N(lambda) ~ lambda^p`` with ``p``
    fitted on the computed spectrum (``N(lambda_top)`` vs ``N(lambda_top/4)``, clipped to [0.25, 0.5]).
    Families with no mode found yet double the count.
    """
    grow = [k + 8]
    if lam.size == 0:
        return 2 * k
    top = max(float(lam[-1]), 1e-300)
    n_top, n_q = lam.size, int(np.sum(lam <= 0.25 * top))
    p = 0.5 if n_q == 0 else float(np.clip(math.log(n_top / n_q) / math.log(4.0), 0.25, 0.5))
    for f, (n, h) in short.items():
        if h == 0:
            grow.append(2 * k)
            continue
        lam_h = max(lam[j] for j, lab in enumerate(labels) if lab == f)
        need = lam_h * (n / h) ** 2
        grow.append(int(math.ceil(1.1 * n_top * (need / top) ** p)) + 4)
    return max(grow)


def _zero_mode_error(beam: BeamFE, info: DofInfo, M, R: np.ndarray, lam: float, x: np.ndarray,
                     zero: float) -> AnalysisError:
    """One-line error for an elastic eigenvalue at the rounding level of zero, naming the part that moves.

    * Booster: the mode minus the rigid motion that best fits the core (M-weighted) is the motion relative
      to the core; a booster with at least half of its kinetic energy is named (disconnected or nearly so).
    * Core: ``U_med``, the strain energy the mode would have if every element had the beam's median
      stiffnesses.  If ``U_med / T`` (``T`` its kinetic energy) is above the zero level, the shape would cost
      real energy in a normal beam, so the core is (nearly) cut: the shortest run of elements holding 90 % of
      ``U_med`` is named.
    * Mesh: otherwise the mode is a smooth one drowned by rounding; a shortest element below
      :data:`MERGE_FRACTION` of the longest is named: it raises the dense solver's rounding level as
      ``(h/L)^3`` (docs/structure.md, section 2).
    """
    nn, nodes = info.n_nodes, info.nodes
    core = slice(0, 6 * nn)
    Rc, Mc = R[core], M[core, core]
    MRc = Mc @ Rc
    r = x - R @ np.linalg.solve(Rc.T @ MRc, MRc.T @ x[core])
    p = r * (M @ r)
    tot = float(p.sum())
    f, fz = math.sqrt(max(lam, 0.0)) / (2 * math.pi), math.sqrt(zero) / (2 * math.pi)
    head = f"free-free modes: an elastic mode at {f:.3g} Hz is at the rounding level of zero ({fz:.3g} Hz)"
    share = p[6 * nn:].reshape(info.n_boosters, 6).sum(axis=1) / tot if tot > 0 else np.zeros(info.n_boosters)
    L = np.diff(nodes)
    if share.size and share.max() >= 0.5:
        bst = beam.boosters[int(np.argmax(share))]
        stiff = ", ".join(f"{a.stiffness}" for a in bst.attachments)
        part = (f"booster {bst.name!r} moves freely against the core ({share.max():.0%} of the relative kinetic "
                f"energy): it is disconnected or nearly so (attachment stiffness {stiff} N/m)")
    else:
        med = {k: float(np.median(getattr(beam, k))) for k in ("ei_y", "ei_z", "ea", "gj")}
        ky, _ = hermite_element(L, med["ei_z"], 0.0)
        kz, _ = hermite_element(L, med["ei_y"], 0.0)
        q = x[core].reshape(nn, 6)
        qe = np.concatenate([q[:-1], q[1:]], axis=1)                    # (ne, 12) element DOFs
        wy = qe[:, [1, 5, 7, 11]] * np.array([1.0, -1.0, 1.0, -1.0])  # w' = -th_z in the x-y plane
        wz = qe[:, [2, 4, 8, 10]]
        e = (np.einsum("ei,eij,ej->e", wy, ky, wy) + np.einsum("ei,eij,ej->e", wz, kz, wz)
             + med["ea"] / L * (qe[:, 6] - qe[:, 0]) ** 2 + med["gj"] / L * (qe[:, 9] - qe[:, 3]) ** 2)
        lo, hi = _shortest_window(e, 0.9)
        lam_med = float(e.sum()) / max(float(r[core] @ (Mc @ r[core])), 1e-300)
        i = int(np.argmin(L))
        if lam_med > zero:
            part = (f"the core is (nearly) cut between stations {nodes[lo]:.6g} and {nodes[hi]:.6g} m (90 % of the "
                    "mode's deformation is there): check the stiffness of that part")
        elif L[i] < MERGE_FRACTION * L.max():
            part = (f"the mesh is too badly graded for this solver (element of {L[i]:.3g} m at s = {nodes[i]:.6g} m, "
                    f"longest {L.max():.3g} m): merge nodes closer than {MERGE_FRACTION:g} of the element length "
                    "(refine_nodes merge_tol)")
        else:
            part = ("no part is cut or disconnected: a smooth mode lies below the solver's rounding level (badly "
                    "conditioned model: widely different stiffnesses or masses?)")
    return AnalysisError(f"{head}: {part}")


def _shortest_window(e: np.ndarray, frac: float) -> tuple[int, int]:
    """Node indices ``(lo, hi)`` of the shortest run of elements ``lo..hi-1`` whose ``e`` sums to ``frac`` of all."""
    need = frac * float(e.sum())
    best = (0, e.size)
    lo, acc = 0, 0.0
    for hi in range(e.size):
        acc += e[hi]
        while lo < hi and acc - e[lo] >= need:
            acc -= e[lo]
            lo += 1
        if acc >= need and hi + 1 - lo < best[1] - best[0]:
            best = (lo, hi + 1)
    return best


def free_free_modes(
    beam: BeamFE,
    n_per_family: int | Mapping[str, int] = 6,
    damping: Mapping[str, float] | None = None,
    *,
    degeneracy_tol: float = 1e-6,
    method: str = "auto",
    mechanisms: str = "raise",
    max_modes: int | None = None,
    tol: float = 1e-8,
    keep: str = "requested",
    blas_threads: int | None = 1,
    n_modes_hint: int | None = None,
    cover_hz: float | None = None,
) -> ModalBasis:
    """Free-free elastic modes of the vehicle, classified, rotated and normalised.

    Parameters
    ----------
    beam : BeamFE
        The model (nodes are used as given; see :func:`refine_beam`).
    n_per_family : int or mapping
        Modes to keep per family.  An int applies to every family present (``booster`` only with
        boosters); in a mapping, absent families get 0.
    damping : mapping of str to float, optional
        Damping ratio per family (absent families: 0).
    degeneracy_tol : float
        Modes whose frequencies differ relatively by less than this form a degenerate group, which is
        rotated (orthogonally, within its subspace) so that its first mode has the largest
        ``bend_y - bend_z`` energy share and the last the smallest.  Groups without plane preference
        (spread of that quantity <= 1e-6) are left unchanged.
    method : {'auto', 'dense', 'lanczos'}
        Eigen solver: dense ``scipy.linalg.eigh`` (``auto`` below 400 DOFs) or the shift-invert block
        Lanczos solver.
    mechanisms : {'raise', 'drop'}
        What to do if boosters have zero-stiffness attachment mechanisms.
    max_modes : int, optional
        Maximum number of elastic modes computed while looking for the requested counts; families
        still short (or ``cover_hz`` not reached) then are returned with fewer modes and, for short
        families, a :class:`RuntimeWarning`.  Default ``max(3 * sum(counts) + 24, 60, 2 * n_modes_hint + 24)``.
    tol : float
        Relative residual tolerance of the Lanczos solver.
    keep : {'requested', 'computed'}
        Return the requested modes only, or every elastic mode computed on the way (at least the
        requested ones; used as the candidate pool for tracking, see :func:`free_free_slices`).
    blas_threads : int or None
        OpenBLAS threads during the solve (see :func:`limit_blas_threads`); ``None`` leaves the setting alone
        (use it when calling from several threads at once).
    n_modes_hint : int, optional
        Expected number of elastic modes needed (e.g. from a previous time slice); only affects speed.
    cover_hz : float, optional
        Also compute every elastic mode up to this frequency (returned with ``keep='computed'``).

    Returns
    -------
    ModalBasis
        Modes in increasing frequency (within a degenerate group: x-y-like first).

    Notes
    -----
    Normalisation (reproducible rule): torsion-family modes are scaled so that ``max |th_x| = 1 rad``
    over the core nodes, the sign making ``th_x`` positive at the most forward node where
    ``|th_x| >= 1e-2``.  Other modes are scaled so that the largest core-node translation amplitude
    ``||(u_x, u_y, u_z)||`` is 1 m, the sign making the largest-magnitude translation component
    positive at the most forward node whose translation amplitude is ``>= 1e-2``; if the core
    translation is below ``1e-3`` of the booster CG translation (booster modes that do not move the
    core) the same rule is applied to the booster CGs instead (:func:`normalisation_factor`).
    ``generalized_mass = phi^T M phi``.
    """
    if keep not in ("requested", "computed"):
        raise ValueError("keep must be 'requested' or 'computed'")
    _SOLVES[0] += 1
    with limit_blas_threads(blas_threads):
        return _free_free_modes(beam, n_per_family, damping, degeneracy_tol, method, mechanisms, max_modes, tol,
                                keep, n_modes_hint, cover_hz)


def _free_free_modes(beam, n_per_family, damping, degeneracy_tol, method, mechanisms, max_modes, tol,
                     keep, n_modes_hint, cover_hz) -> ModalBasis:
    K, M, info = assemble(beam)
    counts = _counts(n_per_family, bool(beam.boosters))
    damping = dict(damping or {})
    for k, v in damping.items():
        if k not in FAMILIES:
            raise ValueError(f"damping: unknown family {k!r}")
        if not (math.isfinite(v) and v >= 0):
            raise ValueError(f"damping[{k!r}] must be >= 0")
    if mechanisms not in ("raise", "drop"):
        raise ValueError("mechanisms must be 'raise' or 'drop'")
    n_mech = sum(n for _, n in info.mechanisms)
    if n_mech and mechanisms == "raise":
        desc = ", ".join(f"{name!r} ({n})" for name, n in info.mechanisms)
        raise ValueError(
            f"zero-stiffness booster attachment mechanisms: {desc}. Two attachment points with "
            "translational springs leave the booster free to rotate about the line through them; "
            "give AttachmentFE.rotational_stiffness, add an attachment, or pass mechanisms='drop'."
        )
    R = info.rigid_modes
    ndof = K.shape[0]
    # Rigid modes must be exact null vectors of K (checks the kinematic conventions).
    kr = np.linalg.norm((K @ R), axis=0)
    kscale = abs(K).sum(axis=1).max() * np.linalg.norm(R, axis=0)
    if np.any(kr > 1e-9 * kscale):
        raise RuntimeError(f"rigid-body modes are not in the null space of K (residuals {kr / kscale})")
    n_zero = 6 + n_mech
    n_el_total = ndof - n_zero
    if n_el_total <= 0:
        raise ValueError("model has no elastic DOFs")
    want = sum(counts.values())
    if max_modes is None:
        max_modes = max(3 * want + 24, 60, 2 * int(n_modes_hint or 0) + 24)
    max_modes = min(max_modes, n_el_total)
    if method == "auto":
        method = "dense" if ndof < 400 else "lanczos"
    if method not in ("dense", "lanczos"):
        raise ValueError("method must be 'auto', 'dense' or 'lanczos'")

    alpha = _shift_estimate(beam)
    dm = M.diagonal()
    lam_scale = float(np.max(K.diagonal()[dm > 0] / dm[dm > 0]))  # >~ lambda_max (Gershgorin-like)
    zero_dense = 1e-11 * lam_scale     # absolute rounding level of zero eigenvalues, dense solver
    zero_lanczos = 1e-7 * alpha        # lambda = 1/mu - alpha: zero modes come out to ~eps alpha
    solver = None
    if method == "lanczos":
        solver = _ShiftInvertBlockLanczos(K, M, R, alpha)
    k = min(max_modes, max(want + 6, int(n_modes_hint or 0)))
    while True:
        # ---- eigenpairs: lam ascending, X M-normalised columns -----------------------------------
        if method == "dense":
            k = max_modes  # one dense call: the cost is dominated by the reduction, not by k
            kk = min(ndof, n_zero + k + 2)
            lam, X = sla.eigh(K.toarray(), M.toarray(), subset_by_index=[0, kk - 1])
            if np.any(np.abs(lam[:n_zero]) > max(1e-6 * abs(lam[n_zero]), zero_dense)):
                raise RuntimeError(f"rigid-body/mechanism eigenvalues not near zero: {lam[:n_zero]}")
            zero = zero_dense
            X0 = X[:, :n_zero]
            lam, X = lam[n_zero:], X[:, n_zero:]
            exhausted = kk == ndof
            mech = np.zeros((ndof, 0))
            if n_mech:  # part of the numerical zero space not spanned by the rigid modes
                MR = M @ R
                X0 = X0 - R @ np.linalg.solve(R.T @ MR, MR.T @ X0)
                g = X0.T @ (M @ X0)
                ev, U = np.linalg.eigh(0.5 * (g + g.T))
                mech = X0 @ (U[:, -n_mech:] / np.sqrt(ev[-n_mech:]))
        else:
            target = k + 2 + n_mech
            guess = min(solver.n_free, 3 * target + 12)  # ~3 Krylov vectors per converged mode
            while True:
                while solver.dim < guess and solver.expand():
                    pass
                theta, Y, res = solver.ritz(target)
                conv = res <= tol
                nconv = conv.size if conv.all() else int(np.argmin(conv))
                if nconv >= target or solver.dim >= solver.n_free:
                    break
                guess = min(solver.n_free, solver.dim + max(2 * solver.block, (target - nconv) * 2))
            lam, X = theta[:nconv], solver.vectors(Y[:, :nconv])
            exhausted = nconv >= solver.n_free
            mech = X[:, :n_mech]
            if n_mech and np.any(np.abs(lam[:n_mech]) > zero_lanczos):
                raise RuntimeError(f"expected {n_mech} mechanism modes near zero, got {lam[:n_mech]}")
            lam, X = lam[n_mech:], X[:, n_mech:]
            zero = zero_lanczos
        if lam.size and lam[0] <= zero:
            raise _zero_mode_error(beam, info, M, R, float(lam[0]), X[:, 0], zero)
        Z = np.hstack([R, mech])
        # ---- exact M-orthogonality to the rigid (and mechanism) modes ------------------------------
        MZ = M @ Z
        X = X - Z @ np.linalg.solve(Z.T @ MZ, MZ.T @ X)
        X = X / np.sqrt(np.einsum("ij,ij->j", X, M @ X))
        # ---- degenerate groups; drop a trailing group that may be incomplete ---------------------
        grp = _groups_by_frequency(lam, degeneracy_tol)
        if not exhausted and len(grp) > 1:
            grp = grp[:-1]
        X, lam = _rotate_degenerate(M, lam, X, grp, info.groups, 1e-6)
        shares = energy_shares(M, X, info.groups)
        fam_idx = np.argmax(shares, axis=0)
        labels = [FAMILIES[i] for i in fam_idx]
        have = {f: labels.count(f) for f in counts}
        short = {f: (n, have[f]) for f, n in counts.items() if have[f] < n}
        lam_cover = (2 * math.pi * cover_hz) ** 2 if cover_hz else 0.0
        uncovered = lam.size == 0 or lam[-1] < lam_cover
        if (not short and not uncovered) or exhausted or k >= max_modes:
            break
        k_next = _next_mode_count(k, lam, labels, short) if short else k + 8
        if uncovered and lam.size:
            top = max(float(lam[-1]), 1e-300)
            n_q = int(np.sum(lam <= 0.25 * top))
            p = 0.5 if n_q == 0 else float(np.clip(math.log(lam.size / n_q) / math.log(4.0), 0.25, 0.5))
            k_next = max(k_next, int(math.ceil(1.1 * lam.size * (lam_cover / top) ** p)) + 4)
        k = min(max_modes, k_next)
    for f, (n, h) in short.items():
        warnings.warn(f"free_free_modes: only {h} of {n} requested {f!r} modes among the lowest "
                      f"{lam.size} elastic modes", RuntimeWarning, stacklevel=3)

    # ---- selection, normalisation, Mode records -------------------------------------------------------
    if keep == "computed":
        kept = list(range(len(labels)))
    else:
        kept = []
        for f, n in counts.items():
            kept.extend([j for j, lab in enumerate(labels) if lab == f][:n])
        kept.sort()
    nn = info.n_nodes
    vecs = np.empty((len(kept), ndof))
    modes = []
    index = dict.fromkeys(FAMILIES, 0)
    for r, j in enumerate(kept):
        fam = labels[j]
        v = X[:, j] * normalisation_factor(X[: 6 * nn, j].reshape(nn, 6), X[6 * nn:, j], fam)
        vecs[r] = v
        index[fam] += 1
        gm = float(v @ (M @ v))
        modes.append(Mode(
            family=fam,
            index=index[fam],
            omega=math.sqrt(max(lam[j], 0.0)),
            damping_ratio=float(damping.get(fam, 0.0)),
            generalized_mass=gm,
            energy_shares={g: float(shares[i, j]) for i, g in enumerate(FAMILIES)},
        ))
    # Final check of M-orthogonality to the rigid modes (relative).
    if vecs.size:
        MR = M @ R
        cross = np.abs(vecs @ MR)
        nrm = np.sqrt(np.einsum("ij,ij->j", R, MR))[None, :] * np.sqrt(np.einsum("ij,ij->j", vecs.T,
                                                                                M @ vecs.T))[:, None]
        if np.any(cross > 1e-10 * nrm):
            raise RuntimeError("elastic modes not M-orthogonal to the rigid modes")
    return ModalBasis(
        modes=tuple(modes),
        nodes=info.nodes,
        shapes=vecs[:, : 6 * nn].reshape(-1, nn, 6),
        booster_shapes=vecs[:, 6 * nn:].reshape(len(kept), info.n_boosters, 6),
        s_ref=beam.s_ref,
        booster_names=info.booster_names,
        booster_stations=info.booster_stations,
    )


def free_free_slices(
    times,
    beams: Sequence[BeamFE],
    n_per_family: int | Mapping[str, int] = 6,
    damping: Mapping[str, float] | None = None,
    *,
    within_family: bool = False,
    cover_margin: float = 1.15,
    beam_at: Callable[[float], BeamFE] | None = None,
    mac_min: float = 0.9,
    max_depth: int = 3,
    **kwargs,
) -> ModalSlices:
    """Modes of a sequence of time slices (same mesh), tracked into :class:`ModalSlices`.

    Slice 0 keeps the requested modes; every later slice is solved with ``keep='computed'`` and
    ``cover_hz = cover_margin * f_max(previous)`` (all modes the solver found, at least up to that frequency)
    and :func:`track_modes` picks, for each mode of the previous slice, its max-MAC continuation from
    that pool.  With ``within_family=False`` (default) a mode may change its energy-share label between
    slices (modes exchange character, e.g. a booster-roll mode becoming torsion-dominated as the boosters
    empty) and keeps its identity family from slice 0.

    If ``beam_at`` is given, an interval whose smallest MAC is below ``mac_min`` is bisected (the model at
    the midpoint time is built with ``beam_at``) up to ``max_depth`` times, so that rapidly changing modes
    (veering) are followed through intermediate slices; the inserted slices are part of the result.  A
    :class:`RuntimeWarning` is issued if any MAC is below 0.5 in the end.

    Parameters
    ----------
    times : array_like
        Strictly increasing slice times.
    beams : sequence of BeamFE
        One model per slice, all on the same nodes.
    n_per_family, damping
        As for :func:`free_free_modes` (applied to slice 0).
    within_family : bool
        Restrict the assignment to the energy-share families.
    cover_margin : float
        Each later slice computes at least all modes up to ``cover_margin`` times the highest tracked
        frequency of the previous slice (the candidate pool).
    beam_at : callable, optional
        ``beam_at(t) -> BeamFE`` on the same nodes, for adaptive refinement.
    mac_min : float
        Refinement threshold.
    max_depth : int
        Maximum number of bisections of one interval.
    **kwargs
        Passed to :func:`free_free_modes` (not ``keep``).

    Returns
    -------
    ModalSlices
    """
    beams = list(beams)
    times = np.asarray(times, dtype=float)
    if len(beams) != times.size:
        raise ValueError("one beam per time is required")
    kwargs.pop("keep", None)
    kwargs.pop("n_modes_hint", None)
    kwargs.pop("cover_hz", None)
    counts = _counts(n_per_family, bool(beams[0].boosters))
    with limit_blas_threads(kwargs.get("blas_threads", 1)):
        return _Slicer(n_per_family, damping, counts, within_family, cover_margin, beam_at, mac_min, max_depth,
                       kwargs).run(times, beams)


class _Slicer:
    def __init__(self, n_per_family, damping, counts, within_family, cover_margin, beam_at, mac_min, max_depth,
                 kwargs):
        self.npf, self.damping, self.counts = n_per_family, damping, counts
        self.within_family, self.cover_margin = within_family, cover_margin
        self.beam_at, self.mac_min, self.max_depth, self.kwargs = beam_at, mac_min, max_depth, kwargs
        self.hint = 0

    def needed(self, basis: ModalBasis) -> int:
        # position (in frequency order) of the highest requested mode: the size the solver must reach
        pos = [basis.family(f)[min(n, len(basis.family(f))) - 1] for f, n in self.counts.items()
               if n and basis.family(f)]
        return max(pos, default=0) + 1

    def step(self, prev: ModalBasis, beam: BeamFE) -> tuple[ModalBasis, np.ndarray]:
        # the pool covers the previous slice's highest tracked frequency with a margin, so that every
        # tracked mode's continuation is computed even if energy labels change
        cover = self.cover_margin * prev.frequencies_hz().max()
        pool = free_free_modes(beam, self.npf, self.damping, keep="computed", n_modes_hint=self.hint,
                               cover_hz=cover, **self.kwargs)
        pair, m = track_modes([prev, pool], within_family=self.within_family, blas_threads=None)
        cover_next = self.cover_margin * pair[1].frequencies_hz().max()
        self.hint = max(self.needed(pool), int(np.sum(pool.frequencies_hz() <= cover_next)) + 4)
        return pair[1], m[1]

    def interval(self, t0: float, prev: ModalBasis, t1: float, beam: BeamFE, depth: int) -> list:
        cur, m = self.step(prev, beam)
        if self.beam_at is None or m.min() >= self.mac_min or depth >= self.max_depth:
            return [(t1, cur, m)]
        tm = 0.5 * (t0 + t1)
        left = self.interval(t0, prev, tm, self.beam_at(tm), depth + 1)
        right = self.interval(tm, left[-1][1], t1, beam, depth + 1)
        return left + right

    def run(self, times: np.ndarray, beams: list[BeamFE]) -> ModalSlices:
        first = free_free_modes(beams[0], self.npf, self.damping, keep="computed", **self.kwargs)
        self.hint = self.needed(first)
        out = [(float(times[0]), first.select(self.counts), np.ones(first.select(self.counts).n_modes))]
        for k in range(1, times.size):
            out += self.interval(out[-1][0], out[-1][1], float(times[k]), beams[k], 0)
        ts = np.array([o[0] for o in out])
        macs = np.stack([o[2] for o in out])
        bases = tuple(o[1] for o in out)
        if macs.min() < 0.5:
            k, j = np.unravel_index(int(np.argmin(macs)), macs.shape)
            warnings.warn(f"free_free_slices: mode {bases[k].modes[j].label} has MAC {macs[k, j]:.3f} with its "
                          f"predecessor at t = {ts[k]:g}; slices may be too far apart (see beam_at)",
                          RuntimeWarning, stacklevel=3)
        return ModalSlices(ts, bases, macs)

