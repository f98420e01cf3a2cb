"""The one numeric interpolant of tabulated data: piecewise linear in one variable, held beyond the ends.

Time histories (tank masses, gain schedules, trajectory columns) are tables with one row per abscissa;
:func:`interp_rows` interpolates all their columns at once. Its CasADi counterpart, for expressions in a
symbolic time, is :func:`rocketflex.casadi_tools.time_interpolant`; both clamp the same way.
"""

from __future__ import annotations

import numpy as np


def interp_rows(x, xp, table) -> np.ndarray:
    """Linear interpolation between the rows of ``table`` at ``x``, clamped to the first and last row.

    Parameters
    ----------
    x : float or array_like
        Where to interpolate. Outside ``[xp[0], xp[-1]]`` the end rows are returned (no extrapolation).
    xp : (n,) array_like
        Increasing abscissae (a repeated abscissa is a jump: the later row holds from it on).
    table : (n, ...) array_like
        One row per abscissa; any trailing shape.

    Returns
    -------
    ndarray of shape ``np.shape(x) + table.shape[1:]``
        Every entry is exactly ``np.interp(x, xp, column)`` of its column.
    """
    xp = np.asarray(xp, dtype=float)
    fp = np.asarray(table, dtype=float)
    if xp.ndim != 1 or xp.size == 0 or fp.ndim == 0 or fp.shape[0] != xp.size:
        raise ValueError(f"interp_rows: {xp.size} abscissae need a table of {xp.size} rows, got shape {fp.shape}")
    x = np.asarray(x, dtype=float)
    columns = fp.reshape(xp.size, -1)
    out = np.empty(x.shape + (columns.shape[1],))
    for j in range(columns.shape[1]):
        out[..., j] = np.interp(x, xp, columns[:, j])
    return out.reshape(x.shape + fp.shape[1:])
