r"""Diagnosis of an elastic eigenvalue at the rounding level of zero: which part of the model moves freely.

Both solvers of :func:`rocketflex.structure.freefree.free_free_modes` check the zero modes; an elastic
eigenvalue at the zero level raises the one-line :class:`~rocketflex.errors.AnalysisError` built here
(docs/structure.md, section 5): a booster moving against the core, a (nearly) cut core, or a badly graded mesh
(docs/structure.md, section 2).
"""

from __future__ import annotations

import math

import numpy as np

from rocketflex.errors import AnalysisError

from .assembly import DofInfo
from .elements import hermite_element
from .mesh import MERGE_FRACTION
from .model import BeamFE

__all__ = ["zero_mode_error"]


def zero_mode_error(beam: BeamFE, info: DofInfo, M, R: np.ndarray, lam: float, x: np.ndarray,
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
