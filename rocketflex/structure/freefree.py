r"""Free-free elastic modes of the vehicle: eigen solution, rigid-body removal, classification, normalisation.

``K phi = omega^2 M phi`` (:func:`rocketflex.structure.assembly.assemble`) is solved either densely
(``scipy.linalg.eigh`` with ``subset_by_index``) or by the shift-invert block Lanczos solver of
:mod:`rocketflex.structure.lanczos` with the six analytic rigid-body modes deflated exactly
(docs/structure.md, section 5).  The rigid modes are first checked to be null vectors of ``K``, the zero
(rigid and mechanism) eigenvalues to be at the rounding level (otherwise
:func:`rocketflex.structure.diagnose.zero_mode_error`), and the elastic modes are projected M-orthogonal to
them.  They are then classified by kinetic-energy shares, degenerate groups are rotated into the body planes
and each mode is normalised (:mod:`rocketflex.structure.families`, docs/structure.md, sections 6-8).  The
number of computed modes grows until every requested family count (and ``cover_hz``) is reached.

BLAS threads: :func:`rocketflex.runtime.limit_blas_threads` (docs/structure.md, section 5).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping

import numpy as np
import scipy.linalg as sla

from rocketflex.errors import AnalysisError
from rocketflex.runtime import limit_blas_threads, require_memory

from .assembly import assemble, booster_spring_stiffness
from .basis import ModalBasis, Mode
from .diagnose import zero_mode_error
from .families import (
    FAMILIES,
    energy_shares,
    family_counts,
    groups_by_frequency,
    normalisation_factor,
    rotate_degenerate,
)
from .lanczos import ShiftInvertBlockLanczos
from .model import BeamFE

__all__ = ["free_free_modes", "solve_count", "limit_blas_threads"]


_SOLVES = [0]   # eigen solves of this process (free_free_modes calls), see solve_count


def solve_count() -> int:
    """Number of free-free eigen solves (:func:`free_free_modes` calls, also those of
    :func:`rocketflex.structure.slices.free_free_slices`) made by this process so far: the measure of what
    :mod:`rocketflex.structure.build`'s cache saves."""
    return _SOLVES[0]


def _shift_estimate(beam: BeamFE) -> float:
    """Rough first-eigenvalue scale (rad^2/s^2) for the spectral shift."""
    Lt = beam.nodes[-1] - beam.nodes[0]
    L = np.diff(beam.nodes)
    mbar = float(np.sum(beam.mass_per_length * L)) / Lt
    mean = lambda a: float(np.sum(a * L)) / Lt  # noqa: E731
    est = [
        (4.73 / Lt) ** 4 * min(mean(beam.ei_y), mean(beam.ei_z)) / mbar,
        (math.pi / Lt) ** 2 * mean(beam.ea) / mbar,
        (math.pi / Lt) ** 2 * mean(beam.gj) / mean(beam.polar_inertia_per_length),
    ]
    for b in beam.boosters:
        k = sum(min([v for v in a.stiffness if v > 0], default=0.0) for a in b.attachments)
        if k > 0:
            est.append(k / b.mass)
    return 0.3 * min(est)


def _next_mode_count(k: int, lam: np.ndarray, labels: list[str], short: dict[str, tuple[int, int]]) -> int:
    """Number of modes to compute next when families are short.

    A short family with ``h >= 1`` of ``n`` modes found is extrapolated bar-like,
    ``lambda_n ~ lambda_h (n/h)^2``; the total count is extrapolated as ``N(lambda) ~ lambda^p`` with ``p``
    fitted on the computed spectrum (``N(lambda_top)`` vs ``N(lambda_top/4)``, clipped to [0.25, 0.5]).
    Families with no mode found yet double the count.
    """
    grow = [k + 8]
    if lam.size == 0:
        return 2 * k
    top = max(float(lam[-1]), 1e-300)
    n_top, n_q = lam.size, int(np.sum(lam <= 0.25 * top))
    p = 0.5 if n_q == 0 else float(np.clip(math.log(n_top / n_q) / math.log(4.0), 0.25, 0.5))
    for f, (n, h) in short.items():
        if h == 0:
            grow.append(2 * k)
            continue
        lam_h = max(lam[j] for j, lab in enumerate(labels) if lab == f)
        need = lam_h * (n / h) ** 2
        grow.append(int(math.ceil(1.1 * n_top * (need / top) ** p)) + 4)
    return max(grow)


