"""General flutter solver: eigen-analysis of ``M(V) q'' + C(V) q' + K(V) q = 0`` over a speed sweep.

At each speed ``V`` the first-order form ``x' = A(V) x``, ``x = [q, q']``,
``A = [[0, I], [-M^-1 K, -M^-1 C]]`` (numeric solve with ``M``, see :mod:`rocketflex.analysis.eigen`) is
solved for its ``2n`` roots ``lambda = s + i w`` and eigenvectors ``[phi, lambda phi]``; the roots are tracked
across the sweep (:func:`rocketflex.analysis.eigen.track`) so that each column follows one mode.

Stability boundaries. With the target damping ratio ``zeta_t`` (0 by default) a root is *unstable* when
``zeta < zeta_t - tol``. Between two grid points where a tracked root changes class, the boundary speed is
the root of the continuous margin function::

    g(V) = |lambda(V)| (zeta(V) - zeta_t + tol)         (= -Re lambda + |lambda| tol   for zeta_t = 0)

found by ``scipy.optimize.brentq`` (bracketing, so it copes with the square-root onset of an undamped
coalescence as well as with a transversal crossing). A root counts as unstable only where its real part exceeds
its numerical resolution ``delta`` (:func:`resolution`: the first-order error ``n eps |A|_1 kappa`` of a
backward-stable eigen solve, ``kappa`` the root's condition number): the nearly defective zero roots of a free
rigid body (``|Re lambda| ~ 1e-12``) are neutral. A boundary is located on ``g`` (the axis crossing), or on
``g + delta`` where the root at the stable end of the bracket is already beyond the axis within its resolution.
Inside the root finder every trial speed is solved anew and its roots are re-tracked
(:func:`~rocketflex.analysis.eigen.track`) from the nearest already solved point on the unstable side of the
bracket, so the same mode is followed even where two modes coalesce inside the bracket. ``kind`` is
``"flutter"`` if the crossing root is complex and ``"divergence"`` if it is real (a real root passing through
``s = 0``, i.e. ``det K(V) = 0``); ``onset`` tells whether the mode becomes unstable (True) or recovers (False)
with increasing speed.

A model is three callables ``M(V), C(V), K(V)`` returning ``(n, n)`` arrays: Python callables, or
``casadi.Function`` objects of one scalar input (evaluated and converted with ``np.array``).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from scipy.linalg import eig
from scipy.optimize import brentq

from rocketflex import progress as progress_
from rocketflex.analysis.eigen import (
    first_order,
    label_eigenvectors,
    modal_properties,
    normalize_eigenvectors,
    track,
)
from rocketflex.errors import AnalysisError

__all__ = ["FlutterModel", "FirstOrderModel", "FlutterSweep", "Boundary", "Crossing", "DenseCheck", "as_flutter_model",
           "flutter_sweep", "dense_check", "resolution"]

_REAL_TOL = 1e-8  # |Im lambda| <= _REAL_TOL * max|lambda| counts as a real root at a boundary


def _evaluate(f, speed: float, name: str) -> np.ndarray:
    if isinstance(f, ca.Function):
        if f.n_in() != 1 or f.numel_in(0) != 1:
            raise ValueError(f"{name}: a casadi.Function of one scalar input is expected, got {f}")
        out = f(float(speed))
        if isinstance(out, (tuple, list)):
            out = out[0]
        value = np.array(out, dtype=float)
    else:
        value = np.asarray(f(speed))
    value = np.atleast_2d(value)
    if value.ndim != 2 or value.shape[0] != value.shape[1]:
        raise ValueError(f"{name}({speed!r}) has shape {value.shape}: expected a square matrix")
    return value


@dataclass(frozen=True)
class FlutterModel:
    """``M(V), C(V), K(V)``: callables or one-input ``casadi.Function`` objects returning ``(n, n)`` arrays.

    Attributes
    ----------
    M, C, K : callable or casadi.Function
    coordinate_names : tuple of str, optional
        Names of the generalized coordinates (for mode labels).
    """

    M: Callable
    C: Callable
    K: Callable
    coordinate_names: tuple[str, ...] | None = None

    def matrices(self, speed: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(M, C, K)`` at ``speed`` as NumPy arrays of equal square shape."""
        M = _evaluate(self.M, speed, "M")
        C = _evaluate(self.C, speed, "C")
        K = _evaluate(self.K, speed, "K")
        if not (M.shape == C.shape == K.shape):
            raise ValueError(f"at V = {speed!r}: M {M.shape}, C {C.shape}, K {K.shape}: expected equal shapes")
        return M, C, K


