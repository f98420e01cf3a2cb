"""LQR state feedback on a :class:`LinearModel` (full state or a named subset such as the pitch plane).

    u = -K z,   minimising  J = int z' Q z + u' R u dt   (``control.lqr``),

on the states ``states`` (default: all) and the inputs ``inputs`` (default: ``delta_cmd.pitch``). A subset is a
truncation of the coupled model (the other states' coupling is dropped); :func:`apply_gain` closes a subset
gain around the full model to check it there.
"""

from __future__ import annotations

import control
import numpy as np

from rocketflex.analysis.linearize import LinearModel
from rocketflex.analysis.stability import plane_of
from rocketflex.errors import VehicleError


def pitch_plane_states(lm: LinearModel) -> tuple[str, ...]:
    """States of the pitch (x-y) plane: phi.z, omega_b.z, v_b.y, bend_y, slosh *.y, gimbal pitch and rates.

    Parameters
    ----------
    lm : LinearModel
        The linear model.

    Returns
    -------
    tuple of str
        The states whose plane (:func:`rocketflex.analysis.labels.plane_of`) is ``y``, in the model's order.
    """
    return tuple(s for s in lm.states if plane_of(s) == "y")


def state_weights(lm: LinearModel, weights: dict, states=None) -> np.ndarray:
    """The LQR state weight Q on ``states`` from weights by signal name.

    A state name sets its diagonal entry; an output name adds w C_i' C_i restricted to ``states`` (e.g.
    ``alpha`` or ``load.Mz.10``).

    Parameters
    ----------
    lm : LinearModel
        The linear model.
    weights : dict of str to float
        ``{state or output name: weight}``, in the inverse squared unit of the signal.
    states : sequence of str, optional
        The state subset Q is on (default all states of ``lm``).

    Returns
    -------
    ndarray
        Symmetric ``(len(states), len(states))`` weight matrix.

    Raises
    ------
    VehicleError
        For a name that is neither a state of the subset nor an output of ``lm``.
    """
    states = tuple(lm.states) if states is None else tuple(states)
    idx = [lm.states.index(s) for s in states]
    Q = np.zeros((len(states), len(states)))
    for name, w in weights.items():
        if name in states:
            k = states.index(name)
            Q[k, k] += w
        elif name in lm.outputs:
            c = lm.C[lm.outputs.index(name), idx]
            Q += w * np.outer(c, c)
        else:
            raise VehicleError("weights", name, "a state of the subset or an output of the linear model")
    return Q


def _subset(lm: LinearModel, states, inputs):
    try:
        si = [lm.states.index(s) for s in states]
        ui = [lm.inputs.index(u) for u in inputs]
    except ValueError as exc:
        raise VehicleError("states/inputs", str(exc), "names of the linear model") from exc
    return lm.A[np.ix_(si, si)], lm.B[np.ix_(si, ui)], si, ui


def lqr_design(lm: LinearModel, Q, R, *, states=None, inputs=("delta_cmd.pitch",)):
    """(K, closed-loop poles of A - B K) on the subset; Q a matrix or a {signal name: weight} dict.

    Parameters
    ----------
    lm : LinearModel
        The linear model.
    Q : array_like or dict of str to float
        State weight on the subset: a matrix, or weights by signal name (:func:`state_weights`: a state's
        diagonal entry, or an output's ``w C_i' C_i``), in the inverse squared unit of the signal.
    R : array_like or float
        Input weight [1/rad^2 for gimbal commands].
    states : sequence of str, optional
        The state subset (e.g. :func:`pitch_plane_states`); default all states.
    inputs : sequence of str
        The inputs fed back.

    Returns
    -------
    K : ndarray
        Gain of ``u = -K z`` on the subset, shape ``(len(inputs), len(states))`` [input unit per state unit].
    poles : ndarray
        Closed-loop eigenvalues of the subset ``A - B K`` [1/s].

    Raises
    ------
    VehicleError
        For a state, input or weight name the linear model does not have.
    """
    states = tuple(lm.states) if states is None else tuple(states)
    A, B, _, _ = _subset(lm, states, inputs)
    Q = state_weights(lm, Q, states) if isinstance(Q, dict) else np.atleast_2d(np.asarray(Q, dtype=float))
    R = np.atleast_2d(np.asarray(R, dtype=float))
    K, _, poles = control.lqr(A, B, Q, R)
    return np.asarray(K), np.asarray(poles)


def apply_gain(lm: LinearModel, K, states, inputs=("delta_cmd.pitch",)) -> np.ndarray:
    """Closed-loop A of the full model under u = -K z_subset (other inputs open)."""
    _, _, si, ui = _subset(lm, states, inputs)
    Kf = np.zeros((len(ui), lm.A.shape[0]))
    Kf[:, si] = K
    return lm.A - lm.B[:, ui] @ Kf
