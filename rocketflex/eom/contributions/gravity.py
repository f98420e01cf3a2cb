r"""Gravity on every mass element, and the gravity potential.

The launch-frame gravity g_L = (-g0, 0, 0) (x_L up; zero for ``flight.gravity = false``) is rotated into the
body, g_b = C_LB g_L. Its generalized force on a point mass m at p(q_e) is (dV_p/dw)^T m g_b (Kane). On the
structure particles the sum over particles reduces to the invariants: (m g_b, S x g_b, Seta^T g_b) on the
(v, omega, eta_dot) rows with S = S0 + Seta eta; the reference model sums particle by particle. Gimballed engines
and slosh particles are point masses at their CG (modules engines, slosh).

Potential V = -m_total g_L . (r_L + C_BL r_cg) with r_cg the body-frame centre of mass of every element; the
output source "gravity" is (m_total g_b, r_cg x m_total g_b) about the body origin.
"""

from __future__ import annotations

import casadi as ca

from rocketflex.eom.context import Context, Contribution
from rocketflex.eom.contributions.engines import engine_masses
from rocketflex.eom.contributions.slosh import slosh_masses
from rocketflex.eom.contributions.structure import first_moment


def center_of_mass(ctx: Context):
    """Body-frame centre of mass of the vehicle (structure, gimballed engines, slosh particles) [m]."""
    moment = ctx.once(first_moment)
    for m_i, pos in ctx.once(engine_masses) + ctx.once(slosh_masses):
        moment = moment + m_i * pos
    return moment / ctx.P["m_total"][0]


def gravity(ctx: Context) -> Contribution:
    """Gravity forces and potential (module docstring)."""
    env, P, L, n = ctx.env, ctx.P, ctx.layout, ctx.n
    g_b = env.g_b
    Q = ctx.zeros_q()
    for m_i, pos in ctx.once(engine_masses) + ctx.once(slosh_masses):
        Q += ctx.generalized(pos, m_i * g_b)
    if ctx.particles is None:
        Q[L.sl("v_b")] += P["m"][0] * g_b
        Q[L.sl("omega_b")] += ca.cross(ctx.once(first_moment), g_b)
        if n:
            Q[L.sl("eta_dot")] += ca.mtimes(P["Seta"].T, g_b)
    else:
        parts = ctx.particles
        for i in range(len(parts.mass)):
            p_i = ca.DM(parts.c[i]) + (ca.mtimes(ca.DM(parts.A[i]), ctx.eta) if n else 0)
            Q += ctx.generalized(p_i, parts.mass[i] * g_b)
    m_total = P["m_total"][0]
    r_cg = ctx.once(center_of_mass)
    V = -m_total * ca.dot(env.g_l, ctx.r_l + ca.mtimes(env.cbl, r_cg))
    return Contribution(V=V, Q=Q, loads={"gravity": (m_total * g_b, ca.cross(r_cg, m_total * g_b))})
