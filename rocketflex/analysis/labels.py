"""Eigenvalue labels of the linearised vehicle: participation factors, repeated roots, unique assignment.

Each root of ``dz/dt = A z`` is named after the state label (docs/architecture.md, "Signal layout": a
coordinate and its rate share one) whose states take part in it most (docs/theory-linear.md, section 8):

1. **Participation.** With the right eigenvectors ``V`` (columns) and the left ones ``U = V^-1`` (rows), the
   participation of state i in root k is ``p_ik = V_ik U_ki`` (Perez-Arriaga, Verghese and Schweppe, IEEE
   Trans. PAS-101, 1982); sum_i p_ik = 1. It does not depend on the units or scaling of the states, and for a
   mechanical system it is the share of the mode's energy each coordinate carries through the full mass and
   stiffness matrices: a slosh mass that the structure carries along at a frequency far above its own (at
   rest in inertial space while its relative coordinate follows the tank wall) takes no part, where the raw
   ``|v_i|^2`` of the relative coordinate would call a torsion mode slosh. A label's participation is
   ``pi_gk = sum_{i in g} p_ik``; its share ``|pi_gk| / sum_g |pi_gk|``.
2. **Repeated roots** (relative spread below ``REPEATED_RTOL``) have no unique eigenvectors: the basis of each
   cluster is chosen to diagonalise ``sum_g c_g P_g`` (``P_g = U_C[:, g] V_C[g, :]``, distinct weights c_g),
   which makes every vector a single label's when the labels decouple (identical actuators, the two planes of
   an axisymmetric vehicle). **Nearly degenerate pairs** (within ``PLANE_RTOL``: a cross wind splits the pitch
   and yaw planes by less than that) whose members mix the planes are rotated to diagonalise the pair's
   plane operator ``P_y - P_z``, so that one member lies in the pitch plane and the other in the yaw plane.
   Both only rename: the eigenvalues are untouched.
3. **Assignment.** Roots are assigned to labels by ``scipy.optimize.linear_sum_assignment`` on the shares, a
   label offering as many places as it has states (a pair of complex roots fills the two of a modal
   coordinate); a root may share a label already taken only where that label's share exceeds every free one
   by ``OVERFLOW_PENALTY``. Complex conjugates carry the label of their upper member; the roots of one label
   are numbered by decreasing real part, the first bare (``rigid.pitch``), the others ``rigid.pitch.2``, ...
   (:func:`rocketflex.eom.layout.root_label`), so no two roots with Im >= 0 share a label.
4. **Modal coordinates** keep the name of the mode they were at the first slice (MAC tracking); their roots are
   labelled by the mode they stand for at the analysed time (``LinearModel.mode_labels``, from
   :func:`mode_labels_at`: the family with most of its kinetic energy at the nearest slice and its rank there),
   the label ``modes_at`` gives that mode.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from rocketflex.analysis.eigen import modal_properties
from rocketflex.eom import layout as lay

#: relative eigenvalue spread below which roots count as repeated (their eigenvectors are arbitrary)
REPEATED_RTOL = 1e-5
#: relative spread of the nearly degenerate pitch/yaw pairs rotated into the planes (a cross wind splits them)
PLANE_RTOL = 1e-2
#: plane share above which a root counts as mixing the two planes
MIXED = 0.01
#: share by which a taken label must beat every free one before a root shares it (with an ordinal)
OVERFLOW_PENALTY = 0.5
#: relative singular value below which the eigenvector matrix counts as rank deficient (defective A)
_PINV_RCOND = 1e-12
#: condition number above which a basis change of a cluster is not applied (nearly defective cluster)
_COND_MAX = 1e8

#: label of each rigid state (kept for callers of rocketflex.analysis.stability.RIGID)
RIGID = {n: lay.state_label(n) for n in ("phi.x", "phi.y", "phi.z", "omega_b.x", "omega_b.y", "omega_b.z",
                                           "v_b.x", "v_b.y", "v_b.z")}


def group_of(name: str) -> str:
    """Eigenvalue label of a state name (coordinate and its rate share it): ``eta.bend_y.1`` -> ``bend_y.1``."""
    return lay.state_label(name)


def plane_of(name: str) -> str | None:
    """Plane of a state name: ``y`` (pitch plane x-y), ``z`` (yaw plane x-z) or None."""
    return lay.plane_of(name)


def state_scales(names, speed: float) -> np.ndarray:
    """Body velocities per unit airspeed (angles), 1 otherwise. Not used by the labels any more (participation
    factors do not depend on the scaling of the states); kept for callers."""
    return np.array([1.0 / max(speed, 1.0) if lay.state_record(n).quantity == "v_b" else 1.0 for n in names])


# ------------------------------------------------------------------------------------------------ participation
def _clusters(lam: np.ndarray, rtol: float) -> list[list[int]]:
    """Index sets of roots chained by |lam_i - lam_j| <= rtol max(|lam_i|, |lam_j|) (sets of two or more)."""
    d = np.abs(lam[:, None] - lam[None, :])
    close = d <= rtol * np.maximum(np.abs(lam)[:, None], np.abs(lam)[None, :])
    parent = list(range(lam.size))

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i, j in zip(*np.nonzero(np.triu(close, 1)), strict=True):
        parent[find(i)] = find(j)
    sets: dict[int, list[int]] = {}
    for i in range(lam.size):
        sets.setdefault(find(i), []).append(i)
    return [s for s in sets.values() if len(s) > 1]


def _rebase(V: np.ndarray, U: np.ndarray, cols, weights: np.ndarray) -> None:
    """Replace the vectors of the roots ``cols`` by the basis of their span that diagonalises
    sum_i weights_i U_ki V_ij (in place); each new vector goes to the root it is made of most."""
    Vc, Uc = V[:, cols], U[cols, :]
    ev, T = np.linalg.eig((Uc * weights[None, :]) @ Vc)
    if not np.all(np.isfinite(T)) or np.linalg.cond(T) > _COND_MAX:
        return
    T = T / np.linalg.norm(T, axis=0)
    root, new = linear_sum_assignment(-np.abs(T))
    perm = np.empty(len(cols), dtype=int)
    perm[root] = new
    T = T[:, perm]
    V[:, cols] = Vc @ T
    U[cols, :] = np.linalg.solve(T, Uc)


def _state_labels(names, mode_labels=None) -> list[str]:
    """Label of every state; ``mode_labels`` renames the modal coordinates (:func:`mode_labels_at`)."""
    out = [lay.state_label(n) for n in names]
    return [mode_labels.get(x, x) for x in out] if mode_labels else out


def participation(lam, vec, names, mode_labels=None) -> tuple[list[str], np.ndarray, np.ndarray]:
    """State labels, label participation ``pi`` (labels x roots, complex) and shares (columns sum to 1).

    ``vec`` holds all right eigenvectors of A (square, columns); repeated roots and nearly degenerate plane
    pairs are re-based first (module docstring). ``mode_labels`` maps modal-coordinate labels to the labels of
    the modes they stand for at the model's time (:func:`mode_labels_at`)."""
    lam = np.asarray(lam, dtype=complex).ravel()
    V = np.array(vec, dtype=complex, ndmin=2)
    names = list(names)
    if V.shape != (len(names), lam.size) or V.shape[0] != V.shape[1]:
        raise ValueError(f"eigenvectors of shape {V.shape} for {lam.size} roots and {len(names)} state names: "
                         "expected all eigenvectors of A (a square matrix)")
    # left eigenvectors; a defective A (a Jordan block: the drift of a vehicle without aerodynamics) has parallel
    # right eigenvectors, whose pseudo-inverse shares the participation between them
    U = np.linalg.pinv(V, rcond=_PINV_RCOND)
    state_labels = _state_labels(names, mode_labels)
    labels = list(dict.fromkeys(state_labels))
    member = np.array([labels.index(x) for x in state_labels])
    plane_of_label = [{"y": 1.0, "z": -1.0}.get(lay.label_plane(x), 0.0) for x in labels]
    plane = np.array([plane_of_label[g] for g in member])
    # repeated roots: the basis that separates the labels (the planes first, then label by label)
    weights = 4.0 * len(labels) * plane + member + 1.0
    for cols in _clusters(lam, REPEATED_RTOL):
        _rebase(V, U, cols, weights)
    # nearly degenerate roots that mix the planes (each plane above MIXED of the participation): re-based
    # together into the planes
    size = np.abs(V * U.T)
    size /= size.sum(axis=0)
    mixed = np.minimum(size[plane > 0].sum(axis=0), size[plane < 0].sum(axis=0)) > MIXED
    for cols in _clusters(lam, PLANE_RTOL):
        cols = [k for k in cols if mixed[k]]
        if len(cols) > 1:
            _rebase(V, U, cols, weights)
    P = V * U.T
    pi = np.zeros((len(labels), lam.size), dtype=complex)
    np.add.at(pi, member, P)
    mag = np.abs(pi)
    total = mag.sum(axis=0)
    return labels, pi, np.divide(mag, total, out=np.zeros_like(mag), where=total > 0)


