"""Classical attitude control: a gain-scheduled PD with rate-gyro blending, sensor bandwidth, a roll-off,
bending filters (low-pass, notch), slosh phase shaping (lead/lag), computation delay and sample rate.

One design, three forms, those of its base :class:`rocketflex.design.hold.AttitudeHold` (the shipped hold is
this design with rigid rates, no filter and no delay):
:meth:`ClassicalDesign.controller` is the ``control.StateSpace`` of one channel at one time (for
:func:`rocketflex.design.margins.loop_margins`), :meth:`ClassicalDesign.closed_loop` the channels closed
around a linear model, and :attr:`ClassicalDesign.law` a CasADi feedback law ``(t, xc, y) -> (xc_dot, u)``
for :func:`rocketflex.analysis.simulate.simulate` (``feedback=design``). All come from the same sections
(:mod:`rocketflex.design.filters`), so the law linearised at a time is the StateSpace (tested).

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

Filters: :class:`rocketflex.design.filters.Filter` (low-pass, notch, lead/lag; transfer functions in
:mod:`rocketflex.design.filters`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rocketflex import progress
from rocketflex.design.filters import FILTER_KINDS, Filter, section  # noqa: F401  (the filters, re-exported)
from rocketflex.design.hold import AttitudeHold, attitude_hold
from rocketflex.eom import layout as lay
from rocketflex.errors import VehicleError

CHANNEL_AXES = dict(lay.CHANNEL_AXIS)


@dataclass
class ClassicalDesign(AttitudeHold):
    """Gain schedule, sensor blend, filters and delay model of the three attitude channels (module docstring).

    Built by :func:`classical_design`; pass it as ``simulate(..., feedback=design)`` (:attr:`law`). The
    controller, closed loop, margins and law are those of :class:`rocketflex.design.hold.AttitudeHold`.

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
    program_rate : tuple
        ``(times [s], nominal pitch rate [rad/s])`` subtracted from the pitch rate in the nonlinear law.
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
    """

    rate_sensors: dict = field(default_factory=dict)       # {gyro name: weight}; {} = rigid omega_b
    sensor_bandwidth_hz: float | None = None
    filters: tuple[Filter, ...] = ()
    roll_filters: tuple[Filter, ...] = ()
    delay: float = 0.0
    sample_rate: float | None = None
    pade_order: int = 2

    LAW_NAME = "classical_attitude"
    SYSTEM_NAME = "classical"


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
    return ClassicalDesign(np.asarray(gains.times), np.asarray(gains.kp), np.asarray(gains.kd), float(tau),
                           tuple(model.output_names), gains.program_rate, rate_sensors=rate_sensors,
                           sensor_bandwidth_hz=bw, filters=tuple(filters), roll_filters=tuple(roll_filters),
                           delay=float(delay), sample_rate=sample_rate, pade_order=int(pade_order))


def mode_frequency_schedule(lms, label: str) -> tuple[tuple, tuple]:
    """(times, frequency [Hz]) of the open-loop mode ``label`` over linear models ``lms`` (a notch schedule).

    Parameters
    ----------
    lms : sequence of LinearModel
        Linear models at increasing times of flight.
    label : str
        Eigenmode label (:func:`rocketflex.analysis.stability.eigenmodes`), e.g. ``"bend_y.1"``.

    Returns
    -------
    tuple of tuple
        ``(times [s], frequencies [Hz])`` of the mode, one entry per linear model (a :class:`Filter` schedule).

    Raises
    ------
    VehicleError
        If a linear model has no mode of that label.
    """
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