def free_free_modes(
    beam: BeamFE,
    n_per_family: int | Mapping[str, int] = 6,
    damping: Mapping[str, float] | None = None,
    *,
    degeneracy_tol: float = 1e-6,
    method: str = "auto",
    mechanisms: str = "raise",
    max_modes: int | None = None,
    tol: float = 1e-8,
    keep: str = "requested",
    blas_threads: int | None = 1,
    n_modes_hint: int | None = None,
    cover_hz: float | None = None,
) -> ModalBasis:
    """Free-free elastic modes of the vehicle, classified, rotated and normalised.

    Parameters
    ----------
    beam : BeamFE
        The model (nodes are used as given; see :func:`rocketflex.structure.mesh.refine_beam`).
    n_per_family : int or mapping
        Modes to keep per family.  An int applies to every family present (``booster`` only with
        boosters); in a mapping, absent families get 0.
    damping : mapping of str to float, optional
        Damping ratio per family (absent families: 0).
    degeneracy_tol : float
        Modes whose frequencies differ relatively by less than this form a degenerate group, which is
        rotated (orthogonally, within its subspace) so that its first mode has the largest
        ``bend_y - bend_z`` energy share and the last the smallest.  Groups without plane preference
        (spread of that quantity <= 1e-6) are left unchanged.
    method : {'auto', 'dense', 'lanczos'}
        Eigen solver: dense ``scipy.linalg.eigh`` (``auto`` below 400 DOFs) or the shift-invert block
        Lanczos solver.
    mechanisms : {'raise', 'drop'}
        What to do if boosters have zero-stiffness attachment mechanisms.
    max_modes : int, optional
        Maximum number of elastic modes computed while looking for the requested counts; families
        still short (or ``cover_hz`` not reached) then are returned with fewer modes and, for short
        families, a :class:`RuntimeWarning`.  Default ``max(3 * sum(counts) + 24, 60, 2 * n_modes_hint + 24)``.
    tol : float
        Relative residual tolerance of the Lanczos solver.
    keep : {'requested', 'computed'}
        Return the requested modes only, or every elastic mode computed on the way (at least the
        requested ones; used as the candidate pool for tracking, see
        :func:`rocketflex.structure.slices.free_free_slices`).
    blas_threads : int or None
        OpenBLAS threads during the solve (see :func:`limit_blas_threads`); ``None`` leaves the setting alone
        (use it when calling from several threads at once).
    n_modes_hint : int, optional
        Expected number of elastic modes needed (e.g. from a previous time slice); only affects speed.
    cover_hz : float, optional
        Also compute every elastic mode up to this frequency (returned with ``keep='computed'``).

    Returns
    -------
    ModalBasis
        Modes in increasing frequency (within a degenerate group: x-y-like first).

    Notes
    -----
    Normalisation (reproducible rule): torsion-family modes are scaled so that ``max |th_x| = 1 rad``
    over the core nodes, the sign making ``th_x`` positive at the most forward node where
    ``|th_x| >= 1e-2``.  Other modes are scaled so that the largest core-node translation amplitude
    ``||(u_x, u_y, u_z)||`` is 1 m, the sign making the largest-magnitude translation component
    positive at the most forward node whose translation amplitude is ``>= 1e-2``; if the core
    translation is below ``1e-3`` of the booster CG translation (booster modes that do not move the
    core) the same rule is applied to the booster CGs instead (:func:`normalisation_factor`).
    ``generalized_mass = phi^T M phi``.
    """
    if keep not in ("requested", "computed"):
        raise ValueError("keep must be 'requested' or 'computed'")
    _SOLVES[0] += 1
    with limit_blas_threads(blas_threads):
        return _free_free_modes(beam, n_per_family, damping, degeneracy_tol, method, mechanisms, max_modes, tol,
                                keep, n_modes_hint, cover_hz)


