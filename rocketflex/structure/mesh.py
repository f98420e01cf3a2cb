"""Meshing of the core beam: nodes at item stations, subdivision of long elements, node merging.

:func:`refine_nodes` inserts stations into a node set (the original nodes are kept exactly) and splits elements
longer than ``max_length``.  A station closer than ``merge_tol`` to an existing node, or to an earlier inserted
station, is not made a node: the two become one.  Nothing is moved by a merge: an item at a dropped station
keeps its exact station and reaches the nodes through the element shape functions
(:func:`rocketflex.structure.elements.shape_functions`), which reproduce rigid motions exactly.
:func:`refine_beam` makes every point-mass and attachment station a node, each new element inheriting the
properties of the element that contains it.  The vehicle mesh merges at :data:`MERGE_FRACTION` of its nominal
element length; the reason for 1/20 is measured in docs/structure.md, section 2 ("Node merging").
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import replace

import numpy as np

from .model import ELEMENT_FIELDS, BeamFE

__all__ = ["MERGE_FRACTION", "refine_nodes", "refine_beam"]


#: Stations of a vehicle closer than this fraction of its nominal element length (``length / beam_elements``)
#: become one node (:func:`rocketflex.structure.build.beam_model`).  The reason for 1/20 (docs/structure.md,
#: section 2): an element of length ``L`` scales the stiffness matrix as ``1/L^3``, so the dense solver's
#: rounding of the low eigenvalues grows as ``(h/L)^3``; at ``L = h/20`` it stays at its uniform-mesh level
#: (measured 9e-8 relative) while merging moves no mass and changed no frequency by more than 2e-5.
MERGE_FRACTION = 0.05


def refine_nodes(nodes, extra_stations: Iterable[float] = (), max_length: float | None = None,
                 merge_tol: float | None = None) -> np.ndarray:
    """Insert stations into a node set and subdivide long elements.

    Parameters
    ----------
    nodes : array_like
        Existing stations (strictly increasing); all are kept exactly.
    extra_stations : iterable of float
        Stations to insert (within ``[nodes[0], nodes[-1]]``), in order of priority: a station closer than
        ``merge_tol`` to an existing node or to an earlier inserted station is not inserted (the two become
        one node; items at the dropped station are then distributed by the element shape functions, see
        :func:`rocketflex.structure.assembly.assemble`).
    max_length : float, optional
        Each resulting interval longer than this is split into equal parts.
    merge_tol : float, optional
        Default ``1e-9`` of the span (exact duplicates only).  :func:`rocketflex.structure.build.beam_model`
        passes :data:`MERGE_FRACTION` of the nominal element length (docs/structure.md, section 2).

    Returns
    -------
    ndarray
        New strictly increasing stations; no two inserted stations, and no inserted station and an
        existing node, are closer than ``merge_tol`` (subdivision gives intervals of at least
        ``max_length / 2`` or the interval length).
    """
    nodes = np.asarray(nodes, dtype=float)
    if nodes.ndim != 1 or nodes.size < 2 or np.any(np.diff(nodes) <= 0):
        raise ValueError("nodes must be strictly increasing with at least 2 entries")
    span = nodes[-1] - nodes[0]
    tol = 1e-9 * span if merge_tol is None else float(merge_tol)
    if not (math.isfinite(tol) and tol >= 0):
        raise ValueError(f"merge_tol must be finite and >= 0, got {merge_tol!r}")
    extra = np.asarray(list(extra_stations), dtype=float)
    if extra.size and (np.any(extra < nodes[0] - tol) or np.any(extra > nodes[-1] + tol)):
        raise ValueError(f"extra stations outside [{nodes[0]}, {nodes[-1]}]")
    out = nodes.copy()
    for s in extra:
        if np.min(np.abs(out - s)) > tol:
            out = np.insert(out, np.searchsorted(out, s), s)
    if max_length is not None:
        if max_length <= 0:
            raise ValueError("max_length must be positive")
        pieces = [out[:1]]
        for a, b in zip(out[:-1], out[1:], strict=True):
            n = max(1, math.ceil((b - a) / max_length - 1e-12))
            pieces.append(np.linspace(a, b, n + 1)[1:])
        out = np.concatenate(pieces)
    return out


def refine_beam(beam: BeamFE, extra_stations: Iterable[float] = (), max_length: float | None = None,
                merge_tol: float | None = None) -> BeamFE:
    """Copy of ``beam`` with nodes at every point-mass and attachment station (plus ``extra_stations``).

    Element properties are inherited from the original element containing each new element, so the
    piecewise-constant property distribution is unchanged.

    Parameters
    ----------
    beam : BeamFE
    extra_stations : iterable of float
        Further stations to make nodes (e.g. sensor or force stations).
    max_length : float, optional
        Maximum element length.
    merge_tol : float, optional
        Stations closer than this to a node are not made nodes (see :func:`refine_nodes`).

    Returns
    -------
    BeamFE
    """
    st = list(beam.item_stations) + [float(s) for s in extra_stations]
    nodes = refine_nodes(beam.nodes, st, max_length, merge_tol)
    mid = 0.5 * (nodes[1:] + nodes[:-1])
    src = np.clip(np.searchsorted(beam.nodes, mid) - 1, 0, beam.nodes.size - 2)
    kw = {name: getattr(beam, name)[src] for name in ELEMENT_FIELDS}
    return replace(beam, nodes=nodes, **kw)
