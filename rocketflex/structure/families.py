r"""Mode families: energy shares, degenerate groups rotated into the body planes, normalisation rule.

Classification (docs/structure.md, section 6): the kinetic-energy share of DOF group ``g`` in mode ``phi`` is
``e_g = sum_{i in g} phi_i (M phi)_i / phi^T M phi`` over the groups ``axial`` (core ``u_x``), ``bend_y``
(``u_y, th_z``), ``bend_z`` (``u_z, th_y``), ``torsion`` (``th_x``) and ``booster`` (all booster DOFs); the
family of a mode is its largest share (:data:`FAMILIES` is the order).

Degenerate groups (docs/structure.md, section 7): consecutive modes closer in frequency than a relative
tolerance form a group; with ``A_g = sym(Q_g^T (M Q)_g)``, ``C = A_y - A_z = U W U^T`` is diagonalised and
the group replaced by ``Q U`` (most x-y-like first), ``lambda'_i = sum_k U_ki^2 lambda_k``.

Normalisation (docs/structure.md, section 8): :func:`normalisation_factor`, and the unit of the generalized
mass it implies, :func:`generalized_mass_unit`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

__all__ = ["FAMILIES", "family_counts", "energy_shares", "groups_by_frequency", "rotate_degenerate",
           "normalisation_factor", "generalized_mass_unit"]


#: Mode families, in the order used for energy shares.
FAMILIES: tuple[str, ...] = ("axial", "bend_y", "bend_z", "torsion", "booster")


def family_counts(n_per_family, has_boosters: bool) -> dict[str, int]:
    """Requested modes per family present (``booster`` only with boosters) from an int or a mapping.

    An int applies to every family present; in a mapping, absent families get 0 and unknown keys raise.
    """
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


def groups_by_frequency(lam: np.ndarray, tol: float) -> list[list[int]]:
    """Runs of consecutive eigenvalues whose frequencies differ relatively by at most ``tol`` (index lists)."""
    om = np.sqrt(np.maximum(lam, 0.0))
    groups: list[list[int]] = []
    for i in range(lam.size):
        if groups and abs(om[i] - om[groups[-1][-1]]) <= tol * max(om[i], 1e-300):
            groups[-1].append(i)
        else:
            groups.append([i])
    return groups


def rotate_degenerate(M, lam: np.ndarray, X: np.ndarray, groups_idx: list[list[int]], dof_groups,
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


def generalized_mass_unit(family: str) -> str:
    """Unit of a mode's generalized mass under :func:`normalisation_factor`: ``"kg m^2"`` for ``torsion`` (shapes
    scaled to a peak twist of 1 rad), ``"kg"`` for the other families (a peak translation of 1 m)."""
    return "kg m^2" if family == "torsion" else "kg"
