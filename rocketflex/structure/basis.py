r"""The modal basis of the elastic vehicle (:class:`ModalBasis`) and its interpolation between nodes.

Conventions (docs/structure.md, section 1): stations ``s`` are measured aft from the nose tip; body axes
``x_b`` forward along the vehicle axis, ``y_b``/``z_b`` lateral, right-handed; the body coordinate of station
``s`` is ``x = s_ref - s`` so ``d/dx = -d/ds``.  Every core node carries six components in body axes,
``[u_x, u_y, u_z, th_x, th_y, th_z]`` (translation and small rotation vector), with

* bending in the x-y plane:  ``th_z = du_y/dx = -du_y/ds``,
* bending in the x-z plane:  ``th_y = -du_z/dx = +du_z/ds``,
* torsion ``th_x`` and axial ``u_x`` interpolated linearly.

A :class:`ModalBasis` holds, for each elastic mode ``j``, the nodal shape ``Phi_j`` (core nodes and
booster centres of gravity), the circular frequency ``omega_j``, the damping ratio ``zeta_j`` and the
generalized mass ``m_j = Phi_j^T M Phi_j``.  With modal coordinates ``eta_j`` the structural equations
are ``m_j (eta_j'' + 2 zeta_j omega_j eta_j' + omega_j^2 eta_j) = Phi_j^T F`` and the physical
displacement is ``u(s, t) = sum_j Phi_j(s) eta_j(t)`` (docs/structure.md, sections 8 and 9).

Interpolation between nodes (:meth:`ModalBasis.displacement`, :meth:`ModalBasis.rotation`) uses the
same shape functions as the finite elements (:func:`rocketflex.structure.elements.shape_functions`): cubic
Hermite polynomials in ``s`` for the lateral translations (with nodal slopes ``du_y/ds = -th_z`` and
``du_z/ds = th_y``), their derivatives for ``th_y``/``th_z``, and linear interpolation for ``u_x`` and ``th_x``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .elements import shape_functions
from .families import FAMILIES

__all__ = ["DOF_NAMES", "Mode", "ModalBasis"]


#: Names of the six nodal components.
DOF_NAMES: tuple[str, ...] = ("u_x", "u_y", "u_z", "th_x", "th_y", "th_z")


def readonly(a: np.ndarray) -> np.ndarray:
    """Float copy of ``a`` that cannot be written (results are shared, docs/structure.md, section 10)."""
    a = np.array(a, dtype=float, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class Mode:
    """Scalar data of one elastic mode.

    Attributes
    ----------
    family : str
        One of :data:`FAMILIES` (largest kinetic-energy share).
    index : int
        1-based index within the family (frequency order when computed; kept through tracking).
    omega : float
        Circular frequency, rad/s.
    damping_ratio : float
        Modal damping ratio (fraction of critical).
    generalized_mass : float
        ``Phi^T M Phi`` for the stored (normalised) shape, kg (kg m^2 for torsion-normalised modes).
    energy_shares : dict of str to float
        Kinetic-energy shares per DOF group (sum to 1); empty when unknown (e.g. read from CSV).
    """

    family: str
    index: int
    omega: float
    damping_ratio: float
    generalized_mass: float
    energy_shares: dict[str, float] = field(default_factory=dict)

    @property
    def frequency_hz(self) -> float:
        """Frequency in Hz."""
        return self.omega / (2.0 * math.pi)

    @property
    def label(self) -> str:
        """Short label such as ``'bend_y2'``."""
        return f"{self.family}{self.index}"


@dataclass(frozen=True, eq=False)
class ModalBasis:
    """Elastic modes of the vehicle on a fixed node set.

    Attributes
    ----------
    modes : tuple of Mode
        Scalar data; position ``j`` matches ``shapes[j]``.
    nodes : (n_nodes,) ndarray
        Core node stations, m, strictly increasing.
    shapes : (n_modes, n_nodes, 6) ndarray
        Core nodal shapes ``[u_x, u_y, u_z, th_x, th_y, th_z]`` in body axes (m per unit modal coordinate,
        rad per unit modal coordinate).
    booster_shapes : (n_modes, n_boosters, 6) ndarray, optional
        Shapes of the booster centres of gravity (same components).  Defaults to no boosters.
    s_ref : float
        Reference station of the body x axis (``x = s_ref - s``), m.
    booster_names : tuple of str
        Names of the boosters (default ``booster0``, ...).
    booster_stations : (n_boosters,) ndarray
        Stations of the booster centres of gravity, m (NaN when unknown).
    """

    modes: tuple[Mode, ...]
    nodes: np.ndarray
    shapes: np.ndarray
    booster_shapes: np.ndarray | None = None
    s_ref: float = 0.0
    booster_names: tuple[str, ...] = ()
    booster_stations: np.ndarray | None = None

    def __post_init__(self) -> None:
        modes = tuple(self.modes)
        nodes = readonly(self.nodes)
        shapes = readonly(self.shapes)
        nm = len(modes)
        if nodes.ndim != 1 or nodes.size < 2 or np.any(np.diff(nodes) <= 0):
            raise ValueError("nodes must be a 1-D strictly increasing array of at least 2 stations")
        if shapes.shape != (nm, nodes.size, 6):
            raise ValueError(f"shapes must have shape {(nm, nodes.size, 6)}, got {shapes.shape}")
        if self.booster_shapes is None:
            bshapes = readonly(np.zeros((nm, len(self.booster_names), 6)))
        else:
            bshapes = readonly(self.booster_shapes)
        if bshapes.ndim != 3 or bshapes.shape[0] != nm or bshapes.shape[2] != 6:
            raise ValueError(f"booster_shapes must have shape ({nm}, n_boosters, 6), got {bshapes.shape}")
        nb = bshapes.shape[1]
        names = tuple(self.booster_names) if self.booster_names else tuple(f"booster{i}" for i in range(nb))
        if len(names) != nb or len(set(names)) != nb:
            raise ValueError("booster_names must be unique and match booster_shapes")
        if "core" in names:
            raise ValueError("'core' is reserved and cannot be a booster name")
        bst = np.full(nb, np.nan) if self.booster_stations is None else np.asarray(self.booster_stations, float)
        if bst.shape != (nb,):
            raise ValueError("booster_stations must have one entry per booster")
        for m in modes:
            if m.family not in FAMILIES:
                raise ValueError(f"unknown family {m.family!r}; expected one of {FAMILIES}")
        object.__setattr__(self, "modes", modes)
        object.__setattr__(self, "nodes", nodes)
        object.__setattr__(self, "shapes", shapes)
        object.__setattr__(self, "booster_shapes", bshapes)
        object.__setattr__(self, "booster_names", names)
        object.__setattr__(self, "booster_stations", readonly(bst))
        object.__setattr__(self, "s_ref", float(self.s_ref))

    # --- scalar views ------------------------------------------------------------------------------
    @property
    def n_modes(self) -> int:
        """Number of modes."""
        return len(self.modes)

    @property
    def n_boosters(self) -> int:
        """Number of boosters."""
        return self.booster_shapes.shape[1]

    @property
    def omegas(self) -> np.ndarray:
        """Circular frequencies, rad/s, ``(n_modes,)``."""
        return np.array([m.omega for m in self.modes], dtype=float)

    @property
    def generalized_masses(self) -> np.ndarray:
        """Generalized masses ``(n_modes,)``."""
        return np.array([m.generalized_mass for m in self.modes], dtype=float)

    @property
    def damping_ratios(self) -> np.ndarray:
        """Damping ratios ``(n_modes,)``."""
        return np.array([m.damping_ratio for m in self.modes], dtype=float)

    @property
    def families(self) -> tuple[str, ...]:
        """Family of each mode."""
        return tuple(m.family for m in self.modes)

    def family(self, name: str) -> list[int]:
        """Indices into :attr:`modes` of the modes of family ``name``, in increasing frequency.

        Parameters
        ----------
        name : str
            Family name (one of :data:`FAMILIES`).

        Returns
        -------
        list of int
        """
        if name not in FAMILIES:
            raise ValueError(f"unknown family {name!r}; expected one of {FAMILIES}")
        idx = [j for j, m in enumerate(self.modes) if m.family == name]
        return sorted(idx, key=lambda j: (self.modes[j].omega, j))

    def frequencies_hz(self, family: str | None = None) -> np.ndarray:
        """Frequencies in Hz, of all modes (basis order) or of one family (frequency order).

        Parameters
        ----------
        family : str or None, optional
            Family name (one of :data:`FAMILIES`); None: all modes.

        Returns
        -------
        ndarray
            ``omega_j / 2 pi``, Hz.
        """
        idx = range(self.n_modes) if family is None else self.family(family)
        return np.array([self.modes[j].omega / (2.0 * math.pi) for j in idx], dtype=float)

    # --- matrices ----------------------------------------------------------------------------------
    def mass_matrix(self) -> np.ndarray:
        """Modal mass matrix ``diag(m_j)``.

        Returns
        -------
        (n_modes, n_modes) ndarray
            Generalized masses on the diagonal, kg (kg m^2 for torsion-normalised modes).
        """
        return np.diag(self.generalized_masses)

    def stiffness_matrix(self) -> np.ndarray:
        """Modal stiffness matrix ``diag(m_j omega_j^2)``.

        Returns
        -------
        (n_modes, n_modes) ndarray
            ``m_j omega_j^2`` on the diagonal, generalized-mass unit per s^2 (kg/s^2, kg m^2/s^2 for torsion).
        """
        return np.diag(self.generalized_masses * self.omegas**2)

    def damping_matrix(self) -> np.ndarray:
        """Modal damping matrix ``diag(2 zeta_j omega_j m_j)``.

        Returns
        -------
        (n_modes, n_modes) ndarray
            ``2 zeta_j omega_j m_j`` on the diagonal, generalized-mass unit per s (kg/s, kg m^2/s for torsion).
        """
        return np.diag(2.0 * self.damping_ratios * self.omegas * self.generalized_masses)

    def dof_vectors(self) -> np.ndarray:
        """Modes as full finite-element DOF vectors ``(n_modes, 6 n_nodes + 6 n_boosters)``.

        The DOF order is that of :func:`rocketflex.structure.assembly.assemble`: core node ``i`` at
        ``6 i .. 6 i + 5``, then booster ``b`` at ``6 n_nodes + 6 b ..``.

        Returns
        -------
        (n_modes, 6 n_nodes + 6 n_boosters) ndarray
            Nodal translations (m) and rotations (rad) per unit modal coordinate.
        """
        nm = self.n_modes
        return np.concatenate([self.shapes.reshape(nm, -1), self.booster_shapes.reshape(nm, -1)], axis=1)

    # --- interpolation -----------------------------------------------------------------------------
    def _interpolate(self, stations) -> np.ndarray:
        e, N = shape_functions(self.nodes, stations)
        q = np.concatenate([self.shapes[:, e, :], self.shapes[:, e + 1, :]], axis=2)  # (nm, ns, 12)
        return np.einsum("sij,msj->msi", N, q)

    def displacement(self, stations) -> np.ndarray:
        """Core translations ``[u_x, u_y, u_z]`` at arbitrary stations.

        Lateral components use the cubic Hermite interpolant of nodal values and slopes, the axial
        component is linear.

        Parameters
        ----------
        stations : float or array_like
            Stations within the meshed span, m.

        Returns
        -------
        (n_modes, n_stations, 3) ndarray
            Translations in body axes, m per unit modal coordinate.
        """
        return self._interpolate(stations)[..., :3]

    def rotation(self, stations) -> np.ndarray:
        """Core rotations ``[th_x, th_y, th_z]`` at arbitrary stations.

        ``th_x`` is linear; ``th_y = du_z/ds`` and ``th_z = -du_y/ds`` are derivatives of the Hermite
        interpolant used by :meth:`displacement`.

        Parameters
        ----------
        stations : float or array_like
            Stations within the meshed span, m.

        Returns
        -------
        (n_modes, n_stations, 3) ndarray
            Rotations in body axes, rad per unit modal coordinate.
        """
        return self._interpolate(stations)[..., 3:]

    # --- subsets -----------------------------------------------------------------------------------
    def take(self, indices: Sequence[int], signs: Sequence[float] | None = None) -> ModalBasis:
        """New basis made of the given modes (in the given order), optionally sign-flipped.

        Parameters
        ----------
        indices : sequence of int
            Positions in :attr:`modes` of the modes to keep, in the new order.
        signs : sequence of float, optional
            Factor (``+1`` or ``-1``) applied to each kept mode's shapes; default all ``+1``.

        Returns
        -------
        ModalBasis
            The selected modes on the same nodes and boosters.
        """
        idx = np.asarray(list(indices), dtype=int)
        sg = np.ones(idx.size) if signs is None else np.asarray(signs, dtype=float)
        return ModalBasis(
            modes=tuple(self.modes[j] for j in idx),
            nodes=self.nodes,
            shapes=self.shapes[idx] * sg[:, None, None],
            booster_shapes=self.booster_shapes[idx] * sg[:, None, None],
            s_ref=self.s_ref,
            booster_names=self.booster_names,
            booster_stations=self.booster_stations,
        )

    def select(self, n_per_family: dict[str, int]) -> ModalBasis:
        """Keep the ``n`` lowest-frequency modes of each named family (others dropped).

        Parameters
        ----------
        n_per_family : dict of str to int
            Families absent from the dict keep no mode.

        Returns
        -------
        ModalBasis
            Modes in the order of this basis.
        """
        keep: list[int] = []
        for name, n in n_per_family.items():
            fam = self.family(name)
            if n < 0 or n > len(fam):
                raise ValueError(f"family {name!r}: {n} modes requested, {len(fam)} available")
            keep.extend(fam[: int(n)])
        return self.take(sorted(keep))
