r"""Assembly of the coupled rigid-elastic-slosh equations of motion from their contributions.

Derivation (docs/theory.md, docs/eom.md). The kinetic energy T(q_e, w) of every mass element is written in the
body frame as a CasADi expression of the elastic/slosh/gimbal coordinates q_e = (eta, sigma, delta) and of the
speeds w = (v, omega, eta_dot, sigma_dot, delta_dot); each contribution (package ``contributions``) adds its
part of T and its generalized forces Q. Lagrange's equations in quasi-coordinates (Meirovitch, *Methods of
Analytical Dynamics*, 1970, sec. 4.12) then give, with p = dT/dw,

    d/dt p_v + omega x p_v                      = F
    d/dt p_omega + v x p_v + omega x p_omega    = M
    d/dt p_e - dT/dq_e                          = Q_e     (modal and slosh rows)

where d/dt p = (dp/dw) dw/dt + (dp/dq_e) dq_e/dt at frozen mass properties (the frozen-mass approximation,
thrust as an external force). F, M, Q_e are the generalized forces of the applied loads through the partial
velocities of their points of application (Kane). The gimbal rows are replaced by the second-order actuators
(driven coordinates, module contributions.actuators). The residual is linear in the accelerations,
R = M(x) a - f(x, u, t); IDAS takes the accelerations as algebraic variables.

This formulation is exactly energy-conserving for any kinetic energy expression, including the small-angle
elastic kinematics used here (modal displacements linear in eta, section inertia fixed in the body frame).

Kinematics: r_L_dot = C_LB v, q_dot = 1/2 q (x) (0, omega) + k (1 - |q|^2) q (norm stabilisation, k = QUAT_GAIN),
q_e_dot = (eta_dot, sigma_dot, delta_dot), w_dot = a. Diagnostics: T, V, the linear momentum C_LB p_v and the
angular momentum about the launch origin C_LB p_omega + r_L x C_LB p_v (launch frame).
"""

from __future__ import annotations

import functools
import operator
from dataclasses import dataclass

import casadi as ca

from rocketflex.casadi_tools import function, quat_rate
from rocketflex.eom.context import Context
from rocketflex.eom.contributions.actuators import actuator_rows
from rocketflex.eom.contributions.aero import aero
from rocketflex.eom.contributions.engines import engines
from rocketflex.eom.contributions.gravity import gravity
from rocketflex.eom.contributions.outputs import outputs
from rocketflex.eom.contributions.slosh import slosh
from rocketflex.eom.contributions.structure import structure

QUAT_GAIN = 1.0           # 1/s, quaternion norm stabilisation


@dataclass(frozen=True)
class Equations:
    """The assembled expressions (module docstring)."""

    T: object                 # kinetic energy [J]
    V: object                 # potential energy [J]
    Q: object                 # generalized forces (n_w,)
    pw: object                # generalized momenta dT/dw
    loads: dict               # output source -> (force, moment about the body origin), body axes
    residual: object
    xdot: object
    momentum: tuple           # (H_L, P_L), launch frame


def _sum(terms):
    return functools.reduce(operator.add, terms)


def lagrange_rows(ctx: Context, T, Q):
    """Lagrange's equations in quasi-coordinates (module docstring) of the rigid, modal and slosh rows, and p."""
    L = ctx.layout
    sv, so = L.sl("v_b"), L.sl("omega_b")
    rows_e = slice(L.sl("eta_dot").start, L.sl("slosh_dot").stop)         # modal and slosh rows of w
    coords_e = slice(0, L.n_modes + L.n_slosh)                             # eta and sigma within q_e
    pw = ca.gradient(T, ctx.w)
    # d/dt (dT/dw) at frozen mass properties, as one forward directional derivative (linear in a)
    dpw = ca.jtimes(pw, ca.vertcat(ctx.w, ctx.qe), ca.vertcat(ctx.a, ctx.qed))
    dT = ca.gradient(T, ctx.qe) if ctx.qe.shape[0] else ca.SX(0, 1)
    R_v = dpw[sv] + ca.cross(ctx.om, pw[sv]) - Q[sv]
    R_w = dpw[so] + ca.cross(ctx.v, pw[sv]) + ca.cross(ctx.om, pw[so]) - Q[so]
    R_e = dpw[rows_e] - dT[coords_e] - Q[rows_e]
    return ca.vertcat(R_v, R_w, R_e), pw


def equations(ctx: Context) -> Equations:
    """Sum the contributions and form the residual, the kinematics and the momenta."""
    parts = [structure(ctx), engines(ctx), slosh(ctx), aero(ctx), gravity(ctx)]
    T = _sum(c.T for c in parts)
    Q = _sum(c.Q for c in parts if c.Q is not None)
    V = _sum(c.V for c in parts)
    rows, pw = lagrange_rows(ctx, T, Q)
    residual = ca.vertcat(rows, *actuator_rows(ctx))
    cbl = ctx.env.cbl
    xdot = ca.vertcat(ca.mtimes(cbl, ctx.v), quat_rate(ctx.q, ctx.om, QUAT_GAIN), ctx.qed, ctx.a)
    p_lin = ca.mtimes(cbl, pw[ctx.layout.sl("v_b")])
    h_ang = ca.mtimes(cbl, pw[ctx.layout.sl("omega_b")]) + ca.cross(ctx.r_l, p_lin)
    loads = functools.reduce(operator.or_, (c.loads for c in parts))
    return Equations(T, V, Q, pw, loads, residual, xdot, (h_ang, p_lin))


def model_functions(ctx: Context, params: ca.Function, frozen_p=None) -> dict:
    """The model's Functions and output names and units (the fields of rocketflex.eom.model.CoupledModel).

    SX Functions with the vehicle data p as an input (cheap to evaluate: no interpolation inside), and MX
    wrappers that evaluate p = params(t) once per call (``frozen_p``: the reference model's fixed data)."""
    eq = equations(ctx)
    outs = outputs(ctx, eq)
    t, x, a, u, p = ctx.t, ctx.x, ctx.a, ctx.u, ctx.p
    inputs = {"t": t, "x": x, "a": a, "u": u, "p": p}
    fns = {
        "residual": function("residual_p", inputs, {"R": eq.residual}),
        "xdot": function("xdot_p", inputs, {"xdot": eq.xdot}),
        "outputs": function("outputs_p", inputs, {"y": ca.vertcat(*[o[2] for o in outs])}),
        "energy": function("energy_p", {"t": t, "x": x, "u": u, "p": p},
                           {"T": eq.T, "V": eq.V, "H_L": eq.momentum[0], "P_L": eq.momentum[1]}),
    }
    tm, xm = ca.MX.sym("t"), ca.MX.sym("x", x.shape[0])
    am, um = ca.MX.sym("a", a.shape[0]), ca.MX.sym("u", u.shape[0])
    pm = ca.DM(frozen_p) if frozen_p is not None else params(tm)
    out = {"params": params}
    for name, fn in fns.items():
        out[name + "_p"] = fn
        args, names = ([tm, xm, um], ["t", "x", "u"]) if name == "energy" else ([tm, xm, am, um], ["t", "x", "a", "u"])
        out[name] = ca.Function(name, args, fn.call(args + [pm]), names, fn.name_out())
    out["output_names"] = tuple(o[0] for o in outs)
    out["output_units"] = tuple(o[1] for o in outs)
    return out
