"""Classical attitude control: a gain-scheduled PD with rate-gyro blending, sensor bandwidth, a roll-off,
bending filters (low-pass, notch), slosh phase shaping (lead/lag), computation delay and sample rate.

One design, two forms: :meth:`ClassicalDesign.controller` is the ``control.StateSpace`` of one channel at one
time (for :func:`rocketflex.design.margins.loop_margins` and the linear closed loop), and
:attr:`ClassicalDesign.law` is a CasADi feedback law ``(t, xc, y) -> (xc_dot, u)`` for
:func:`rocketflex.analysis.simulate.simulate` (``feedback=design``). Both come from the same filter
coefficients (:func:`section`), so the law linearised at a time is the StateSpace (tested).

Per channel c (pitch about z_b, yaw about y_b, roll about x_b; axis a = z, y, x), with e = ``att_err.<a>`` and
r = sum_i w_i ``sensor.<gyro_i>.<a>`` (for pitch, minus the program pitch rate in the nonlinear law):

    r_f   = w_s/(s + w_s) r                        rate-gyro bandwidth (the vehicle's sensor bandwidth_hz)
    u_raw = -(K_p(t) e + K_d(t) r_f)               gains of the rigid short-period design at omega_c, zeta
    u     = F_1(s) ... F_n(s) u_raw/(tau s + 1)    roll-off, then the filters (pitch/yaw: ``filters``;
                                                   roll: ``roll_filters``), frequencies scheduled over time
    delta_cmd.c = D(s) u                           computation delay tau_d and zero-order hold at f_s

The gains are those of :func:`rocketflex.design.hold.attitude_hold` (K_p = (omega_c^2 + mu_alpha)/mu_c,
K_d = 2 zeta omega_c/mu_c against the rigid short period). The delay D(s) is exact in the margins
(e^{-jw tau_d} and the ZOH (1 - e^{-jwT})/(jwT), applied by ``loop_margins``); in the linear closed loop and
in the nonlinear law it is a Pade approximation (order ``pade_order``) of tau_d + T/2, the ZOH's mean delay
(the nonlinear loop is continuous: the sampling itself is not simulated). The attitude is the navigation
attitude (rigid ``att_err``); the rates are the blended gyros, which see the local elastic rotation rate.
Gimbal mixing of delta_cmd.pitch/yaw/roll to the gimballed engines is the model's (``docs/conventions.md``:
delta_pitch = c_pitch + c_roll sin phi, delta_yaw = c_yaw + c_roll cos phi per engine).

Filters (w = 2 pi f_hz):

- ``lowpass``: w^2/(s^2 + 2 zeta w s + w^2);
- ``notch``: (s^2 + 2 zeta_z w s + w^2)/(s^2 + 2 zeta_p w s + w^2), zeta_p = width, zeta_z = width 10^(-depth/20)
  (``depth`` dB attenuation at f_hz);
- ``lead``: sqrt(a) (s + w/sqrt(a))/(s + w sqrt(a)), a = (1 + sin phi)/(1 - sin phi): phase ``phase_deg`` = phi
  (lead > 0, lag < 0) and unit gain at f_hz (gain 1/sqrt(a) at DC, sqrt(a) at high frequency).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import control
import numpy as np

from rocketflex import progress
from rocketflex.analysis.linearize import LinearModel
from rocketflex.casadi_tools import function
from rocketflex.eom import layout as lay
from rocketflex.errors import VehicleError

CHANNEL_AXES = dict(lay.CHANNEL_AXIS)
FILTER_KINDS = ("lowpass", "notch", "lead")


@dataclass(frozen=True)
class Filter:
    """A filter section: ``kind`` one of lowpass, notch, lead; ``f_hz`` a number or a schedule on ``times``.

    The transfer functions are in the module docstring.

    Parameters
    ----------
    kind : str
        ``"lowpass"``, ``"notch"`` or ``"lead"`` (a lag for a negative ``phase_deg``).
    f_hz : float or tuple of float
        Centre (lowpass: natural) frequency [Hz], or its values at ``times``.
    times : tuple of float, optional
        Schedule times [s] of a tuple ``f_hz`` (interpolated linearly, held beyond).
    zeta : float
        Low-pass damping ratio [-].
    depth : float
        Notch attenuation at ``f_hz`` [dB].
    width : float
        Notch pole damping ratio ``zeta_p`` [-] (the -3 dB band is about ``2 zeta_p f_hz`` wide).
    phase_deg : float
        Lead (> 0) or lag (< 0) phase at ``f_hz`` [deg], in (-80, 80).

    Raises
    ------
    VehicleError
        For an unknown kind, a non-positive frequency, a schedule without matching times, or a phase out of range.
    """

    kind: str
    f_hz: float | tuple = 1.0
    times: tuple | None = None
    zeta: float = 0.7           # lowpass
    depth: float = 20.0         # notch [dB]
    width: float = 0.3          # notch zeta_p
    phase_deg: float = 0.0      # lead (> 0) or lag (< 0) at f_hz

    def __post_init__(self):
        if self.kind not in FILTER_KINDS:
            raise VehicleError("filter kind", self.kind, "one of " + ", ".join(FILTER_KINDS))
        f = np.atleast_1d(np.asarray(self.f_hz, dtype=float))
        if np.any(f <= 0) or not np.all(np.isfinite(f)):
            raise VehicleError("filter f_hz", self.f_hz, "positive frequencies [Hz]")
        if f.size > 1 and (self.times is None or len(self.times) != f.size):
            raise VehicleError("filter times", self.times, f"{f.size} times for the f_hz schedule")
        if not -80.0 < self.phase_deg < 80.0:
            raise VehicleError("filter phase_deg", self.phase_deg, "a phase in (-80, 80) deg")
        object.__setattr__(self, "f_hz", float(f[0]) if f.size == 1 else tuple(float(x) for x in f))
        if self.times is not None:
            object.__setattr__(self, "times", tuple(float(x) for x in self.times))

    def frequency_hz(self, t: float) -> float:
        """The filter frequency at time ``t``.

        Parameters
        ----------
        t : float
            Time of flight [s].

        Returns
        -------
        float
            ``f_hz`` [Hz], interpolated on the schedule (held beyond it).
        """
        if isinstance(self.f_hz, tuple):
            return float(np.interp(t, self.times, self.f_hz))
        return float(self.f_hz)

    def frequency_expr(self, t):
        """f_hz(t) as a CasADi expression (linear interpolation, held beyond the schedule).

        Parameters
        ----------
        t : casadi.SX
            Time [s].

        Returns
        -------
        float or casadi.SX
            The frequency [Hz] (a float for a constant ``f_hz``).
        """
        if not isinstance(self.f_hz, tuple):
            return self.f_hz
        tc = ca.fmin(ca.fmax(t, self.times[0]), self.times[-1])
        return ca.interpolant(f"f_{self.kind}", "linear", [list(self.times)], list(self.f_hz))(tc)

    def coefficients(self, f_hz):
        """(numerator, monic denominator), highest power first; ``f_hz`` a float or a CasADi expression.

        Parameters
        ----------
        f_hz : float or casadi.SX
            Filter frequency [Hz].

        Returns
        -------
        tuple of list
            ``(num, den)`` of the section in ``s`` [rad/s], ``den`` monic.
        """
        w = 2 * np.pi * f_hz
        if self.kind == "lowpass":
            return [0.0, 0.0, w * w], [1.0, 2 * self.zeta * w, w * w]
        if self.kind == "notch":
            zz = self.width * 10 ** (-self.depth / 20)
            return [1.0, 2 * zz * w, w * w], [1.0, 2 * self.width * w, w * w]
        s = np.sin(np.radians(self.phase_deg))
        ra = np.sqrt((1 + s) / (1 - s))
        return [ra, w], [1.0, w * ra]


def section(num, den):
    """Controllable canonical realisation (A, B, C, D) as nested lists of a proper SISO section of order 1 or 2
    (``den`` monic, highest power first); entries may be floats or CasADi expressions."""
    n = len(den) - 1
    b = [0.0] * (n + 1 - len(num)) + list(num)
    b0 = b[0]
    if n == 1:
        return [[-den[1]]], [[1.0]], [[b[1] - den[1] * b0]], [[b0]]
    if n == 2:
        return ([[0.0, 1.0], [-den[2], -den[1]]], [[0.0], [1.0]],
                [[b[2] - den[2] * b0, b[1] - den[1] * b0]], [[b0]])
    raise ValueError("sections are of order 1 or 2")


def _ss(sec) -> control.StateSpace:
    A, B, C, D = (np.array(m, dtype=float) for m in sec)
    return control.ss(A, B, C, D)


@dataclass
class ClassicalDesign:
    """Gain schedule, sensor blend, filters and delay model of the three attitude channels (module docstring).

    Built by :func:`classical_design`; pass it as ``simulate(..., feedback=design)`` (:attr:`law`).

    Attributes
    ----------
    times : (n_t,) ndarray
        Gain schedule times [s].
    kp : (n_t, 3) ndarray
        Attitude gains (pitch, yaw, roll) [rad of command per rad of error].
    kd : (n_t, 3) ndarray
        Rate gains (pitch, yaw, roll) [rad of command per rad/s, i.e. s].
    tau : float
        Roll-off time constant [s].
    output_names : tuple of str
        The model's output names (what the law reads).
    rate_sensors : dict of str to float
        ``{gyro name: weight}``; empty: the rigid ``omega_b``.
    sensor_bandwidth_hz : float or None
        Rate-gyro bandwidth [Hz] (a first-order lag); None: none.
    filters : tuple of Filter
        Pitch and yaw filter sections after the roll-off.
    roll_filters : tuple of Filter
        Roll filter sections.
    delay : float
        Computation delay [s].
    sample_rate : float or None
        Sampling rate [Hz] (zero-order hold); None: continuous.
    pade_order : int
        Order of the Pade delay of the closed loop and the nonlinear law.
    program_rate : tuple
        ``(times [s], nominal pitch rate [rad/s])`` subtracted from the pitch rate in the nonlinear law.
    """

    times: np.ndarray
    kp: np.ndarray                      # (n_t, 3) pitch, yaw, roll
    kd: np.ndarray
    tau: float
    output_names: tuple[str, ...]
    rate_sensors: dict = field(default_factory=dict)       # {gyro name: weight}; {} = rigid omega_b
    sensor_bandwidth_hz: float | None = None
    filters: tuple[Filter, ...] = ()
    roll_filters: tuple[Filter, ...] = ()
    delay: float = 0.0
    sample_rate: float | None = None
    pade_order: int = 2
    program_rate: tuple = ((0.0, 1.0), (0.0, 0.0))        # (times, nominal pitch rate [rad/s])
    _law: ca.Function | None = field(default=None, repr=False)
    _law_states: tuple = field(default=(), repr=False)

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
            ``(K_p [rad/rad], K_d [s])``, interpolated linearly.
        """
        k = list(CHANNEL_AXES).index(channel)
        return float(np.interp(t, self.times, self.kp[:, k])), float(np.interp(t, self.times, self.kd[:, k]))

    def channel_filters(self, channel: str) -> tuple[Filter, ...]:
        """The filter sections of one channel.

        Parameters
        ----------
        channel : str
            ``"pitch"``, ``"yaw"`` or ``"roll"``.

        Returns
        -------
        tuple of Filter
            :attr:`roll_filters` for roll, else :attr:`filters`.
        """
        return self.roll_filters if channel == "roll" else self.filters

    @property
    def total_delay(self) -> float:
        """tau_d + T/2: the delay the Pade approximation stands for."""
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

    # ------------------------------------------------------------------------------------------ linear form
    def controller(self, t: float, channel: str = "pitch", *, delay: bool = False) -> control.StateSpace:
        """The channel's controller at time t: inputs (attitude error, blended rate), output the command.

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
            Inputs ``att_err_<a>`` [rad], ``rate_<a>`` [rad/s]; output ``delta_cmd_<channel>`` [rad].

        Raises
        ------
        VehicleError
            For an unknown channel.
        """
        if channel not in CHANNEL_AXES:
            raise VehicleError("channel", channel, "pitch, yaw or roll")
        kp, kd = self.gains(t, channel)
        if self.sensor_bandwidth_hz:
            ws = 2 * np.pi * self.sensor_bandwidth_hz
            K = control.ss([[-ws]], [[0.0, ws]], [[-kd]], [[-kp, 0.0]])
        else:
            K = control.ss([], [], [], [[-kp, -kd]])
        K = control.series(K, _ss(section([1.0 / self.tau], [1.0, 1.0 / self.tau])))
        for f in self.channel_filters(channel):
            K = control.series(K, _ss(section(*f.coefficients(f.frequency_hz(t)))))
        P = self._pade() if delay else None
        if P is not None:
            K = control.series(K, P)
        a = CHANNEL_AXES[channel]
        pc = lay.python_control_name
        return control.ss(K.A, K.B, K.C, K.D, inputs=[pc(lay.att_err_name(a)), f"rate_{a}"],
                          outputs=[pc(lay.command_name(channel))],
                          states=[pc(n) for n in lay.controller_state_names(channel, K.nstates)],
                          name=pc(f"classical_{channel}_t{t:g}"))

    def margins(self, lm: LinearModel, channel: str = "pitch", **kw):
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

    def closed_loop(self, lm: LinearModel, channels=tuple(CHANNEL_AXES)) -> LinearModel:
        """The ``channels`` (default all three; Pade delay) closed around ``lm``.

        Parameters
        ----------
        lm : LinearModel
            The open-loop linear model (with ``att_err.*`` and the sensor outputs).
        channels : sequence of str
            Channels to close (``"pitch"``, ``"yaw"``, ``"roll"``).

        Returns
        -------
        LinearModel
            States ``lm.states`` + ``controller.<channel>.<i>``, inputs the commands of the open channels and
            the rest (``wind_gust.*``), outputs ``lm``'s.
        """
        sel = {n: i for i, n in enumerate(lm.outputs)}
        blocks, names = [], []
        rows_c, rows_d = [], []
        for ch in channels:
            if ch not in CHANNEL_AXES:
                raise VehicleError("channel", ch, "pitch, yaw or roll")
            meas = lay.measurements(ch, {"rate": self.sensors(ch)})
            for s in (meas["attitude"], meas["rate"]):
                c, d = np.zeros(lm.C.shape[1]), np.zeros(lm.D.shape[1])
                for name, w in s.items():
                    if name not in sel:
                        raise VehicleError("outputs", name, "an output of the linear model")
                    c, d = c + w * lm.C[sel[name]], d + w * lm.D[sel[name]]
                rows_c.append(c)
                rows_d.append(d)
            K = self.controller(lm.time, ch, delay=True)
            blocks.append(K)
            names += lay.controller_state_names(ch, K.nstates)
        iu = [lm.inputs.index(lay.command_name(ch)) for ch in channels]
        iw = [i for i in range(len(lm.inputs)) if i not in iu]
        Cm, Dm = np.array(rows_c), np.array(rows_d)
        Ak, Bk, Ck, Dk = (_blkdiag([getattr(K, m) for K in blocks]) for m in "ABCD")
        Bu, Bw = lm.B[:, iu], lm.B[:, iw]
        Dmu, Dmw = Dm[:, iu], Dm[:, iw]
        nu = len(iu)
        # u = Ck xk + Dk m,  m = Cm z + Dmu u + Dmw w  ->  u = E (Ck xk + Dk Cm z + Dk Dmw w),  E = (I - Dk Dmu)^-1
        E = np.linalg.inv(np.eye(nu) - Dk @ Dmu)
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

        Every section is in equilibrium for the constant raw PD command that gives it, zero rate. A trimmed
        start, like the shipped hold's roll-off state set to the trim command (the PD then acts on the actual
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
        pade = self._pade()
        for k, ch in enumerate(CHANNEL_AXES):
            secs = [section([1.0 / self.tau], [1.0, 1.0 / self.tau])]
            secs += [section(*f.coefficients(f.frequency_hz(t))) for f in self.channel_filters(ch)]
            if pade is not None:
                secs.append((pade.A, pade.B, pade.C, pade.D))
            secs = [tuple(np.array(m, dtype=float) for m in sec) for sec in secs]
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
        """CasADi ``law(t, xc, y) -> (xc_dot, u)`` on the model outputs (``simulate(..., feedback=design)``)."""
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

        tc = ca.fmin(ca.fmax(t, float(self.times[0])), float(self.times[-1]))
        pt, pr = self.program_rate
        theta_dot = ca.interpolant("theta_dot", "linear", [list(pt)], list(pr))(ca.fmin(ca.fmax(t, pt[0]), pt[-1]))
        pade = self._pade()
        sections_all, n = [], 0
        for k, ch in enumerate(CHANNEL_AXES):
            kp = ca.interpolant(f"kp_{ch}", "linear", [list(self.times)], list(self.kp[:, k]))(tc)
            kd = ca.interpolant(f"kd_{ch}", "linear", [list(self.times)], list(self.kd[:, k]))(tc)
            secs = [section([1.0 / self.tau], [1.0, 1.0 / self.tau])]
            secs += [section(*f.coefficients(f.frequency_expr(t))) for f in self.channel_filters(ch)]
            if pade is not None:
                secs.append((pade.A.tolist(), pade.B.tolist(), pade.C.tolist(), pade.D.tolist()))
            n_ch = (1 if self.sensor_bandwidth_hz else 0) + sum(len(s[0]) for s in secs)
            sections_all.append((ch, kp, kd, secs, n_ch))
            n += n_ch
        xc = ca.SX.sym("xc", n)
        xdot, cmd, i0 = [], [], 0
        for ch, kp, kd, secs, _n_ch in sections_all:
            a = CHANNEL_AXES[ch]
            e = out(lay.att_err_name(a))
            r = sum(w * out(name) for name, w in self.sensors(ch).items())
            if ch == "pitch":
                r = r - theta_dot
            if self.sensor_bandwidth_hz:
                ws = 2 * np.pi * self.sensor_bandwidth_hz
                xdot.append(ws * (r - xc[i0]))
                r = xc[i0]
                i0 += 1
            u = -(kp * e + kd * r)
            for A, B, C, D in secs:
                m = len(A)
                x = [xc[i0 + i] for i in range(m)]
                for i in range(m):
                    xdot.append(sum(A[i][j] * x[j] for j in range(m)) + B[i][0] * u)
                u = sum(C[0][j] * x[j] for j in range(m)) + D[0][0] * u
                i0 += m
            cmd.append(u)
        self._law_states = sum((lay.controller_state_names(ch, n_ch) for ch, _, _, _, n_ch in sections_all), ())
        return function("classical_attitude", {"t": t, "xc": xc, "y": y},
                        {"xc_dot": ca.vertcat(*xdot), "u": ca.vertcat(*cmd)})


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