def label_modes(lam: np.ndarray, vec: np.ndarray, names, speed: float = 1.0, mode_labels=None) -> list[str]:
    """Unique label of every root (module docstring); ``mode_labels`` as for :func:`participation`; ``speed`` is
    unused (kept for callers)."""
    lam = np.asarray(lam, dtype=complex).ravel()
    labels, _, S = participation(lam, vec, names, mode_labels)
    counts = np.bincount([labels.index(x) for x in _state_labels(names, mode_labels)], minlength=len(labels))
    slot_label = np.repeat(np.arange(len(labels)), counts)
    m = lam.size
    # places: one per state of each label, then as many again taken at a penalty (overflow)
    cost = np.hstack([-S[slot_label].T, -S[slot_label].T + OVERFLOW_PENALTY])
    rows, cols = linear_sum_assignment(cost)
    assigned = np.empty(m, dtype=int)
    assigned[rows] = slot_label[cols % slot_label.size]
    upper = np.flatnonzero(lam.imag >= 0)
    lower = np.flatnonzero(lam.imag < 0)
    partner = {}
    if lower.size:
        cand = np.flatnonzero(lam.imag > 0)
        d = np.abs(lam[lower][:, None] - np.conj(lam[cand])[None, :])
        r, c = linear_sum_assignment(d)
        partner = {int(lower[i]): int(cand[j]) for i, j in zip(r, c, strict=True)}
    out = [""] * m
    for g in np.unique(assigned[upper]):
        roots = [k for k in upper if assigned[k] == g]
        roots.sort(key=lambda k: (-lam[k].real, abs(lam[k].imag), k))
        for n, k in enumerate(roots, start=1):
            out[k] = lay.root_label(labels[g], n)
    for k in lower:
        out[k] = out[partner[k]] if int(k) in partner else lay.root_label(labels[assigned[k]], 1)
    return out


