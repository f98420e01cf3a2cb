r"""Element matrices and interpolation of the core beam (docs/structure.md, sections 3 and 4).

Element ``e`` runs from ``s_e`` to ``s_{e+1}`` (length ``L``, ``xi = (s - s_e)/L``).  Bending (both planes) uses
cubic Hermite elements in ``s`` with DOFs ``(w_1, w'_1, w_2, w'_2)``, ``w' = dw/ds``
(:func:`hermite_element`)::

    K = EI/L^3 [[12, 6L, -12, 6L], [6L, 4L^2, -6L, 2L^2], [-12, -6L, 12, -6L], [6L, 2L^2, -6L, 4L^2]]
    M = m L/420 [[156, 22L, 54, -13L], [22L, 4L^2, 13L, -3L^2], [54, 13L, 156, -22L], [-13L, -3L^2, -22L, 4L^2]]
      + r/(30 L) [[36, 3L, -36, 3L], [3L, 4L^2, -3L, -L^2], [-36, -3L, 36, -3L], [3L, -L^2, -3L, 4L^2]]

(``m`` mass per length, ``r`` rotary inertia per length about a lateral axis).  The element DOFs map to the
nodal DOFs by ``w' = -th_z`` (x-y plane, ``w = u_y``) and ``w' = +th_y`` (x-z plane, ``w = u_z``).  Axial
(``u_x``, ``EA``, ``m``) and torsion (``th_x``, ``GJ``, polar inertia per length ``I_p``) use 2-node linear
elements with consistent mass (:func:`linear_element`): ``K = k/L [[1, -1], [-1, 1]]``,
``M = mu L/6 [[2, 1], [1, 2]]``.  Linear elements were kept (frequency error of axial mode ``n`` on a uniform
mesh of ``N`` elements is ``~ (n pi/N)^2/24``; 0.1 % on five modes needs ``N >= 115``, which the ~200-element
vehicle mesh satisfies; docs/structure.md, section 3).

:func:`shape_functions` gives the 6 x 12 interpolation matrix ``N(s)`` of the element containing ``s``, built
from the same functions ``H1 = 1 - 3 xi^2 + 2 xi^3``, ``H2 = L (xi - 2 xi^2 + xi^3)``, ``H3 = 3 xi^2 - 2 xi^3``,
``H4 = L (xi^3 - xi^2)``: Hermite for ``u_y``, ``u_z``, their derivatives for ``th_z = -du_y/ds`` and
``th_y = du_z/ds``, linear for ``u_x`` and ``th_x``; at a node it is the identity on that node's DOFs.  It
distributes off-node items in the assembly and interpolates mode shapes between nodes.
"""

from __future__ import annotations

import numpy as np

__all__ = ["hermite_element", "linear_element", "shape_functions"]


_KH = np.array([[12.0, 6, -12, 6], [6, 4, -6, 2], [-12, -6, 12, -6], [6, 2, -6, 4]])
_MH = np.array([[156.0, 22, 54, -13], [22, 4, 13, -3], [54, 13, 156, -22], [-13, -3, -22, 4]])
_RH = np.array([[36.0, 3, -36, 3], [3, 4, -3, -1], [-36, -3, 36, -3], [3, -1, -3, 4]])
_LIN_K = np.array([[1.0, -1], [-1, 1]])
_LIN_M = np.array([[2.0, 1], [1, 2]])


def hermite_element(length, ei, mass_per_length, rotary_per_length=0.0) -> tuple[np.ndarray, np.ndarray]:
    """Hermite beam element matrices in the local DOFs ``(w_1, w'_1, w_2, w'_2)``, ``w' = dw/ds``.

    Parameters
    ----------
    length, ei, mass_per_length, rotary_per_length : float or array_like
        Broadcastable element data.

    Returns
    -------
    K, M : ndarray
        Shape ``(..., 4, 4)``: stiffness and consistent mass (translational plus rotary inertia).
    """
    L = np.asarray(length, dtype=float)
    one = np.ones_like(L)
    S = np.stack([one, L, one, L], axis=-1)
    SS = S[..., :, None] * S[..., None, :]
    L = L[..., None, None]
    ei = np.asarray(ei, dtype=float)[..., None, None]
    m = np.asarray(mass_per_length, dtype=float)[..., None, None]
    r = np.asarray(rotary_per_length, dtype=float)[..., None, None]
    K = ei / L**3 * SS * _KH
    M = m * L / 420.0 * SS * _MH + r / (30.0 * L) * SS * _RH
    return K, M


