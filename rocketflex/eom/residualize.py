r"""Modal truncation with static correction: elastic modes above a frequency residualised (docs/structure.md,
section "Residualised modes").

The full model's equations are split into the retained coordinates k (rigid body, retained modes, slosh,
gimbals) and the residualised modal coordinates r. For the r rows the inertia and damping of the residualised
modes are dropped (eta_r_dot = eta_r_ddot = 0) and so is the inertial coupling to the accelerations of the
retained coordinates (the r rows are evaluated at a = 0); what is left is the static equation

    S(eta_r; t, x_k, u) = R_r(t, x_k, eta_r, eta_r_dot = 0, a = 0, u) = 0,

the modal stiffness, the geometric stiffness, the aerodynamic, thrust and gravity loads and the centrifugal load of
the rigid rates on the residualised modes. It is solved symbolically by one Newton step from eta_r = 0 with the
exact Jacobian J = dS/deta_r (eta_r = -J^-1 S(0); exact where S is affine in eta_r, second order in eta_r
elsewhere), and the full model's residual, kinematics, outputs and energy are evaluated at the retained states with
eta_r substituted (eta_r_dot = 0, eta_r_ddot = 0). The coordinates of the result are those of the full model without
eta_r and eta_r_dot; its residual stays linear in the accelerations (eta_r does not depend on them), so
``mass_matrix``, the simulation and the linearisation use it unchanged. The static deflections are the extra outputs
``eta.<mode>``.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from rocketflex.casadi_tools import function
from rocketflex.eom.layout import Layout, eta_name


def mode_frequencies(model) -> np.ndarray:
    """Frequency [Hz] of every modal coordinate of a (full) model at every slice, (n_slices, n_modes): the
    Rayleigh quotient sqrt(K_ii / M_ii) / (2 pi) of the modal stiffness and the diagonal of the model's own mass
    matrix (structure, engines and slosh masses carried by the mode) at the nominal state of the slice time."""
    rows = model.layout.sl("eta_dot")
    out = np.zeros((len(model.times), rows.stop - rows.start))
    for k, (t, sl) in enumerate(zip(model.times, model.slices, strict=True)):
        x = model.initial_state(float(t))
        mass = np.array(model.mass_matrix(float(t), x, np.zeros(model.n_u), model.parameters_at(float(t)))[0])
        stiff = np.asarray(sl.arrays["K"], dtype=float).ravel()
        out[k] = np.sqrt(np.maximum(stiff, 0.0) / np.diag(mass)[rows]) / (2.0 * np.pi)
    return out


def residualised_modes(model, above_hz: float) -> tuple[str, ...]:
    """The modal coordinates of ``model`` whose frequency (:func:`mode_frequencies`) is above ``above_hz`` at every
    slice: quasi-static over the whole flight."""
    freqs = mode_frequencies(model)
    return tuple(m for j, m in enumerate(model.layout.modes) if freqs.shape[0] and np.min(freqs[:, j]) > above_hz)


def _indices(full: Layout, residual: tuple[str, ...]):
    """Positions of the retained states and accelerations in the full model's x and a, and those of eta_r."""
    names = full.states.names
    drop = {eta_name(m) for m in residual} | {eta_name(m, True) for m in residual}
    keep_x = [i for i, n in enumerate(names) if n not in drop]
    keep_a = [i for i, n in enumerate(full.speeds.names) if n not in drop]
    eta_x = [names.index(eta_name(m)) for m in residual]
    rows_r = [full.speeds.names.index(eta_name(m, True)) for m in residual]
    return keep_x, keep_a, eta_x, rows_r


def residualise(fns: dict, full: Layout, residual: tuple[str, ...]) -> tuple[dict, Layout]:
    """The SX Functions ``residual_p``, ``xdot_p``, ``outputs_p``, ``energy_p`` of the model with the modes
    ``residual`` residualised (module docstring), from those of the full model (``fns``, layout ``full``); the
    retained layout. The outputs are the full model's followed by ``eta.<mode>`` of each residualised mode."""
    keep_x, keep_a, eta_x, rows_r = _indices(full, residual)
    layout = Layout(tuple(m for m in full.modes if m not in residual), full.slosh, full.gimbals)
    nx, na = len(full.states), len(full.speeds)
    res = fns["residual_p"]
    t, u = ca.SX.sym("t"), ca.SX.sym("u", res.size1_in(3))
    p = ca.SX.sym("p", res.size1_in(4))
    xk, ak = ca.SX.sym("x", len(keep_x)), ca.SX.sym("a", len(keep_a))

    def full_x(eta_r):
        x = ca.SX.zeros(nx)
        x[keep_x] = xk
        x[eta_x] = eta_r                   # eta_r_dot stays zero
        return x

    a_full = ca.SX.zeros(na)
    a_full[keep_a] = ak
    e = ca.SX.sym("e", len(residual))
    static = res(t, full_x(e), ca.SX.zeros(na), u, p)[rows_r]             # S(eta_r), at a = 0
    loaded = res(t, full_x(e), a_full, u, p)[rows_r]                      # S + M_rk a_k: with the inertial loads
    zero = ca.DM.zeros(len(residual))
    s0, s0a, jac = ca.substitute([static, loaded, ca.jacobian(static, e)], [e], [zero])
    eta_r = -ca.solve(jac, s0)
    eta_y = -ca.solve(jac, s0a)            # the outputs: mode-acceleration load recovery (docs/structure.md)
    x = full_x(eta_r)
    args = {"t": t, "x": xk, "a": ak, "u": u, "p": p}
    out = {
        "residual_p": function("residual_p", args, {"R": res(t, x, a_full, u, p)[keep_a]}),
        "xdot_p": function("xdot_p", args, {"xdot": fns["xdot_p"](t, x, a_full, u, p)[keep_x]}),
        "outputs_p": function("outputs_p", args,
                              {"y": ca.vertcat(fns["outputs_p"](t, full_x(eta_y), a_full, u, p), eta_y)}),
    }
    en = fns["energy_p"].call([t, x, u, p])
    out["energy_p"] = function("energy_p", {"t": t, "x": xk, "u": u, "p": p},
                               dict(zip(fns["energy_p"].name_out(), en, strict=True)))
    return out, layout


def wrap(fns_p: dict, params: ca.Function, frozen_p=None) -> dict:
    """The MX wrappers ``name(t, x, a, u)`` (``energy(t, x, u)``) of the SX ``name_p`` Functions, with the data
    p = params(t) (or the reference model's fixed data ``frozen_p``), as rocketflex.eom.assemble.model_functions."""
    res = fns_p["residual_p"]
    tm, xm = ca.MX.sym("t"), ca.MX.sym("x", res.size1_in(1))
    am, um = ca.MX.sym("a", res.size1_in(2)), ca.MX.sym("u", res.size1_in(3))
    pm = ca.DM(frozen_p) if frozen_p is not None else params(tm)
    out = {}
    for key, fn in fns_p.items():
        name = key[:-2]
        out[key] = fn
        args, names = ([tm, xm, um], ["t", "x", "u"]) if name == "energy" else ([tm, xm, am, um], ["t", "x", "a", "u"])
        out[name] = ca.Function(name, args, fn.call(args + [pm]), names, fn.name_out())
    return out