def mode_labels_at(model, time: float) -> dict[str, str]:
    """``{coordinate label: label at time}`` of the modal coordinates of ``model`` whose mode at the time slice
    nearest ``time`` is of another family or rank than its tracked name says
    (:func:`rocketflex.eom.layout.current_mode_labels`); empty when the model does not record them."""
    per_slice = model.options.mode_labels
    if not per_slice:
        return {}
    k = int(np.argmin(np.abs(np.asarray(model.times, dtype=float) - float(time))))
    return {m: x for m, x in zip(model.layout.modes, per_slice[k], strict=True) if m != x}


# ------------------------------------------------------------------------------------------------ eigenmodes
@dataclass(frozen=True)
class Eigenmode:
    """A labelled root: ``label`` (unique among the roots with Im >= 0), eigenvalue, frequency and damping.

    Attributes
    ----------
    label : str
        The root's label (module docstring): ``rigid.pitch``, ``bend_y.1``, ``slosh.<tank>.<k>.<y|z>``, ...,
        with an ordinal (``rigid.pitch.2``) for a further root of the same states.
    eigenvalue : complex
        The root ``lambda`` [1/s].
    frequency_hz : float
        ``|Im lambda| / 2 pi`` [Hz].
    damping_ratio : float
        ``-Re lambda / |lambda|`` [-] (``-sign(lambda)`` for a real root).
    """

    label: str
    eigenvalue: complex
    frequency_hz: float
    damping_ratio: float

    @property
    def record(self) -> lay.LabelRecord:
        """The parsed label (:func:`rocketflex.eom.layout.label_record`)."""
        return lay.label_record(self.label)

    @property
    def kind(self) -> str:
        """rigid, elastic, slosh, actuator, controller or other."""
        return self.record.kind

    @property
    def plane(self) -> str | None:
        """``"y"`` (pitch plane), ``"z"`` (yaw plane) or None."""
        return self.record.plane


def eigenmodes(lm) -> list[Eigenmode]:
    """Labelled eigenvalues of a linear model, sorted by frequency then real part.

    Modal coordinates are renamed by the linear model's ``mode_labels`` (see :func:`mode_labels_at`).

    Parameters
    ----------
    lm : LinearModel
        The linear model (its ``A``, ``states`` and ``mode_labels``).

    Returns
    -------
    list of Eigenmode
        Every eigenvalue of ``lm.A`` with its label, frequency [Hz] and damping ratio [-].
    """
    lam, vec = np.linalg.eig(lm.A)
    labels = label_modes(lam, vec, lm.states, mode_labels=getattr(lm, "mode_labels", None))
    f, z = modal_properties(lam)
    order = np.lexsort((lam.real, f))
    return [Eigenmode(labels[i], complex(lam[i]), float(f[i]), float(z[i])) for i in order]