def _free_free_modes(beam, n_per_family, damping, degeneracy_tol, method, mechanisms, max_modes, tol,
                     keep, n_modes_hint, cover_hz) -> ModalBasis:
    K, M, info = assemble(beam)
    counts = family_counts(n_per_family, bool(beam.boosters))
    damping = dict(damping or {})
    for k, v in damping.items():
        if k not in FAMILIES:
            raise ValueError(f"damping: unknown family {k!r}")
        if not (math.isfinite(v) and v >= 0):
            raise ValueError(f"damping[{k!r}] must be >= 0")
    n_mech = _mechanism_count(info, mechanisms)
    R = info.rigid_modes
    ndof = K.shape[0]
    # Rigid modes must be exact null vectors of K (checks the kinematic conventions).
    kr = np.linalg.norm((K @ R), axis=0)
    kscale = abs(K).sum(axis=1).max() * np.linalg.norm(R, axis=0)
    if np.any(kr > 1e-9 * kscale):
        raise RuntimeError(f"rigid-body modes are not in the null space of K (residuals {kr / kscale})")
    n_el_total = ndof - (6 + n_mech)
    if n_el_total <= 0:
        raise ValueError("model has no elastic DOFs")
    want = sum(counts.values())
    if max_modes is None:
        max_modes = max(3 * want + 24, 60, 2 * int(n_modes_hint or 0) + 24)
    max_modes = min(max_modes, n_el_total)
    if method == "auto":
        method = "dense" if ndof < 400 else "lanczos"
    if method not in ("dense", "lanczos"):
        raise ValueError("method must be 'auto', 'dense' or 'lanczos'")
    if method == "dense":
        # K and M as dense arrays (2 n^2 doubles), and eigh's copies of both and its eigenvectors (3 n^2 more)
        require_memory(5 * 8.0 * ndof**2, f"the dense eigen-solution of {ndof} DOFs")
    lam, X, shares, labels, short = _solve(beam, K, M, info, n_mech, counts, method, max_modes, tol,
                                           degeneracy_tol, n_modes_hint, cover_hz)
    if want and lam.size == 0:
        h = np.diff(beam.nodes)
        raise AnalysisError(f"free-free modes: no elastic eigenpair converged among {n_el_total} elastic DOFs (mesh "
                            f"of {h.size} elements, shortest {h.min():.3g} m of a {beam.nodes[-1] - beam.nodes[0]:.4g} "
                            "m core): the model is beyond what double precision resolves (docs/performance.md, "
                            "'Scale')")
    for f, (n, h) in short.items():
        warnings.warn(f"free_free_modes: only {h} of {n} requested {f!r} modes among the lowest "
                      f"{lam.size} elastic modes", RuntimeWarning, stacklevel=3)
    basis = _basis(beam, M, info, lam, X, shares, labels, counts, damping, keep)
    _check_eigenvalues(beam, basis)
    return basis


#: largest accepted relative difference between a mode's eigenvalue from the solver and the Rayleigh quotient of
#: its shape computed from the element strains (:func:`_check_eigenvalues`). Measured: 3e-11 on the uniform beam at
#: 100 elements and at most 4e-9 on the built-in vehicles; 1e-6 is 250 times that, and 10 times the uniform-mesh
#: rounding of the low eigenvalues of docs/structure.md, section 2 (9e-8)
EIGENVALUE_RTOL = 1e-6


