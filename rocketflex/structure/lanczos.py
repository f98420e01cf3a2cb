r"""Shift-invert block Lanczos eigensolver for ``K phi = lambda M phi`` with exactly deflated modes.

The Krylov space is built on ``S = (K + alpha M)^{-1} M`` (sparse LU, SuperLU) in the M-complement of ``Z``
(the six rigid-body modes, deflated exactly), with block size 6 so that degenerate pairs are captured, and full
M-reorthogonalisation.  Ritz pairs come from ``T = (M V)^T S V`` (``lambda = 1/mu - alpha``), which is well
conditioned, unlike ``V^T K V``; convergence is ``||S x - mu x||_M / mu <= tol``, the residual preconditioned
by ``(K + alpha M)^{-1}``.  The random start block is seeded, so results are deterministic
(docs/structure.md, section 5).  :func:`rocketflex.structure.freefree.free_free_modes` drives it.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from rocketflex.errors import AnalysisError

__all__ = ["ShiftInvertBlockLanczos"]


class ShiftInvertBlockLanczos:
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
        try:
            self.lu = splu(sp.csc_array(self.K + alpha * self.M))
        except RuntimeError as err:        # "Factor is exactly singular": e.g. an element of 1e-12 m
            raise AnalysisError(f"free-free modes: the shifted stiffness K + alpha M cannot be factorised ({err}): "
                                "the model is beyond what double precision resolves (docs/performance.md, "
                                "'Scale')") from None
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
