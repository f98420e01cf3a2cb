r"""Internal loads by force summation at the output stations (derivation: docs/loads.md).

Cut the core at station s_k (body frame B, x = s_ref - s forward; cut point r_k = c_k + A_k eta on the deformed
axis). The internal force and moment that the part forward of the cut (stations s < s_k, the nose side) exerts on
the part aft of it are the sums of the applied and inertial (d'Alembert) forces on the forward part:

    F_k = sum_fwd [F_applied + m (g_b - a_P)],
    M_k = sum_fwd [(p - r_k) x (F_applied + m (g_b - a_P)) - dH/dt],

with a_P = v_dot + omega x v + omega_dot x p + omega x (omega x p) + 2 omega x p_dot_rel + p_ddot_rel the inertial
acceleration of a mass point p(q_e) in body axes and dH/dt the inertial rate of the angular momentum of a
section or body about its own centre. This is the sign convention of the mode-displacement loads
``load.*.k`` (tension positive, M = EI theta' on the face whose outward normal is +x_b), so both methods give the
same numbers where they agree. Components: N = F_x, V_y = F_y, V_z = F_z, M_x, M_y, M_z.

The engines are aft, so a forward cut holds no thrust: the forward part is loaded by its inertia, gravity and
air alone (summing over the aft part would give the same loads, by the rigid-body balance of the whole vehicle,
but would need the thrust and the engine inertia at every station). What is summed, by the station where it
enters the core:

- core structure particles (beam Gauss points, point masses, fixed liquid, locked engines) at their station,
  from per-station inertia invariants of the particles forward of it (module rocketflex.eom.data,
  ``force_summation_arrays``), to first order in the elastic coordinates (products of two elastic quantities,
  eta eta_ddot, eta eta, eta eta_dot, are left out: docs/loads.md);
- gimballed engines (mass, rotary inertia and thrust) and the thrust of fixed engines at their gimbal or thrust
  station; slosh particles at their station; aerodynamic strips at their station, the axial force at the nose;
- each booster (its rigid body, engines, slosh particles) through its attachments, statically determinate: the
  forward attachment takes the booster's axial load and roll moment, both take the lateral load, split so that
  the booster's pitch and yaw moment is carried by the couple of the two lateral reactions.

Every term is exact except the first-order truncation of the structure invariants; at the aft-most station
the sum is the vehicle's rigid-body balance and vanishes to that order (tests/test_loads.py).
"""

from __future__ import annotations

import casadi as ca

from rocketflex.eom.context import Context
from rocketflex.eom.contributions.aero import axial_force, strip_forces
from rocketflex.eom.contributions.engines import gimbal_bodies, thrust
from rocketflex.eom.contributions.slosh import slosh_masses

#: components of the force-summation loads, in output order (name, unit)
FS_COMPONENTS = (("Mx", "N m"), ("My", "N m"), ("Mz", "N m"), ("Vy", "N"), ("Vz", "N"), ("N", "N"))


def _rigid_accel(ctx: Context):
    """(a0 = v_dot + omega x v, omega_dot): the rigid part of every point's inertial acceleration."""
    L = ctx.layout
    return ctx.a[L.sl("v_b")] + ca.cross(ctx.om, ctx.v), ctx.a[L.sl("omega_b")]


def _point_load(ctx: Context, m_i, pos, h=None):
    """d'Alembert force m (g_b - a_P) and its moment about the body origin, minus dH/dt for angular momentum h."""
    a0, omd = ctx.once(_rigid_accel)
    qe, qed = ctx.qe, ctx.qed
    if qe.shape[0]:
        pd = ca.jtimes(pos, qe, qed)
        pdd = ca.jtimes(pd, qe, qed) + ca.jtimes(pos, qe, ctx.qedd)
    else:
        pd = pdd = ca.DM.zeros(3)
    om = ctx.om
    acc = a0 + ca.cross(omd, pos) + ca.cross(om, ca.cross(om, pos)) + 2 * ca.cross(om, pd) + pdd
    f = m_i * (ctx.env.g_b - acc)
    mo = ca.cross(pos, f)
    if h is not None:
        args = ca.vertcat(ctx.w, qe)
        mo = mo - ca.jtimes(h, args, ca.vertcat(ctx.a, qed)) - ca.cross(om, h)
    return f, mo


