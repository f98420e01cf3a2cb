"""Eigen-analysis utilities: modal properties, first-order form, mode labels and mode tracking.

Second-order system and its first-order form (state ``x = [q, q']``)::

    M q'' + C q' + K q = 0,      x' = A x,      A = [[0, I], [-M^-1 K, -M^-1 C]]

``M^-1 K`` and ``M^-1 C`` are formed by one numeric solve with ``M`` (``np.linalg.solve``), never by an
inverse. An eigenvector of ``A`` for the root ``lambda`` is ``[phi, lambda phi]``; its first ``n`` entries
(the displacement half) are the mode shape ``phi``.

Modal properties of a root ``lambda = s + i w``::

    f = |w| / (2 pi)            [Hz when time is in seconds]
    zeta = -s / |lambda|        (complex root)
    zeta = -sign(s), f = 0      (real root, exactly: the project's JSON contract)

Correlation of two eigenvectors: the square root of the modal assurance criterion, the one MAC of rocketflex
(:func:`rocketflex.structure.tracking.mac`, docs/theory-linear.md section 8)::

    MAC(a, b) = |a^H b|^2 / ((a^H a)(b^H b)),    c(a, b) = sqrt(MAC(a, b)) = |a^H b| / (|a| |b|)   in [0, 1]

invariant to the complex scaling of a and b; tracking thresholds (``ambiguity``) are differences of c.

Tracking (:func:`track`) orders the roots of every sweep point so that each column follows one mode:
assignment by maximum correlation with the previous point (``scipy.optimize.linear_sum_assignment``);
rows whose best correlation is not clearly better than a competitor's (by less than ``ambiguity``) are
grouped and re-assigned inside each group by proximity to the eigenvalues predicted by linear extrapolation
of the two previous points. All ``2n`` roots are tracked (conjugates included); conjugate pairs are kept
consistent: if columns ``j`` and ``p`` held a conjugate pair at the previous point and the root of ``j`` is
still complex, column ``p`` gets its conjugate.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment

from rocketflex.eom.layout import matches, prefix
from rocketflex.errors import AnalysisError
from rocketflex.structure.tracking import mac

__all__ = [
    "modal_properties", "first_order", "eig_first_order", "normalize_eigenvectors", "correlation_matrix",
    "coordinate_shares", "label_eigenvectors", "prefix_groups", "track",
]


def modal_properties(eigvals) -> tuple[np.ndarray, np.ndarray]:
    """Frequency and damping ratio of continuous-time roots.

    Parameters
    ----------
    eigvals : array_like of complex
        Roots ``lambda = s + i w`` (any shape).

    Returns
    -------
    frequency_hz : ndarray
        ``|w| / (2 pi)``, the same shape as ``eigvals`` (cycles per unit time: Hz for time in s).
    damping_ratio : ndarray
        ``-s / |lambda|`` for a complex root; exactly ``-sign(s)`` for a real root (``w == 0``), which
        gives 0 for ``lambda = 0``.

    Examples
    --------
    >>> f, z = modal_properties([-0.3 + 0.4j, 2.0, -1.0])
    >>> z.tolist()
    [0.6, -1.0, 1.0]
    """
    lam = np.asarray(eigvals, dtype=complex)
    s, w = lam.real, lam.imag
    mag = np.abs(lam)
    real = w == 0.0
    with np.errstate(invalid="ignore", divide="ignore"):
        zeta = np.where(real, -np.sign(s), -s / np.where(mag > 0.0, mag, 1.0))
    return np.abs(w) / (2.0 * np.pi), zeta


def _square(name: str, X, n: int | None = None) -> np.ndarray:
    X = np.atleast_2d(np.asarray(X))
    if X.ndim != 2 or X.shape[0] != X.shape[1] or (n is not None and X.shape[0] != n):
        want = "a square matrix" if n is None else f"an ({n}, {n}) matrix"
        raise ValueError(f"{name} has shape {X.shape}: expected {want}")
    if not np.all(np.isfinite(X)):
        raise ValueError(f"{name} has non-finite entries")
    return X


def first_order(M, C, K) -> np.ndarray:
    """First-order state matrix of ``M q'' + C q' + K q = 0`` with state ``[q, q']``.

    Parameters
    ----------
    M, C, K : array_like, shape (n, n)
        Mass, damping and stiffness matrices (need not be symmetric).

    Returns
    -------
    A : ndarray, shape (2n, 2n)
        ``[[0, I], [-M^-1 K, -M^-1 C]]``, with ``M^-1 [K, C]`` from one ``np.linalg.solve``.

    Raises
    ------
    ValueError
        Shapes do not match or entries are not finite.
    AnalysisError
        ``M`` is singular.
    """
    M = _square("M", M)
    n = M.shape[0]
    C, K = _square("C", C, n), _square("K", K, n)
    try:
        X = np.linalg.solve(M, np.hstack([K, C]))
    except np.linalg.LinAlgError as exc:
        raise AnalysisError(f"mass matrix is singular ({exc}): no first-order form") from None
    dtype = np.result_type(X, float)
    A = np.zeros((2 * n, 2 * n), dtype=dtype)
    A[:n, n:] = np.eye(n)
    A[n:, :n] = -X[:, :n]
    A[n:, n:] = -X[:, n:]
    return A


def normalize_eigenvectors(vectors, n_q: int | None = None) -> np.ndarray:
    """Scale each column to unit norm with its largest displacement entry real and positive.

    Parameters
    ----------
    vectors : array_like, shape (d, m)
        Eigenvectors as columns.
    n_q : int, optional
        Number of leading (displacement) rows used to choose the phase; default all rows.

    Returns
    -------
    ndarray, shape (d, m), complex
    """
    V = np.array(vectors, dtype=complex, ndmin=2)
    rows = V[: (V.shape[0] if n_q is None else n_q)]
    k = np.argmax(np.abs(rows), axis=0)
    pivot = rows[k, np.arange(V.shape[1])]
    phase = np.where(np.abs(pivot) > 0, np.conj(pivot) / np.where(np.abs(pivot) > 0, np.abs(pivot), 1), 1.0)
    norm = np.linalg.norm(V, axis=0)
    return V * (phase / np.where(norm > 0, norm, 1.0))


def eig_first_order(M, C, K, n_q: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Roots and normalized eigenvectors of the first-order form of ``(M, C, K)``.

    Parameters
    ----------
    M, C, K : array_like, shape (n, n)
    n_q : int, optional
        Rows used to fix the phase of each eigenvector (default ``n``, the displacement half).

    Returns
    -------
    eigvals : ndarray, shape (2n,), complex
    eigvecs : ndarray, shape (2n, 2n), complex
        Column ``k`` belongs to ``eigvals[k]``; unit norm, largest displacement entry real positive.
    """
    A = first_order(M, C, K)
    lam, V = np.linalg.eig(A)
    n = A.shape[0] // 2
    return lam.astype(complex), normalize_eigenvectors(V, n if n_q is None else n_q)