@dataclass(frozen=True)
class FirstOrderModel:
    """A first-order model ``x' = A(V) x`` (e.g. a linearised vehicle), solved directly for its roots.

    Attributes
    ----------
    A : callable
        ``A(V) -> (n, n)`` array.
    coordinate_names : tuple of str
        Names of the n states (labels use all of them).
    """

    A: Callable
    coordinate_names: tuple[str, ...]

    def solve(self, speed: float) -> tuple[np.ndarray, np.ndarray]:
        lam, vec = np.linalg.eig(_evaluate(self.A, speed, "A"))
        return lam, normalize_eigenvectors(vec)


def as_flutter_model(model) -> FlutterModel:
    """A :class:`FlutterModel` from a FlutterModel, a ``(M, C, K)`` sequence or an object with M, C, K."""
    if isinstance(model, FlutterModel):
        return model
    if isinstance(model, Sequence) and len(model) == 3:
        return FlutterModel(*model)
    if all(hasattr(model, a) for a in "MCK"):
        names = getattr(model, "coordinate_names", None)
        return FlutterModel(model.M, model.C, model.K, None if names is None else tuple(names))
    raise TypeError(f"model = {model!r}: expected a FlutterModel, a (M, C, K) tuple of callables, "
                    "or an object with attributes M, C, K")


