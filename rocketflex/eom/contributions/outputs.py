r"""Every output signal of the coupled model (name, unit, expression), in a fixed order (a contract).

- flight condition at the instantaneous CG r_cg (air-relative V_cg = v + omega x r_cg - w_b):
  alpha = atan2(-V_y, V_x), beta = atan2(V_z, V_x), total angle of attack, q = 1/2 rho |V_cg|^2, q alpha, q beta,
  Mach, altitude, airspeed, the axial specific force a_x, mass, CG station s_ref - x_cg;
- forces and moments about the CG per source: aero (and its elastic, damping and elastic-damping parts, which
  are diagnostics, not summed into the total), thrust, gravity, and the inertia of the bodies moving relative to
  the body frame (gimballed engines, slosh particles): -m (p_ddot_rel + 2 omega x p_dot_rel);
- generalized forces of the modal and slosh rows; the elastic terms of the slosh equations (the part of
  d/dt(dT/d sigma_dot) from the elastic accelerations and velocities);
- elastic displacement, rotation and mode-displacement internal loads at the output stations; slosh displacements;
- sensors: rate gyros omega + B eta_dot, accelerometers (specific force a_P - g_b of their point);
- attitude error against the nominal pitch program theta_ref(t) (linear in time, held beyond its ends; body axes,
  small-angle vector 2 sign(q_err,0) q_err,1:3 / |q|, q_err = q_ref^* (x) q), theta_ref, body rates, quaternion
  norm error, kinetic and potential energy;
- internal loads by force summation at the output stations, ``load_fs.<Mx|My|Mz|Vy|Vz|N>.<k>`` (module
  rocketflex.eom.contributions.loads, docs/loads.md), last, so that the earlier outputs keep their indices.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import casadi as ca

from rocketflex.casadi_tools import quat_conj, quat_multiply, time_interpolant
from rocketflex.eom.context import Context
from rocketflex.eom.contributions.aero import flight_condition
from rocketflex.eom.contributions.axial import axial_accel
from rocketflex.eom.contributions.engines import engine_masses
from rocketflex.eom.contributions.gravity import center_of_mass
from rocketflex.eom.contributions.loads import force_summation_outputs
from rocketflex.eom.contributions.slosh import slosh_masses

if TYPE_CHECKING:
    from rocketflex.eom.assemble import Equations

#: output force/moment sources that are parts of others (not summed into force.total / moment.total)
DIAGNOSTIC_SOURCES = ("aero_elastic", "aero_damping", "aero_elastic_damping")
#: the sources of applied loads, in output order (then the relative-motion inertia of the moving bodies)
LOAD_SOURCES = ("aero", "aero_elastic", "aero_damping", "aero_elastic_damping", "thrust", "gravity")
AXES = "xyz"


def flight_outputs(ctx: Context, eq: Equations) -> list:
    env, fc = ctx.env, ctx.once(flight_condition)
    r_cg = ctx.once(center_of_mass)
    v_cg = ctx.v + ca.cross(ctx.om, r_cg) - env.wind_b
    alpha = ca.atan2(-v_cg[1], v_cg[0])
    beta = ca.atan2(v_cg[2], v_cg[0])
    qdyn = 0.5 * env.rho * ca.dot(v_cg, v_cg)
    return [("alpha", "rad", alpha), ("beta", "rad", beta),
            ("alpha_total", "rad", ca.atan2(ca.sqrt(v_cg[1] ** 2 + v_cg[2] ** 2 + 1e-300), v_cg[0])),
            ("dynamic_pressure", "Pa", qdyn), ("q_alpha", "Pa rad", qdyn * alpha), ("q_beta", "Pa rad", qdyn * beta),
            ("mach", "-", fc.mach), ("altitude", "m", env.altitude), ("airspeed", "m/s", fc.speed),
            ("axial_accel", "m/s^2", ctx.once(axial_accel)), ("mass", "kg", ctx.P["m_total"][0]),
            ("cg_station", "m", ctx.s_ref - r_cg[0])]


def _relative_inertia(ctx: Context, bodies) -> tuple:
    """Force and moment about the origin of -m (p_ddot_rel + 2 omega x p_dot_rel) over bodies (mass, p(q_e))."""
    qe, qed = ctx.qe, ctx.qed
    f_tot, m_tot = ca.SX.zeros(3), ca.SX.zeros(3)
    for m_i, pos in bodies:
        rel_acc = ca.jtimes(ca.jtimes(pos, qe, qed), qe, qed) + ca.jtimes(pos, qe, ctx.qedd) \
            + 2 * ca.cross(ctx.om, ca.jtimes(pos, qe, qed))
        f_i = -m_i * rel_acc
        f_tot += f_i
        m_tot += ca.cross(pos, f_i)
    return f_tot, m_tot


def load_outputs(ctx: Context, eq: Equations) -> list:
    """Forces and moments about the instantaneous CG, per source, and their total (module docstring)."""
    r_cg = ctx.once(center_of_mass)
    sources = {k: eq.loads[k] for k in LOAD_SOURCES}
    sources["engine_inertia"] = _relative_inertia(ctx, ctx.once(engine_masses))
    sources["slosh_inertia"] = _relative_inertia(ctx, ctx.once(slosh_masses))
    out = []
    total_f, total_m = ca.SX.zeros(3), ca.SX.zeros(3)
    for label, (f_s, m_o) in sources.items():
        m_cg = m_o - ca.cross(r_cg, f_s)
        for a_i, ax in enumerate(AXES):
            out.append((f"force.{label}.{ax}", "N", f_s[a_i]))
            out.append((f"moment.{label}.{ax}", "N m", m_cg[a_i]))
        if label not in DIAGNOSTIC_SOURCES:
            total_f += f_s
            total_m += m_cg
    for a_i, ax in enumerate(AXES):
        out.append((f"force.total.{ax}", "N", total_f[a_i]))
        out.append((f"moment.total.{ax}", "N m", total_m[a_i]))
    return out


def generalized_force_outputs(ctx: Context, eq: Equations) -> list:
    """Generalized forces of the modal and slosh rows, and the elastic terms of the slosh equations."""
    L, n, ns = ctx.layout, ctx.layout.n_modes, ctx.layout.n_slosh
    Q, e, s = eq.Q, L.sl("eta_dot"), L.sl("slosh_dot")
    out = [(f"Q.{m}", "N", Q[e.start + i]) for i, m in enumerate(L.modes)]
    for j, name in enumerate(L.slosh):
        out += [(f"Q.slosh.{name}.y", "N", Q[s.start + 2 * j]), (f"Q.slosh.{name}.z", "N", Q[s.start + 2 * j + 1])]
    if n and ns:
        # d/dt(dT/d sigma_dot) along the elastic accelerations and velocities only
        d_w = ca.vertcat(ca.DM.zeros(e.start), ctx.a[e], ca.DM.zeros(ctx.a.shape[0] - e.stop))
        d_q = ca.vertcat(ctx.etad, ca.DM.zeros(ctx.qe.shape[0] - n))
        el = ca.jtimes(eq.pw[s], ca.vertcat(ctx.w, ctx.qe), ca.vertcat(d_w, d_q))
    else:
        el = ca.DM.zeros(ns)
    for j, name in enumerate(L.slosh):
        out += [(f"slosh_elastic.{name}.y", "N", el[2 * j]), (f"slosh_elastic.{name}.z", "N", el[2 * j + 1])]
    return out


def station_outputs(ctx: Context, eq: Equations) -> list:
    """Elastic displacement, rotation and internal loads at the output stations; slosh displacements."""
    n, P = ctx.n, ctx.P
    out = []
    for k in range(len(ctx.output_stations)):
        if n:
            A_o = ca.reshape(P["out.A"][k, :], 3, n)
            B_o = ca.reshape(P["out.B"][k, :], 3, n)
            ld = ca.reshape(P["out.loads"][k, :], 4, n)
            disp, rot, loads = ca.mtimes(A_o, ctx.eta), ca.mtimes(B_o, ctx.eta), ca.mtimes(ld, ctx.eta)
        else:
            disp = rot = ca.DM.zeros(3)
            loads = ca.DM.zeros(4)
        out += [(f"disp.{ax}.{k}", "m", disp[a_i]) for a_i, ax in enumerate(AXES)]
        out += [(f"rot.{ax}.{k}", "rad", rot[a_i]) for a_i, ax in enumerate(AXES)]
        out += [(f"load.{name}.{k}", unit, loads[i])
                for i, (name, unit) in enumerate((("Mx", "N m"), ("My", "N m"), ("Mz", "N m"), ("N", "N")))]
    for j, name in enumerate(ctx.layout.slosh):
        out += [(f"slosh.{name}.y", "m", ctx.sig[2 * j]), (f"slosh.{name}.z", "m", ctx.sig[2 * j + 1])]
    return out


def sensor_outputs(ctx: Context, eq: Equations) -> list:
    """Rate gyros and accelerometers: rigid plus local elastic motion at their stations."""
    n, P, om, a, L = ctx.n, ctx.P, ctx.om, ctx.a, ctx.layout
    accel_origin = a[L.sl("v_b")] + ca.cross(om, ctx.v)
    out = []
    for k, s in enumerate(ctx.vehicle.sensors):
        c_s = P["sensor.c"][k, :].T
        if n:
            A_s = ca.reshape(P["sensor.A"][k, :], 3, n)
            B_s = ca.reshape(P["sensor.B"][k, :], 3, n)
            pos = c_s + ca.mtimes(A_s, ctx.eta)
            rate = om + ca.mtimes(B_s, ctx.etad)
            pd, pdd = ca.mtimes(A_s, ctx.etad), ca.mtimes(A_s, a[L.sl("eta_dot")])
        else:
            pos, rate, pd, pdd = c_s, om, ca.DM.zeros(3), ca.DM.zeros(3)
        if s.kind == "rate_gyro":
            out += [(f"sensor.{s.name}.{ax}", "rad/s", rate[a_i]) for a_i, ax in enumerate(AXES)]
        else:
            a_pt = accel_origin + ca.cross(a[L.sl("omega_b")], pos) + ca.cross(om, ca.cross(om, pos)) \
                + 2 * ca.cross(om, pd) + pdd
            f_spec = a_pt - ctx.env.g_b
            out += [(f"sensor.{s.name}.{ax}", "m/s^2", f_spec[a_i]) for a_i, ax in enumerate(AXES)]
    return out


def attitude_outputs(ctx: Context, eq: Equations) -> list:
    """Attitude error against the nominal pitch program, body rates, quaternion norm error, energies."""
    traj = ctx.trajectory
    theta_ref = time_interpolant("theta_ref", traj.times, traj.pitch)(ctx.t)       # held beyond the program's ends
    q_ref = ca.vertcat(ca.cos(theta_ref / 2), 0, 0, ca.sin(theta_ref / 2))
    q_err = quat_multiply(quat_conj(q_ref), ctx.q)
    qn2 = ctx.env.qn2
    att = 2 * ca.sign(q_err[0] + 1e-300) * q_err[1:4] / ca.sqrt(qn2)
    out = [(f"att_err.{ax}", "rad", att[a_i]) for a_i, ax in enumerate(AXES)]
    out.append(("theta_ref", "rad", theta_ref))
    out += [(f"omega_b.{ax}", "rad/s", ctx.om[a_i]) for a_i, ax in enumerate(AXES)]
    return out + [("quat_norm_error", "-", ca.sqrt(qn2) - 1), ("energy.kinetic", "J", eq.T),
                  ("energy.potential", "J", eq.V)]


def outputs(ctx: Context, eq: Equations) -> list[tuple[str, str, object]]:
    """Every output (name, unit, expression), in the order of the module docstring."""
    groups = (flight_outputs, load_outputs, generalized_force_outputs, station_outputs, sensor_outputs,
              attitude_outputs, lambda c, e: force_summation_outputs(c))
    return [o for g in groups for o in g(ctx, eq)]