def correlation_matrix(A, B) -> np.ndarray:
    """Correlation ``|a^H b| / (|a| |b|)``, the square root of the MAC (:func:`rocketflex.structure.tracking.mac`),
    of every column of ``A`` with every column of ``B``.

    Parameters
    ----------
    A : array_like, shape (d, m)
    B : array_like, shape (d, k)

    Returns
    -------
    ndarray, shape (m, k), entries in [0, 1] (0 where a column is zero)
    """
    A = np.array(A, dtype=complex, ndmin=2)
    B = np.array(B, dtype=complex, ndmin=2)
    return np.sqrt(mac(A.T, B.T))


def prefix_groups(depth: int = 1, sep: str = ".") -> Callable[[str], str]:
    """Grouping by the first ``depth`` fields of a coordinate name.

    ``prefix_groups(2)("eta.bend_y.1") == "eta.bend_y"``; use as ``groups=`` of :func:`label_eigenvectors`.
    """
    if depth < 1:
        raise ValueError(f"depth = {depth}: expected >= 1")
    return lambda name: prefix(name, depth, sep)


def _group_of(names: Sequence[str], groups) -> list[str]:
    if groups is None:
        return list(names)
    if callable(groups):
        return [str(groups(n)) for n in names]
    if isinstance(groups, Mapping):
        out = []
        for n in names:
            hit = next((g for g, members in groups.items()
                        if any(matches(n, m) for m in
                               ([members] if isinstance(members, str) else members))), None)
            out.append(n if hit is None else str(hit))
        return out
    raise TypeError(f"groups = {groups!r}: expected None, a callable name -> group or a mapping group -> names")


