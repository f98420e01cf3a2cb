r"""Modes of a sequence of time slices on one mesh, solved, tracked and refined where modes veer.

:func:`free_free_slices` solves slice 0 for the requested modes, every later slice for a candidate pool
covering ``cover_margin`` times the previous slice's highest tracked frequency, tracks with
:func:`rocketflex.structure.tracking.track_modes` (by default across families), and with ``beam_at`` bisects
every interval whose smallest MAC is below ``mac_min`` (docs/structure.md, section 10).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping, Sequence

import numpy as np

from .basis import ModalBasis
from .families import family_counts
from .freefree import free_free_modes, limit_blas_threads
from .model import BeamFE
from .tracking import ModalSlices, track_modes

__all__ = ["free_free_slices"]


def free_free_slices(
    times,
    beams: Sequence[BeamFE],
    n_per_family: int | Mapping[str, int] = 6,
    damping: Mapping[str, float] | None = None,
    *,
    within_family: bool = False,
    cover_margin: float = 1.15,
    beam_at: Callable[[float], BeamFE] | None = None,
    mac_min: float = 0.9,
    max_depth: int = 3,
    **kwargs,
) -> ModalSlices:
    """Modes of a sequence of time slices (same mesh), tracked into :class:`ModalSlices`.

    Slice 0 keeps the requested modes; every later slice is solved with ``keep='computed'`` and
    ``cover_hz = cover_margin * f_max(previous)`` (all modes the solver found, at least up to that frequency)
    and :func:`track_modes` picks, for each mode of the previous slice, its max-MAC continuation from
    that pool.  With ``within_family=False`` (default) a mode may change its energy-share label between
    slices (modes exchange character, e.g. a booster-roll mode becoming torsion-dominated as the boosters
    empty) and keeps its identity family from slice 0.

    If ``beam_at`` is given, an interval whose smallest MAC is below ``mac_min`` is bisected (the model at
    the midpoint time is built with ``beam_at``) up to ``max_depth`` times, so that rapidly changing modes
    (veering) are followed through intermediate slices; the inserted slices are part of the result.  A
    :class:`RuntimeWarning` is issued if any MAC is below 0.5 in the end.

    Parameters
    ----------
    times : array_like
        Strictly increasing slice times.
    beams : sequence of BeamFE
        One model per slice, all on the same nodes.
    n_per_family, damping
        As for :func:`free_free_modes` (applied to slice 0).
    within_family : bool
        Restrict the assignment to the energy-share families.
    cover_margin : float
        Each later slice computes at least all modes up to ``cover_margin`` times the highest tracked
        frequency of the previous slice (the candidate pool).
    beam_at : callable, optional
        ``beam_at(t) -> BeamFE`` on the same nodes, for adaptive refinement.
    mac_min : float
        Refinement threshold.
    max_depth : int
        Maximum number of bisections of one interval.
    **kwargs
        Passed to :func:`free_free_modes` (not ``keep``).

    Returns
    -------
    ModalSlices
    """
    beams = list(beams)
    times = np.asarray(times, dtype=float)
    if len(beams) != times.size:
        raise ValueError("one beam per time is required")
    kwargs.pop("keep", None)
    kwargs.pop("n_modes_hint", None)
    kwargs.pop("cover_hz", None)
    counts = family_counts(n_per_family, bool(beams[0].boosters))
    with limit_blas_threads(kwargs.get("blas_threads", 1)):
        return _Slicer(n_per_family, damping, counts, within_family, cover_margin, beam_at, mac_min, max_depth,
                       kwargs).run(times, beams)


class _Slicer:
    def __init__(self, n_per_family, damping, counts, within_family, cover_margin, beam_at, mac_min, max_depth,
                 kwargs):
        self.npf, self.damping, self.counts = n_per_family, damping, counts
        self.within_family, self.cover_margin = within_family, cover_margin
        self.beam_at, self.mac_min, self.max_depth, self.kwargs = beam_at, mac_min, max_depth, kwargs
        self.hint = 0

    def needed(self, basis: ModalBasis) -> int:
        # position (in frequency order) of the highest requested mode: the size the solver must reach
        pos = [basis.family(f)[min(n, len(basis.family(f))) - 1] for f, n in self.counts.items()
               if n and basis.family(f)]
        return max(pos, default=0) + 1

    def step(self, prev: ModalBasis, beam: BeamFE) -> tuple[ModalBasis, np.ndarray]:
        # the pool covers the previous slice's highest tracked frequency with a margin, so that every
        # tracked mode's continuation is computed even if energy labels change
        cover = self.cover_margin * prev.frequencies_hz().max()
        pool = free_free_modes(beam, self.npf, self.damping, keep="computed", n_modes_hint=self.hint,
                               cover_hz=cover, **self.kwargs)
        pair, m = track_modes([prev, pool], within_family=self.within_family, blas_threads=None)
        cover_next = self.cover_margin * pair[1].frequencies_hz().max()
        self.hint = max(self.needed(pool), int(np.sum(pool.frequencies_hz() <= cover_next)) + 4)
        return pair[1], m[1]

    def interval(self, t0: float, prev: ModalBasis, t1: float, beam: BeamFE, depth: int) -> list:
        cur, m = self.step(prev, beam)
        if self.beam_at is None or m.min() >= self.mac_min or depth >= self.max_depth:
            return [(t1, cur, m)]
        tm = 0.5 * (t0 + t1)
        left = self.interval(t0, prev, tm, self.beam_at(tm), depth + 1)
        right = self.interval(tm, left[-1][1], t1, beam, depth + 1)
        return left + right

    def run(self, times: np.ndarray, beams: list[BeamFE]) -> ModalSlices:
        first = free_free_modes(beams[0], self.npf, self.damping, keep="computed", **self.kwargs)
        self.hint = self.needed(first)
        out = [(float(times[0]), first.select(self.counts), np.ones(first.select(self.counts).n_modes))]
        for k in range(1, times.size):
            out += self.interval(out[-1][0], out[-1][1], float(times[k]), beams[k], 0)
        ts = np.array([o[0] for o in out])
        macs = np.stack([o[2] for o in out])
        bases = tuple(o[1] for o in out)
        if macs.min() < 0.5:
            k, j = np.unravel_index(int(np.argmin(macs)), macs.shape)
            warnings.warn(f"free_free_slices: mode {bases[k].modes[j].label} has MAC {macs[k, j]:.3f} with its "
                          f"predecessor at t = {ts[k]:g}; slices may be too far apart (see beam_at)",
                          RuntimeWarning, stacklevel=3)
        return ModalSlices(ts, bases, macs)