def _structure_forward(ctx: Context, k: int):
    """Applied-plus-inertial force and moment about the origin of the core structure forward of station k."""
    P, n, om, eta = ctx.P, ctx.n, ctx.om, ctx.eta
    etad, etadd = ctx.etad, ctx.a[ctx.layout.sl("eta_dot")]
    a0, omd = ctx.once(_rigid_accel)
    g = ctx.env.g_b
    m_k = P["fs.m"][k]
    S = P["fs.S0"][k, :].T
    Pi = ca.reshape(P["fs.P0"][k, :], 3, 3)
    Jr = ca.reshape(P["fs.Jr"][k, :], 3, 3)
    f = m_k * (g - a0)
    h_rot = ca.mtimes(Jr, om)
    mo = -ca.mtimes(Jr, omd)
    if n:
        Seta = ca.reshape(P["fs.Seta"][k, :], 3, n)
        C1 = ca.reshape(P["fs.C1"][k, :], 9, n)
        Hr = ca.reshape(P["fs.Hr"][k, :], 3, n)
        S = S + ca.mtimes(Seta, eta)
        P1 = ca.reshape(ca.mtimes(C1, eta), 3, 3)
        Pi = Pi + P1 + P1.T
        u_d = ca.mtimes(Seta, etad)
        f += -2 * ca.cross(om, u_d) - ca.mtimes(Seta, etadd)
        Cd = ca.reshape(ca.mtimes(C1, etad), 3, 3)             # sum m c_a (A eta_dot)_b
        Cdd = ca.reshape(ca.mtimes(C1, etadd), 3, 3)
        mo += -2 * (om * ca.trace(Cd) - ca.mtimes(Cd.T, om))    # -2 sum m c x (omega x A eta_dot)
        mo += -ca.vertcat(Cdd[1, 2] - Cdd[2, 1], Cdd[2, 0] - Cdd[0, 2], Cdd[0, 1] - Cdd[1, 0])
        mo += -ca.mtimes(Hr, etadd)
        h_rot = h_rot + ca.mtimes(Hr, etad)
    f += -ca.cross(omd, S) - ca.cross(om, ca.cross(om, S))
    J = ca.trace(Pi) * ca.SX.eye(3) - Pi
    mo += ca.cross(S, g - a0) - ca.mtimes(J, omd) - ca.cross(om, ca.mtimes(J, om)) - ca.cross(om, h_rot)
    return f, mo


def _entries(ctx: Context):
    """Loads entering the core: list of (station [m] or the key of a forward indicator, force, moment about the
    origin), and the applied-plus-inertial loads of each booster (force, moment about the origin)."""
    vehicle, L = ctx.vehicle, ctx.layout
    body_of_engine = {e.name: e.body for e in vehicle.engines}
    station_of_engine = {e.name: e.station for e in vehicle.engines}
    boosters = {b.name: [ca.SX.zeros(3), ca.SX.zeros(3)] for b in vehicle.boosters}
    core = []

    def add(body, station, f, mo):
        if body == "core":
            core.append((station, f, mo))
        else:
            boosters[body][0] += f
            boosters[body][1] += mo

    bodies = ctx.once(gimbal_bodies)
    for name, b in bodies.items():
        h = ca.mtimes(b.inertia, b.omega)
        f, mo = _point_load(ctx, b.mass, b.cg, h)
        add(body_of_engine[name], station_of_engine[name], f, mo)
    th = ctx.once(thrust)
    for e in vehicle.engines:
        pt, axis = th.vectors[e.name]
        f = th.magnitude[e.name] * axis
        add(e.body, e.station, f, ca.cross(pt, f))
    tanks = {t.name: t for t in vehicle.tanks}
    for j, (m_s, pos) in enumerate(ctx.once(slosh_masses)):
        name = L.slosh[j]
        f, mo = _point_load(ctx, m_s, pos)
        # core slosh particles enter at their station, which moves as the tank drains: a datum per output station
        add(tanks[L.slosh_tank(name)].body, f"fs.slosh.{name}", f, mo)
    for station, pj, f in ctx.once(strip_forces):
        core.append((station, f, ca.cross(pj, f)))
    ax = ctx.once(axial_force)
    core.append((0.0, ax.force, ca.cross(ax.nose, ax.force)))
    return core, boosters


