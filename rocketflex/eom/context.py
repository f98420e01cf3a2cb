r"""The shared context of the contributions to the equations of motion (module assemble.py).

One :class:`Context` holds the CasADi symbols (t, x, a, u and the vehicle data vector p), the data unpacked by
name (``P``), every coordinate and speed taken from the layout's slices, the vehicle and the build options, and
the environment in body axes. Each contribution (package ``contributions``) is a function of the context that
returns a :class:`Contribution`; quantities that several of them need are computed once through
:meth:`Context.once`, so that every CasADi node exists once (the instruction count of the residual does not
depend on how many contributions read a quantity).

Coordinates q = (r_L, quaternion, eta, sigma, delta), speeds w = (v, omega, eta_dot, sigma_dot, delta_dot)
(docs/eom.md); the elastic, slosh and gimbal coordinates together are q_e = (eta, sigma, delta).
Body frame B: origin at station ``s_ref``, x forward (x = s_ref - s), docs/conventions.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Protocol

import casadi as ca
import numpy as np

from rocketflex.aero.atmosphere import us76_casadi
from rocketflex.aero.wind import wind_model
from rocketflex.casadi_tools import quat_to_dcm
from rocketflex.vehicle.schema import G0, Vehicle

if TYPE_CHECKING:
    from rocketflex.aero.strips import AeroStrips
    from rocketflex.eom.data import Particles
    from rocketflex.eom.layout import Layout
    from rocketflex.eom.pack import Packer


class ReferenceTrajectory(Protocol):
    """What the plant reads of the nominal ascent (rocketflex.guidance.trajectory.NominalTrajectory is one): the pitch
    program for the attitude-error outputs, the axial acceleration for the modal slices, the state for
    ``initial_state``."""

    times: np.ndarray
    pitch: np.ndarray            # rad, body axis from vertical toward downrange
    axial_accel: np.ndarray      # m/s^2
    velocity: np.ndarray         # (n, 2) launch-frame (x_up, y_downrange) m/s

    def at(self, t: float) -> dict[str, float]: ...

    def pitch_rate(self, t: float) -> float: ...


@dataclass(frozen=True)
class ModelOptions:
    """How the equations were built (see :func:`rocketflex.eom.model.build_model`)."""

    slosh_axial_accel: float | None      # fixed apparent axial acceleration of the slosh springs [m/s^2], or None
    reference: bool                      # the reference particle-sum model, frozen at one slice
    slice_index: int                     # the slice of the reference model
    slosh_kinds: dict[str, str]          # tank name -> slosh analog kind ("spring-mass" or "pendulum")
    #: per modal slice, the eigenvalue label of each modal coordinate: the mode it stands for at that slice
    #: (rocketflex.eom.layout.current_mode_labels; read by rocketflex.analysis.labels.mode_labels_at)
    mode_labels: tuple[tuple[str, ...], ...] = ()
    #: modal truncation with static correction (rocketflex.eom.residualize, docs/structure.md): the cut [Hz], the
    #: residualised modes (static, not states) and every mode of the data in data order (empty: no truncation)
    residualize_above_hz: float | None = None
    residual_modes: tuple[str, ...] = ()
    full_modes: tuple[str, ...] = ()


@dataclass
class Contribution:
    """What one physical effect adds to the equations of motion (all in body axes).

    T: kinetic energy [J]; V: potential energy [J] (the energy diagnostic only); Q: generalized forces on the
    rows of the speeds (n_w,), or None; loads: per output source, (force [N], moment about the body origin
    [N m]); bodies: (mass [kg], body-frame position) of the masses that move relative to the body frame.
    """

    T: object = 0
    V: object = 0
    Q: object = None
    loads: dict = field(default_factory=dict)
    bodies: tuple = ()


@dataclass(frozen=True)
class Environment:
    """Attitude, atmosphere, gravity and wind at the vehicle (launch frame L: x up, y downrange)."""

    cbl: object                  # body -> launch rotation of the (not necessarily unit) quaternion
    qn2: object                  # |q|^2
    clb: object                  # launch -> body, the exact inverse cbl^T / |q|^2
    altitude: object             # m
    rho: object                  # kg/m^3
    p_amb: object                # Pa
    a_snd: object                # m/s
    g_l: object                  # gravity, launch axes [m/s^2]
    g_b: object                  # gravity, body axes
    wind_b: object               # wind velocity (profile, gust, shear and the gust input u), body axes [m/s]


class Context:
    """Symbols, data, slices and environment shared by the contributions (module docstring)."""

    def __init__(self, vehicle: Vehicle, layout: Layout, packer: Packer, strips: AeroStrips, options: ModelOptions,
                 trajectory: ReferenceTrajectory, s_ref: float, output_stations: np.ndarray,
                 particles: Particles | None = None):
        self.vehicle, self.layout, self.strips, self.options = vehicle, layout, strips, options
        self.trajectory, self.s_ref, self.output_stations = trajectory, s_ref, output_stations
        self.particles = particles
        L = layout
        self.t = ca.SX.sym("t")
        self.x = ca.SX.sym("x", len(L.states))
        self.a = ca.SX.sym("a", len(L.speeds))
        self.u = ca.SX.sym("u", len(L.inputs))
        self.p = ca.SX.sym("p", packer.size)         # the time-varying vehicle data, p(t) = params(t)
        self.P = packer.unpack(self.p)
        self.n = L.n_modes
        coords, self.w = self.x[:len(L.coords)], self.x[len(L.coords):]
        self.r_l, self.q = coords[L.sl("r_L")], coords[L.sl("q")]
        self.eta, self.sig, self.dlt = coords[L.sl("eta")], coords[L.sl("slosh")], coords[L.sl("delta")]
        self.v, self.om = self.w[L.sl("v_b")], self.w[L.sl("omega_b")]
        self.etad, self.sigd, self.dltd = self.w[L.sl("eta_dot")], self.w[L.sl("slosh_dot")], self.w[L.sl("delta_dot")]
        self.qe = ca.vertcat(self.eta, self.sig, self.dlt)
        self.qed = ca.vertcat(self.etad, self.sigd, self.dltd)
        self.qedd = self.a[L.sl("eta_dot").start:]                 # the accelerations of q_e
        self._memo: dict = {}

    def once(self, fn):
        """fn(self), computed on the first call only (quantities that several contributions read)."""
        if fn not in self._memo:
            self._memo[fn] = fn(self)
        return self._memo[fn]

    def zeros_q(self) -> ca.SX:
        """A generalized-force vector (one row per speed), zero."""
        return ca.SX.zeros(self.w.shape[0])

    def point_velocity(self, p):
        """Body-axes velocity of a body-frame point p(q_e) (linear in the speeds)."""
        return self.v + ca.cross(self.om, p) + ca.jtimes(p, self.qe, self.qed)

    def generalized(self, p, force):
        """Generalized force of a force (body axes) applied at p(q_e): (dV_p/dw)^T F (Kane; reverse mode)."""
        return ca.jtimes(self.point_velocity(p), self.w, force, True)

    def on_structure(self, key: str):
        """Body-frame position c + A eta of the point ``key`` of the data (``key.c``, ``key.A``)."""
        return self.P[key + ".c"] + (ca.mtimes(self.P[key + ".A"], self.eta) if self.n else 0)

    def section_rotation(self, key: str):
        """Small elastic rotation B eta of the section at the point ``key`` of the data (``key.B``)."""
        return ca.mtimes(self.P[key + ".B"], self.eta) if self.n else ca.DM.zeros(3)

    @cached_property
    def env(self) -> Environment:
        vehicle = self.vehicle
        q = self.q
        cbl = quat_to_dcm(q)
        qn2 = ca.dot(q, q)
        clb = cbl.T / qn2                                      # launch -> body (exact inverse for non-unit q)
        altitude = vehicle.flight.launch_altitude + self.r_l[0]
        if vehicle.flight.atmosphere:
            rho, p_amb, a_snd = us76_casadi(altitude)
        else:
            rho, p_amb, a_snd = 0.0, 0.0, 340.0
        g_l = ca.vertcat(-G0 if vehicle.flight.gravity else 0.0, 0, 0)
        g_b = ca.mtimes(clb, g_l)
        gust = self.u[self.layout.sl("wind_gust")]
        wind_l = (wind_model(vehicle).casadi(altitude) if vehicle.flight.atmosphere else ca.DM.zeros(3)) + gust
        return Environment(cbl, qn2, clb, altitude, rho, p_amb, a_snd, g_l, g_b, ca.mtimes(clb, wind_l))