def strain_energy_quotients(beam: BeamFE, basis: ModalBasis) -> np.ndarray:
    """Rayleigh quotients ``2 U / (phi^T M phi)`` of the modes, the strain energy ``U`` summed element by element.

    The assembled ``phi^T K phi`` of a smooth mode cancels terms of size ``EI / h^3`` (element length ``h``) down
    to ``omega^2``, so its rounding grows as ``eps (L/h)^4`` (``L`` the core length): on the uniform beam it
    moved bend 1 by 1e-3 at 5,000 elements and by -16 % at 20,000, where the solver's eigenvalue, which has the
    same floor (the shift-inverted operator is factorised from the assembled matrices), went with it. Here the
    strains are formed first, from differences of nodal values (curvature ``w''`` of the Hermite elements at the
    two Gauss points, exact for the quadratic ``(w'')^2``; axial and torsional strains of the linear elements),
    and squared: a sum of positive terms whose rounding grows as ``eps (L/h)^2`` only. The booster joints'
    springs (no element length in them) are the assembled quadratic form.

    Parameters
    ----------
    beam : BeamFE
        The model the modes are of.
    basis : ModalBasis
        Its modes (``shapes`` and ``booster_shapes``).

    Returns
    -------
    ndarray
        One quotient per mode [rad^2/s^2].
    """
    L = np.diff(beam.nodes)
    q = basis.shapes                                  # (n_modes, n_nodes, 6)
    g = 0.5 + 0.5 * np.array([-1.0, 1.0]) / math.sqrt(3.0)
    energy = np.zeros(q.shape[0])
    for w_i, slope, sign, ei in ((1, 5, -1.0, beam.ei_z), (2, 4, 1.0, beam.ei_y)):
        dw = np.diff(q[:, :, w_i], axis=1)
        wp = sign * q[:, :, slope]
        for xi in g:      # w'' = ((6 - 12 xi) (w2 - w1) / h + (6 xi - 4) w1' + (6 xi - 2) w2') / h
            curv = ((6 - 12 * xi) * dw / L + (6 * xi - 4) * wp[:, :-1] + (6 * xi - 2) * wp[:, 1:]) / L
            energy += 0.5 * np.sum(ei * curv**2 * L, axis=1)
    energy += np.sum(beam.ea * np.diff(q[:, :, 0], axis=1) ** 2 / L, axis=1)
    energy += np.sum(beam.gj * np.diff(q[:, :, 3], axis=1) ** 2 / L, axis=1)
    vecs = np.concatenate([q.reshape(q.shape[0], -1), basis.booster_shapes.reshape(q.shape[0], -1)], axis=1)
    if beam.boosters:
        energy += np.einsum("ij,ji->i", vecs, booster_spring_stiffness(beam) @ vecs.T)
    gm = np.array([m.generalized_mass for m in basis.modes])
    return energy / gm


def _check_eigenvalues(beam: BeamFE, basis: ModalBasis) -> None:
    """Raise :class:`AnalysisError` if a mode's eigenvalue disagrees with its element-wise Rayleigh quotient.

    The quotient (:func:`strain_energy_quotients`) is stationary at an eigenvector and computed without the
    assembled stiffness matrix's rounding floor; a solver eigenvalue off it by more than
    :data:`EIGENVALUE_RTOL` is a wrong answer (a mesh too fine or too uneven for double precision), not a mode.
    """
    if not basis.modes:
        return
    rq = strain_energy_quotients(beam, basis)
    lam = np.array([m.omega**2 for m in basis.modes])
    rel = np.abs(lam - rq) / np.maximum(rq, np.finfo(float).tiny)
    j = int(np.argmax(rel))
    if rel[j] > EIGENVALUE_RTOL:
        m = basis.modes[j]
        h = np.diff(beam.nodes)
        raise AnalysisError(
            f"free-free modes: {m.family} {m.index} at {m.omega / (2 * math.pi):.6g} Hz from the eigen-solver is "
            f"{math.sqrt(max(rq[j], 0.0)) / (2 * math.pi):.6g} Hz by its strain energy (relative difference "
            f"{rel[j]:.2g} in omega^2, above {EIGENVALUE_RTOL:g}): the mesh of {h.size} elements (shortest "
            f"{h.min():.3g} m of a {beam.nodes[-1] - beam.nodes[0]:.4g} m core) is beyond what double precision "
            "resolves; use fewer beam_elements or merge the shortest segment (docs/performance.md, 'Scale')")


def _mechanism_count(info, mechanisms: str) -> int:
    """Number of booster mechanism (zero) modes; raises unless ``mechanisms='drop'`` when there are any."""
    if mechanisms not in ("raise", "drop"):
        raise ValueError("mechanisms must be 'raise' or 'drop'")
    n_mech = sum(n for _, n in info.mechanisms)
    if n_mech and mechanisms == "raise":
        desc = ", ".join(f"{name!r} ({n})" for name, n in info.mechanisms)
        raise ValueError(
            f"zero-stiffness booster attachment mechanisms: {desc}. Two attachment points with "
            "translational springs leave the booster free to rotate about the line through them; "
            "give AttachmentFE.rotational_stiffness, add an attachment, or pass mechanisms='drop'."
        )
    return n_mech


