r"""Modal bases of the elastic vehicle: interpolation, MAC tracking across time slices, CSV exchange.

Conventions
-----------
Stations ``s`` are measured aft from the nose tip (``s = 0`` at the nose).  Body axes: ``x_b`` forward
along the vehicle axis, ``y_b``/``z_b`` lateral, right-handed; the body coordinate of station ``s`` is
``x = s_ref - s`` so ``d/dx = -d/ds``.  Every core node carries six components in body axes,
``[u_x, u_y, u_z, th_x, th_y, th_z]`` (translation and small rotation vector), with

* bending in the x-y plane:  ``th_z = du_y/dx = -du_y/ds``,
* bending in the x-z plane:  ``th_y = -du_z/dx = +du_z/ds``,
* torsion ``th_x`` and axial ``u_x`` interpolated linearly.

A :class:`ModalBasis` holds, for each elastic mode ``j``, the nodal shape ``Phi_j`` (core nodes and
booster centres of gravity), the circular frequency ``omega_j``, the damping ratio ``zeta_j`` and the
generalized mass ``m_j = Phi_j^T M Phi_j``.  With modal coordinates ``eta_j`` the structural equations
are ``m_j (eta_j'' + 2 zeta_j omega_j eta_j' + omega_j^2 eta_j) = Phi_j^T F`` and the physical
displacement is ``u(s, t) = sum_j Phi_j(s) eta_j(t)``.

Interpolation between nodes (:meth:`ModalBasis.displacement`, :meth:`ModalBasis.rotation`) uses the
same shape functions as the finite elements: cubic Hermite polynomials in ``s`` for the lateral
translations (with nodal slopes ``du_y/ds = -th_z`` and ``du_z/ds = th_y``), their derivatives for
``th_y``/``th_z``, and linear interpolation for ``u_x`` and ``th_x``.

Time slices (:class:`ModalSlices`) are modal bases computed at a sequence of times (propellant
depletion).  :func:`track_modes` reorders and re-signs the modes of every slice so that position ``j``
of every slice is the same physical mode: the assignment maximising the sum of the modal assurance
criterion (MAC) with the previous slice is taken (Hungarian algorithm, by default within each family), and the
sign is flipped where the correlation with the predecessor is negative.  :meth:`ModalSlices.at`
interpolates frequencies, generalized masses, damping ratios and shapes linearly in time; the time
derivative of the shapes (``dPhi/dt``, i.e. the transport terms of a time-varying basis) is neglected.
The assignment may also be global over all families (``within_family=False``) and may draw from a
larger candidate pool than the tracked set, because modes exchange character as propellant
depletes; a tracked mode keeps the family and index of its first slice
(:func:`rocketflex.structure.fem.free_free_slices` builds the pools).

See ``docs/structure.md`` for the full theory note.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from scipy.optimize import linear_sum_assignment

from rocketflex.runtime import limit_blas_threads

__all__ = [
    "DOF_NAMES",
    "FAMILIES",
    "CSV_COLUMNS",
    "Mode",
    "ModalBasis",
    "ModalSlices",
    "shape_functions",
    "normalisation_factor",
    "limit_blas_threads",
    "mac",
    "track_modes",
    "read_modal_csv",
    "write_modal_csv",
]

#: Mode families, in the order used for energy shares.
FAMILIES: tuple[str, ...] = ("axial", "bend_y", "bend_z", "torsion", "booster")
#: Names of the six nodal components.
DOF_NAMES: tuple[str, ...] = ("u_x", "u_y", "u_z", "th_x", "th_y", "th_z")
#: Required CSV columns (see :func:`read_modal_csv`).
CSV_COLUMNS: tuple[str, ...] = (
    "mode_id",
    "family",
    "frequency_hz",
    "generalized_mass",
    "damping_ratio",
    "station",
    *DOF_NAMES,
)
_CSV_OPTIONAL: tuple[str, ...] = ("family_index", "body")


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float, copy=True)
    a.setflags(write=False)
    return a


# ----------------------------------------------------------------------------------------------------
# Shape functions
# ----------------------------------------------------------------------------------------------------
def shape_functions(nodes: np.ndarray, stations) -> tuple[np.ndarray, np.ndarray]:
    r"""Element interpolation matrices of the beam at arbitrary stations.

    Parameters
    ----------
    nodes : (n,) array_like
        Node stations, strictly increasing.
    stations : float or array_like
        Stations at which to interpolate; must lie in ``[nodes[0], nodes[-1]]`` (a relative tolerance
        of ``1e-9`` of the span is accepted and clipped).

    Returns
    -------
    elem : (m,) ndarray of int
        Element index ``e`` containing each station (element ``e`` spans nodes ``e`` and ``e+1``).
    N : (m, 6, 12) ndarray
        ``[u_x, u_y, u_z, th_x, th_y, th_z](s) = N(s) @ q_e`` where ``q_e`` stacks the six components of
        node ``e`` and then node ``e+1``.

    Notes
    -----
    With ``L = s_{e+1} - s_e`` and ``xi = (s - s_e)/L`` the cubic Hermite functions are
    ``H1 = 1 - 3 xi^2 + 2 xi^3``, ``H2 = L (xi - 2 xi^2 + xi^3)``, ``H3 = 3 xi^2 - 2 xi^3``,
    ``H4 = L (xi^3 - xi^2)``; a lateral deflection ``w`` with nodal slope ``w' = dw/ds`` is
    ``w = H1 w_1 + H2 w'_1 + H3 w_2 + H4 w'_2``.  For ``u_y`` the slope is ``-th_z``, for ``u_z`` it is
    ``+th_y``; ``th_y = du_z/ds`` and ``th_z = -du_y/ds`` are the derivatives of the interpolant.
    """
    nodes = np.asarray(nodes, dtype=float)
    s = np.atleast_1d(np.asarray(stations, dtype=float))
    if s.ndim != 1:
        raise ValueError("stations must be a scalar or a 1-D array")
    if not np.all(np.isfinite(s)):
        raise ValueError("stations must be finite")
    tol = 1e-9 * (nodes[-1] - nodes[0])
    bad = (s < nodes[0] - tol) | (s > nodes[-1] + tol)
    if np.any(bad):
        raise ValueError(
            f"station(s) {s[bad][:5].tolist()} outside the beam [{nodes[0]:g}, {nodes[-1]:g}] m"
        )
    e = np.clip(np.searchsorted(nodes, s, side="right") - 1, 0, nodes.size - 2)
    L = nodes[e + 1] - nodes[e]
    xi = np.clip((s - nodes[e]) / L, 0.0, 1.0)
    xi2, xi3 = xi * xi, xi * xi * xi
    h1 = 1.0 - 3.0 * xi2 + 2.0 * xi3
    h2 = L * (xi - 2.0 * xi2 + xi3)
    h3 = 3.0 * xi2 - 2.0 * xi3
    h4 = L * (xi3 - xi2)
    d1 = (6.0 * xi2 - 6.0 * xi) / L
    d2 = 1.0 - 4.0 * xi + 3.0 * xi2
    d3 = (6.0 * xi - 6.0 * xi2) / L
    d4 = 3.0 * xi2 - 2.0 * xi
    N = np.zeros((s.size, 6, 12))
    N[:, 0, 0], N[:, 0, 6] = 1.0 - xi, xi  # u_x
    N[:, 1, 1], N[:, 1, 5], N[:, 1, 7], N[:, 1, 11] = h1, -h2, h3, -h4  # u_y (slope -th_z)
    N[:, 2, 2], N[:, 2, 4], N[:, 2, 8], N[:, 2, 10] = h1, h2, h3, h4  # u_z (slope +th_y)
    N[:, 3, 3], N[:, 3, 9] = 1.0 - xi, xi  # th_x
    N[:, 4, 2], N[:, 4, 4], N[:, 4, 8], N[:, 4, 10] = d1, d2, d3, d4  # th_y = du_z/ds
    N[:, 5, 1], N[:, 5, 5], N[:, 5, 7], N[:, 5, 11] = -d1, d2, -d3, d4  # th_z = -du_y/ds
    return e, N


# ----------------------------------------------------------------------------------------------------
# Normalisation rule
# ----------------------------------------------------------------------------------------------------
def normalisation_factor(core: np.ndarray, boosters: np.ndarray, family: str) -> float:
    """Signed factor ``c`` such that ``c * phi`` obeys the normalisation rule of ``family``.

    Rule (reproducible): ``torsion`` modes -- ``max |th_x| = 1 rad`` over the core nodes, ``th_x > 0`` at the
    most forward node with ``|th_x| >= 1e-2`` of the maximum.  Other modes -- the largest core-node
    translation amplitude ``||(u_x, u_y, u_z)||`` is 1 m and the largest-magnitude translation component is
    positive at the most forward node whose amplitude is ``>= 1e-2`` of the maximum; if the core
    translation is below ``1e-3`` of the largest booster-CG translation (booster modes that leave the
    core still) the same rule is applied to the booster CGs (in booster order).  Nodes are in station
    order, so "most forward" is the first node.

    Parameters
    ----------
    core : (n_nodes, 6) ndarray
    boosters : (n_boosters, 6) ndarray
    family : str

    Returns
    -------
    float
    """
    core = np.asarray(core, dtype=float)
    boost = np.asarray(boosters, dtype=float).reshape(-1, 6)
    tc = np.linalg.norm(core[:, :3], axis=1)
    tb = np.linalg.norm(boost[:, :3], axis=1) if boost.size else np.zeros(0)
    ac = float(tc.max())
    ab = float(tb.max()) if tb.size else 0.0
    tx = np.abs(core[:, 3])
    if family == "torsion" and tx.max() > 0:
        scale = float(tx.max())
        i = int(np.argmax(tx >= 1e-2 * scale))
        sign = math.copysign(1.0, core[i, 3])
    elif ac > 0 and ac >= 1e-3 * ab:
        scale = ac
        i = int(np.argmax(tc >= 1e-2 * ac))
        sign = math.copysign(1.0, core[i, int(np.argmax(np.abs(core[i, :3])))])
    elif ab > 0:
        scale = ab
        i = int(np.argmax(tb >= 1e-2 * ab))
        sign = math.copysign(1.0, boost[i, int(np.argmax(np.abs(boost[i, :3])))])
    else:
        flat = np.concatenate([core.ravel(), boost.ravel()])
        scale = float(np.abs(flat).max())
        if scale == 0:
            raise ValueError("cannot normalise an identically zero mode")
        sign = math.copysign(1.0, flat[int(np.argmax(np.abs(flat) >= 1e-2 * scale))])
    return sign / scale


# ----------------------------------------------------------------------------------------------------
# Modes and modal bases
# ----------------------------------------------------------------------------------------------------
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
        Reference station of the body x axis (``x = s_ref - s``).
    booster_names : tuple of str
        Names of the boosters (default ``booster0``, ...).
    booster_stations : (n_boosters,) ndarray
        Stations of the booster centres of gravity (NaN when unknown).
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
        nodes = _readonly(self.nodes)
        shapes = _readonly(self.shapes)
        nm = len(modes)
        if nodes.ndim != 1 or nodes.size < 2 or np.any(np.diff(nodes) <= 0):
            raise ValueError("nodes must be a 1-D strictly increasing array of at least 2 stations")
        if shapes.shape != (nm, nodes.size, 6):
            raise ValueError(f"shapes must have shape {(nm, nodes.size, 6)}, got {shapes.shape}")
        if self.booster_shapes is None:
            bshapes = _readonly(np.zeros((nm, len(self.booster_names), 6)))
        else:
            bshapes = _readonly(self.booster_shapes)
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
        object.__setattr__(self, "booster_stations", _readonly(bst))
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
        """Frequencies in Hz, of all modes (basis order) or of one family (frequency order)."""
        idx = range(self.n_modes) if family is None else self.family(family)
        return np.array([self.modes[j].omega / (2.0 * math.pi) for j in idx], dtype=float)

    # --- matrices ----------------------------------------------------------------------------------
    def mass_matrix(self) -> np.ndarray:
        """Modal mass matrix ``diag(m_j)``."""
        return np.diag(self.generalized_masses)

    def stiffness_matrix(self) -> np.ndarray:
        """Modal stiffness matrix ``diag(m_j omega_j^2)``."""
        return np.diag(self.generalized_masses * self.omegas**2)

    def damping_matrix(self) -> np.ndarray:
        """Modal damping matrix ``diag(2 zeta_j omega_j m_j)``."""
        return np.diag(2.0 * self.damping_ratios * self.omegas * self.generalized_masses)

    def dof_vectors(self) -> np.ndarray:
        """Modes as full finite-element DOF vectors ``(n_modes, 6 n_nodes + 6 n_boosters)``.

        The DOF order is that of :func:`rocketflex.structure.fem.assemble`: core node ``i`` at
        ``6 i .. 6 i + 5``, then booster ``b`` at ``6 n_nodes + 6 b ..``.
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
            Stations within the meshed span.

        Returns
        -------
        (n_modes, n_stations, 3) ndarray
        """
        return self._interpolate(stations)[..., :3]

    def rotation(self, stations) -> np.ndarray:
        """Core rotations ``[th_x, th_y, th_z]`` at arbitrary stations.

        ``th_x`` is linear; ``th_y = du_z/ds`` and ``th_z = -du_y/ds`` are derivatives of the Hermite
        interpolant used by :meth:`displacement`.

        Returns
        -------
        (n_modes, n_stations, 3) ndarray
        """
        return self._interpolate(stations)[..., 3:]

    # --- subsets -----------------------------------------------------------------------------------
    def take(self, indices: Sequence[int], signs: Sequence[float] | None = None) -> ModalBasis:
        """New basis made of the given modes (in the given order), optionally sign-flipped."""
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


# ----------------------------------------------------------------------------------------------------
# MAC and tracking
# ----------------------------------------------------------------------------------------------------
def _as_vectors(phi) -> np.ndarray:
    if isinstance(phi, ModalBasis):
        return phi.dof_vectors()
    a = np.asarray(phi, dtype=float)
    if a.ndim == 1:
        a = a[None, :]
    return a.reshape(a.shape[0], -1)


def mac(phi_a, phi_b, mass=None) -> np.ndarray:
    r"""Modal assurance criterion matrix.

    ``MAC_ij = (a_i^T W b_j)^2 / ((a_i^T W a_i)(b_j^T W b_j))`` with ``W = M`` if given, else ``I``.

    Parameters
    ----------
    phi_a, phi_b : array_like or ModalBasis
        Modes as rows: shape ``(n_a, ...)``/``(n_b, ...)`` (trailing dimensions are flattened) or
        :class:`ModalBasis` (flattened with :meth:`ModalBasis.dof_vectors`).
    mass : (N, N) array_like or sparse matrix, optional
        Weighting matrix (usually the FE mass matrix).

    Returns
    -------
    (n_a, n_b) ndarray
        Values in [0, 1]; 0 where a vector is identically zero.
    """
    a, b = _as_vectors(phi_a), _as_vectors(phi_b)
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"mode vectors have different lengths ({a.shape[1]} and {b.shape[1]})")
    if mass is None:
        wb, wa = b, a
    else:
        wb = np.asarray((mass @ b.T).T)
        wa = np.asarray((mass @ a.T).T)
    cross = a @ wb.T
    na = np.einsum("ij,ij->i", a, wa)
    nb = np.einsum("ij,ij->i", b, wb)
    den = np.outer(na, nb)
    out = np.zeros_like(cross)
    np.divide(cross**2, den, out=out, where=den > 0)
    return out


def track_modes(
    bases: Sequence[ModalBasis], mass=None, *, within_family: bool = True, blas_threads: int | None = 1
) -> tuple[list[ModalBasis], np.ndarray]:
    r"""Give every mode a persistent identity and sign across a sequence of slices.

    Slice 0 defines the tracked set.  For slice ``k >= 1`` the (already tracked) modes of slice ``k-1``
    are assigned one-to-one to modes of slice ``k`` by maximising the total MAC
    (:func:`scipy.optimize.linear_sum_assignment`), within each family (``within_family=True``) or over all
    modes.  Slice ``k`` may hold more modes than slice 0 (a candidate pool): unassigned ones are dropped.
    Each assigned mode is placed at the position of its predecessor, gets its family and
    :attr:`Mode.index` (its identity), is re-normalised with the rule of that family
    (:func:`normalisation_factor`; generalized mass scaled accordingly) when its own energy label
    differs, and is sign-flipped where ``phi_{k-1}^T W phi_k < 0``.  Energy shares stay those computed for
    the slice.

    Parameters
    ----------
    bases : sequence of ModalBasis
        Slices on identical nodes with the same boosters.
    mass : array_like or sparse, optional
        Weighting for the MAC and the sign correlation (FE mass matrix of a representative slice);
        unweighted on :meth:`ModalBasis.dof_vectors` if omitted.
    within_family : bool
        Restrict the assignment to modes of the same family label.
    blas_threads : int or None
        OpenBLAS threads during the computation (:func:`limit_blas_threads`; ``None``: unchanged).

    Returns
    -------
    tracked : list of ModalBasis
        Slice 0 unchanged; later slices reordered, re-signed, with the modes of slice 0.
    mac_with_previous : (n_slices, n_modes) ndarray
        MAC of mode ``j`` of slice ``k`` with mode ``j`` of slice ``k-1`` (row 0 is 1).

    Raises
    ------
    ValueError
        If nodes or booster counts differ, or a slice has too few (candidate) modes of a family.
    """
    with limit_blas_threads(blas_threads):
        return _track(list(bases), mass, within_family)


def _track(bases: list[ModalBasis], mass, within_family: bool) -> tuple[list[ModalBasis], np.ndarray]:
    if not bases:
        raise ValueError("track_modes needs at least one basis")
    ref = bases[0]
    ref_counts = {f: len(ref.family(f)) for f in FAMILIES}
    for k, b in enumerate(bases):
        if b.nodes.shape != ref.nodes.shape or not np.allclose(b.nodes, ref.nodes, rtol=0, atol=1e-9):
            raise ValueError(f"slice {k}: nodes differ from slice 0 (slices must share the mesh)")
        if b.n_boosters != ref.n_boosters:
            raise ValueError(f"slice {k}: {b.n_boosters} boosters, slice 0 has {ref.n_boosters}")
        counts = {f: len(b.family(f)) for f in FAMILIES}
        if within_family and any(counts[f] < n for f, n in ref_counts.items()):
            raise ValueError(f"slice {k}: modes per family {counts} fewer than in slice 0 {ref_counts}")
        if b.n_modes < ref.n_modes:
            raise ValueError(f"slice {k}: {b.n_modes} modes, slice 0 has {ref.n_modes}")
    out = [ref]
    macs = np.ones((len(bases), ref.n_modes))
    groups = [[f] for f in FAMILIES] if within_family else [list(FAMILIES)]
    for k in range(1, len(bases)):
        prev, cur = out[-1], bases[k]
        pv, cv = prev.dof_vectors(), cur.dof_vectors()
        order = np.empty(ref.n_modes, dtype=int)
        for fams in groups:
            ip = [j for j, m in enumerate(prev.modes) if m.family in fams]
            ic = [j for j, m in enumerate(cur.modes) if m.family in fams]
            if not ip:
                continue
            mm = mac(pv[ip], cv[ic], mass)
            # tiny preference for an unchanged label breaks exact ties deterministically
            same = np.array([[prev.modes[a].family == cur.modes[c].family for c in ic] for a in ip], float)
            rows, cols = linear_sum_assignment(-(mm + 1e-9 * same))
            for r, c in zip(rows, cols, strict=True):
                order[ip[r]] = ic[c]
                macs[k, ip[r]] = mm[r, c]
        shapes = np.empty_like(prev.shapes)
        bshapes = np.empty_like(prev.booster_shapes)
        modes = []
        for j, jc in enumerate(order):
            m_id, m_cur = prev.modes[j], cur.modes[jc]
            sh, bs = cur.shapes[jc].copy(), cur.booster_shapes[jc].copy()
            gm = m_cur.generalized_mass
            if m_cur.family != m_id.family:
                c = abs(normalisation_factor(sh, bs, m_id.family) / normalisation_factor(sh, bs, m_cur.family))
                sh, bs, gm = sh * c, bs * c, gm * c * c
            v = np.concatenate([sh.ravel(), bs.ravel()])
            wv = v if mass is None else np.asarray(mass @ v).ravel()
            if float(pv[j] @ wv) < 0.0:
                sh, bs = -sh, -bs
            shapes[j], bshapes[j] = sh, bs
            modes.append(replace(m_cur, family=m_id.family, index=m_id.index, generalized_mass=gm))
        out.append(replace(cur, modes=tuple(modes), shapes=shapes, booster_shapes=bshapes))
    return out, macs


@dataclass(frozen=True, eq=False)
class ModalSlices:
    """Tracked modal bases at a sequence of times.

    Attributes
    ----------
    times : (n_t,) ndarray
        Strictly increasing times, s.
    bases : tuple of ModalBasis
        Tracked slices (see :func:`track_modes`): same nodes, same families at every position.
    mac_with_previous : (n_t, n_modes) ndarray
        MAC of each mode with the same mode of the previous slice (row 0 is 1).
    """

    times: np.ndarray
    bases: tuple[ModalBasis, ...]
    mac_with_previous: np.ndarray

    def __post_init__(self) -> None:
        times = _readonly(self.times)
        bases = tuple(self.bases)
        macs = _readonly(self.mac_with_previous)
        if times.ndim != 1 or times.size != len(bases) or times.size == 0:
            raise ValueError("times must be 1-D with one entry per basis")
        if np.any(np.diff(times) <= 0):
            raise ValueError("times must be strictly increasing")
        ref = bases[0]
        for k, b in enumerate(bases):
            # Slices are assumed meshed on the same nodes; this is asserted here.
            if b.nodes.shape != ref.nodes.shape or not np.allclose(b.nodes, ref.nodes, rtol=0, atol=1e-9):
                raise ValueError(f"slice {k}: nodes differ from slice 0")
            if b.families != ref.families or b.n_boosters != ref.n_boosters:
                raise ValueError(f"slice {k}: mode families/boosters differ from slice 0 (track first)")
        if macs.shape != (times.size, ref.n_modes):
            raise ValueError(f"mac_with_previous must have shape {(times.size, ref.n_modes)}")
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "bases", bases)
        object.__setattr__(self, "mac_with_previous", macs)

    @classmethod
    def from_bases(cls, times, bases: Sequence[ModalBasis], mass=None, *, within_family: bool = True
                   ) -> ModalSlices:
        """Track ``bases`` with :func:`track_modes` and wrap them with their ``times``."""
        tracked, macs = track_modes(bases, mass, within_family=within_family)
        return cls(np.asarray(times, dtype=float), tuple(tracked), macs)

    @property
    def omegas(self) -> np.ndarray:
        """``(n_t, n_modes)`` circular frequencies."""
        return np.stack([b.omegas for b in self.bases])

    @property
    def generalized_masses(self) -> np.ndarray:
        """``(n_t, n_modes)`` generalized masses."""
        return np.stack([b.generalized_masses for b in self.bases])

    @property
    def damping_ratios(self) -> np.ndarray:
        """``(n_t, n_modes)`` damping ratios."""
        return np.stack([b.damping_ratios for b in self.bases])

    @property
    def shapes(self) -> np.ndarray:
        """``(n_t, n_modes, n_nodes, 6)`` core shapes."""
        return np.stack([b.shapes for b in self.bases])

    @property
    def booster_shapes(self) -> np.ndarray:
        """``(n_t, n_modes, n_boosters, 6)`` booster shapes."""
        return np.stack([b.booster_shapes for b in self.bases])

    def at(self, t: float) -> ModalBasis:
        """Modal basis at time ``t`` by linear interpolation between the bracketing slices.

        Frequencies, generalized masses, damping ratios, energy shares and shapes are interpolated
        linearly; ``t`` outside ``[times[0], times[-1]]`` is clamped to the end slice.  The shapes are
        not re-orthogonalised and ``dPhi/dt`` is neglected.

        Parameters
        ----------
        t : float
            Time, s.

        Returns
        -------
        ModalBasis
        """
        times = self.times
        if times.size == 1 or t <= times[0]:
            return self.bases[0]
        if t >= times[-1]:
            return self.bases[-1]
        k = int(np.searchsorted(times, t, side="right") - 1)
        w = (t - times[k]) / (times[k + 1] - times[k])
        a, b = self.bases[k], self.bases[k + 1]
        modes = []
        for ma, mb in zip(a.modes, b.modes, strict=True):
            keys = set(ma.energy_shares) | set(mb.energy_shares)
            shares = {
                key: (1 - w) * ma.energy_shares.get(key, 0.0) + w * mb.energy_shares.get(key, 0.0)
                for key in sorted(keys)
            }
            modes.append(
                replace(
                    ma,
                    omega=(1 - w) * ma.omega + w * mb.omega,
                    damping_ratio=(1 - w) * ma.damping_ratio + w * mb.damping_ratio,
                    generalized_mass=(1 - w) * ma.generalized_mass + w * mb.generalized_mass,
                    energy_shares=shares,
                )
            )
        return ModalBasis(
            modes=tuple(modes),
            nodes=a.nodes,
            shapes=(1 - w) * a.shapes + w * b.shapes,
            booster_shapes=(1 - w) * a.booster_shapes + w * b.booster_shapes,
            s_ref=a.s_ref,
            booster_names=a.booster_names,
            booster_stations=(1 - w) * a.booster_stations + w * b.booster_stations,
        )


# ----------------------------------------------------------------------------------------------------
# CSV exchange
# ----------------------------------------------------------------------------------------------------
def write_modal_csv(basis: ModalBasis, path) -> None:
    """Write a modal basis to CSV (layout documented in :func:`read_modal_csv`).

    Values are written with 17 significant digits, so a round trip is exact.  Energy shares are not
    written.

    Parameters
    ----------
    basis : ModalBasis
    path : str or os.PathLike
    """
    header = list(CSV_COLUMNS) + list(_CSV_OPTIONAL)
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for j, m in enumerate(basis.modes):
            head = [j + 1, m.family, repr(m.frequency_hz), repr(m.generalized_mass), repr(m.damping_ratio)]
            for i, s in enumerate(basis.nodes):
                w.writerow(head + [repr(float(s))] + [repr(float(v)) for v in basis.shapes[j, i]]
                           + [m.index, "core"])
            for b, name in enumerate(basis.booster_names):
                w.writerow(head + [repr(float(basis.booster_stations[b]))]
                           + [repr(float(v)) for v in basis.booster_shapes[j, b]] + [m.index, name])


def read_modal_csv(path, s_ref: float = 0.0) -> ModalBasis:
    """Read a modal basis from CSV.

    Layout: a header row, then one row per station per mode.  Required columns (any order):
    ``mode_id, family, frequency_hz, generalized_mass, damping_ratio, station, u_x, u_y, u_z, th_x,
    th_y, th_z``; units SI (Hz, kg, m, rad), components in body axes with the conventions of this
    module.  Optional columns: ``body`` (``core`` -- the default -- or a booster name; booster rows
    give the shape of the booster centre of gravity at ``station`` = its CG station) and
    ``family_index`` (1-based index within the family; default: order of ``mode_id`` within the
    family).  Every mode must list the same core stations (any row order); ``family``,
    ``frequency_hz``, ``generalized_mass``, ``damping_ratio`` and ``family_index`` must be constant
    within a mode.  Modes are ordered by ``mode_id``.

    Parameters
    ----------
    path : str or os.PathLike
    s_ref : float
        Reference station of the body x axis for the returned basis.

    Returns
    -------
    ModalBasis
        With empty :attr:`Mode.energy_shares`.

    Raises
    ------
    ValueError
        On any malformed content; the message names the file, the (1-based) row and the column.
    """
    path = Path(path)

    def err(row: int, col: str, msg: str) -> ValueError:
        return ValueError(f"{path}: row {row}, column '{col}': {msg}")

    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        raise err(1, "<header>", "empty file")
    header = [h.strip() for h in rows[0]]
    for col in CSV_COLUMNS:
        if col not in header:
            raise err(1, col, "required column missing from header")
    unknown = [h for h in header if h not in CSV_COLUMNS and h not in _CSV_OPTIONAL]
    if unknown:
        raise err(1, unknown[0], "unknown column")
    if len(set(header)) != len(header):
        raise err(1, "<header>", "duplicate column names")
    col = {h: i for i, h in enumerate(header)}
    if len(rows) < 2:
        raise err(2, "<data>", "no data rows")

    per_mode: dict[int, dict] = {}
    for r, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) != len(header):
            raise err(r, "<row>", f"{len(row)} fields, header has {len(header)}")

        def num(name: str, row=row, r=r) -> float:
            txt = row[col[name]].strip()
            try:
                v = float(txt)
            except ValueError:
                raise err(r, name, f"cannot parse {txt!r} as a number") from None
            if not math.isfinite(v):
                raise err(r, name, f"non-finite value {txt!r}")
            return v

        mid_f = num("mode_id")
        if mid_f != int(mid_f) or mid_f < 0:
            raise err(r, "mode_id", f"not a non-negative integer: {row[col['mode_id']]!r}")
        mid = int(mid_f)
        fam = row[col["family"]].strip()
        if fam not in FAMILIES:
            raise err(r, "family", f"unknown family {fam!r}; expected one of {FAMILIES}")
        f_hz, gm, zeta = num("frequency_hz"), num("generalized_mass"), num("damping_ratio")
        if f_hz < 0:
            raise err(r, "frequency_hz", "negative frequency")
        if gm <= 0:
            raise err(r, "generalized_mass", "generalized mass must be positive")
        if zeta < 0:
            raise err(r, "damping_ratio", "negative damping ratio")
        fidx = None
        if "family_index" in col:
            fi = num("family_index")
            if fi != int(fi) or fi < 1:
                raise err(r, "family_index", "not a positive integer")
            fidx = int(fi)
        body = row[col["body"]].strip() if "body" in col else "core"
        if not body:
            raise err(r, "body", "empty body name")
        station = num("station")
        vals = np.array([num(c) for c in DOF_NAMES])
        scalars = {"family": fam, "frequency_hz": f_hz, "generalized_mass": gm,
                   "damping_ratio": zeta, "family_index": fidx}
        if mid not in per_mode:
            per_mode[mid] = {"scalars": scalars, "core": {}, "boost": {}, "row": r}
        else:
            ref = per_mode[mid]["scalars"]
            for key, v in scalars.items():
                if v != ref[key]:
                    raise err(r, key, f"value {v!r} differs from earlier rows of mode {mid} ({ref[key]!r})")
        if body == "core":
            if station in per_mode[mid]["core"]:
                raise err(r, "station", f"duplicate station {station!r} for mode {mid}")
            per_mode[mid]["core"][station] = vals
        else:
            if body in per_mode[mid]["boost"]:
                raise err(r, "body", f"duplicate booster {body!r} for mode {mid}")
            per_mode[mid]["boost"][body] = (station, vals, r)

    if not per_mode:
        raise err(2, "<data>", "no data rows")
    mids = sorted(per_mode)
    first = per_mode[mids[0]]
    nodes = np.array(sorted(first["core"]))
    if nodes.size < 2:
        raise err(2, "station", "fewer than two core stations")
    bnames = list(first["boost"])
    bstations = np.array([first["boost"][n][0] for n in bnames])
    shapes = np.empty((len(mids), nodes.size, 6))
    bshapes = np.empty((len(mids), len(bnames), 6))
    modes = []
    counters: dict[str, int] = {}
    for j, mid in enumerate(mids):
        d = per_mode[mid]
        if set(d["core"]) != set(nodes.tolist()):
            raise err(d["row"], "station",
                      f"mode {mid} (first row {d['row']}) does not list the same core stations as mode {mids[0]}")
        if set(d["boost"]) != set(bnames):
            raise err(d["row"], "body",
                      f"mode {mid} (first row {d['row']}) does not list the same boosters as mode {mids[0]}")
        for i, s in enumerate(nodes):
            shapes[j, i] = d["core"][s]
        for b, name in enumerate(bnames):
            st, vals, r = d["boost"][name]
            if st != bstations[b]:
                raise err(r, "station", f"booster {name!r} station differs between modes")
            bshapes[j, b] = vals
        sc = d["scalars"]
        counters[sc["family"]] = counters.get(sc["family"], 0) + 1
        idx = sc["family_index"] if sc["family_index"] is not None else counters[sc["family"]]
        modes.append(Mode(family=sc["family"], index=idx, omega=2.0 * math.pi * sc["frequency_hz"],
                          damping_ratio=sc["damping_ratio"], generalized_mass=sc["generalized_mass"],
                          energy_shares={}))
    return ModalBasis(modes=tuple(modes), nodes=nodes, shapes=shapes, booster_shapes=bshapes, s_ref=s_ref,
                      booster_names=tuple(bnames), booster_stations=bstations)
