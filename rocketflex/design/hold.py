"""The shipped rigid attitude hold: a gain-scheduled PD with a first-order roll-off, as a CasADi Function.

Pitch (about z_b), yaw (about y_b) and roll (about x_b) channels, each

    u_raw = -K_p(t) e - K_d(t) (omega - omega_ref),     tau du/dt = u_raw - u,

with e the attitude error against the nominal pitch program (output ``att_err.*``) and omega_ref the
program's pitch rate. It feeds back the rigid-body attitude and rates (not the sensors), so it cannot
destabilise the flexible modes through the gyros; the control issue replaces it with a sensor-based design
with bending filters. Gains place the rigid closed-loop poles at ``omega_c`` with damping ``zeta`` against
the rigid short-period model  I theta'' = M_delta delta + M_alpha theta  at each time of flight:

    K_p = (omega_c^2 + mu_alpha)/mu_c,   K_d = 2 zeta omega_c / mu_c,
    mu_c = M_delta / I,   mu_alpha = q S_ref C_N_alpha (s_cg - s_cp) / I   (> 0: statically unstable).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from rocketflex.aero.atmosphere import us76
from rocketflex.aero.strips import aero_strips
from rocketflex.casadi_tools import function
from rocketflex.eom import layout as lay
from rocketflex.vehicle.mass import MassModel

CHANNELS = lay.CHANNELS


@dataclass
class AttitudeHold:
    """Feedback law ``law(t, xc, y) -> (xc_dot, u)`` on the model outputs (see module docstring).

    Attributes
    ----------
    law : casadi.Function
        ``attitude_hold(t, xc, y) -> (xc_dot, u)``: ``t`` [s], controller states ``xc`` (the three filtered
        commands [rad]), model outputs ``y``; gimbal commands ``u`` (pitch, yaw, roll) [rad].
    n_states : int
        Number of controller states (3).
    times : (n_t,) ndarray
        Gain schedule times [s] (the gains are interpolated linearly, held outside).
    kp : (n_t, 3) ndarray
        Attitude gains ``K_p`` (pitch, yaw, roll) [rad of command per rad of error].
    kd : (n_t, 3) ndarray
        Rate gains ``K_d`` (pitch, yaw, roll) [rad of command per rad/s, i.e. s].
    tau : float
        Roll-off time constant [s].
    """

    law: ca.Function
    n_states: int
    times: np.ndarray
    kp: np.ndarray      # (n_t, 3) pitch, yaw, roll
    kd: np.ndarray
    tau: float

    @property
    def state_names(self) -> tuple[str, ...]:
        """One roll-off state per channel: ``controller.pitch.0``, ``controller.yaw.0``, ``controller.roll.0``."""
        return tuple(lay.controller_state_name(c, 0) for c in CHANNELS)


def attitude_hold(model, omega_c: float = 1.5, zeta: float = 0.7, omega_roll: float = 2.0, tau: float = 0.1,
                  ) -> AttitudeHold:
    """Design the rigid attitude hold for a :class:`rocketflex.eom.model.CoupledModel`.

    Parameters
    ----------
    model : CoupledModel
        The model (its vehicle, trajectory and output names).
    omega_c : float
        Rigid pitch and yaw closed-loop natural frequency [rad/s].
    zeta : float
        Closed-loop damping ratio of every channel [-].
    omega_roll : float
        Roll closed-loop natural frequency [rad/s].
    tau : float
        Roll-off time constant of the commands [s].

    Returns
    -------
    AttitudeHold
        The feedback law with its gain schedule (30 times over the trajectory; gains held after the last
        gimballed cutoff).
    """
    vehicle = model.vehicle
    mm = MassModel(vehicle)
    traj = model.trajectory
    strips = aero_strips(vehicle)
    times = np.linspace(0.0, traj.times[-1], 30)
    # gains are designed while the gimballed engines burn; after their cutoff the last gains are held
    t_cut = max((e.cutoff_time for e in vehicle.engines if e.gimballed), default=float(traj.times[-1]))
    kp, kd = [], []
    for t in np.minimum(times, t_cut - 1.0):
        mp = mm.at(float(t))
        nom = traj.at(float(t))
        i_lat = 0.5 * (mp.inertia[1, 1] + mp.inertia[2, 2])
        i_roll = mp.inertia[0, 0]
        m_delta, m_roll = 0.0, 0.0
        p_amb = float(us76(nom["altitude"]).pressure) if vehicle.flight.atmosphere else 0.0
        for e in vehicle.engines:
            if e.gimballed and e.ignition_time <= t < e.cutoff_time:
                thrust = e.thrust_vac - p_amb * e.exit_area
                m_delta += thrust * (e.station - mp.cg_station)
                m_roll += thrust * e.radial_offset
        m_delta = max(m_delta, 1e-6)
        m_roll = max(m_roll, 1e-6)
        mu_c, mu_r = m_delta / i_lat, m_roll / i_roll
        q_s_cn = nom["dynamic_pressure"] * strips.reference_area * strips.total(nom["mach"])
        # no normal force (vacuum, or no aerodynamic data): no aerodynamic moment, and no centre of pressure
        mu_a = q_s_cn * (mp.cg_station - strips.center_of_pressure(nom["mach"])) / i_lat if q_s_cn else 0.0
        kp_p = (omega_c**2 + max(mu_a, 0.0)) / mu_c
        kd_p = 2 * zeta * omega_c / mu_c
        kp.append([kp_p, kp_p, omega_roll**2 / mu_r])
        kd.append([kd_p, kd_p, 2 * zeta * omega_roll / mu_r])
    kp, kd = np.array(kp), np.array(kd)
    names = model.output_names
    meas = [lay.measurements(c) for c in CHANNELS]
    idx_e = [names.index(next(iter(m["attitude"]))) for m in meas]
    idx_w = [names.index(next(iter(m["rate"]))) for m in meas]
    t = ca.SX.sym("t")
    xc = ca.SX.sym("xc", 3)
    y = ca.SX.sym("y", len(names))
    kp_f = ca.interpolant("kp", "linear", [times], kp.ravel(order="C"))
    kd_f = ca.interpolant("kd", "linear", [times], kd.ravel(order="C"))
    tc = ca.fmin(ca.fmax(t, times[0]), times[-1])
    theta_dot = ca.interpolant("theta_dot", "linear", [traj.times], np.gradient(traj.pitch, traj.times))(tc)
    e = ca.vertcat(*[y[i] for i in idx_e])
    w = ca.vertcat(*[y[i] for i in idx_w]) - ca.vertcat(theta_dot, 0, 0)
    raw = -kp_f(tc) * e - kd_f(tc) * w
    law = function("attitude_hold", {"t": t, "xc": xc, "y": y}, {"xc_dot": (raw - xc) / tau, "u": xc})
    return AttitudeHold(law, 3, times, kp, kd, tau)