def coordinate_shares(vectors, coordinate_names: Sequence[str], groups=None,
                      n_q: int | None = None) -> tuple[list[str], np.ndarray]:
    """Share of ``|v|^2`` carried by each coordinate (or group) for each eigenvector.

    Parameters
    ----------
    vectors : array_like, shape (d,) or (d, m)
        Eigenvectors as columns.
    coordinate_names : sequence of str
        One name per row used (``n_q`` names when ``n_q`` is given).
    groups : None, callable or mapping, optional
        ``None``: each coordinate is its own group. A callable maps a name to its group name (e.g.
        :func:`prefix_groups`). A mapping ``group -> names`` puts a coordinate in the first group that
        lists its name or a prefix of it (``"eta.bend_y"`` holds ``"eta.bend_y.1"``); unlisted coordinates
        stay on their own.
    n_q : int, optional
        Use only the first ``n_q`` rows (the displacement half of a first-order eigenvector).

    Returns
    -------
    group_names : list of str
        In order of first appearance.
    shares : ndarray, shape (len(group_names), m)
        Columns sum to 1 (0 for a zero vector).
    """
    V = np.asarray(vectors, dtype=complex)
    if V.ndim == 1:
        V = V[:, None]
    if n_q is not None:
        V = V[:n_q]
    names = list(coordinate_names)
    if len(names) != V.shape[0]:
        raise ValueError(f"{len(names)} coordinate names for eigenvectors of {V.shape[0]} entries"
                         + ("" if n_q is None else f" (n_q = {n_q})"))
    member = _group_of(names, groups)
    group_names = list(dict.fromkeys(member))
    energy = np.abs(V) ** 2
    shares = np.zeros((len(group_names), V.shape[1]))
    for i, g in enumerate(member):
        shares[group_names.index(g)] += energy[i]
    total = shares.sum(axis=0)
    return group_names, np.divide(shares, total, out=np.zeros_like(shares), where=total > 0)


def label_eigenvectors(vectors, coordinate_names: Sequence[str], groups=None,
                       n_q: int | None = None) -> list[str]:
    """Label each eigenvector by the coordinate (or group) carrying the largest share of ``|v|^2``.

    Parameters are those of :func:`coordinate_shares`; ties go to the first group.

    Returns
    -------
    list of str, one per column of ``vectors``
    """
    group_names, shares = coordinate_shares(vectors, coordinate_names, groups, n_q)
    return [group_names[k] for k in np.argmax(shares, axis=0)]


# ----------------------------------------------------------------------------------------------- tracking

def _initial_order(lam: np.ndarray) -> np.ndarray:
    """Real roots first, then by frequency with the upper member of each pair first."""
    return np.lexsort((lam.real, lam.imag < 0, np.round(np.abs(lam.imag), 12)))


def _partners(lam: np.ndarray, tol: float) -> np.ndarray:
    """Index of the conjugate of each complex root (-1 for real roots or when absent)."""
    scale = max(float(np.max(np.abs(lam), initial=0.0)), np.finfo(float).tiny)
    out = np.full(lam.size, -1)
    for j in np.flatnonzero(np.abs(lam.imag) > tol * scale):
        d = np.abs(lam - np.conj(lam[j]))
        d[j] = np.inf
        k = int(np.argmin(d))
        if d[k] <= tol * scale:
            out[j] = k
    return out


class _Union:
    def __init__(self, n: int):
        self.parent = list(range(n))

    def find(self, i: int) -> int:
        while self.parent[i] != i:
            self.parent[i] = self.parent[self.parent[i]]
            i = self.parent[i]
        return i

    def union(self, i: int, j: int) -> None:
        self.parent[self.find(i)] = self.find(j)


def _assign(R: np.ndarray, pred: np.ndarray, new: np.ndarray, ambiguity: float) -> np.ndarray:
    """Column permutation of the new point: correlation first, proximity inside ambiguous groups."""
    m = R.shape[0]
    _, perm = linear_sum_assignment(-R)
    inv = np.empty(m, dtype=int)
    inv[perm] = np.arange(m)
    groups = _Union(m)
    for a in range(m):
        best = R[a, perm[a]]
        for b in np.flatnonzero(R[a] >= best - ambiguity):
            groups.union(a, inv[b])
        for c in np.flatnonzero(R[:, perm[a]] >= best - ambiguity):
            groups.union(a, c)
    roots: dict[int, list[int]] = {}
    for a in range(m):
        roots.setdefault(groups.find(a), []).append(a)
    for rows in roots.values():
        if len(rows) < 2:
            continue
        cols = perm[rows]
        cost = np.abs(pred[rows][:, None] - new[cols][None, :])
        _, k = linear_sum_assignment(cost)
        perm[rows] = cols[k]
    return perm


