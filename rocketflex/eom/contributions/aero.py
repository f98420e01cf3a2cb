r"""Aerodynamics: strip normal forces along the body and the axial force at the nose (docs/aero.md).

Strip j at p_j = c_j + A_j eta, with velocity V_j = v + omega x p_j + A_j eta_dot, air-relative
V_rel = V_j - w_b (w_b the wind in body axes) and its local axis e_j = e_x + (B_j eta) x e_x (elastic slope):

    F_j = -1/2 rho |V_rel| S_ref C_N_alpha,j(M) V_n,    V_n = V_rel - (V_rel . e_j) e_j / |e_j|^2,

so aerodynamic stiffness and damping (rigid and elastic) come out of the strip velocities, no separate term.
C_N_alpha,j is scaled by the datum ``cn_scale`` of p (dispersions). Generalized force of F_j: its force and
moment about the body origin on the rigid rows and A_j^T F_j on the modal rows. Axial force at the nose
(p = c_nose + A_nose eta): F_x = -1/2 rho |V| V_x S_ref C_A(M), V = v - w_b at the origin.

Loads for the outputs: the total, and the same loads without the elastic deformation (rigid strips at c_j, for
the elastic part), without the rotation and elastic velocities (for the aerodynamic damping) and without the
elastic velocities alone (for the damping caused by the elastic motion).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from rocketflex.casadi_tools import smooth_norm
from rocketflex.eom.context import Context, Contribution

V_EPS = 1e-2              # m/s, smoothing of |V| at zero airspeed
#: the strip-load variants summed for the outputs (module docstring)
_VARIANTS = ("full", "rigid", "static", "no_elastic_rate")


@dataclass(frozen=True)
class FlightCondition:
    v_rel: object             # air-relative velocity of the body origin, body axes [m/s]
    speed: object             # |v_rel| (smoothed) [m/s]
    mach: object


@dataclass(frozen=True)
class AxialForce:
    nose: object              # the nose point c_nose + A_nose eta
    force: object             # (F_x, 0, 0) [N]


def flight_condition(ctx: Context) -> FlightCondition:
    v_rel = ctx.v - ctx.env.wind_b
    speed = smooth_norm(v_rel, V_EPS)
    return FlightCondition(v_rel, speed, speed / ctx.env.a_snd)


def axial_force(ctx: Context) -> AxialForce:
    """The axial force at the nose (module docstring)."""
    n = ctx.n
    fc = ctx.once(flight_condition)
    nose = ctx.P["nose.c"].T + (ca.mtimes(ca.reshape(ctx.P["nose.A"], 3, n), ctx.eta) if n else 0)
    ca_coef = ctx.strips.axial.casadi(fc.mach)
    sref = ctx.strips.reference_area
    return AxialForce(nose, ca.vertcat(-0.5 * ctx.env.rho * fc.speed * fc.v_rel[0] * sref * ca_coef, 0, 0))


def _strips(ctx: Context):
    """Generalized force of the strip loads, their sums (force, moment about the origin) per variant and the
    force of each strip (station, point, force) of the full variant (read by the force-summation loads)."""
    n, L, P, v, om, wind_b = ctx.n, ctx.layout, ctx.P, ctx.v, ctx.om, ctx.env.wind_b
    strips = ctx.strips
    mach = ctx.once(flight_condition).mach
    cn = strips.table.casadi(mach) if len(strips.mach) > 1 else ca.DM(strips.cn_alpha[0])
    cn = cn * P["cn_scale"][0]           # a datum of p: dispersions scale the normal force without a rebuild
    ex = ca.DM([1, 0, 0])

    def strip_load(pj, vj, thj):
        vr = vj - wind_b
        axis = ex + ca.cross(thj, ex)
        vn = vr - ca.dot(vr, axis) / ca.dot(axis, axis) * axis
        return -0.5 * ctx.env.rho * smooth_norm(vr, V_EPS) * strips.reference_area * vn

    Q = ctx.zeros_q()
    sums = {k: [ca.SX.zeros(3), ca.SX.zeros(3)] for k in _VARIANTS}
    per_strip = []

    def add(variant, point, f):
        sums[variant][0] += f
        sums[variant][1] += ca.cross(point, f)

    for j in range(len(strips.stations)):
        cj = P["strip.c"][j, :].T
        if n:
            Aj = ca.reshape(P["strip.A"][j, :], 3, n)
            pj = cj + ca.mtimes(Aj, ctx.eta)
            vj = v + ca.cross(om, pj) + ca.mtimes(Aj, ctx.etad)
            thj = ca.mtimes(ca.reshape(P["strip.B"][j, :], 3, n), ctx.eta)
        else:
            pj, vj, thj = cj, v + ca.cross(om, cj), ca.DM.zeros(3)
        f = cn[j] * strip_load(pj, vj, thj)
        add("rigid", cj, cn[j] * strip_load(cj, v + ca.cross(om, cj), ca.DM.zeros(3)))
        add("static", pj, cn[j] * strip_load(pj, v, thj))
        add("no_elastic_rate", pj, cn[j] * strip_load(pj, v + ca.cross(om, pj), thj))
        Q[L.sl("v_b")] += f
        Q[L.sl("omega_b")] += ca.cross(pj, f)
        if n:
            Q[L.sl("eta_dot")] += ca.mtimes(Aj.T, f)
        add("full", pj, f)
        per_strip.append((float(strips.stations[j]), pj, f))
    return Q, sums, per_strip


def strip_forces(ctx: Context) -> list:
    """(station [m], point, force [N]) of every aerodynamic strip, body axes (module docstring)."""
    return ctx.once(_strips)[2]


def aero(ctx: Context) -> Contribution:
    """Strip and axial aerodynamic forces (module docstring), and their parts for the outputs."""
    Q, sums, _ = ctx.once(_strips)
    ax = ctx.once(axial_force)
    Q += ctx.generalized(ax.nose, ax.force)
    m_nose = ca.cross(ax.nose, ax.force)
    for variant, acc in sums.items():
        acc[0] += ax.force
        acc[1] += ca.cross(ctx.P["nose.c"].T, ax.force) if variant == "rigid" else m_nose
    (F, M), (F_r, M_r), (F_s, M_s), (F_n, M_n) = (sums[k] for k in _VARIANTS)
    return Contribution(Q=Q, loads={"aero": (F, M), "aero_elastic": (F - F_r, M - M_r),
                                    "aero_damping": (F - F_s, M - M_s), "aero_elastic_damping": (F - F_n, M - M_n)})