def _solve_point(model, n_q: int | None, speed: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Roots, normalized eigenvectors and the resolution of each root (:func:`resolution`) at one speed."""
    if isinstance(model, FirstOrderModel):
        A, rows = _evaluate(model.A, speed, "A"), None
    else:
        A = first_order(*model.matrices(speed))
        rows = A.shape[0] // 2 if n_q is None else n_q
    lam, left, right = eig(A, left=True, right=True)
    return lam.astype(complex), normalize_eigenvectors(right, rows), resolution(A, lam, left, right)


def resolution(A, eigenvalues, left, right) -> np.ndarray:
    """Numerical resolution of each root of ``A``: ``n eps |A|_1 kappa_j``, at most ``max |lambda|``.

    A backward-stable eigen solve returns the exact roots of ``A + E`` with ``|E| <= c(n) eps |A|`` (``c(n) = n`` is
    taken), and to first order a root moves by at most ``kappa_j |E|``, ``kappa_j = |y_j| |x_j| / |y_j^H x_j|`` its
    condition number (``y_j``, ``x_j``: its left and right eigenvectors, columns of ``left`` and ``right``). A
    nearly defective root (a Jordan block of the free rigid body: ``kappa`` ~ 1e9 to 1e17) has a resolution far
    above its computed real part; a root whose resolution exceeds the spectral radius is not resolved at all
    (capped there). The norm is that of ``A`` itself, not of ``A`` balanced as LAPACK balances it: for a nearly
    reducible matrix (a vehicle in vacuum) the balancing scales some entries by 2^55 and more, and the balanced
    bound, rigorous but attained by no actual error, exceeds the real part of roots that agree across a sweep to
    1e-13 (measured on Beal's follower-thrust beam).
    """
    A = np.asarray(A)
    lam = np.asarray(eigenvalues)
    rho = float(np.max(np.abs(lam), initial=0.0))
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        s = np.abs(np.sum(np.conj(left) * right, axis=0))
        kappa = np.linalg.norm(left, axis=0) * np.linalg.norm(right, axis=0) / s
        delta = A.shape[0] * np.finfo(float).eps * np.linalg.norm(A, 1) * kappa
    return np.minimum(np.nan_to_num(delta, nan=np.inf), rho)


def _carry(values: np.ndarray, raw_vectors: np.ndarray, tracked_vectors: np.ndarray) -> np.ndarray:
    """``values`` (one per raw root) in the column order that :func:`track` gave the raw eigenvectors."""
    index: dict[bytes, list[int]] = {}
    for i in range(raw_vectors.shape[1]):
        index.setdefault(raw_vectors[:, i].tobytes(), []).append(i)
    return np.array([values[index[tracked_vectors[:, j].tobytes()].pop(0)] for j in range(tracked_vectors.shape[1])])


def _margin(lam, target: float, tol: float, delta=0.0):
    """``|lambda| (zeta - target + tol) + delta``: negative exactly when the root is unstable (beyond its
    resolution ``delta``)."""
    _, zeta = modal_properties(lam)
    return np.abs(lam) * (zeta - target + tol) + delta


def is_real_root(lam: complex, all_roots: np.ndarray) -> bool:
    """Whether ``lam`` is a real root: its imaginary part within ``_REAL_TOL`` of the largest root's magnitude."""
    scale = max(float(np.max(np.abs(all_roots), initial=0.0)), np.finfo(float).tiny)
    return abs(lam.imag) <= _REAL_TOL * scale


@dataclass(frozen=True)
class Boundary:
    """A stability boundary of one tracked mode.

    Attributes
    ----------
    label : str
        Label of the tracked mode (its dominant coordinate at the first speed).
    kind : str
        ``"flutter"`` (complex crossing root) or ``"divergence"`` (real root through ``s = 0``).
    speed : float
        Boundary speed (root of the margin function), in the sweep parameter's unit (m/s for a speed).
    frequency_hz : float
        ``|Im lambda| / 2 pi`` of the crossing root (0 for divergence).
    mode_index : int
        Column of the tracked mode in :attr:`FlutterSweep.eigenvalues`.
    onset : bool
        True if the mode becomes unstable with increasing speed, False if it recovers.
    eigenvalue : complex
        The root on the unstable side, within the root finder's tolerance of ``speed``.
    bracket : tuple of float
        The two grid speeds that bracket the boundary.
    """

    label: str
    kind: str
    speed: float
    frequency_hz: float
    mode_index: int
    onset: bool = True
    eigenvalue: complex = complex(np.nan, np.nan)
    bracket: tuple[float, float] = (np.nan, np.nan)


@dataclass(frozen=True)
class Crossing:
    """A change of stability class of one tracked mode between grid points ``index`` and ``index + 1``.

    Attributes
    ----------
    mode_index : int
        Column of the tracked mode in :attr:`FlutterSweep.eigenvalues`.
    index : int
        Grid point below the crossing.
    lower, upper : float
        Grid speeds ``speeds[index]`` and ``speeds[index + 1]`` (sweep parameter unit).
    onset : bool
        True if the mode becomes unstable with increasing speed, False if it recovers.
    kind : str
        ``"flutter"`` (complex root) or ``"divergence"`` (real root).
    estimate : float
        Linear interpolation of the margin function's zero between the two grid points.
    """

    mode_index: int
    index: int
    lower: float
    upper: float
    onset: bool
    kind: str
    estimate: float  # linear interpolation of the margin function between the two grid points


@dataclass
class FlutterSweep:
    """Tracked roots of a speed sweep (:func:`flutter_sweep`).

    Attributes
    ----------
    speeds : ndarray, shape (N,)
        The sweep parameter's values (speeds [m/s] for a flutter sweep; unit in ``speed_label``).
    eigenvalues : ndarray, shape (N, 2n), complex
        Column ``j`` follows one mode across the sweep (conjugates are tracked too).
    eigenvectors : ndarray, shape (N, 2n, 2n), complex
        ``eigenvectors[k][:, j]`` belongs to ``eigenvalues[k, j]`` (unit norm).
    correlation : ndarray, shape (N, 2n)
        Correlation of each column with the previous point.
    labels : tuple of str
        Label of each column from its eigenvector at the first speed.
    coordinate_names : tuple of str
        Name of each state coordinate (row of the eigenvectors).
    n_q : int
        Number of leading displacement coordinates used for labels.
    model : FlutterModel
        The model solved at each speed (also by the root finder's extra points).
    tol : float
        Default damping-ratio tolerance below the target for a root to count as unstable [-].
    ambiguity : float
        Correlation margin below which two assignments of the tracking count as ambiguous
        (:func:`rocketflex.analysis.eigen.track`).
    speed_label, frequency_label : str
        Axis labels with units, for plots and tables.
    resolution : ndarray, shape (N, 2n)
        Numerical resolution of each root (:func:`resolution`); a root is unstable only beyond it.
    """

    speeds: np.ndarray
    eigenvalues: np.ndarray
    eigenvectors: np.ndarray
    correlation: np.ndarray
    labels: tuple[str, ...]
    coordinate_names: tuple[str, ...]
    n_q: int
    model: FlutterModel = field(repr=False)
    tol: float = 1e-9
    ambiguity: float = 0.1
    speed_label: str = "speed [m/s]"
    frequency_label: str = "frequency [Hz]"
    resolution: np.ndarray | None = field(default=None, repr=False)

    def __repr__(self) -> str:
        v = self.speeds
        return "\n".join([f"FlutterSweep over {self.speed_label} from {v[0]:g} to {v[-1]:g} ({len(v)} points), "
                          f"{len(self.coordinate_names)} states", "  " + summary_line(self),
                          "  boundaries(), crossings(), to_dataframe(), frequencies_hz, damping_ratios"])

    def __post_init__(self):
        if self.resolution is None:
            self.resolution = np.zeros(self.eigenvalues.shape)

    def margins(self, target_damping: float = 0.0, tol: float | None = None) -> np.ndarray:
        """Margin ``g`` of every tracked root, shape (N, 2n): negative exactly where the root is unstable.

        Parameters
        ----------
        target_damping : float
            Damping ratio that defines the boundary [-] (0: neutral stability).
        tol : float, optional
            Damping-ratio tolerance below the target (default :attr:`tol`).

        Returns
        -------
        ndarray, shape (N, 2n)
            ``|lambda| (zeta - target + tol) + resolution`` [1/s].
        """
        tol = self.tol if tol is None else tol
        return _margin(self.eigenvalues, target_damping, tol, self.resolution)

    def unstable(self, target_damping: float = 0.0, tol: float | None = None) -> np.ndarray:
        """Whether each tracked root is unstable (damping ratio below the target, beyond its resolution).

        Parameters
        ----------
        target_damping : float
            Damping ratio that defines the boundary [-].
        tol : float, optional
            Damping-ratio tolerance below the target (default :attr:`tol`).

        Returns
        -------
        ndarray of bool, shape (N, 2n)
            ``margins(target_damping, tol) < 0``.
        """
        return self.margins(target_damping, tol) < 0

    @property
    def frequencies_hz(self) -> np.ndarray:
        """``|Im lambda| / 2 pi``, shape (N, 2n)."""
        return modal_properties(self.eigenvalues)[0]

    @property
    def damping_ratios(self) -> np.ndarray:
        """``-Re lambda / |lambda|`` (``-sign`` for real roots), shape (N, 2n)."""
        return modal_properties(self.eigenvalues)[1]

    @property
    def distinct_modes(self) -> list[int]:
        """Columns whose (frequency, damping ratio) curves are not repeats of an earlier column's.

        A conjugate partner repeats its pair's curves, and so do two real roots of the same sign.
        """
        f, z = self.frequencies_hz, self.damping_ratios
        out: list[int] = []
        for j in range(f.shape[1]):
            if not any(np.allclose(f[:, j], f[:, i], rtol=1e-9, atol=1e-12)
                       and np.allclose(z[:, j], z[:, i], rtol=1e-9, atol=1e-9) for i in out):
                out.append(j)
        return out

    def to_dataframe(self):
        """Long table: one row per speed and tracked column.

        Returns
        -------
        pandas.DataFrame
            Columns ``speed`` (sweep unit), ``mode``, ``label``, ``distinct``, ``eig_real``, ``eig_imag``
            [1/s], ``frequency_hz`` [Hz], ``damping_ratio`` [-], ``correlation`` [-].
        """
        import pandas as pd

        N, m = self.eigenvalues.shape
        distinct = np.zeros(m, dtype=bool)
        distinct[self.distinct_modes] = True
        f, z = self.frequencies_hz, self.damping_ratios
        return pd.DataFrame({
            "speed": np.repeat(self.speeds, m),
            "mode": np.tile(np.arange(m), N),
            "label": np.tile(np.array(self.labels, dtype=object), N),
            "distinct": np.tile(distinct, N),
            "eig_real": self.eigenvalues.real.ravel(),
            "eig_imag": self.eigenvalues.imag.ravel(),
            "frequency_hz": f.ravel(),
            "damping_ratio": z.ravel(),
            "correlation": self.correlation.ravel(),
        })

    # ------------------------------------------------------------------------------------- boundaries
    def crossings(self, target_damping: float = 0.0, tol: float | None = None) -> list[Crossing]:
        """Grid intervals where a tracked mode changes stability class (no refinement).

        Conjugate duplicates (the partner of a complex crossing root in the same interval) are dropped.

        Parameters
        ----------
        target_damping : float
            Damping ratio that defines the boundary [-].
        tol : float, optional
            Damping-ratio tolerance below the target (default :attr:`tol`).

        Returns
        -------
        list of Crossing
            Sorted by estimated speed, then column.
        """
        g = self.margins(target_damping, tol)
        unstable = g < 0
        raw = []
        for k, j in zip(*np.nonzero(unstable[1:] != unstable[:-1]), strict=True):
            onset = bool(unstable[k + 1, j])
            ku = k + 1 if onset else k
            raw.append((int(k), int(j), onset, ku, self.eigenvalues[ku, j]))
        out: list[Crossing] = []
        for k, j, onset, ku, lam in raw:
            scale = np.max(np.abs(self.eigenvalues[ku]))
            if lam.imag < 0 and any(kk == k and jj != j and o == onset and abs(mu - np.conj(lam)) <= 1e-8 * scale
                                    for kk, jj, o, _, mu in raw):
                continue  # the conjugate partner (Im > 0) of a crossing root in the same interval
            a, b = float(self.speeds[k]), float(self.speeds[k + 1])
            ga, gb = float(g[k, j]), float(g[k + 1, j])
            est = a + (b - a) * ga / (ga - gb) if ga != gb else 0.5 * (a + b)
            kind = "divergence" if is_real_root(lam, self.eigenvalues[ku]) else "flutter"
            out.append(Crossing(j, k, a, b, onset, kind, float(est)))
        return sorted(out, key=lambda c: (c.estimate, c.mode_index))

    def boundaries(self, target_damping: float = 0.0, *, tol: float | None = None, rtol: float = 1e-12,
                   select: Callable[[Crossing], bool] | None = None) -> list[Boundary]:
        """Stability boundaries located by a bracketing root finder between the grid points.

        Parameters
        ----------
        target_damping : float, optional
            Damping ratio that defines the boundary (0: neutral stability).
        tol : float, optional
            Damping-ratio tolerance below the target for a root to count as unstable (default
            :attr:`tol`); it keeps round-off on undamped roots (``|Re lambda| ~ 1e-16``) from counting.
        rtol : float, optional
            Relative tolerance of the boundary speed (``brentq`` ``xtol = rtol max(|a|, |b|)``).
        select : callable, optional
            ``select(crossing) -> bool``: the crossings (:meth:`crossings`) to locate; the others are neither
            located nor returned (default: all).

        Returns
        -------
        list of Boundary, sorted by speed
        """
        tol = self.tol if tol is None else tol
        # a crossing counts only where the number of unstable roots (counted without tracking) changes between
        # its grid points: this rejects tracking artefacts (two real roots swapped between grid points make a
        # jump of the tracked margin that brentq would converge onto)
        unstable = np.sum(self.unstable(target_damping, tol), axis=1)
        out: list[Boundary] = []
        for c in self.crossings(target_damping, tol):
            if unstable[c.index] == unstable[c.index + 1] or (select is not None and not select(c)):
                continue
            b = self._locate(c, target_damping, tol, rtol)
            # the conjugate partner of a complex crossing root crosses at the same speed: one boundary (the
            # partners of crossings in the same grid interval are already dropped by crossings())
            if b.kind == "flutter" and any(
                    o.kind == "flutter" and o.onset == b.onset
                    and abs(o.speed - b.speed) <= 1e3 * rtol * max(abs(x) for x in b.bracket)
                    and abs(o.eigenvalue - np.conj(b.eigenvalue)) <= 1e-6 * abs(b.eigenvalue) for o in out):
                continue
            out.append(b)
        return sorted(out, key=lambda b: (b.speed, b.mode_index))

    def _locate(self, c: Crossing, target: float, tol: float, rtol: float) -> Boundary:
        j, k = c.mode_index, c.index
        a, b = c.lower, c.upper
        ku = k + 1 if c.onset else k
        refs = [(float(self.speeds[ku]), self.eigenvalues[ku], self.eigenvectors[ku])]
        # the boundary is where the root crosses (the margin without its resolution) if that margin changes sign
        # across the bracket; if the root at the stable end is already beyond the axis, within its resolution, it
        # is where the root leaves its resolution (the margin with it)
        ks = k if c.onset else k + 1
        with_delta = bool(_margin(self.eigenvalues[ks, j], target, tol) < 0)
        g = _margin(self.eigenvalues[k:k + 2, j], target, tol, self.resolution[k:k + 2, j] if with_delta else 0.0)
        ends = {a: float(g[0]), b: float(g[1])}

        def margin_at(speed: float) -> float:
            if speed in ends:
                return ends[speed]
            lam_all, vec_all, res = _solve_point(self.model, self.n_q, speed)
            _, r_eig, r_vec = min(refs, key=lambda r: abs(r[0] - speed))
            E, W, _ = track([r_eig, lam_all], [r_vec, vec_all], sort_first=False, ambiguity=self.ambiguity)
            delta = _carry(res, vec_all, W[1])[j] if with_delta else 0.0
            value = float(_margin(E[1, j], target, tol, delta))
            if value < 0:
                refs.append((speed, E[1], W[1]))
            return value

        rtol = max(rtol, 4 * np.finfo(float).eps)
        root = brentq(margin_at, a, b, xtol=rtol * max(abs(a), abs(b)), rtol=rtol, maxiter=500)
        _, r_eig, _ = min(refs, key=lambda r: abs(r[0] - root))
        lam = complex(r_eig[j])
        real = is_real_root(lam, r_eig)
        return Boundary(label=self.labels[j], kind="divergence" if real else "flutter", speed=float(root),
                        frequency_hz=0.0 if real else abs(lam.imag) / (2 * np.pi), mode_index=j, onset=c.onset,
                        eigenvalue=lam, bracket=(a, b))


def summary_line(fs) -> str:
    """One line on a sweep's tracked roots: how many, how many unstable somewhere, the least damped."""
    zeta = fs.damping_ratios
    distinct = fs.distinct_modes
    unstable = [j for j in distinct if np.any(fs.unstable()[:, j])]
    text = f"{len(distinct)} tracked modes (of {fs.eigenvalues.shape[1]} roots), {len(unstable)} unstable somewhere"
    if distinct:
        j = min(distinct, key=lambda j: float(np.min(zeta[:, j])))
        text += f"; least damped {fs.labels[j]} (zeta min {float(np.min(zeta[:, j])):.3g})"
    return text


def flutter_sweep(model, speeds, n_q: int | None = None, *, coordinate_names: Sequence[str] | None = None,
                  groups=None, executor: Executor | None = None, progress: bool | None = None, tol: float = 1e-9,
                  ambiguity: float = 0.1, speed_label: str = "speed [m/s]",
                  frequency_label: str = "frequency [Hz]") -> FlutterSweep:
    """Solve and track the roots of ``M(V) q'' + C(V) q' + K(V) q = 0`` over a speed grid.

    Parameters
    ----------
    model : FlutterModel, (M, C, K) tuple, or object with attributes M, C, K
        Callables of the speed returning ``(n, n)`` arrays, or one-input ``casadi.Function`` objects.
    speeds : array_like, shape (N,)
        Strictly increasing speeds, N >= 2.
    n_q : int, optional
        Number of leading displacement coordinates used to label modes and fix eigenvector phases
        (default ``n``: the whole displacement half of the first-order eigenvectors).
    coordinate_names : sequence of str, optional
        Names of the coordinates (``n`` or ``n_q`` of them); default the model's, else ``q0, q1, ...``.
    groups : None, callable or mapping, optional
        Coordinate groups for labels (see :func:`rocketflex.analysis.eigen.coordinate_shares`).
    executor : concurrent.futures.Executor, optional
        Maps the per-point eigen solves (``executor.map``); default serial. A process pool needs a
        picklable model: CasADi Functions and module-level functions are, lambdas are not.
    progress : bool or None, optional
        Show a progress bar over the per-point solves on stderr; None (default): on a terminal
        (:func:`rocketflex.progress.active`).
    tol : float, optional
        Default damping-ratio tolerance of :meth:`FlutterSweep.boundaries`.
    ambiguity : float, optional
        Correlation ambiguity of the tracking (see :func:`rocketflex.analysis.eigen.track`).
    speed_label, frequency_label : str, optional
        Axis labels (with units) used by :mod:`rocketflex.plots`.

    Returns
    -------
    FlutterSweep
    """
    fm = model if isinstance(model, FirstOrderModel) else as_flutter_model(model)
    V = np.asarray(speeds, dtype=float).ravel()
    if V.size < 2 or not np.all(np.isfinite(V)) or np.any(np.diff(V) <= 0):
        raise ValueError(f"speeds: expected at least 2 finite, strictly increasing values, got {V.size} values")
    solve = functools.partial(_solve_point, fm, n_q)
    results = executor.map(solve, V) if executor is not None else map(solve, V)
    what = speed_label.split(" [")[0]
    results = list(progress_.bar(results, total=V.size, desc=f"{what} sweep: eigenvalues", unit="point",
                                 progress=progress))
    eigs = [r[0] for r in results]
    vecs = [r[1] for r in results]
    res = [r[2] for r in results]
    n = eigs[0].size if isinstance(fm, FirstOrderModel) else eigs[0].size // 2
    n_q = n if n_q is None else int(n_q)
    if not 1 <= n_q <= n:
        raise ValueError(f"n_q = {n_q}: expected 1 <= n_q <= n = {n}")
    names = coordinate_names if coordinate_names is not None else fm.coordinate_names
    names = tuple(f"q{i}" for i in range(n)) if names is None else tuple(str(x) for x in names)
    if len(names) not in (n, n_q):
        raise ValueError(f"{len(names)} coordinate names: expected n = {n} or n_q = {n_q}")
    E, W, corr = track(eigs, vecs, params=V, ambiguity=ambiguity)
    labels = tuple(label_eigenvectors(W[0], names[:n_q], groups, n_q))
    res = np.array([_carry(r, v, w) for r, v, w in zip(res, vecs, W, strict=True)])
    return FlutterSweep(speeds=V, eigenvalues=E, eigenvectors=W, correlation=corr, labels=labels,
                        coordinate_names=names, n_q=n_q, model=fm, tol=tol, ambiguity=ambiguity,
                        speed_label=speed_label, frequency_label=frequency_label, resolution=res)


@dataclass(frozen=True)
class DenseCheck:
    """A boundary checked against the class change of a dense grid sweep (:func:`dense_check`)."""

    speed: float         # the boundary checked
    lower: float         # dense grid points bracketing the matching class change
    upper: float
    estimate: float      # linear interpolation of the margin between them
    spacing: float
    n: int

    @property
    def contains(self) -> bool:
        """The dense-grid bracket contains the boundary speed."""
        return self.lower <= self.speed <= self.upper

    @property
    def within_spacing(self) -> bool:
        """The dense-grid estimate is within one grid spacing of the boundary speed."""
        return abs(self.estimate - self.speed) <= self.spacing


def dense_check(model, boundary: Boundary, lo: float, hi: float, n: int = 2000, *, target_damping: float = 0.0,
                n_q: int | None = None, tol: float = 1e-9, executor: Executor | None = None) -> DenseCheck:
    """Re-find a boundary as a class change on a dense uniform grid, without root finding.

    Parameters
    ----------
    model
        As for :func:`flutter_sweep`.
    boundary : Boundary
        The boundary to check (its ``kind`` and ``onset`` are matched).
    lo, hi : float
        Range of the dense grid.
    n : int, optional
        Number of grid points.

    Returns
    -------
    DenseCheck
        The matching class change nearest to ``boundary.speed``.

    Raises
    ------
    AnalysisError
        No class change of that kind and direction on the dense grid.
    """
    grid = np.linspace(lo, hi, n)
    sweep = flutter_sweep(model, grid, n_q=n_q, executor=executor, tol=tol)
    cands = [c for c in sweep.crossings(target_damping, tol) if c.onset == boundary.onset and c.kind == boundary.kind]
    if not cands:
        raise AnalysisError(f"no {boundary.kind} {'onset' if boundary.onset else 'recovery'} on the dense grid "
                            f"[{lo}, {hi}] ({n} points)")
    c = min(cands, key=lambda c: abs(c.estimate - boundary.speed))
    return DenseCheck(speed=boundary.speed, lower=c.lower, upper=c.upper, estimate=c.estimate,
                      spacing=float(grid[1] - grid[0]), n=n)
