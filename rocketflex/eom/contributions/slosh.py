r"""Propellant slosh: the slosh particles of each tank's analog (docs/slosh.md) and their springs and dampers.

Position of slosh particle j (body frame B), riding on the elastic motion of its tank station (booster tanks on
their booster's rigid motion), with (sigma_y, sigma_z) its lateral coordinates:

    spring-mass:  p = c + A eta + (0, sigma_y, sigma_z)
    pendulum:     p = h + A eta + (-sqrt(L^2 - sigma_y^2 - sigma_z^2), sigma_y, sigma_z)    (h the hinge)

Kinetic energy 1/2 m |V_p|^2 with V_p = v + omega x p + dp/dq_e q_e_dot. Generalized forces on the slosh rows:
spring-mass -k sigma - c sigma_dot with k = (k/a) a, c = 2 zeta sqrt(k m); pendulum -c sigma_dot with
c = 2 zeta m sqrt(a / L) (no spring: its restoring force comes out of the kinetic energy, coupled with the
body's acceleration). a is the rigid specific force of the applied loads (module axial, clipped at 0), or
the fixed ``slosh_axial_accel`` of the conservative configuration, whose spring energy 1/2 k |sigma|^2 then
enters the potential energy.
"""

from __future__ import annotations

import casadi as ca

from rocketflex.eom.context import Context, Contribution
from rocketflex.eom.contributions.axial import axial_accel


def _kind(ctx: Context, name: str) -> str:
    return ctx.options.slosh_kinds[ctx.layout.slosh_tank(name)]


def slosh_masses(ctx: Context) -> list[tuple[object, object]]:
    """(mass, body-frame position) of every slosh particle, in layout order."""
    out = []
    sig = ctx.sig
    for j, name in enumerate(ctx.layout.slosh):
        key = f"slosh.{name}"
        sy, sz = sig[2 * j], sig[2 * j + 1]
        base = ctx.on_structure(key)
        if _kind(ctx, name) == "spring-mass":
            pos = base + ca.vertcat(0, sy, sz)
        else:
            length = ctx.P[key + ".L"][0]
            pos = base + ca.vertcat(-ca.sqrt(length**2 - sy**2 - sz**2), sy, sz)
        out.append((ctx.P[key + ".m"][0], pos))
    return out


def slosh(ctx: Context) -> Contribution:
    """Kinetic energy of the slosh particles, their springs and dampers (module docstring)."""
    T = 0
    for m_s, pos in ctx.once(slosh_masses):
        vel = ctx.point_velocity(pos)
        T += 0.5 * m_s * ca.dot(vel, vel)
    fixed = ctx.options.slosh_axial_accel
    a_slosh = ctx.once(axial_accel) if fixed is None else fixed
    a_pos = ca.fmax(a_slosh, 0) if fixed is None else a_slosh
    Q, V = ctx.zeros_q(), 0
    rows = ctx.layout.sl("slosh_dot").start
    for j, name in enumerate(ctx.layout.slosh):
        key = f"slosh.{name}"
        m_s, zeta = ctx.P[key + ".m"][0], ctx.P[key + ".zeta"][0]
        sig, sigd = ctx.sig[2 * j:2 * j + 2], ctx.sigd[2 * j:2 * j + 2]
        r = slice(rows + 2 * j, rows + 2 * j + 2)
        if _kind(ctx, name) == "spring-mass":
            k_s = ctx.P[key + ".k_per_a"][0] * a_pos
            c_s = 2 * zeta * ca.sqrt(k_s * m_s + 1e-12)
            Q[r] += -k_s * sig - c_s * sigd
            if fixed is not None:
                V += 0.5 * ctx.P[key + ".k_per_a"][0] * a_slosh * ca.dot(sig, sig)
        else:
            c_s = 2 * zeta * m_s * ca.sqrt(a_pos / ctx.P[key + ".L"][0] + 1e-12)
            Q[r] += -c_s * sigd
    return Contribution(T=T, V=V, Q=Q)