def _solve(beam, K, M, info, n_mech, counts, method, max_modes, tol, degeneracy_tol, n_modes_hint, cover_hz):
    """Eigenpairs, classified, with as many modes as the requested counts and ``cover_hz`` need.

    Returns ``lam`` (ascending), ``X`` (M-normalised columns, M-orthogonal to the rigid and mechanism modes),
    the energy shares, the family labels and the families still short ``{family: (requested, found)}``.
    """
    R = info.rigid_modes
    alpha = _shift_estimate(beam)
    dm = M.diagonal()
    lam_scale = float(np.max(K.diagonal()[dm > 0] / dm[dm > 0]))  # >~ lambda_max (Gershgorin-like)
    zero_dense = 1e-11 * lam_scale     # absolute rounding level of zero eigenvalues, dense solver
    zero_lanczos = 1e-7 * alpha        # lambda = 1/mu - alpha: zero modes come out to ~eps alpha
    solver = None
    if method == "lanczos":
        solver = ShiftInvertBlockLanczos(K, M, R, alpha)
    k = min(max_modes, max(sum(counts.values()) + 6, int(n_modes_hint or 0)))
    while True:
        # ---- eigenpairs: lam ascending, X M-normalised columns -----------------------------------
        if method == "dense":
            k = max_modes  # one dense call: the cost is dominated by the reduction, not by k
            lam, X, mech, exhausted = _dense_pairs(K, M, R, n_mech, k, zero_dense)
            zero = zero_dense
        else:
            lam, X, mech, exhausted = _lanczos_pairs(solver, k, n_mech, tol, zero_lanczos)
            zero = zero_lanczos
        if lam.size and lam[0] <= zero:
            raise zero_mode_error(beam, info, M, R, float(lam[0]), X[:, 0], zero)
        X, lam, shares, labels = _classified(M, np.hstack([R, mech]), lam, X, info.groups, degeneracy_tol,
                                             exhausted)
        have = {f: labels.count(f) for f in counts}
        short = {f: (n, have[f]) for f, n in counts.items() if have[f] < n}
        lam_cover = (2 * math.pi * cover_hz) ** 2 if cover_hz else 0.0
        uncovered = lam.size == 0 or lam[-1] < lam_cover
        if (not short and not uncovered) or exhausted or k >= max_modes:
            return lam, X, shares, labels, short
        k_next = _next_mode_count(k, lam, labels, short) if short else k + 8
        if uncovered and lam.size:
            top = max(float(lam[-1]), 1e-300)
            n_q = int(np.sum(lam <= 0.25 * top))
            p = 0.5 if n_q == 0 else float(np.clip(math.log(lam.size / n_q) / math.log(4.0), 0.25, 0.5))
            k_next = max(k_next, int(math.ceil(1.1 * lam.size * (lam_cover / top) ** p)) + 4)
        k = min(max_modes, k_next)


def _dense_pairs(K, M, R, n_mech: int, k: int, zero: float):
    """Lowest ``k + 2`` elastic eigenpairs by ``scipy.linalg.eigh``; also the mechanism modes.

    Returns ``lam, X, mech, exhausted`` (``mech``: M-normalised part of the numerical zero space not spanned by
    the rigid modes; ``exhausted``: every eigenpair of the model was computed).
    """
    ndof = K.shape[0]
    n_zero = 6 + n_mech
    kk = min(ndof, n_zero + k + 2)
    lam, X = sla.eigh(K.toarray(), M.toarray(), subset_by_index=[0, kk - 1])
    if np.any(np.abs(lam[:n_zero]) > max(1e-6 * abs(lam[n_zero]), zero)):
        raise RuntimeError(f"rigid-body/mechanism eigenvalues not near zero: {lam[:n_zero]}")
    X0 = X[:, :n_zero]
    lam, X = lam[n_zero:], X[:, n_zero:]
    exhausted = kk == ndof
    mech = np.zeros((ndof, 0))
    if n_mech:  # part of the numerical zero space not spanned by the rigid modes
        MR = M @ R
        X0 = X0 - R @ np.linalg.solve(R.T @ MR, MR.T @ X0)
        g = X0.T @ (M @ X0)
        ev, U = np.linalg.eigh(0.5 * (g + g.T))
        mech = X0 @ (U[:, -n_mech:] / np.sqrt(ev[-n_mech:]))
    return lam, X, mech, exhausted