def _conjugate_fix(perm: np.ndarray, prev: np.ndarray, new: np.ndarray, tol: float) -> np.ndarray:
    """Keep columns that held a conjugate pair on conjugate roots while the roots stay complex."""
    pp = _partners(prev, tol)
    scale = max(float(np.max(np.abs(new), initial=0.0)), np.finfo(float).tiny)
    perm = perm.copy()
    done: set[int] = set()
    for j in range(perm.size):
        p = pp[j]
        if p <= j or j in done:
            continue
        cur = new[perm]
        if abs(cur[j].imag) <= tol * scale or abs(cur[p] - np.conj(cur[j])) <= tol * scale:
            continue
        d = np.abs(cur - np.conj(cur[j]))
        d[[j, *done]] = np.inf
        q = int(np.argmin(d))
        if d[q] <= tol * scale and q != p:
            perm[[p, q]] = perm[[q, p]]
            done.update((j, p))
    return perm


def track(eigs_list, vecs_list, *, params=None, ambiguity: float = 0.1, sort_first: bool = True,
          conjugate_tol: float = 1e-8) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Order the roots of each sweep point so that each column follows one mode.

    Parameters
    ----------
    eigs_list : sequence of array_like, each shape (m,)
        Roots at each sweep point.
    vecs_list : sequence of array_like, each shape (d, m)
        Matching eigenvectors as columns (``np.linalg.eig`` convention).
    params : array_like, shape (N,), optional
        Sweep parameter, for the linear prediction used by the proximity fallback (default: equal steps).
    ambiguity : float, optional
        A previous mode whose correlation with another candidate is within ``ambiguity`` of its best one
        (or a candidate claimed that closely by two previous modes) is ambiguous; each connected group of
        ambiguous modes is re-assigned by eigenvalue proximity to the linear prediction.
    sort_first : bool, optional
        Sort the first point (real roots first, then by frequency, the upper member of a conjugate pair
        first); otherwise keep its order.
    conjugate_tol : float, optional
        Relative tolerance (on the largest ``|lambda|``) to recognise conjugate pairs.

    Returns
    -------
    eigs_tracked : ndarray, shape (N, m), complex
    vecs_tracked : ndarray, shape (N, d, m), complex
    correlation : ndarray, shape (N, m)
        Correlation of each column with the same column at the previous point (1 on the first row).

    Notes
    -----
    All ``m`` roots are tracked, conjugates included, so that the shapes of the outputs never change when a
    pair of complex roots becomes two real roots (coalescence on the real axis) or the reverse.
    """
    E = [np.asarray(e, dtype=complex).ravel() for e in eigs_list]
    W = [np.array(v, dtype=complex, ndmin=2) for v in vecs_list]
    if not E or len(E) != len(W):
        raise ValueError(f"{len(E)} eigenvalue sets and {len(W)} eigenvector sets: expected the same number >= 1")
    m, d = E[0].size, W[0].shape[0]
    for k, (e, v) in enumerate(zip(E, W, strict=True)):
        if e.size != m or v.shape != (d, m):
            raise ValueError(f"point {k}: {e.size} roots and eigenvectors of shape {v.shape}: "
                             f"expected {m} roots and shape ({d}, {m})")
    N = len(E)
    p = np.arange(N, dtype=float) if params is None else np.asarray(params, dtype=float).ravel()
    if p.size != N:
        raise ValueError(f"{p.size} parameter values for {N} points")
    eigs = np.empty((N, m), dtype=complex)
    vecs = np.empty((N, d, m), dtype=complex)
    corr = np.ones((N, m))
    order = _initial_order(E[0]) if sort_first else np.arange(m)
    eigs[0], vecs[0] = E[0][order], W[0][:, order]
    for k in range(1, N):
        prev = eigs[k - 1]
        pred = prev
        if k >= 2 and p[k - 1] != p[k - 2]:
            pred = prev + (prev - eigs[k - 2]) * (p[k] - p[k - 1]) / (p[k - 1] - p[k - 2])
        R = correlation_matrix(vecs[k - 1], W[k])
        perm = _assign(R, pred, E[k], ambiguity)
        perm = _conjugate_fix(perm, prev, E[k], conjugate_tol)
        eigs[k], vecs[k] = E[k][perm], W[k][:, perm]
        corr[k] = R[np.arange(m), perm]
    return eigs, vecs, corr
