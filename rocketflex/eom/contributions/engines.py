r"""Engines: the gimballed engine bodies and the thrust of every engine.

Gimballed engine (a body hinged at its gimbal, riding on the elastic motion of its station): gimbal point
g = c_g + A_g eta; engine axis d = (I + [B_g eta x]) d0, d0 = R_z(-delta_p) R_y(-delta_y) e_x (+pitch gives a
moment about +z_b, +yaw about +y_b, docs/conventions.md); CG at g - l d (l the gimbal-to-CG arm); angular
velocity omega + B_g eta_dot + omega_delta, omega_delta = (0, 0, -delta_p_dot) + R_z (0, -delta_y_dot, 0);
inertia about its CG (I_gimbal - m l^2) (I - d0 d0^T). Kinetic energy 1/2 m |V_cg|^2 + 1/2 omega_e^T I omega_e.

Thrust of engine e: (T_vac - p_amb A_exit) f(t) along its axis (gimballed: d; fixed: the elastically rotated
body axis (I + [B_t eta x]) e_x) at its gimbal or thrust point (booster engines on their booster), with f(t)
ramping over TAIL_OFF at ignition (if after lift-off) and at cutoff. Its generalized force is
(dV_P/dw)^T F (Kane). Thrust is an external force (frozen-mass approximation, docs/eom.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from rocketflex.eom.context import Context, Contribution

TAIL_OFF = 0.5            # s, linear thrust tail-off centred on each cutoff time


@dataclass(frozen=True)
class GimbalBody:
    """A gimballed engine's geometry in the body frame (module docstring)."""

    mass: float
    gimbal: object            # gimbal point g
    axis0: object             # engine axis before the elastic rotation, d0
    axis: object              # engine axis d
    cg: object                # CG g - l d
    omega: object             # angular velocity omega_e
    inertia: object           # about its CG


@dataclass(frozen=True)
class Thrust:
    """Thrust of every engine: magnitude [N], point and axis, totals in body axes and generalized force."""

    magnitude: dict           # engine name -> |F|
    vectors: dict             # engine name -> (point, axis)
    force: object             # sum of the thrust forces [N]
    moment: object            # their moment about the body origin [N m]
    Q: object                 # generalized force (n_w,)


def gimbal_rotation(dp, dy):
    """Engine axis rotation R = Rz(-delta_pitch) Ry(-delta_yaw): +pitch -> +moment about z_b, +yaw about y_b."""
    cz, sz = ca.cos(-dp), ca.sin(-dp)
    cy, sy = ca.cos(-dy), ca.sin(-dy)
    rz = ca.vertcat(ca.horzcat(cz, -sz, 0), ca.horzcat(sz, cz, 0), ca.horzcat(0, 0, 1))
    ry = ca.vertcat(ca.horzcat(cy, 0, sy), ca.horzcat(0, 1, 0), ca.horzcat(-sy, 0, cy))
    return rz, ry


def thrust_factor(t, ignition: float, cutoff: float):
    """Thrust on/off factor: 1 from ignition (ramped over TAIL_OFF if ignition > 0) to a linear tail-off."""
    up = 1.0 if ignition <= 0 else ca.fmin(ca.fmax((t - ignition) / TAIL_OFF + 0.5, 0), 1)
    down = ca.fmin(ca.fmax((cutoff - t) / TAIL_OFF + 0.5, 0), 1)
    return up * down


def gimbal_bodies(ctx: Context) -> dict[str, GimbalBody]:
    """The gimballed engines, by name, in vehicle order."""
    out = {}
    gimballed = [e for e in ctx.vehicle.engines if e.gimballed]
    dlt, dltd = ctx.dlt, ctx.dltd
    for k, e in enumerate(gimballed):
        key = f"eng.{e.name}"
        gpt = ctx.on_structure(key)
        theta = ctx.section_rotation(key)
        rz, ry = gimbal_rotation(dlt[2 * k], dlt[2 * k + 1])
        axis0 = ca.mtimes([rz, ry, ca.DM([1, 0, 0])])
        axis = axis0 + ca.cross(theta, axis0)
        om_rel = ca.vertcat(0, 0, -dltd[2 * k]) + ca.mtimes(rz, ca.vertcat(0, -dltd[2 * k + 1], 0))
        om_e = ctx.om + (ca.mtimes(ctx.P[key + ".B"], ctx.etad) if ctx.n else 0) + om_rel
        inertia = e.inertia_cg * (ca.SX.eye(3) - ca.mtimes(axis0, axis0.T))
        out[e.name] = GimbalBody(e.mass, gpt, axis0, axis, gpt - e.arm * axis, om_e, inertia)
    return out


def thrust(ctx: Context) -> Thrust:
    """Every engine's thrust (module docstring); the gimballed ones along their engine axis."""
    bodies = ctx.once(gimbal_bodies)
    vectors = {}
    for e in ctx.vehicle.engines:
        if e.gimballed:
            vectors[e.name] = (bodies[e.name].gimbal, bodies[e.name].axis)
        else:
            key = f"thr.{e.name}"
            theta = ctx.section_rotation(key)
            vectors[e.name] = (ctx.on_structure(key), ca.DM([1, 0, 0]) + ca.cross(theta, ca.DM([1, 0, 0])))
    magnitude = {}
    Q = ctx.zeros_q()
    force_total, moment_origin = ca.SX.zeros(3), ca.SX.zeros(3)
    for e in ctx.vehicle.engines:
        mag = thrust_factor(ctx.t, e.ignition_time, e.cutoff_time) * e.thrust(ctx.env.p_amb)
        magnitude[e.name] = mag
        pt, axis = vectors[e.name]
        force = mag * axis
        Q += ctx.generalized(pt, force)
        force_total += force
        moment_origin += ca.cross(pt, force)
    return Thrust(magnitude, vectors, force_total, moment_origin, Q)


def engine_masses(ctx: Context) -> list[tuple[object, object]]:
    """(mass, CG) of the gimballed engines: the bodies that move relative to the body frame."""
    return [(b.mass, b.cg) for b in ctx.once(gimbal_bodies).values()]


def engines(ctx: Context) -> Contribution:
    """Kinetic energy of the gimballed engines and the thrust of all engines."""
    T = 0
    for b in ctx.once(gimbal_bodies).values():
        vel = ctx.point_velocity(b.cg)
        T += 0.5 * b.mass * ca.dot(vel, vel) + 0.5 * ca.mtimes([b.omega.T, b.inertia, b.omega])
    th = ctx.once(thrust)
    return Contribution(T=T, Q=th.Q, loads={"thrust": (th.force, th.moment)})