def _lanczos_pairs(solver: ShiftInvertBlockLanczos, k: int, n_mech: int, tol: float, zero: float):
    """Lowest converged eigenpairs (at least ``k + 2`` elastic ones unless the space is complete).

    Returns ``lam, X, mech, exhausted`` as :func:`_dense_pairs` does.
    """
    target = k + 2 + n_mech
    guess = min(solver.n_free, 3 * target + 12)  # ~3 Krylov vectors per converged mode
    while True:
        while solver.dim < guess and solver.expand():
            pass
        theta, Y, res = solver.ritz(target)
        conv = res <= tol
        nconv = conv.size if conv.all() else int(np.argmin(conv))
        if nconv >= target or solver.dim >= solver.n_free:
            break
        guess = min(solver.n_free, solver.dim + max(2 * solver.block, (target - nconv) * 2))
    lam, X = theta[:nconv], solver.vectors(Y[:, :nconv])
    exhausted = nconv >= solver.n_free
    mech = X[:, :n_mech]
    if n_mech and np.any(np.abs(lam[:n_mech]) > zero):
        raise RuntimeError(f"expected {n_mech} mechanism modes near zero, got {lam[:n_mech]}")
    return lam[n_mech:], X[:, n_mech:], mech, exhausted


def _classified(M, Z: np.ndarray, lam: np.ndarray, X: np.ndarray, dof_groups, degeneracy_tol: float,
                exhausted: bool):
    """Project ``X`` M-orthogonal to ``Z``, normalise, rotate degenerate groups, label by energy shares.

    A trailing degenerate group may be incomplete unless the spectrum is ``exhausted``: it is not rotated.
    Returns ``X, lam, shares, labels``.
    """
    # ---- exact M-orthogonality to the rigid (and mechanism) modes ------------------------------
    MZ = M @ Z
    X = X - Z @ np.linalg.solve(Z.T @ MZ, MZ.T @ X)
    X = X / np.sqrt(np.einsum("ij,ij->j", X, M @ X))
    # ---- degenerate groups; drop a trailing group that may be incomplete ---------------------
    grp = groups_by_frequency(lam, degeneracy_tol)
    if not exhausted and len(grp) > 1:
        grp = grp[:-1]
    X, lam = rotate_degenerate(M, lam, X, grp, dof_groups, 1e-6)
    shares = energy_shares(M, X, dof_groups)
    fam_idx = np.argmax(shares, axis=0)
    labels = [FAMILIES[i] for i in fam_idx]
    return X, lam, shares, labels


def _basis(beam, M, info, lam, X, shares, labels, counts, damping, keep) -> ModalBasis:
    """Selection, normalisation and :class:`Mode` records of the classified modes; checks rigid orthogonality."""
    if keep == "computed":
        kept = list(range(len(labels)))
    else:
        kept = []
        for f, n in counts.items():
            kept.extend([j for j, lab in enumerate(labels) if lab == f][:n])
        kept.sort()
    R = info.rigid_modes
    ndof = M.shape[0]
    nn = info.n_nodes
    vecs = np.empty((len(kept), ndof))
    modes = []
    index = dict.fromkeys(FAMILIES, 0)
    for r, j in enumerate(kept):
        fam = labels[j]
        v = X[:, j] * normalisation_factor(X[: 6 * nn, j].reshape(nn, 6), X[6 * nn:, j], fam)
        vecs[r] = v
        index[fam] += 1
        gm = float(v @ (M @ v))
        modes.append(Mode(
            family=fam,
            index=index[fam],
            omega=math.sqrt(max(lam[j], 0.0)),
            damping_ratio=float(damping.get(fam, 0.0)),
            generalized_mass=gm,
            energy_shares={g: float(shares[i, j]) for i, g in enumerate(FAMILIES)},
        ))
    # Final check of M-orthogonality to the rigid modes (relative).
    if vecs.size:
        MR = M @ R
        cross = np.abs(vecs @ MR)
        nrm = np.sqrt(np.einsum("ij,ij->j", R, MR))[None, :] * np.sqrt(np.einsum("ij,ij->j", vecs.T,
                                                                                M @ vecs.T))[:, None]
        if np.any(cross > 1e-10 * nrm):
            raise RuntimeError("elastic modes not M-orthogonal to the rigid modes")
    return ModalBasis(
        modes=tuple(modes),
        nodes=info.nodes,
        shapes=vecs[:, : 6 * nn].reshape(-1, nn, 6),
        booster_shapes=vecs[:, 6 * nn:].reshape(len(kept), info.n_boosters, 6),
        s_ref=beam.s_ref,
        booster_names=info.booster_names,
        booster_stations=info.booster_stations,
    )
