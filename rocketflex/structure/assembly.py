r"""Assembly of the stiffness and mass matrices of core beam, lumped masses, attachment springs and boosters.

Element matrices come from :mod:`rocketflex.structure.elements`; the DOF layout is that of
:mod:`rocketflex.structure.model` (docs/structure.md, sections 1 and 4).

Lumped items
------------
A point mass at station ``s`` with rigid offset ``r`` contributes ``(T N)^T D (T N)`` where ``N(s)`` is the
element interpolation matrix (:func:`rocketflex.structure.elements.shape_functions`, identity on the node
when ``s`` is a node), ``T = [[I, -[r]x], [0, I]]`` is the rigid-arm transformation (``u_p = u + th x r``)
and ``D = diag(m_ax, m_lat, m_lat, I_roll, I_lat, I_lat)``.  Off-node stations are thus distributed
consistently with the element shape functions; :func:`rocketflex.structure.mesh.refine_beam` inserts nodes
at all point-mass and attachment stations (preferred).

A booster attachment at station ``s_a`` joins the core point ``P = (s_ref - s_a) e_x + a e_r``
(``a`` = attachment radius) seen from the core (arm ``r_c = a e_r`` from the axis node) and from the
booster (arm ``r_b = P - p_cg``).  The relative displacement ``d = T_b q_b - T_c N(s_a) q_c``
(``T = [I, -[r]x]``) loads a spring ``K_s = E diag(k_axial, k_radial, k_tangential) E^T`` with
``E = [e_x, e_r, e_t]``; optionally a rotational spring acts on ``th_b - th_c(s_a)``.  Core torsion thus
couples to booster tangential motion (``th_x x a e_r = a th_x e_t``) and core bending to booster axial
motion (``th_z x a e_r = -a cos(phi) th_z e_x``).

Two attachment points with translational springs only leave each booster free to rotate about the
line through them (a zero-energy mechanism).  :func:`assemble` detects it (``DofInfo.mechanisms``,
:func:`booster_mechanisms`); :func:`rocketflex.structure.freefree.free_free_modes` raises unless
``mechanisms='drop'`` (the zero modes are then omitted, which locks that motion in a truncated modal model)
or the attachments carry ``rotational_stiffness``.

Rigid-body modes (docs/structure.md, sections 1 and 5): ``u(p) = t + theta x p``, ``th = theta`` at every
core node and booster CG (:func:`rigid_body_modes`); ``K R = 0`` checks every sign convention at once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from .elements import hermite_element, linear_element, shape_functions
from .model import AttachmentFE, BeamFE, RigidBodyFE

__all__ = ["DofInfo", "rigid_body_modes", "booster_mechanisms", "assemble"]


_EYE3 = np.eye(3)


def _skew(r) -> np.ndarray:
    """Matrix ``[r]x`` with ``[r]x v = r x v``."""
    x, y, z = r
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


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


def booster_spring_stiffness(beam: BeamFE) -> sp.csr_array:
    """The stiffness of the booster attachments alone (translational and rotational springs), in the DOFs of
    :func:`assemble`: ``K`` less the core's elements (used to sum a mode's strain energy element by element,
    :func:`rocketflex.structure.freefree.strain_energy_quotients`).

    Parameters
    ----------
    beam : BeamFE

    Returns
    -------
    scipy.sparse.csr_array
        ``(n_dof, n_dof)``, ``n_dof = 6 (n_nodes + n_boosters)``.
    """
    out = _Triplets()
    _add_boosters(out, beam)
    return out.matrices(6 * (beam.nodes.size + len(beam.boosters)))[0]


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


class _Triplets:
    """COO triplets of ``K`` and ``M``, summed into CSR matrices in the order they were added."""

    def __init__(self) -> None:
        self.rows: list[np.ndarray] = []
        self.cols: list[np.ndarray] = []
        self.kdat: list[np.ndarray] = []
        self.mdat: list[np.ndarray] = []

    def add(self, idx: np.ndarray, k: np.ndarray | None, m: np.ndarray | None) -> None:
        """Add local matrices ``k``, ``m`` (``None``: zero) at the global DOFs ``idx`` (rows of local DOFs)."""
        idx = np.asarray(idx).reshape(-1, idx.shape[-1])
        nloc = idx.shape[1]
        self.rows.append(np.repeat(idx, nloc, axis=1).ravel())
        self.cols.append(np.tile(idx, (1, nloc)).ravel())
        z = np.zeros((idx.shape[0], nloc, nloc))
        self.kdat.append((z if k is None else np.broadcast_to(k, z.shape)).ravel())
        self.mdat.append((z if m is None else np.broadcast_to(m, z.shape)).ravel())

    def matrices(self, ndof: int) -> tuple[sp.csr_array, sp.csr_array]:
        """``K`` and ``M`` as ``(ndof, ndof)`` CSR arrays (explicit zeros of ``K`` removed)."""
        r = np.concatenate(self.rows)
        c = np.concatenate(self.cols)
        K = sp.csr_array(sp.coo_array((np.concatenate(self.kdat), (r, c)), shape=(ndof, ndof)))
        M = sp.csr_array(sp.coo_array((np.concatenate(self.mdat), (r, c)), shape=(ndof, ndof)))
        K.eliminate_zeros()
        return K, M


def _add_core_elements(out: _Triplets, beam: BeamFE) -> None:
    """Bending (both planes), axial and torsion elements of the core beam."""
    L = np.diff(beam.nodes)
    base = 6 * np.arange(beam.nodes.size - 1)
    # Bending, x-y plane: (u_y, th_z) with w' = -th_z; stiffness EI_z.
    Ky, My = hermite_element(L, beam.ei_z, beam.mass_per_length, beam.rotary_inertia_per_length)
    Kz, Mz = hermite_element(L, beam.ei_y, beam.mass_per_length, beam.rotary_inertia_per_length)
    Ty = np.array([1.0, -1.0, 1.0, -1.0])
    TT = Ty[:, None] * Ty[None, :]
    out.add(base[:, None] + np.array([1, 5, 7, 11]), Ky * TT, My * TT)
    # Bending, x-z plane: (u_z, th_y) with w' = +th_y; stiffness EI_y.
    out.add(base[:, None] + np.array([2, 4, 8, 10]), Kz, Mz)
    # Axial and torsion: linear elements, consistent mass.
    out.add(base[:, None] + np.array([0, 6]), *linear_element(L, beam.ea, beam.mass_per_length))
    out.add(base[:, None] + np.array([3, 9]), *linear_element(L, beam.gj, beam.polar_inertia_per_length))


def _add_point_masses(out: _Triplets, beam: BeamFE) -> None:
    """Point masses: rigid arm and, off a node, consistent distribution by the shape functions."""
    for p in beam.point_masses:
        e, N = shape_functions(beam.nodes, p.station)
        T = np.eye(6)
        T[0:3, 3:6] = -_skew(p.offset)
        D = np.diag([p.mass_axial, p.mass_lateral, p.mass_lateral, p.inertia_roll, p.inertia_lateral,
                     p.inertia_lateral])
        TN = T @ N[0]
        out.add(6 * e[0] + np.arange(12)[None, :], None, TN.T @ D @ TN)


def _add_boosters(out: _Triplets, beam: BeamFE) -> np.ndarray:
    """Booster rigid-body masses and attachment springs; returns the booster CGs ``(n_boosters, 3)``."""
    nn = beam.nodes.size
    cg = np.zeros((len(beam.boosters), 3))
    for ib, b in enumerate(beam.boosters):
        bdof = 6 * (nn + ib) + np.arange(6)
        phi = math.radians(b.azimuth_deg)
        cg[ib] = [beam.s_ref - b.cg_station, b.radial_offset * math.cos(phi), b.radial_offset * math.sin(phi)]
        out.add(bdof[None, :], None, np.diag([b.mass, b.mass, b.mass, *b.inertia]))
        for a in b.attachments:
            E, Tc, Tb = _booster_kinematics(beam, b, a)
            e, N = shape_functions(beam.nodes, a.station)
            idx = np.concatenate([6 * e[0] + np.arange(12), bdof])
            Ks = E @ np.diag(a.stiffness) @ E.T
            B = np.hstack([-Tc @ N[0], Tb])
            Kr = E @ np.diag(a.rotational_stiffness) @ E.T
            Br = np.hstack([-N[0][3:6], np.zeros((3, 3)), _EYE3])
            out.add(idx[None, :], B.T @ Ks @ B + Br.T @ Kr @ Br, None)
    return cg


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
    nn = nodes.size
    ndof = 6 * (nn + len(beam.boosters))
    out = _Triplets()
    _add_core_elements(out, beam)
    _add_point_masses(out, beam)
    cg = _add_boosters(out, beam)
    mechanisms = booster_mechanisms(beam)
    K, M = out.matrices(ndof)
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
