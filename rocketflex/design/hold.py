"""Attitude control of the three channels, and the shipped rigid attitude hold.

One object, three forms. An :class:`AttitudeHold` (the shipped hold, or its extension
:class:`rocketflex.design.classical.ClassicalDesign` with sensors, filters and delay) gives

- :meth:`AttitudeHold.controller`: the ``control.StateSpace`` of one channel at one time, named signals
  (for :func:`rocketflex.design.margins.loop_margins` and python-control);
- :meth:`AttitudeHold.closed_loop`: the channels closed around a
  :class:`rocketflex.analysis.linearize.LinearModel` (stability, sweeps, the Monte Carlo);
- :attr:`AttitudeHold.law`: the CasADi feedback law ``(t, xc, y) -> (xc_dot, u)`` on the model outputs for
  :func:`rocketflex.analysis.simulate.simulate` (``feedback=hold``).

All three come from the same gain schedule, sections (:mod:`rocketflex.design.filters`) and measurement rows
(:func:`rocketflex.eom.layout.measurements`), so the law linearised at a time is the StateSpace and the closed
loop is the StateSpace closed around the plant (tested).

The shipped hold. Pitch (about z_b), yaw (about y_b) and roll (about x_b) channels, each

    u_raw = -K_p(t) e - K_d(t) (omega - omega_ref),     tau du/dt = u_raw - u,

with e the attitude error against the nominal pitch program (output ``att_err.*``) and omega_ref the
program's pitch rate (the nonlinear law only: the linear forms act on perturbations). It feeds back the
rigid-body attitude and rates (not the sensors), so it cannot destabilise the flexible modes through the gyros;
:mod:`rocketflex.design.classical` adds gyro blending and bending filters. Gains place the rigid closed-loop
poles at ``omega_c`` with damping ``zeta`` against the rigid short-period model
I theta'' = M_delta delta + M_alpha theta  at each time of flight:

    K_p = (omega_c^2 + mu_alpha)/mu_c,   K_d = 2 zeta omega_c / mu_c,
    mu_c = M_delta / I,   mu_alpha = q S_ref C_N_alpha (s_cg - s_cp) / I   (> 0: statically unstable).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType

import casadi as ca
import control
import numpy as np

from rocketflex.aero.atmosphere import us76
from rocketflex.aero.strips import aero_strips
from rocketflex.casadi_tools import function, time_interpolant
from rocketflex.design.filters import rolloff, section
from rocketflex.eom import layout as lay
from rocketflex.errors import VehicleError
from rocketflex.interp import interp_rows
from rocketflex.vehicle.mass import MassModel

CHANNELS = lay.CHANNELS
#: number of gain-schedule times over the trajectory
N_SCHEDULE = 30


@dataclass
class AttitudeHold:
    """The attitude-control object: gain-scheduled PD with a first-order roll-off per channel (module docstring).

    As built by :func:`attitude_hold`, the shipped rigid hold: PD on the rigid attitude and rate, no filter, no
    delay (``rate_sensors``, ``filters`` and ``delay`` are class constants here). The base of
    :class:`rocketflex.design.classical.ClassicalDesign`, which makes them fields (gyros, filters, delay). Pass it
    as ``simulate(..., feedback=hold)`` (:attr:`law`), to ``loop_margins(lm, hold)``, or close it around a linear
    model (:meth:`closed_loop`).

    Attributes
    ----------
    times : (n_t,) ndarray
        Gain schedule times [s] (the gains are interpolated linearly, held outside).
    kp : (n_t, 3) ndarray
        Attitude gains ``K_p`` (pitch, yaw, roll) [rad of command per rad of error].
    kd : (n_t, 3) ndarray
        Rate gains ``K_d`` (pitch, yaw, roll) [rad of command per rad/s, i.e. s].
    tau : float
        Roll-off time constant [s].
    output_names : tuple of str
        The model's output names (what the law reads); empty: no law (the linear forms need none).
    program_rate : tuple
        ``(times [s], nominal pitch rate [rad/s])`` subtracted from the pitch rate in the nonlinear law.
    """

    times: np.ndarray
    kp: np.ndarray                      # (n_t, 3) pitch, yaw, roll
    kd: np.ndarray
    tau: float
    output_names: tuple[str, ...] = ()
    program_rate: tuple = ((0.0, 1.0), (0.0, 0.0))        # (times, nominal pitch rate [rad/s])
    _law: ca.Function | None = field(default=None, init=False, repr=False, compare=False)
    _law_states: tuple = field(default=(), init=False, repr=False, compare=False)

    #: names of the law's Function and of the controllers' python-control systems
    LAW_NAME = "attitude_hold"
    SYSTEM_NAME = "hold"
    # the shipped hold's sensors, filters and delay (fields of ClassicalDesign)
    rate_sensors = MappingProxyType({})
    sensor_bandwidth_hz = None
    filters = ()
    roll_filters = ()
    delay = 0.0
    sample_rate = None
    pade_order = 2

    @classmethod
    def from_gains(cls, gains) -> AttitudeHold:
        """The shipped hold with the gain schedule of ``gains``.

        Parameters
        ----------
        gains : object
            Anything with ``times``, ``kp``, ``kd`` and ``tau`` (an :class:`AttitudeHold`, which is returned
            as it is, a ``ClassicalDesign``, whose sensors, filters and delay are dropped, or a namespace).

        Returns
        -------
        AttitudeHold
            Rigid rates, no filter, no delay; the law's output names and program rate of ``gains`` if it has
            them.
        """
        if type(gains) is AttitudeHold:
            return gains
        return AttitudeHold(np.asarray(gains.times, dtype=float), np.asarray(gains.kp, dtype=float),
                            np.asarray(gains.kd, dtype=float), float(gains.tau),
                            tuple(getattr(gains, "output_names", ())),
                            getattr(gains, "program_rate", AttitudeHold.program_rate))

    # ------------------------------------------------------------------------------------------ schedule
    def gains(self, t: float, channel: str) -> tuple[float, float]:
        """The scheduled gains of one channel.

        Parameters
        ----------
        t : float
            Time of flight [s].
        channel : str
            ``"pitch"``, ``"yaw"`` or ``"roll"``.

        Returns
        -------
        tuple of float
            ``(K_p [rad/rad], K_d [s])``, interpolated linearly (:func:`rocketflex.interp.interp_rows`).
        """
        k = _channel_index(channel)
        return float(interp_rows(t, self.times, self.kp)[k]), float(interp_rows(t, self.times, self.kd)[k])

    def channel_filters(self, channel: str) -> tuple:
        """The filter sections of one channel.

        Parameters
        ----------
        channel : str
            ``"pitch"``, ``"yaw"`` or ``"roll"``.

        Returns
        -------
        tuple of Filter
            :attr:`roll_filters` for roll, else :attr:`filters` (none for the shipped hold).
        """
        return tuple(self.roll_filters if channel == "roll" else self.filters)

    @property
    def total_delay(self) -> float:
        """tau_d + T/2: the delay the Pade approximation stands for [s] (0 for the shipped hold)."""
        return self.delay + (0.5 / self.sample_rate if self.sample_rate else 0.0)

    def _pade(self):
        if self.total_delay <= 0 or self.pade_order <= 0:
            return None
        return control.ss(control.tf(*control.pade(self.total_delay, self.pade_order)))

    def sensors(self, channel: str) -> dict:
        """The rate blend of one channel as ``{output name: weight}`` (``loop_margins``' ``sensors``).

        Parameters
        ----------
        channel : str
            ``"pitch"``, ``"yaw"`` or ``"roll"``.

        Returns
        -------
        dict of str to float
            ``sensor.<gyro>.<axis>`` -> weight, or ``{"omega_b.<axis>": 1.0}`` without rate sensors.
        """
        return lay.gyro_blend(channel, self.rate_sensors)

    def _sections(self, t, channel: str, *, symbolic: bool = False, delay: bool = True) -> list:
        """The channel's sections after the PD, in order: roll-off, filters, Pade delay (numbers at time ``t``,
        or CasADi expressions of the symbolic time ``t``)."""
        secs = [rolloff(self.tau)]
        for f in self.channel_filters(channel):
            secs.append(section(*f.coefficients(f.frequency_expr(t) if symbolic else f.frequency_hz(t))))
        pade = self._pade() if delay else None
        if pade is not None:
            secs.append((pade.A.tolist(), pade.B.tolist(), pade.C.tolist(), pade.D.tolist()))
        return secs

    # ------------------------------------------------------------------------------------------ linear form
    def controller(self, t: float, channel: str = "pitch", *, delay: bool = False) -> control.StateSpace:
        """The channel's controller at time t: inputs (attitude error, rate), output the command.

        Parameters
        ----------
        t : float
            Time of flight [s] (gains and filter frequencies).
        channel : str
            ``"pitch"``, ``"yaw"`` or ``"roll"``.
        delay : bool
            Append the Pade delay (otherwise ``loop_margins`` applies the exact one).

        Returns
        -------
        control.StateSpace
            Inputs ``att_err_<a>`` [rad] and the rate [rad/s]: the python-control name of the measured signal
            when it is one (``omega_b_<a>`` for the shipped hold, ``sensor_<gyro>_<a>``), ``rate_<a>`` for a
            blend; output ``delta_cmd_<channel>`` [rad]; states ``controller_<channel>_<i>`` (the first
            section's state after the rate lag is the filtered command).

        Raises
        ------
        VehicleError
            For an unknown channel.
        """
        A, B, C, D = self._realisation(t, channel, delay)
        a = lay.CHANNEL_AXIS[channel]
        pc = lay.python_control_name
        blend = self.sensors(channel)
        rate = pc(next(iter(blend))) if len(blend) == 1 and next(iter(blend.values())) == 1.0 else f"rate_{a}"
        return control.ss(A, B, C, D, inputs=[pc(lay.att_err_name(a)), rate], outputs=[pc(lay.command_name(channel))],
                          states=[pc(n) for n in lay.controller_state_names(channel, A.shape[0])],
                          name=pc(f"{self.SYSTEM_NAME}_{channel}_t{t:g}"))

    def _realisation(self, t: float, channel: str, delay: bool):
        """(A, B, C, D) of :meth:`controller`: the PD (with the rate lag), then each section in series, as
        ``control.series`` connects them (the earlier system's states first), in plain numpy."""
        _channel_index(channel)
        kp, kd = self.gains(t, channel)
        if self.sensor_bandwidth_hz:
            ws = 2 * np.pi * self.sensor_bandwidth_hz
            A, B, C, D = np.array([[-ws]]), np.array([[0.0, ws]]), np.array([[-kd]]), np.array([[-kp, 0.0]])
        else:
            A, B, C, D = np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), np.array([[-kp, -kd]])
        for sec in self._sections(t, channel, delay=delay):
            A2, B2, C2, D2 = (np.array(m, dtype=float) for m in sec)
            A = np.block([[A, np.zeros((A.shape[0], A2.shape[0]))], [B2 @ C, A2]])
            B, C, D = np.vstack([B, B2 @ D]), np.hstack([D2 @ C, C2]), D2 @ D
        return A, B, C, D

    def margins(self, lm, channel: str = "pitch", **kw):
        """:func:`loop_margins` of the channel at ``lm.time`` with this design's sensors, delay and ZOH.

        Parameters
        ----------
        lm : LinearModel
            The linear model (with the sensor outputs the blend uses).
        channel : str
            ``"pitch"`` or ``"yaw"``.
        **kw : dict
            Further keyword arguments of :func:`rocketflex.design.margins.loop_margins` (``w_min``, ``modes``, ...).

        Returns
        -------
        Margins
            The loop's margins [dB, deg].
        """
        from rocketflex.design.margins import loop_margins

        return loop_margins(lm, self.controller(lm.time, channel), channel=channel, sensors=self.sensors(channel),
                            delay=self.delay, sample_rate=self.sample_rate, **kw)

    def closed_loop(self, lm, channels=CHANNELS):
        """The ``channels`` (default all three; Pade delay) closed around ``lm``.

        Parameters
        ----------
        lm : LinearModel
            The open-loop linear model (with ``att_err.*`` and the rate outputs the channels read).
        channels : sequence of str
            Channels to close (``"pitch"``, ``"yaw"``, ``"roll"``).

        Returns
        -------
        LinearModel
            States ``lm.states`` + ``controller.<channel>.<i>``, inputs the commands of the open channels and
            the rest (``wind_gust.*``), outputs ``lm``'s.

        Raises
        ------
        VehicleError
            For an unknown channel or a measured signal that is not an output of ``lm``.
        """
        from rocketflex.analysis.linearize import LinearModel

        Cm, Dm = measurement_rows(lm, [(ch, {"rate": self.sensors(ch)}) for ch in channels])
        blocks = [self._realisation(lm.time, ch, True) for ch in channels]
        names = sum((lay.controller_state_names(ch, K[0].shape[0]) for ch, K in zip(channels, blocks, strict=True)),
                    ())
        iu = [lm.inputs.index(lay.command_name(ch)) for ch in channels]
        iw = [i for i in range(len(lm.inputs)) if i not in iu]
        Ak, Bk, Ck, Dk = (_blkdiag([K[i] for K in blocks]) for i in range(4))
        Bu, Bw = lm.B[:, iu], lm.B[:, iw]
        Dmu, Dmw = Dm[:, iu], Dm[:, iw]
        # u = Ck xk + Dk m,  m = Cm z + Dmu u + Dmw w  ->  u = E (Ck xk + Dk Cm z + Dk Dmw w),  E = (I - Dk Dmu)^-1
        E = np.linalg.inv(np.eye(len(iu)) - Dk @ Dmu)
        Uz, Ux, Uw = E @ Dk @ Cm, E @ Ck, E @ Dk @ Dmw
        Mz, Mx, Mw = Cm + Dmu @ Uz, Dmu @ Ux, Dmw + Dmu @ Uw
        A = np.block([[lm.A + Bu @ Uz, Bu @ Ux], [Bk @ Mz, Ak + Bk @ Mx]])
        B = np.vstack([Bw + Bu @ Uw, Bk @ Mw])
        C = np.hstack([lm.C + lm.D[:, iu] @ Uz, lm.D[:, iu] @ Ux])
        D = lm.D[:, iw] + lm.D[:, iu] @ Uw
        return LinearModel(A, B, C, D, tuple(lm.states) + tuple(names), tuple(lm.inputs[i] for i in iw),
                           tuple(lm.outputs), lm.time, lm.op, mode_labels=lm.mode_labels, metadata=lm.metadata)

    def steady_state(self, t: float, command) -> np.ndarray:
        """Controller states of the nonlinear law (its ordering) that hold the command ``command`` at time t.

        Every section is in equilibrium for the constant raw PD command that gives it, zero rate: a trimmed
        start (for the shipped hold, the roll-off states are the command; the PD then acts on the actual
        attitude error).

        Parameters
        ----------
        t : float
            Time of flight [s] (filter frequencies).
        command : sequence of float
            ``delta_cmd`` pitch, yaw, roll [rad].

        Returns
        -------
        ndarray
            ``xc`` of :attr:`law` (size :attr:`n_states`).
        """
        xs = []
        for k, ch in enumerate(CHANNELS):
            secs = [tuple(np.array(m, dtype=float) for m in sec) for sec in self._sections(t, ch)]
            dc = [float((D - C @ np.linalg.solve(A, B))[0, 0]) for A, B, C, D in secs]
            v = float(command[k]) / float(np.prod(dc))
            if self.sensor_bandwidth_hz:
                xs.append(0.0)
            for (A, B, _, _), g in zip(secs, dc, strict=True):
                xs.extend((-np.linalg.solve(A, B) * v).ravel())
                v *= g
        return np.array(xs)

    # ------------------------------------------------------------------------------------------ nonlinear form
    @property
    def n_states(self) -> int:
        """Number of states of the nonlinear law."""
        return self.law.size1_in(1)

    @property
    def state_names(self) -> tuple[str, ...]:
        """Names of the law's states, channel by channel: ``controller.<channel>.<i>``."""
        if self._law is None:
            self._law = self._build_law()
        return self._law_states

    @property
    def law(self) -> ca.Function:
        """CasADi ``law(t, xc, y) -> (xc_dot, u)`` on the model outputs (``simulate(..., feedback=self)``)."""
        if self._law is None:
            self._law = self._build_law()
        return self._law

    def _build_law(self) -> ca.Function:
        names = list(self.output_names)
        t = ca.SX.sym("t")
        y = ca.SX.sym("y", len(names))

        def out(name):
            if name not in names:
                raise VehicleError("design signal", name, "an output of the model")
            return y[names.index(name)]

        pt, pr = self.program_rate
        theta_dot = time_interpolant("theta_dot", np.asarray(pt, dtype=float), np.asarray(pr, dtype=float))(t)
        kp_all = time_interpolant("kp", np.asarray(self.times, dtype=float), np.asarray(self.kp, dtype=float))(t)
        kd_all = time_interpolant("kd", np.asarray(self.times, dtype=float), np.asarray(self.kd, dtype=float))(t)
        plan = [(ch, self._sections(t, ch, symbolic=True)) for ch in CHANNELS]
        counts = [(1 if self.sensor_bandwidth_hz else 0) + sum(len(s[0]) for s in secs) for _, secs in plan]
        xc = ca.SX.sym("xc", sum(counts))
        xdot, cmd, i0 = [], [], 0
        for k, (ch, secs) in enumerate(plan):
            a = lay.CHANNEL_AXIS[ch]
            r = sum(w * out(name) for name, w in self.sensors(ch).items())
            if ch == "pitch":
                r = r - theta_dot
            if self.sensor_bandwidth_hz:
                ws = 2 * np.pi * self.sensor_bandwidth_hz
                xdot.append(ws * (r - xc[i0]))
                r = xc[i0]
                i0 += 1
            u = -(kp_all[k] * out(lay.att_err_name(a)) + kd_all[k] * r)
            # the roll-off (its state the filtered command): tau x' = u - x
            xdot.append((u - xc[i0]) / self.tau)
            u, i0 = xc[i0], i0 + 1
            for A, B, C, D in secs[1:]:
                m = len(A)
                x = [xc[i0 + i] for i in range(m)]
                for i in range(m):
                    xdot.append(sum(A[i][j] * x[j] for j in range(m)) + B[i][0] * u)
                u = sum(C[0][j] * x[j] for j in range(m)) + D[0][0] * u
                i0 += m
            cmd.append(u)
        self._law_states = sum((lay.controller_state_names(ch, n) for (ch, _), n in zip(plan, counts, strict=True)),
                               ())
        return function(self.LAW_NAME, {"t": t, "xc": xc, "y": y},
                        {"xc_dot": ca.vertcat(*xdot), "u": ca.vertcat(*cmd)})


def _channel_index(channel: str) -> int:
    if channel not in CHANNELS:
        raise VehicleError("channel", channel, "pitch, yaw or roll")
    return CHANNELS.index(channel)


def measurement_rows(lm, channels, what: str = "outputs") -> tuple[np.ndarray, np.ndarray]:
    """Rows of C and D of ``lm`` that the controllers read: per ``(channel, sensors)`` the attitude, then the rate.

    Parameters
    ----------
    lm : LinearModel
        The linear model.
    channels : sequence of (str, object)
        ``(channel, sensors)`` pairs, ``sensors`` as :func:`rocketflex.eom.layout.measurements` takes them.
    what : str
        The argument named in the error for a missing signal.

    Returns
    -------
    Cm, Dm : ndarray
        ``(2 n, n_x)`` and ``(2 n, n_u)``: each measurement the weighted sum of its output rows.

    Raises
    ------
    VehicleError
        For an unknown channel or a measured signal that is not an output of ``lm``.
    """
    sel = {n: i for i, n in enumerate(lm.outputs)}
    rows_c, rows_d = [], []
    for ch, sensors in channels:
        _channel_index(ch)
        meas = lay.measurements(ch, sensors)
        for key in ("attitude", "rate"):
            c, d = np.zeros(lm.C.shape[1]), np.zeros(lm.D.shape[1])
            for name, w in meas[key].items():
                if name not in sel:
                    raise VehicleError(what, name, "an output of the linear model")
                c, d = c + w * lm.C[sel[name]], d + w * lm.D[sel[name]]
            rows_c.append(c)
            rows_d.append(d)
    return np.array(rows_c).reshape(-1, lm.C.shape[1]), np.array(rows_d).reshape(-1, lm.D.shape[1])


def _blkdiag(mats):
    mats = [np.atleast_2d(np.asarray(m, dtype=float)) if np.size(m) else np.zeros(np.shape(m)) for m in mats]
    r = sum(m.shape[0] for m in mats)
    c = sum(m.shape[1] for m in mats)
    out = np.zeros((r, c))
    i = j = 0
    for m in mats:
        out[i:i + m.shape[0], j:j + m.shape[1]] = m
        i, j = i + m.shape[0], j + m.shape[1]
    return out


def hold_gains(model, omega_c: float = 1.5, zeta: float = 0.7, omega_roll: float = 2.0):
    """The gain schedule of the shipped hold against the rigid short period (module docstring).

    Parameters
    ----------
    model : CoupledModel
        The model (its vehicle and trajectory).
    omega_c : float
        Rigid pitch and yaw closed-loop natural frequency [rad/s].
    zeta : float
        Closed-loop damping ratio of every channel [-].
    omega_roll : float
        Roll closed-loop natural frequency [rad/s].

    Returns
    -------
    times : (30,) ndarray
        Schedule times over the trajectory [s].
    kp, kd : (30, 3) ndarray
        Gains (pitch, yaw, roll) [rad/rad] and [s]; designed while the gimballed engines burn
        (:attr:`rocketflex.vehicle.schema.Vehicle.gimballed_burn_end`), the gains of 1 s before that cutoff
        held after it.
    """
    vehicle, traj = model.vehicle, model.trajectory
    mm = MassModel(vehicle)
    strips = aero_strips(vehicle)
    times = np.linspace(0.0, traj.times[-1], N_SCHEDULE)
    t_cut = vehicle.gimballed_burn_end
    t_cut = float(traj.times[-1]) if t_cut is None else t_cut
    kp, kd = [], []
    for t in np.minimum(times, t_cut - 1.0):
        mp = mm.at(float(t))
        nom = traj.at(float(t))
        i_lat = 0.5 * (mp.inertia[1, 1] + mp.inertia[2, 2])
        i_roll = mp.inertia[0, 0]
        p_amb = float(us76(nom["altitude"]).pressure) if vehicle.flight.atmosphere else 0.0
        gimballed = [e for e in vehicle.burning_engines(float(t)) if e.gimballed]
        m_delta = max(sum(e.thrust(p_amb) * (e.station - mp.cg_station) for e in gimballed), 1e-6)
        m_roll = max(sum(e.thrust(p_amb) * e.radial_offset for e in gimballed), 1e-6)
        mu_c, mu_r = m_delta / i_lat, m_roll / i_roll
        q_s_cn = nom["dynamic_pressure"] * strips.reference_area * strips.total(nom["mach"])
        # no normal force (vacuum, or no aerodynamic data): no aerodynamic moment, and no centre of pressure
        mu_a = q_s_cn * (mp.cg_station - strips.center_of_pressure(nom["mach"])) / i_lat if q_s_cn else 0.0
        kp_p = (omega_c**2 + max(mu_a, 0.0)) / mu_c
        kd_p = 2 * zeta * omega_c / mu_c
        kp.append([kp_p, kp_p, omega_roll**2 / mu_r])
        kd.append([kd_p, kd_p, 2 * zeta * omega_roll / mu_r])
    return times, np.array(kp), np.array(kd)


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
        The hold with its gain schedule (:func:`hold_gains`: 30 times over the trajectory; gains held after
        the last gimballed cutoff): controller, closed loop and law.
    """
    times, kp, kd = hold_gains(model, omega_c, zeta, omega_roll)
    traj = model.trajectory
    program = (tuple(float(x) for x in traj.times), tuple(float(x) for x in np.gradient(traj.pitch, traj.times)))
    return AttitudeHold(times, kp, kd, float(tau), tuple(model.output_names), program)
