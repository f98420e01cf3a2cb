r"""Mode identity across time slices: MAC, assignment, sign, and the tracked slices (:class:`ModalSlices`).

Time slices are modal bases computed at a sequence of times (propellant depletion).  :func:`track_modes`
reorders and re-signs the modes of every slice so that position ``j`` of every slice is the same physical mode:
the assignment maximising the sum of the modal assurance criterion (:func:`mac`,
``MAC_ij = (a_i^T W b_j)^2 / ((a_i^T W a_i)(b_j^T W b_j))``) with the previous slice is taken (Hungarian
algorithm, by default within each family), and the sign is flipped where the correlation with the predecessor
is negative.  The assignment may also be global over all families (``within_family=False``) and may draw from
a larger candidate pool than the tracked set, because modes exchange character as propellant depletes; a
tracked mode keeps the family and index of its first slice (:func:`rocketflex.structure.slices.free_free_slices`
builds the pools).  :meth:`ModalSlices.at` interpolates frequencies, generalized masses, damping ratios and
shapes linearly in time; the time derivative of the shapes (``dPhi/dt``, i.e. the transport terms of a
time-varying basis) is neglected (docs/structure.md, section 10).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import linear_sum_assignment

from .basis import ModalBasis, readonly
from .families import FAMILIES, normalisation_factor
from .freefree import limit_blas_threads

__all__ = ["mac", "track_modes", "ModalSlices"]


def _as_vectors(phi) -> np.ndarray:
    if isinstance(phi, ModalBasis):
        return phi.dof_vectors()
    a = np.asarray(phi)
    a = a.astype(complex if np.iscomplexobj(a) else float)
    if a.ndim == 1:
        a = a[None, :]
    return a.reshape(a.shape[0], -1)


def mac(phi_a, phi_b, mass=None) -> np.ndarray:
    r"""Modal assurance criterion matrix: the one MAC of rocketflex (docs/theory-linear.md, section 8).

    ``MAC_ij = |a_i^H W b_j|^2 / ((a_i^H W a_i)(b_j^H W b_j))`` with ``W = M`` if given, else ``I``; for real
    modes ``a^H = a^T``. Complex vectors (eigenvectors of a first-order system) are compared by it too
    (:func:`rocketflex.analysis.eigen.correlation_matrix` is its square root).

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
    cross = np.abs(a.conj() @ wb.T) ** 2
    na = np.einsum("ij,ij->i", a.conj(), wa).real
    nb = np.einsum("ij,ij->i", b.conj(), wb).real
    den = np.outer(na, nb)
    out = np.zeros(cross.shape)
    np.divide(cross, den, out=out, where=den > 0)
    return np.clip(out, 0.0, 1.0)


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
        times = readonly(self.times)
        bases = tuple(self.bases)
        macs = readonly(self.mac_with_previous)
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
        """Track ``bases`` with :func:`track_modes` and wrap them with their ``times``.

        Parameters
        ----------
        times : array_like
            Strictly increasing times of the slices, s.
        bases : sequence of ModalBasis
            Untracked slices on identical nodes with the same boosters, one per time.
        mass : array_like or sparse, optional
            MAC weighting (FE mass matrix of a representative slice); unweighted if omitted.
        within_family : bool
            Restrict the assignment to modes of the same family label.

        Returns
        -------
        ModalSlices
            The tracked slices and the MAC of each mode with its predecessor.
        """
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