def linear_element(length, stiffness, mu) -> tuple[np.ndarray, np.ndarray]:
    """Two-node linear element matrices (axial or torsion) in the local DOFs ``(v_1, v_2)``.

    Parameters
    ----------
    length, stiffness, mu : (n,) array_like
        Element lengths, stiffnesses (``EA`` or ``GJ``) and inertias per length (``m`` or ``I_p``).

    Returns
    -------
    K, M : ndarray
        Shape ``(n, 2, 2)``: ``K = k/L [[1, -1], [-1, 1]]`` and the consistent ``M = mu L/6 [[2, 1], [1, 2]]``.
    """
    return (stiffness / length)[:, None, None] * _LIN_K, (mu * length / 6.0)[:, None, None] * _LIN_M


def shape_functions(nodes: np.ndarray, stations) -> tuple[np.ndarray, np.ndarray]:
    r"""Element interpolation matrices of the beam at arbitrary stations.

    Parameters
    ----------
    nodes : (n,) array_like
        Node stations, strictly increasing.
    stations : float or array_like
        Stations at which to interpolate; must lie in ``[nodes[0], nodes[-1]]`` (a relative tolerance
        of ``1e-9`` of the span is accepted and clipped).

    Returns
    -------
    elem : (m,) ndarray of int
        Element index ``e`` containing each station (element ``e`` spans nodes ``e`` and ``e+1``).
    N : (m, 6, 12) ndarray
        ``[u_x, u_y, u_z, th_x, th_y, th_z](s) = N(s) @ q_e`` where ``q_e`` stacks the six components of
        node ``e`` and then node ``e+1``.

    Notes
    -----
    With ``L = s_{e+1} - s_e`` and ``xi = (s - s_e)/L`` the cubic Hermite functions are
    ``H1 = 1 - 3 xi^2 + 2 xi^3``, ``H2 = L (xi - 2 xi^2 + xi^3)``, ``H3 = 3 xi^2 - 2 xi^3``,
    ``H4 = L (xi^3 - xi^2)``; a lateral deflection ``w`` with nodal slope ``w' = dw/ds`` is
    ``w = H1 w_1 + H2 w'_1 + H3 w_2 + H4 w'_2``.  For ``u_y`` the slope is ``-th_z``, for ``u_z`` it is
    ``+th_y``; ``th_y = du_z/ds`` and ``th_z = -du_y/ds`` are the derivatives of the interpolant.
    """
    nodes = np.asarray(nodes, dtype=float)
    s = np.atleast_1d(np.asarray(stations, dtype=float))
    if s.ndim != 1:
        raise ValueError("stations must be a scalar or a 1-D array")
    if not np.all(np.isfinite(s)):
        raise ValueError("stations must be finite")
    tol = 1e-9 * (nodes[-1] - nodes[0])
    bad = (s < nodes[0] - tol) | (s > nodes[-1] + tol)
    if np.any(bad):
        raise ValueError(
            f"station(s) {s[bad][:5].tolist()} outside the beam [{nodes[0]:g}, {nodes[-1]:g}] m"
        )
    e = np.clip(np.searchsorted(nodes, s, side="right") - 1, 0, nodes.size - 2)
    L = nodes[e + 1] - nodes[e]
    xi = np.clip((s - nodes[e]) / L, 0.0, 1.0)
    xi2, xi3 = xi * xi, xi * xi * xi
    h1 = 1.0 - 3.0 * xi2 + 2.0 * xi3
    h2 = L * (xi - 2.0 * xi2 + xi3)
    h3 = 3.0 * xi2 - 2.0 * xi3
    h4 = L * (xi3 - xi2)
    d1 = (6.0 * xi2 - 6.0 * xi) / L
    d2 = 1.0 - 4.0 * xi + 3.0 * xi2
    d3 = (6.0 * xi - 6.0 * xi2) / L
    d4 = 3.0 * xi2 - 2.0 * xi
    N = np.zeros((s.size, 6, 12))
    N[:, 0, 0], N[:, 0, 6] = 1.0 - xi, xi  # u_x
    N[:, 1, 1], N[:, 1, 5], N[:, 1, 7], N[:, 1, 11] = h1, -h2, h3, -h4  # u_y (slope -th_z)
    N[:, 2, 2], N[:, 2, 4], N[:, 2, 8], N[:, 2, 10] = h1, h2, h3, h4  # u_z (slope +th_y)
    N[:, 3, 3], N[:, 3, 9] = 1.0 - xi, xi  # th_x
    N[:, 4, 2], N[:, 4, 4], N[:, 4, 8], N[:, 4, 10] = d1, d2, d3, d4  # th_y = du_z/ds
    N[:, 5, 1], N[:, 5, 5], N[:, 5, 7], N[:, 5, 11] = -d1, d2, -d3, d4  # th_z = -du_y/ds
    return e, N
