r"""The structure: kinetic energy of its particles, modal stiffness and damping, geometric stiffness.

Structure particles i (module rocketflex.eom.data: Gauss points of the beam, point masses, fixed liquid,
locked engines, boosters) sit at p_i = c_i + A_i eta in the body frame B, move with
V_i = v + omega x p_i + A_i eta_dot, and their sections turn with omega + B_i eta_dot (inertia J_i fixed in B):

    T = sum_i 1/2 m_i |V_i|^2 + 1/2 (omega + B_i eta_dot)^T J_i (omega + B_i eta_dot).

The production model evaluates T from the inertia invariants of the particles (m, S0, Seta, P0, C1, Q, Jr, Hr,
Mr; docs/eom.md), at a cost of O(n_modes^2); the reference model sums particle by particle (tests).

Generalized forces on the modal rows: -(K + K_G) eta - D eta_dot, with the modal stiffness K and damping D of
the finite-element modes and the geometric stiffness of the quasi-static axial load (docs/decisions.md)

    K_G = -(a_x Kg_m - F_ax Kg_1 - sum_e T_e Kg_e),

a_x the rigid specific force of the applied loads (module axial), F_ax the axial aerodynamic force (negative for
drag), T_e the thrust of engine e. Potential energy 1/2 eta^T K eta (the elastic part of the energy diagnostic).
"""

from __future__ import annotations

import casadi as ca

from rocketflex.eom.context import Context, Contribution
from rocketflex.eom.contributions.aero import axial_force
from rocketflex.eom.contributions.axial import axial_accel
from rocketflex.eom.contributions.engines import thrust
from rocketflex.eom.data import Particles


def kinetic_structure_invariants(P: dict, n: int, v, om, eta, etad):
    """Kinetic energy of the structure particles from their inertia invariants (module data.py)."""
    m = P["m"][0]
    S = P["S0"] + (ca.mtimes(P["Seta"], eta) if n else 0)
    T = 0.5 * m * ca.dot(v, v) + ca.dot(v, ca.cross(om, S))
    Pm = P["P0"]
    if n:
        P1 = ca.reshape(ca.mtimes(P["C1"], eta), 3, 3)
        Q = P["Q"]
        P2 = ca.SX(3, 3)
        cross_q = [[None] * 3 for _ in range(3)]
        for a_ in range(3):
            for b_ in range(3):
                Qab = Q[a_ * n:(a_ + 1) * n, b_ * n:(b_ + 1) * n]
                P2[a_, b_] = ca.mtimes([eta.T, Qab, eta])
                cross_q[a_][b_] = ca.mtimes([eta.T, Qab, etad])
        Pm = Pm + P1 + P1.T + P2
        C1e = ca.reshape(ca.mtimes(P["C1"], etad), 3, 3)      # sum m c_a (A etad)_b
        # sum m p x pdot, with p = c + A eta, pdot = A etad
        Pc = [[C1e[a_, b_] + cross_q[a_][b_] for b_ in range(3)] for a_ in range(3)]
        hcross = ca.vertcat(Pc[1][2] - Pc[2][1], Pc[2][0] - Pc[0][2], Pc[0][1] - Pc[1][0])
        Mtt = sum(Q[a_ * n:(a_ + 1) * n, a_ * n:(a_ + 1) * n] for a_ in range(3))
        T += ca.dot(v, ca.mtimes(P["Seta"], etad)) + ca.dot(om, hcross) + 0.5 * ca.mtimes([etad.T, Mtt, etad])
        T += ca.dot(om, ca.mtimes(P["Hr"], etad)) + 0.5 * ca.mtimes([etad.T, P["Mr"], etad])
    J = ca.trace(Pm) * ca.SX.eye(3) - Pm
    T += 0.5 * ca.mtimes([om.T, J + P["Jr"], om])
    return T


def kinetic_structure_particles(parts: Particles, v, om, eta, etad):
    """Reference: the same kinetic energy summed particle by particle (cost grows with the nodes)."""
    T = 0
    n = parts.A.shape[2]
    for i in range(len(parts.mass)):
        A = ca.DM(parts.A[i]) if n else None
        B = ca.DM(parts.B[i]) if n else None
        p = ca.DM(parts.c[i]) + (ca.mtimes(A, eta) if n else 0)
        vel = v + ca.cross(om, p) + (ca.mtimes(A, etad) if n else 0)
        wi = om + (ca.mtimes(B, etad) if n else 0)
        T += 0.5 * parts.mass[i] * ca.dot(vel, vel) + 0.5 * ca.mtimes([wi.T, ca.DM(parts.J[i]), wi])
    return T


def first_moment(ctx: Context):
    """sum_i m_i p_i = S0 + Seta eta of the structure particles (body frame) [kg m]."""
    P = ctx.P
    return P["S0"] + (ca.mtimes(P["Seta"], ctx.eta) if ctx.n else 0)


def structure(ctx: Context) -> Contribution:
    """Kinetic energy of the structure, its elastic and geometric stiffness and damping, elastic energy."""
    P, n = ctx.P, ctx.n
    if ctx.particles is None:
        T = kinetic_structure_invariants(P, n, ctx.v, ctx.om, ctx.eta, ctx.etad)
    else:
        T = kinetic_structure_particles(ctx.particles, ctx.v, ctx.om, ctx.eta, ctx.etad)
    Q = ctx.zeros_q()
    V = 0
    if n:
        a_x, f_axial = ctx.once(axial_accel), ctx.once(axial_force).force
        kg = a_x * P["Kg_m"] - f_axial[0] * P["Kg_1"]
        for e in ctx.vehicle.engines:
            kg -= ctx.once(thrust).magnitude[e.name] * P[f"Kg_e.{e.name}"]
        K = ca.diag(P["K"]) - kg
        Q[ctx.layout.sl("eta_dot")] += -ca.mtimes(K, ctx.eta) - P["Dm"] * ctx.etad
        V = 0.5 * ca.dot(P["K"] * ctx.eta, ctx.eta)
    return Contribution(T=T, V=V, Q=Q)
