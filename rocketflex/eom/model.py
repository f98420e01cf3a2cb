r"""The coupled rigid-elastic-slosh equations of motion, derived by automatic differentiation.

Derivation (docs/theory.md). The kinetic energy T(q_e, w) of every mass element is written in the body frame
as a CasADi expression of the elastic/slosh/gimbal coordinates q_e = (eta, sigma, delta) and of the speeds
w = (v, omega, eta_dot, sigma_dot, delta_dot). Lagrange's equations in quasi-coordinates (Meirovitch,
*Methods of Analytical Dynamics*, 1970, sec. 4.12) then give, with p = dT/dw,

    d/dt p_v + omega x p_v                      = F
    d/dt p_omega + v x p_v + omega x p_omega    = M
    d/dt p_e - dT/dq_e                          = Q_e     (modal and slosh rows)

where d/dt p = (dp/dw) dw/dt + (dp/dq_e) dq_e/dt at frozen mass properties (the frozen-mass
approximation, thrust as an external force; DESIGN 3.4). F, M, Q_e are the generalized forces of the applied
loads through the partial velocities of their points of application (Kane). The gimbal rows are replaced by the
second-order actuators (driven coordinates). The residual is linear in the accelerations,
R = M(x) a - f(x, u, t); IDAS takes the accelerations as algebraic variables.

This formulation is exactly energy-conserving for any kinetic energy expression, including the small-angle
elastic kinematics used here (modal displacements linear in eta, section inertia fixed in the body frame).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import casadi as ca
import numpy as np

from rocketflex.aerodata import AeroStrips, aero_strips
from rocketflex.atmosphere import us76_casadi
from rocketflex.casadi_tools import function, quat_rate, quat_to_dcm, smooth_norm, time_interpolant
from rocketflex.eom.data import Particles, SliceData, slice_arrays
from rocketflex.eom.layout import Layout, current_mode_labels
from rocketflex.eom.pack import Packer
from rocketflex.errors import VehicleError
from rocketflex.structure.build import mode_counts, slice_times, tracked_slices
from rocketflex.trajectory import NominalTrajectory, nominal_trajectory
from rocketflex.vehicle.mass import MassModel, radial_position
from rocketflex.vehicle.schema import G0, Vehicle
from rocketflex.wind import WindModel

VARIANTS = {
    "rigid": (False, False),
    "rigid-elastic": (True, False),
    "rigid-slosh": (False, True),
    "rigid-elastic-slosh": (True, True),
}
TAIL_OFF = 0.5            # s, linear thrust tail-off centred on each cutoff time
QUAT_GAIN = 1.0           # 1/s, quaternion norm stabilisation
V_EPS = 1e-2              # m/s, smoothing of |V| at zero airspeed
#: output force/moment sources that are parts of others (not summed into force.total / moment.total)
DIAGNOSTIC_SOURCES = ("aero_elastic", "aero_damping", "aero_elastic_damping")


@dataclass
class CoupledModel:
    """The vehicle's equations of motion as named CasADi Functions (see the module docstring).

    Functions
    ---------
    residual(t, x, a, u) -> R           the residual M(x) a - f(x, u, t) (x = coordinates and speeds)
    xdot(t, x, a, u) -> xdot            the kinematics: coordinate rates from speeds, speed rates = a
    outputs(t, x, a, u) -> y            every output signal (names in ``output_names``)
    energy(t, x) -> (T, V, H_L, P_L)    diagnostics: kinetic, potential energy, angular and linear momentum
    """

    vehicle: Vehicle
    variant: str
    layout: Layout
    times: np.ndarray
    slices: list[SliceData]
    packer: Packer
    strips: AeroStrips
    trajectory: NominalTrajectory
    s_ref: float
    output_stations: np.ndarray
    options: dict = field(default_factory=dict)
    functions: dict[str, ca.Function] = field(default_factory=dict)
    output_names: tuple[str, ...] = ()
    output_units: tuple[str, ...] = ()
    _symbols: dict = field(default_factory=dict, repr=False)
    _cache: dict = field(default_factory=dict, repr=False)      # derived Functions (e.g. linearisation blocks)

    @property
    def residual(self) -> ca.Function:
        return self.functions["residual"]

    @property
    def xdot(self) -> ca.Function:
        return self.functions["xdot"]

    @property
    def outputs(self) -> ca.Function:
        return self.functions["outputs"]

    @property
    def energy(self) -> ca.Function:
        return self.functions["energy"]

    @property
    def n_x(self) -> int:
        return len(self.layout.states)

    @property
    def n_a(self) -> int:
        return len(self.layout.speeds)

    @property
    def n_u(self) -> int:
        return len(self.layout.inputs)

    def parameters_at(self, t: float) -> np.ndarray:
        """The vehicle data vector p(t) (frozen at the reference slice for the reference model)."""
        if self.options["reference"]:
            return self.packer.pack(self.slices[self.options["slice_index"]].arrays)
        return np.array(self.functions["params"](t)).ravel()

    def output_subset(self, indices) -> ca.Function:
        """An SX Function (t, x, a, u, p) -> y of the outputs at ``indices`` only (pruned: cheap)."""
        s = self._symbols
        y = ca.vertcat(*[s["y"][i] for i in indices]) if len(indices) else ca.SX(0, 1)
        return function("outputs_subset", {k: s[k] for k in ("t", "x", "a", "u", "p")}, {"y": y})

    @cached_property
    def mass_matrix(self) -> ca.Function:
        t, x, a, u = (ca.SX.sym(n, k) for n, k in (("t", 1), ("x", self.n_x), ("a", self.n_a), ("u", self.n_u)))
        p = ca.SX.sym("p", self.packer.size)
        r = self.functions["residual_p"](t, x, a, u, p)
        zero = ca.DM.zeros(self.n_a)          # R is linear in a: M = dR/da and f = -R(a = 0), exactly
        return function("mass_matrix", {"t": t, "x": x, "u": u, "p": p},
                        {"M": ca.substitute(ca.jacobian(r, a), a, zero), "f": -ca.substitute(r, a, zero)})

    def accelerations(self, t: float, x: np.ndarray, u: np.ndarray | None = None) -> np.ndarray:
        """Solve M(x) a = f(x, u, t) numerically."""
        u = np.zeros(self.n_u) if u is None else u
        out = self.mass_matrix(t, x, u, self.parameters_at(t))
        return np.linalg.solve(np.array(out[0]), np.array(out[1]).ravel())

    def initial_state(self, t: float = 0.0) -> np.ndarray:
        """State on the nominal trajectory at time t: attitude and velocity from it, no elastic/slosh motion."""
        x = np.zeros(self.n_x)
        nom = self.trajectory.at(t)
        theta = nom["pitch"]
        x[3:7] = [np.cos(theta / 2), 0.0, 0.0, np.sin(theta / 2)]
        x[0] = nom["altitude"] - self.vehicle.flight.launch_altitude
        x[1] = nom["downrange"]
        vl = np.array([np.interp(t, self.trajectory.times, self.trajectory.velocity[:, k]) for k in range(2)])
        c, s = np.cos(theta), np.sin(theta)
        nc = len(self.layout.coords)
        x[nc + 0] = c * vl[0] + s * vl[1]
        x[nc + 1] = -s * vl[0] + c * vl[1]
        x[nc + 5] = self.trajectory.pitch_rate(t)
        return x


def build_model(vehicle: Vehicle, variant: str = "rigid-elastic-slosh", *, n_modes: dict[str, int] | None = None,
                times=None, n_slices: int = 16, output_stations=None, slosh_axial_accel: float | None = None,
                reference: bool = False, slice_index: int = 0, trajectory: NominalTrajectory | None = None
                ) -> CoupledModel:
    """Build the coupled model of ``vehicle`` for a variant (``rigid``, ``rigid-elastic``, ``rigid-slosh``,
    ``rigid-elastic-slosh``).

    Parameters
    ----------
    n_modes : modes per family (default ``DEFAULT_MODES``); ignored by the rigid variants.
    times : modal time slices [s] (default: ``n_slices`` over the burn plus each cutoff).
    output_stations : stations [m] of the displacement and load outputs (default: 26 along the body).
    slosh_axial_accel : if given, a fixed apparent axial acceleration [m/s^2] for the slosh stiffness (the
        conservative validation configuration); default: the rigid specific force from the applied loads.
    reference : build the reference particle-sum model at ``times[slice_index]`` instead of the production
        model from inertia invariants (tests only: cost grows with the number of beam nodes).
    """
    if variant not in VARIANTS:
        raise VehicleError("variant", variant, "one of " + ", ".join(VARIANTS))
    elastic, slosh = VARIANTS[variant]
    mm = MassModel(vehicle)
    traj = trajectory or nominal_trajectory(vehicle, mass_model=mm)
    times = slice_times(vehicle, n_slices) if times is None else np.atleast_1d(np.asarray(times, dtype=float))
    counts = mode_counts(vehicle, n_modes)
    if not elastic:
        counts = {k: 0 for k in counts}
    strips = aero_strips(vehicle)
    out_st = np.linspace(0.0, vehicle.length, 26) if output_stations is None else np.asarray(output_stations, float)
    modal, beams, tanks_t = tracked_slices(vehicle, times, counts, slosh, mm,
                                           lambda t: np.interp(t, traj.times, traj.axial_accel))
    times = modal.times
    bases = list(modal.bases)
    slices = [slice_arrays(vehicle, b, basis, tk, strips, slosh, out_st, float(t))
              for t, b, basis, tk in zip(times, beams, bases, tanks_t, strict=True)]
    modes = tuple(f"{m.family}.{m.index}" for m in bases[0].modes)
    slosh_names = tuple(f"{ts.name}.{k + 1}" for ts in tanks_t[0] for k in range(len(ts.model.slosh_masses))) \
        if slosh else ()
    gimbals = tuple(e.name for e in vehicle.engines if e.gimballed)
    layout = Layout(modes, slosh_names, gimbals)
    packer = Packer.from_arrays(slices[0].arrays)
    table = np.array([packer.pack(s.arrays) for s in slices])
    model = CoupledModel(vehicle, variant, layout, times, slices, packer, strips, traj, beams[0].s_ref, out_st,
                         {"slosh_axial_accel": slosh_axial_accel, "reference": reference,
                          "slice_index": slice_index, "slosh_kinds": {ts.name: ts.model.kind for ts in tanks_t[0]},
                          "mode_labels": tuple(current_mode_labels(b.modes) for b in bases)})
    params = time_interpolant("params", times, table)
    model.functions["params"] = params
    _build_functions(model, params, slices[slice_index].particles if reference else None)
    return model


# ------------------------------------------------------------------------------------------------ physics
def _cross(a, b):
    return ca.cross(a, b)


def kinetic_structure_invariants(P: dict, n: int, v, om, eta, etad):
    """Kinetic energy of the structure particles from their inertia invariants (module data.py)."""
    m = P["m"][0]
    S = P["S0"] + (ca.mtimes(P["Seta"], eta) if n else 0)
    T = 0.5 * m * ca.dot(v, v) + ca.dot(v, _cross(om, S))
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
        vel = v + _cross(om, p) + (ca.mtimes(A, etad) if n else 0)
        wi = om + (ca.mtimes(B, etad) if n else 0)
        T += 0.5 * parts.mass[i] * ca.dot(vel, vel) + 0.5 * ca.mtimes([wi.T, ca.DM(parts.J[i]), wi])
    return T


def _gimbal_rotation(dp, dy):
    """Engine axis rotation R = Rz(-delta_pitch) Ry(-delta_yaw): +pitch -> +moment about z_b, +yaw about y_b."""
    cz, sz = ca.cos(-dp), ca.sin(-dp)
    cy, sy = ca.cos(-dy), ca.sin(-dy)
    rz = ca.vertcat(ca.horzcat(cz, -sz, 0), ca.horzcat(sz, cz, 0), ca.horzcat(0, 0, 1))
    ry = ca.vertcat(ca.horzcat(cy, 0, sy), ca.horzcat(0, 1, 0), ca.horzcat(-sy, 0, cy))
    return rz, ry


def _mixing(vehicle: Vehicle) -> dict[str, np.ndarray]:
    """Gimbal mixing: per gimballed engine, [pitch; yaw] = Mix @ [cmd_pitch, cmd_yaw, cmd_roll].

    Roll: an engine at (y_e, z_e) = r (cos phi, sin phi) deflects pitch by +cmd_roll sin phi and yaw by
    +cmd_roll cos phi, which gives a positive roll moment T r cmd_roll (docs/conventions.md).
    """
    out = {}
    for e in vehicle.engines:
        if not e.gimballed:
            continue
        y, z = radial_position(e.radial_offset, e.azimuth_deg)
        r = e.radial_offset
        sphi, cphi = (z / r, y / r) if r > 0 else (0.0, 0.0)
        out[e.name] = np.array([[1.0, 0.0, sphi], [0.0, 1.0, cphi]])
    return out


def _on(t, ignition: float, cutoff: float):
    """Thrust on/off factor: 1 from ignition (ramped over TAIL_OFF if ignition > 0) to a linear tail-off."""
    up = 1.0 if ignition <= 0 else ca.fmin(ca.fmax((t - ignition) / TAIL_OFF + 0.5, 0), 1)
    down = ca.fmin(ca.fmax((cutoff - t) / TAIL_OFF + 0.5, 0), 1)
    return up * down


def _build_functions(model: CoupledModel, params: ca.Function, particles: Particles | None) -> None:
    vehicle, L = model.vehicle, model.layout
    n, ns = L.n_modes, L.n_slosh
    nc = len(L.coords)
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", len(L.states))
    acc = ca.SX.sym("a", len(L.speeds))
    u = ca.SX.sym("u", len(L.inputs))
    p_sym = ca.SX.sym("p", model.packer.size)       # the time-varying vehicle data, p(t) = params(t)
    P = model.packer.unpack(p_sym)
    coords, speeds = x[:nc], x[nc:]
    r_l, q = coords[0:3], coords[3:7]
    eta, sig, dlt = coords[L.sl_eta], coords[L.sl_slosh], coords[L.sl_delta]
    v, om = speeds[0:3], speeds[3:6]
    etad = speeds[6:6 + n]
    sigd = speeds[6 + n:6 + n + ns]
    dltd = speeds[6 + n + ns:]
    w = speeds
    qe = ca.vertcat(eta, sig, dlt)
    qed = ca.vertcat(etad, sigd, dltd)

    def point_velocity(p):
        """Body-axes velocity of a body-frame point p(q_e) (linear in the speeds)."""
        return v + _cross(om, p) + ca.jtimes(p, qe, qed)

    def generalized(p, force):
        """Generalized force of a force (body axes) applied at p(q_e): (dV_p/dw)^T F (reverse mode)."""
        return ca.jtimes(point_velocity(p), w, force, True)

    # ---------------------------------------------------------------- environment
    cbl = quat_to_dcm(q)
    qn2 = ca.dot(q, q)
    clb = cbl.T / qn2                                      # launch -> body (exact inverse for non-unit q)
    altitude = vehicle.flight.launch_altitude + r_l[0]
    if vehicle.flight.atmosphere:
        rho, p_amb, a_snd = us76_casadi(altitude)
    else:
        rho, p_amb, a_snd = 0.0, 0.0, 340.0
    g_l = ca.vertcat(-G0 if vehicle.flight.gravity else 0.0, 0, 0)
    g_b = ca.mtimes(clb, g_l)
    wind_model = _wind_model(vehicle)
    wind_l = (wind_model.casadi(altitude) if vehicle.flight.atmosphere else ca.DM.zeros(3)) + u[3:6]
    wind_b = ca.mtimes(clb, wind_l)

    # ---------------------------------------------------------------- kinetic energy
    if particles is None:
        T_struct = kinetic_structure_invariants(P, n, v, om, eta, etad)
    else:
        T_struct = kinetic_structure_particles(particles, v, om, eta, etad)
    T = T_struct
    Q = ca.SX.zeros(w.shape[0])
    rel_force = {"engine_inertia": [], "slosh_inertia": []}   # (mass, body-frame position) for diagnostics
    mix = _mixing(vehicle)
    gimballed = [e for e in vehicle.engines if e.gimballed]
    thrust_force_total = ca.SX.zeros(3)
    thrust_moment_origin = ca.SX.zeros(3)
    thrust_vectors = {}
    # gimballed engines: bodies hinged at the gimbal, riding on the elastic motion of their station
    for k, e in enumerate(gimballed):
        dp, dy = dlt[2 * k], dlt[2 * k + 1]
        dpd, dyd = dltd[2 * k], dltd[2 * k + 1]
        gpt = P[f"eng.{e.name}.c"] + (ca.mtimes(P[f"eng.{e.name}.A"], eta) if n else 0)
        theta = ca.mtimes(P[f"eng.{e.name}.B"], eta) if n else ca.DM.zeros(3)
        rz, ry = _gimbal_rotation(dp, dy)
        axis0 = ca.mtimes([rz, ry, ca.DM([1, 0, 0])])
        axis = axis0 + _cross(theta, axis0)
        cg = gpt - e.arm * axis
        vel = point_velocity(cg)
        om_rel = ca.vertcat(0, 0, -dpd) + ca.mtimes(rz, ca.vertcat(0, -dyd, 0))
        om_e = om + (ca.mtimes(P[f"eng.{e.name}.B"], etad) if n else 0) + om_rel
        inertia_cg = (e.inertia_gimbal - e.mass * e.arm**2) * (ca.SX.eye(3) - ca.mtimes(axis0, axis0.T))
        T += 0.5 * e.mass * ca.dot(vel, vel) + 0.5 * ca.mtimes([om_e.T, inertia_cg, om_e])
        Q += generalized(cg, e.mass * g_b)
        rel_force["engine_inertia"].append((e.mass, cg))
        thrust_vectors[e.name] = (gpt, axis)
    # fixed engines: thrust along the (elastically rotated) body axis at their thrust point
    for e in vehicle.engines:
        if e.gimballed:
            continue
        tpt = P[f"thr.{e.name}.c"] + (ca.mtimes(P[f"thr.{e.name}.A"], eta) if n else 0)
        theta = ca.mtimes(P[f"thr.{e.name}.B"], eta) if n else ca.DM.zeros(3)
        thrust_vectors[e.name] = (tpt, ca.DM([1, 0, 0]) + _cross(theta, ca.DM([1, 0, 0])))
    thrust_mag = {}
    for e in vehicle.engines:
        mag = _on(t, e.ignition_time, e.cutoff_time) * (e.thrust_vac - p_amb * e.exit_area)
        thrust_mag[e.name] = mag
        pt, axis = thrust_vectors[e.name]
        force = mag * axis
        Q += generalized(pt, force)
        thrust_force_total += force
        thrust_moment_origin += _cross(pt, force)
    # slosh particles
    slosh_pos = []
    for j, name in enumerate(L.slosh):
        key = f"slosh.{name}"
        m_s = P[key + ".m"][0]
        sy, sz = sig[2 * j], sig[2 * j + 1]
        base = P[key + ".c"] + (ca.mtimes(P[key + ".A"], eta) if n else 0)
        kind = model.options["slosh_kinds"][name.rsplit(".", 1)[0]]
        if kind == "spring-mass":
            pos = base + ca.vertcat(0, sy, sz)
        else:
            length = P[key + ".L"][0]
            pos = base + ca.vertcat(-ca.sqrt(length**2 - sy**2 - sz**2), sy, sz)
        vel = point_velocity(pos)
        T += 0.5 * m_s * ca.dot(vel, vel)
        Q += generalized(pos, m_s * g_b)
        rel_force["slosh_inertia"].append((m_s, pos))
        slosh_pos.append(pos)

    # ---------------------------------------------------------------- aerodynamics
    nst = len(model.strips.stations)
    v_rel_origin = v - wind_b
    speed = smooth_norm(v_rel_origin, V_EPS)
    mach = speed / a_snd
    cn = model.strips.table.casadi(mach) if len(model.strips.mach) > 1 else ca.DM(model.strips.cn_alpha[0])
    cn = cn * P["cn_scale"][0]           # a datum of p: dispersions scale the normal force without a rebuild
    sref = model.strips.reference_area
    strip_c, strip_a, strip_b = P["strip.c"], P["strip.A"], P["strip.B"]
    F_aero = ca.SX.zeros(3)
    M_aero = ca.SX.zeros(3)
    F_aero_rigid = ca.SX.zeros(3)
    M_aero_rigid = ca.SX.zeros(3)
    # diagnostics: the loads without the rotation and elastic velocities (-> aerodynamic damping) and without
    # the elastic velocities alone (-> aerodynamic damping caused by the elastic motion)
    F_aero_static, M_aero_static = ca.SX.zeros(3), ca.SX.zeros(3)
    F_aero_noel, M_aero_noel = ca.SX.zeros(3), ca.SX.zeros(3)
    ex = ca.DM([1, 0, 0])

    def strip_load(pj, vj, thj):
        vr = vj - wind_b
        axis = ex + _cross(thj, ex)
        vn = vr - ca.dot(vr, axis) / ca.dot(axis, axis) * axis
        return -0.5 * rho * smooth_norm(vr, V_EPS) * sref * vn

    for j in range(nst):
        cj = strip_c[j, :].T
        if n:
            Aj = ca.reshape(strip_a[j, :], 3, n)
            Bj = ca.reshape(strip_b[j, :], 3, n)
            pj = cj + ca.mtimes(Aj, eta)
            vj = v + _cross(om, pj) + ca.mtimes(Aj, etad)
            thj = ca.mtimes(Bj, eta)
        else:
            Aj = None
            pj, vj, thj = cj, v + _cross(om, cj), ca.DM.zeros(3)
        f = cn[j] * strip_load(pj, vj, thj)
        f_rigid = cn[j] * strip_load(cj, v + _cross(om, cj), ca.DM.zeros(3))
        f_static = cn[j] * strip_load(pj, v, thj)
        f_noel = cn[j] * strip_load(pj, v + _cross(om, pj), thj)
        F_aero_static += f_static
        M_aero_static += _cross(pj, f_static)
        F_aero_noel += f_noel
        M_aero_noel += _cross(pj, f_noel)
        Q[0:3] += f
        Q[3:6] += _cross(pj, f)
        if n:
            Q[6:6 + n] += ca.mtimes(Aj.T, f)
        F_aero += f
        M_aero += _cross(pj, f)
        F_aero_rigid += f_rigid
        M_aero_rigid += _cross(cj, f_rigid)
    # axial force at the nose
    nose = P["nose.c"].T + (ca.mtimes(ca.reshape(P["nose.A"], 3, n), eta) if n else 0)
    ca_coef = model.strips.axial.casadi(mach)
    f_axial = ca.vertcat(-0.5 * rho * speed * v_rel_origin[0] * sref * ca_coef, 0, 0)
    Q += generalized(nose, f_axial)
    F_aero += f_axial
    M_aero += _cross(nose, f_axial)
    F_aero_rigid += f_axial
    M_aero_rigid += _cross(P["nose.c"].T, f_axial)
    F_aero_static += f_axial
    M_aero_static += _cross(nose, f_axial)
    F_aero_noel += f_axial
    M_aero_noel += _cross(nose, f_axial)

    # ---------------------------------------------------------------- gravity on the structure
    m_struct = P["m"][0]
    S_struct = P["S0"] + (ca.mtimes(P["Seta"], eta) if n else 0)
    if particles is None:
        Q[0:3] += m_struct * g_b
        Q[3:6] += _cross(S_struct, g_b)
        if n:
            Q[6:6 + n] += ca.mtimes(P["Seta"].T, g_b)
    else:
        for i in range(len(particles.mass)):
            p_i = ca.DM(particles.c[i]) + (ca.mtimes(ca.DM(particles.A[i]), eta) if n else 0)
            Q += generalized(p_i, particles.mass[i] * g_b)

    # ---------------------------------------------------------------- elastic, geometric and slosh springs
    m_total = P["m_total"][0]
    a_x = (thrust_force_total[0] + f_axial[0]) / m_total          # rigid specific force from applied loads
    if n:
        kg = a_x * P["Kg_m"] - f_axial[0] * P["Kg_1"]
        for e in vehicle.engines:
            kg -= thrust_mag[e.name] * P[f"Kg_e.{e.name}"]
        K = ca.diag(P["K"]) - kg
        Q[6:6 + n] += -ca.mtimes(K, eta) - P["Dm"] * etad
    a_slosh = a_x if model.options["slosh_axial_accel"] is None else model.options["slosh_axial_accel"]
    for j, name in enumerate(L.slosh):
        key = f"slosh.{name}"
        kind = model.options["slosh_kinds"][name.rsplit(".", 1)[0]]
        m_s, zeta = P[key + ".m"][0], P[key + ".zeta"][0]
        a_pos = ca.fmax(a_slosh, 0) if model.options["slosh_axial_accel"] is None else a_slosh
        if kind == "spring-mass":
            k_s = P[key + ".k_per_a"][0] * a_pos
            c_s = 2 * zeta * ca.sqrt(k_s * m_s + 1e-12)
            Q[6 + n + 2 * j:6 + n + 2 * j + 2] += -k_s * sig[2 * j:2 * j + 2] - c_s * sigd[2 * j:2 * j + 2]
        else:
            c_s = 2 * zeta * m_s * ca.sqrt(a_pos / P[key + ".L"][0] + 1e-12)
            Q[6 + n + 2 * j:6 + n + 2 * j + 2] += -c_s * sigd[2 * j:2 * j + 2]

    # ---------------------------------------------------------------- Lagrange's equations
    pw = ca.gradient(T, w)
    # d/dt (dT/dw) at frozen mass properties, as one forward directional derivative (linear in acc)
    dpw = ca.jtimes(pw, ca.vertcat(w, qe), ca.vertcat(acc, qed))
    dT = ca.gradient(T, qe) if qe.shape[0] else ca.SX(0, 1)
    R_v = dpw[0:3] + _cross(om, pw[0:3]) - Q[0:3]
    R_w = dpw[3:6] + _cross(v, pw[0:3]) + _cross(om, pw[3:6]) - Q[3:6]
    ne = n + ns
    R_e = dpw[6:6 + ne] - dT[0:ne] - Q[6:6 + ne]
    # gimbal rows: second-order actuators from the mixed commands (rate and angle limits)
    R_d = []
    for k, e in enumerate(gimballed):
        cmd = ca.mtimes(ca.DM(mix[e.name]), u[0:3])
        act = e.actuator
        wn = 2 * np.pi * act.frequency_hz
        lim = np.radians(act.angle_limit_deg)
        rate = np.radians(act.rate_limit_deg_s)
        for d in range(2):
            idx = 2 * k + d
            target = ca.fmin(ca.fmax(cmd[d], -lim), lim)
            rate_des = ca.fmin(ca.fmax(wn / (2 * act.damping) * (target - dlt[idx]), -rate), rate)
            R_d.append(acc[6 + ne + idx] - 2 * act.damping * wn * (rate_des - dltd[idx]))
    residual = ca.vertcat(R_v, R_w, R_e, *R_d)

    # ---------------------------------------------------------------- kinematics
    xd = ca.vertcat(ca.mtimes(cbl, v), quat_rate(q, om, QUAT_GAIN), qed, acc)

    # ---------------------------------------------------------------- energy and momentum
    V_pot = 0
    if n:
        V_pot += 0.5 * ca.dot(P["K"] * eta, eta)
    for j, name in enumerate(L.slosh):
        kind = model.options["slosh_kinds"][name.rsplit(".", 1)[0]]
        if kind == "spring-mass" and model.options["slosh_axial_accel"] is not None:
            V_pot += 0.5 * P[f"slosh.{name}.k_per_a"][0] * a_slosh * ca.dot(sig[2 * j:2 * j + 2], sig[2 * j:2 * j + 2])
    # gravity potential of the whole vehicle: -m g . r_cg (launch frame)
    first_moment = S_struct
    for m_i, pos in rel_force["engine_inertia"] + rel_force["slosh_inertia"]:
        first_moment = first_moment + m_i * pos
    r_cg_b = first_moment / m_total
    V_pot += -m_total * ca.dot(g_l, r_l + ca.mtimes(cbl, r_cg_b))
    p_lin = ca.mtimes(cbl, pw[0:3])
    h_ang = ca.mtimes(cbl, pw[3:6]) + _cross(r_l, p_lin)

    # ---------------------------------------------------------------- outputs
    outs: list[tuple[str, str, ca.SX]] = []

    def add(name, unit, expr):
        outs.append((name, unit, expr))

    v_cg = v + _cross(om, r_cg_b) - wind_b
    alpha = ca.atan2(-v_cg[1], v_cg[0])
    beta = ca.atan2(v_cg[2], v_cg[0])
    qdyn = 0.5 * rho * ca.dot(v_cg, v_cg)
    add("alpha", "rad", alpha)
    add("beta", "rad", beta)
    add("alpha_total", "rad", ca.atan2(ca.sqrt(v_cg[1] ** 2 + v_cg[2] ** 2 + 1e-300), v_cg[0]))
    add("dynamic_pressure", "Pa", qdyn)
    add("q_alpha", "Pa rad", qdyn * alpha)
    add("q_beta", "Pa rad", qdyn * beta)
    add("mach", "-", mach)
    add("altitude", "m", altitude)
    add("airspeed", "m/s", speed)
    add("axial_accel", "m/s^2", a_x)
    add("mass", "kg", m_total)
    add("cg_station", "m", model.s_ref - r_cg_b[0])
    # forces and moments about the instantaneous CG, per source
    accel_origin = acc[0:3] + _cross(om, v)
    sources = {
        "aero": (F_aero, M_aero),
        "aero_elastic": (F_aero - F_aero_rigid, M_aero - M_aero_rigid),
        "aero_damping": (F_aero - F_aero_static, M_aero - M_aero_static),
        "aero_elastic_damping": (F_aero - F_aero_noel, M_aero - M_aero_noel),
        "thrust": (thrust_force_total, thrust_moment_origin),
        "gravity": (m_total * g_b, _cross(r_cg_b, m_total * g_b)),
    }
    for label, bodies in rel_force.items():
        f_tot, m_tot_ = ca.SX.zeros(3), ca.SX.zeros(3)
        for m_i, pos in bodies:
            rel_acc = ca.jtimes(ca.jtimes(pos, qe, qed), qe, qed) + ca.jtimes(pos, qe, acc[6:]) \
                + 2 * _cross(om, ca.jtimes(pos, qe, qed))
            f_i = -m_i * rel_acc
            f_tot += f_i
            m_tot_ += _cross(pos, f_i)
        sources[label] = (f_tot, m_tot_)
    total_f, total_m = ca.SX.zeros(3), ca.SX.zeros(3)
    for label, (f_s, m_o) in sources.items():
        m_cg = m_o - _cross(r_cg_b, f_s)
        for a_i, ax in enumerate("xyz"):
            add(f"force.{label}.{ax}", "N", f_s[a_i])
            add(f"moment.{label}.{ax}", "N m", m_cg[a_i])
        if label not in DIAGNOSTIC_SOURCES:
            total_f += f_s
            total_m += m_cg
    for a_i, ax in enumerate("xyz"):
        add(f"force.total.{ax}", "N", total_f[a_i])
        add(f"moment.total.{ax}", "N m", total_m[a_i])
    for i, mname in enumerate(L.modes):
        add(f"Q.{mname}", "N", Q[6 + i])
    for j, sname in enumerate(L.slosh):
        add(f"Q.slosh.{sname}.y", "N", Q[6 + n + 2 * j])
        add(f"Q.slosh.{sname}.z", "N", Q[6 + n + 2 * j + 1])
    # the elastic terms of the slosh equations: the part of d/dt(dT/d sigma_dot) that comes from the elastic
    # accelerations and velocities (the inertial forcing of the slosh mass by the bending of its tank station)
    if n and ns:
        d_w = ca.vertcat(ca.DM.zeros(6), acc[6:6 + n], ca.DM.zeros(acc.shape[0] - 6 - n))
        d_q = ca.vertcat(etad, ca.DM.zeros(qe.shape[0] - n))
        el = ca.jtimes(pw[6 + n:6 + n + ns], ca.vertcat(w, qe), ca.vertcat(d_w, d_q))
    else:
        el = ca.DM.zeros(ns)
    for j, sname in enumerate(L.slosh):
        add(f"slosh_elastic.{sname}.y", "N", el[2 * j])
        add(f"slosh_elastic.{sname}.z", "N", el[2 * j + 1])
    # elastic displacement, rotation and internal loads at the output stations
    nout = len(model.output_stations)
    for k in range(nout):
        if n:
            A_o = ca.reshape(P["out.A"][k, :], 3, n)
            B_o = ca.reshape(P["out.B"][k, :], 3, n)
            ld = ca.reshape(P["out.loads"][k, :], 4, n)
            disp, rot, loads = ca.mtimes(A_o, eta), ca.mtimes(B_o, eta), ca.mtimes(ld, eta)
        else:
            disp = rot = ca.DM.zeros(3)
            loads = ca.DM.zeros(4)
        for a_i, ax in enumerate("xyz"):
            add(f"disp.{ax}.{k}", "m", disp[a_i])
        for a_i, ax in enumerate("xyz"):
            add(f"rot.{ax}.{k}", "rad", rot[a_i])
        add(f"load.Mx.{k}", "N m", loads[0])
        add(f"load.My.{k}", "N m", loads[1])
        add(f"load.Mz.{k}", "N m", loads[2])
        add(f"load.N.{k}", "N", loads[3])
    for j, sname in enumerate(L.slosh):
        add(f"slosh.{sname}.y", "m", sig[2 * j])
        add(f"slosh.{sname}.z", "m", sig[2 * j + 1])
    # sensors: rigid plus local elastic motion
    for k, s in enumerate(vehicle.sensors):
        c_s = P["sensor.c"][k, :].T
        if n:
            A_s = ca.reshape(P["sensor.A"][k, :], 3, n)
            B_s = ca.reshape(P["sensor.B"][k, :], 3, n)
            pos = c_s + ca.mtimes(A_s, eta)
            rate = om + ca.mtimes(B_s, etad)
            pd, pdd = ca.mtimes(A_s, etad), ca.mtimes(A_s, acc[6:6 + n])
        else:
            pos, rate, pd, pdd = c_s, om, ca.DM.zeros(3), ca.DM.zeros(3)
        if s.kind == "rate_gyro":
            for a_i, ax in enumerate("xyz"):
                add(f"sensor.{s.name}.{ax}", "rad/s", rate[a_i])
        else:
            a_pt = accel_origin + _cross(acc[3:6], pos) + _cross(om, _cross(om, pos)) + 2 * _cross(om, pd) + pdd
            f_spec = a_pt - g_b
            for a_i, ax in enumerate("xyz"):
                add(f"sensor.{s.name}.{ax}", "m/s^2", f_spec[a_i])
    # attitude error against the nominal pitch program (body axes, small-angle vector)
    theta_ref = ca.interpolant("theta_ref", "linear", [model.trajectory.times], model.trajectory.pitch)(t)
    q_ref = ca.vertcat(ca.cos(theta_ref / 2), 0, 0, ca.sin(theta_ref / 2))
    from rocketflex.casadi_tools import quat_conj, quat_multiply

    q_err = quat_multiply(quat_conj(q_ref), q)
    att = 2 * ca.sign(q_err[0] + 1e-300) * q_err[1:4] / ca.sqrt(qn2)
    for a_i, ax in enumerate("xyz"):
        add(f"att_err.{ax}", "rad", att[a_i])
    add("theta_ref", "rad", theta_ref)
    for a_i, ax in enumerate("xyz"):
        add(f"omega_b.{ax}", "rad/s", om[a_i])
    add("quat_norm_error", "-", ca.sqrt(qn2) - 1)
    add("energy.kinetic", "J", T)
    add("energy.potential", "J", V_pot)

    # SX Functions with the vehicle data p as an input (cheap to evaluate: no interpolation inside), and
    # MX wrappers that evaluate p = params(t) once per call (the reference model freezes p at its slice)
    inputs = {"t": t, "x": x, "a": acc, "u": u, "p": p_sym}
    fns = {
        "residual": function("residual_p", inputs, {"R": residual}),
        "xdot": function("xdot_p", inputs, {"xdot": xd}),
        "outputs": function("outputs_p", inputs, {"y": ca.vertcat(*[o[2] for o in outs])}),
        "energy": function("energy_p", {"t": t, "x": x, "u": u, "p": p_sym},
                           {"T": T, "V": V_pot, "H_L": h_ang, "P_L": p_lin}),
    }
    frozen = ca.DM(model.packer.pack(model.slices[model.options["slice_index"]].arrays)) if particles is not None \
        else None
    tm, xm = ca.MX.sym("t"), ca.MX.sym("x", x.shape[0])
    am, um = ca.MX.sym("a", acc.shape[0]), ca.MX.sym("u", u.shape[0])
    pm = frozen if frozen is not None else params(tm)
    for name, fn in fns.items():
        model.functions[name + "_p"] = fn
        args, names = ([tm, xm, um], ["t", "x", "u"]) if name == "energy" else ([tm, xm, am, um], ["t", "x", "a", "u"])
        model.functions[name] = ca.Function(name, args, fn.call(args + [pm]), names, fn.name_out())
    model._symbols = {"t": t, "x": x, "a": acc, "u": u, "p": p_sym, "y": [o[2] for o in outs]}
    model.output_names = tuple(o[0] for o in outs)
    model.output_units = tuple(o[1] for o in outs)


def _wind_model(vehicle: Vehicle) -> WindModel:
    w = vehicle.flight.wind
    kw = {}
    if w.gust is not None:
        kw.update(gust_altitude=w.gust.altitude, gust_thickness=w.gust.thickness, gust_speed=w.gust.speed,
                  gust_direction_deg=w.gust.direction_deg)
    if w.shear is not None:
        kw.update(shear_altitude=w.shear.altitude, shear_thickness=w.shear.thickness,
                  shear_speed_change=w.shear.speed_change)
    return WindModel(np.array(w.altitude), np.array(w.speed), np.array(w.direction_deg), **kw)