@progress.timed(lambda model, **k: "classical design")
def classical_design(model, *, omega_c: float = 1.5, zeta: float = 0.7, omega_roll: float = 2.0, tau: float = 0.1,
                     rate_sensors=None, filters=(), roll_filters=(), delay: float = 0.0,
                     sample_rate: float | None = None, pade_order: int = 2) -> ClassicalDesign:
    """Design the classical attitude controller of a :class:`rocketflex.eom.model.CoupledModel`.

    Parameters
    ----------
    model : CoupledModel
        The model (vehicle, trajectory, output names).
    omega_c : float
        Rigid pitch and yaw closed-loop natural frequency [rad/s].
    zeta : float
        Closed-loop damping ratio [-], in (0, 5).
    omega_roll : float
        Roll closed-loop natural frequency [rad/s].
    tau : float
        Roll-off time constant [s].
    rate_sensors : dict of str to float, optional
        ``{gyro name: weight}`` (weights summing to 1 keep the rigid rate gain) or None for the rigid
        ``omega_b``; the gyros' bandwidth (the lowest ``bandwidth_hz`` of the blend) is a first-order lag in
        the loop.
    filters : sequence of Filter
        Pitch and yaw sections after the roll-off.
    roll_filters : sequence of Filter
        Roll sections after the roll-off.
    delay : float
        Computation delay [s].
    sample_rate : float, optional
        Sampling rate [Hz] (ZOH); None: continuous.
    pade_order : int
        Order of the nonlinear/closed-loop delay model.

    Returns
    -------
    ClassicalDesign
        The gain schedule of :func:`rocketflex.design.hold.attitude_hold` with the sensors, filters and delay.

    Raises
    ------
    VehicleError
        For a design parameter out of range or a rate sensor that is not a rate gyro of the vehicle.
    """
    from rocketflex.design.hold import attitude_hold

    if omega_c <= 0 or not 0 < zeta < 5 or tau <= 0 or delay < 0 or (sample_rate is not None and sample_rate <= 0):
        raise VehicleError("design", dict(omega_c=omega_c, zeta=zeta, tau=tau, delay=delay, sample_rate=sample_rate),
                           "omega_c > 0, 0 < zeta < 5, tau > 0, delay >= 0, sample_rate > 0 or None")
    gains = attitude_hold(model, omega_c=omega_c, zeta=zeta, omega_roll=omega_roll, tau=tau)
    rate_sensors = dict(rate_sensors or {})
    known = {s.name: s for s in model.vehicle.sensors}
    bw = None
    for g in rate_sensors:
        if g not in known or known[g].kind != "rate_gyro":
            raise VehicleError("rate_sensors", g, "a rate gyro of the vehicle: " +
                               ", ".join(n for n, s in known.items() if s.kind == "rate_gyro"))
        if known[g].bandwidth_hz:
            bw = known[g].bandwidth_hz if bw is None else min(bw, known[g].bandwidth_hz)
    traj = model.trajectory
    pr = (tuple(float(x) for x in traj.times), tuple(float(x) for x in np.gradient(traj.pitch, traj.times)))
    return ClassicalDesign(np.asarray(gains.times), np.asarray(gains.kp), np.asarray(gains.kd), float(tau),
                           tuple(model.output_names), rate_sensors, bw, tuple(filters), tuple(roll_filters),
                           float(delay), sample_rate, int(pade_order), pr)


