r"""Finite-element model description: the core beam, its lumped masses and the rigid strap-on boosters.

These frozen dataclasses are the input of the structural model (docs/structure.md, sections 1 and 2); each
validates itself on construction.  The matrices they give are built by :func:`rocketflex.structure.assembly.assemble`.

Conventions (docs/structure.md, section 1)
------------------------------------------
* SI units; stations ``s`` measured aft from the nose tip, increasing aft; body ``x = s_ref - s``
  (``x_b`` forward), ``y_b``/``z_b`` lateral, right-handed; ``d/dx = -d/ds``.
* Core node ``i`` has six DOFs in body axes, global indices ``6 i + [0..5]`` =
  ``[u_x, u_y, u_z, th_x, th_y, th_z]``.  Booster ``b`` (rigid body) has six DOFs at its centre of
  gravity, indices ``6 n_nodes + 6 b + [0..5]``, same components.
* x-y bending: ``u_y`` with ``th_z = du_y/dx = -du_y/ds``, stiffness ``EI_z`` (about z).
  x-z bending: ``u_z`` with ``th_y = -du_z/dx = +du_z/ds``, stiffness ``EI_y`` (about y).
* Azimuth ``phi`` from ``+y_b`` toward ``+z_b``: ``e_r = (0, cos phi, sin phi)``,
  ``e_t = (0, -sin phi, cos phi)``.

Element ``e`` of a :class:`BeamFE` spans ``nodes[e]..nodes[e+1]`` with constant properties
(:data:`ELEMENT_FIELDS`).  A :class:`PointMassFE` moves with the axis point at its station through a rigid
offset, ``u + th x offset``; a :class:`RigidBodyFE` booster has six DOFs at its CG and is joined to the core
by :class:`AttachmentFE` springs (docs/structure.md, section 4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["PointMassFE", "AttachmentFE", "RigidBodyFE", "BeamFE", "ELEMENT_FIELDS"]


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


#: Per-element arrays of :class:`BeamFE` (shape ``(n-1,)``, constant over each element).
ELEMENT_FIELDS = ("mass_per_length", "ei_y", "ei_z", "gj", "ea", "rotary_inertia_per_length",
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
        for name in ELEMENT_FIELDS:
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