def force_summation_loads(ctx: Context) -> list[tuple[object, object]]:
    """(F_k, M_k about the cut point) at every output station k (module docstring)."""
    core, boosters = ctx.once(_entries)
    P, n = ctx.P, ctx.n
    vehicle = ctx.vehicle
    booster_entries = []
    for kb, b in enumerate(vehicle.boosters):
        body = P[f"fs.booster.{kb}.c"] + (ca.mtimes(P[f"fs.booster.{kb}.A"], ctx.eta) if n else 0)
        h = ca.mtimes(P[f"fs.booster.{kb}.J"], ctx.om + (ca.mtimes(P[f"fs.booster.{kb}.B"], ctx.etad) if n else 0))
        f_b, m_b = _point_load(ctx, P[f"fs.booster.{kb}.m"][0], body, h)
        f_b, m_b = f_b + boosters[b.name][0], m_b + boosters[b.name][1]
        pts = []
        for r in (2 * kb, 2 * kb + 1):
            c = P["fs.att.c"][r, :].T
            pts.append(c + (ca.mtimes(ca.reshape(P["fs.att.A"][r, :], 3, n), ctx.eta) if n else 0))
        r_f, r_a = pts
        m_f = m_b - ca.cross(r_f, f_b)                         # about the forward attachment
        d_x = P["fs.att.c"][2 * kb + 1, 0] - P["fs.att.c"][2 * kb, 0]
        react = ca.vertcat(0, m_f[2] / d_x, -m_f[1] / d_x)    # aft lateral reaction: (r_a - r_f) x R = m_f (y, z)
        couple = m_f - ca.cross(r_a - r_f, react)              # what the forward joint carries as a moment
        s_f, s_a = b.attachments[0].station, b.attachments[-1].station
        booster_entries.append((s_f, f_b - react, ca.cross(r_f, f_b - react) + couple))
        booster_entries.append((s_a, react, ca.cross(r_a, react)))
    fixed = sorted((e for e in core + booster_entries if not isinstance(e[0], str)), key=lambda e: e[0])
    indicated = [e for e in core if isinstance(e[0], str)]
    out = []
    acc_f, acc_m, i = ca.SX.zeros(3), ca.SX.zeros(3), 0
    for k, s_k in enumerate(ctx.output_stations):
        while i < len(fixed) and fixed[i][0] < s_k:          # running sums over the entries, nose first
            acc_f, acc_m, i = acc_f + fixed[i][1], acc_m + fixed[i][2], i + 1
        f_s, m_s = _structure_forward(ctx, k)
        f, mo = f_s + acc_f, m_s + acc_m
        for key, f_e, m_e in indicated:                     # slosh particles: forward indicator of the slice
            f, mo = f + P[key][k] * f_e, mo + P[key][k] * m_e
        r_k = P["out.c"][k, :].T + (ca.mtimes(ca.reshape(P["out.A"][k, :], 3, n), ctx.eta) if n else 0)
        out.append((f, mo - ca.cross(r_k, f)))
    return out


def force_summation_outputs(ctx: Context) -> list:
    """The outputs ``load_fs.<component>.<k>`` (module docstring), station by station."""
    out = []
    for k, (f, mo) in enumerate(ctx.once(force_summation_loads)):
        values = {"Mx": mo[0], "My": mo[1], "Mz": mo[2], "Vy": f[1], "Vz": f[2], "N": f[0]}
        out += [(f"load_fs.{name}.{k}", unit, values[name]) for name, unit in FS_COMPONENTS]
    return out