def mode_frequency_schedule(lms, label: str) -> tuple[tuple, tuple]:
    """(times, frequency [Hz]) of the open-loop mode ``label`` over linear models ``lms`` (a notch schedule)."""
    from rocketflex.analysis.stability import eigenmodes

    times, freqs = [], []
    for lm in lms:
        f = [m.frequency_hz for m in eigenmodes(lm) if m.label == label and m.eigenvalue.imag > 0]
        if not f:
            raise VehicleError("mode", label, f"a mode of the linear model at t = {lm.time:g} s")
        times.append(float(lm.time))
        freqs.append(float(f[0]))
    return tuple(times), tuple(freqs)


#: the reference design of the control_design study (docs/control-design.md)
REFERENCE = {"omega_c": 1.5, "zeta": 0.7, "rate_sensors": {"gyro_iu": 0.5, "gyro_aft": 0.5}, "delay": 0.02,
             "sample_rate": 100.0, "lead_hz": 0.8, "lead_deg": 30.0, "notch_mode": "bend_y.1", "notch_depth_db": 20.0,
             "notch_width": 0.3, "lowpass_hz": 5.0, "lowpass_zeta": 0.7}


@progress.timed(lambda model, lms, **k: f"classical reference design ({len(lms)} linear models)")
def reference_design(model, lms, **changes) -> ClassicalDesign:
    """The study's design: :data:`REFERENCE` (with ``changes``) and a notch on the first pitch bending mode.

    The notch is scheduled on the first pitch bending frequency of the linear models ``lms`` (times of flight
    in increasing order; no notch when the models have no such mode).

    Parameters
    ----------
    model : CoupledModel
        The model (its rate gyros among ``REFERENCE["rate_sensors"]`` are blended, weights renormalised).
    lms : sequence of LinearModel
        Linear models at increasing times of flight (the notch schedule).
    **changes : dict
        Values replacing keys of :data:`REFERENCE` (``omega_c`` [rad/s], ``delay`` [s], ``lead_hz`` [Hz],
        ``notch_depth_db`` [dB], ...).

    Returns
    -------
    ClassicalDesign
        Lead, scheduled notch and low-pass filters on the reference gains.

    Raises
    ------
    VehicleError
        For a key of ``changes`` that is not in :data:`REFERENCE`.
    """
    unknown = set(changes) - set(REFERENCE)
    if unknown:
        raise VehicleError("design parameter", sorted(unknown), "keys of REFERENCE: " + ", ".join(REFERENCE))
    r = {**REFERENCE, **changes}
    filters = [Filter("lead", r["lead_hz"], phase_deg=r["lead_deg"])]
    try:
        times, f_b = mode_frequency_schedule(lms, r["notch_mode"])
    except VehicleError:                       # no such mode (rigid variants): no notch
        times = f_b = ()
    if f_b:
        filters.append(Filter("notch", f_b if len(f_b) > 1 else f_b[0], times if len(f_b) > 1 else None,
                              depth=r["notch_depth_db"], width=r["notch_width"]))
    filters.append(Filter("lowpass", r["lowpass_hz"], zeta=r["lowpass_zeta"]))
    sensors = {g: w for g, w in r["rate_sensors"].items() if g in {s.name for s in model.vehicle.sensors}}
    sensors = {g: w / sum(sensors.values()) for g, w in sensors.items()}
    return classical_design(model, omega_c=r["omega_c"], zeta=r["zeta"], rate_sensors=sensors or None,
                            filters=filters, delay=r["delay"], sample_rate=r["sample_rate"])
