r"""Dispersed nonlinear flights: a Monte Carlo of the coupled simulation through dispersed winds.

Each sample is one :func:`rocketflex.analysis.simulate.simulate` flight of the built model (default variant
``rigid-elastic-slosh``) under the shipped attitude hold (:func:`rocketflex.design.hold.attitude_hold`) or the
classical reference design (``controller="classical"``, :func:`controller_of`), with:

* the structural knobs of :mod:`rocketflex.analysis.dispersion` (stiffness, slosh damping and frequency, CG,
  C_N_alpha) applied to the vehicle data vector of **every** time slice of the model
  (:func:`~rocketflex.analysis.dispersion.dispersed_parameters` slice by slice, then the same linear interpolation
  in time as the model's own data): one model per process, its Functions reused;
* the actuator bandwidth (``actuator_bandwidth_scale``): the datum ``actuator_bw_scale`` of the same data vector,
  which scales every gimbal actuator's natural frequency (rocketflex/eom/contributions/actuators.py);
* the thrust misalignment (pitch, yaw) added to the gimbal commands: the applied engine angle is the command plus
  the misalignment;
* the thrust level (``thrust_scale``, vacuum thrust of every engine times the scale at fixed Isp): the model of the
  dispersed vehicle is built along the nominal reference ascent and flown by the nominal hold (pitch program and
  gains), so the flight departs from the nominal; this knob is fixed at 1 by default — a dispersed thrust costs a
  model build per sample;
* the wind of :mod:`rocketflex.aero.wind_dispersion`, fed to the model's ``wind_gust`` inputs as a function of the
  **flown** altitude (the ``altitude`` output), through the feedback law.

A sample's values depend only on (seed, index): :func:`rocketflex.aero.wind_dispersion.sample_rng`, the
structural knobs first (order :data:`rocketflex.analysis.dispersion.KNOBS`), then ``thrust_scale``, then the wind
(:data:`rocketflex.aero.wind_dispersion.WIND_DRAWS`), then ``actuator_bandwidth_scale``. A sample with every knob
at its nominal value and no wind increment flies exactly the nominal flight (same model, same law object):
bit-identical.

Rows (:func:`flight_row`): the drawn values, ``status`` (``"ok"`` or ``"failed: ..."``: a diverged or failed
flight is a row, never an exception of the run) and the maxima with their times (docs/dispersed-flights.md).
With ``out`` every finished row is written at once to ``out/rows/sample_NNNNNN.json`` (temporary name, then
``os.replace``: a row file is whole or absent), so an interrupted run, started again with the same arguments,
evaluates only the missing samples and ends with the same table. Each row file also holds the flight's decimated
history (:func:`flight_history`: magnitudes against time, loads envelope along the body), the input of
:func:`time_envelope` and :func:`station_envelope` (docs/dispersed-flights.md, "Envelopes against time and
station"). A window that starts after lift-off starts cold (the trajectory's rigid state) or, with ``warm=True``,
from the nominal flight's state at its start (:func:`nominal_state`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rocketflex.aero.wind_dispersion import WindDispersion, sample_rng
from rocketflex.analysis.dispersion import KNOBS, Dispersion, Spread, dispersed_parameters, fixed, normal
from rocketflex.errors import ArgumentError, RocketflexError, VehicleError

__all__ = ["FlightSetup", "FlightDispersion", "dispersed_flights", "FlightsResult", "envelope",
           "quantile_confidence", "METRICS", "HISTORY", "STATION_LOADS", "time_envelope", "station_envelope",
           "flight_history", "nominal_state", "CONTROLLERS"]

#: the per-flight maxima: name -> unit (each has a ``time_of_<name>`` column [s])
METRICS = {"max_alpha_deg": "deg", "max_q_alpha_pa_rad": "Pa rad", "max_bending_moment_nm": "N m",
           "max_slosh_m": "m", "max_gimbal_deg": "deg", "max_gimbal_rate_deg_s": "deg/s",
           "max_attitude_error_deg": "deg"}
ROW_FORMAT = "rocketflex.dispersed_flight_row.1"


@dataclass(frozen=True)
class FlightDispersion:
    """What a sample disperses: the structural knobs, the thrust level and the wind.

    Parameters
    ----------
    structure : Dispersion
        The knobs of :mod:`rocketflex.analysis.dispersion` (default ``Dispersion()``).
    thrust_scale : Spread
        Factor on every engine's vacuum thrust [-] (default fixed(1): a dispersed thrust rebuilds the model per
        sample).
    wind : WindDispersion
        The wind (default ``WindDispersion()``).
    actuator_bandwidth_scale : Spread
        Factor on every gimbal actuator's natural frequency [-] (the datum ``actuator_bw_scale`` of the data
        vector; default normal(1, 0.05), docs/dispersed-flights.md).
    """

    structure: Dispersion = field(default_factory=Dispersion)
    thrust_scale: Spread = field(default_factory=lambda: fixed(1.0))
    wind: WindDispersion = field(default_factory=WindDispersion)
    actuator_bandwidth_scale: Spread = field(default_factory=lambda: normal(1.0, 0.05))

    @classmethod
    def none(cls) -> FlightDispersion:
        """Every dispersion off: every sample is the nominal flight.

        Returns
        -------
        FlightDispersion
            Nominal knobs, no thrust change, no wind increment.
        """
        return cls(Dispersion.none(), fixed(1.0), WindDispersion.none(), fixed(1.0))

    def draw(self, seed: int, index: int, band: tuple[float, float]) -> dict[str, float]:
        """The values of sample ``index`` (module docstring for the order of the draws).

        Parameters
        ----------
        seed, index : int
            Run seed and sample index.
        band : tuple of float
            Default altitude band of the gust and shear [m].

        Returns
        -------
        dict
            Knob values, ``thrust_scale`` and the wind values.
        """
        rng = sample_rng(seed, index)
        s = {k: self.structure.spread_of(k).draw(rng) for k in KNOBS}
        s["thrust_scale"] = self.thrust_scale.draw(rng)
        s.update(self.wind.draw(rng, band))
        s["actuator_bandwidth_scale"] = self.actuator_bandwidth_scale.draw(rng)     # last: earlier draws unchanged
        for k in ("stiffness_scale", "slosh_damping_scale", "slosh_frequency_scale", "aero_cn_scale", "thrust_scale",
                  "actuator_bandwidth_scale"):
            if not s[k] > 0:
                raise VehicleError(f"sample {index}: {k}", s[k], "a positive scale (reduce the spread of this knob)")
        return s


@dataclass(frozen=True)
class FlightSetup:
    """What every flight shares (hashable: keys the per-process model cache).

    Parameters
    ----------
    vehicle : Vehicle
        The nominal vehicle.
    variant : str
        Model variant.
    n_modes : tuple of (str, int) or None
        Elastic modes per family (None: the model's default).
    t0, t_final : float or None
        Simulated window [s] (None: lift-off / end of the burn). A flight started after lift-off starts from the
        nominal state (a cold start: a transient of its own).
    dt : float
        Output interval [s].
    rtol, atol : float
        IDAS tolerances.
    alpha_gate_mps : float
        Airspeed below which alpha and q alpha are not counted [m/s] (default the simulation's gate).
    metrics_hook : str or None
        ``"module:function"`` called as ``function(result, model) -> dict`` on every finished flight, its entries
        added to the row (the hook for the loads envelope of force-summation loads).
    controller : str
        ``"hold"`` (the shipped attitude hold, :func:`rocketflex.design.hold.attitude_hold`) or ``"classical"``
        (the reference classical design, :func:`rocketflex.design.classical.reference_design`, its notch scheduled
        on linear models at 10 s, max q and 10 s before the end of the burn).
    x0 : tuple of float or None
        Initial state at ``t0`` (model states, then controller states); None: the nominal trajectory's state (a
        cold start). :func:`dispersed_flights` with ``warm=True`` sets it to the nominal flight's state at t0.
    history_points : int
        Largest number of points of the decimated per-flight history (:func:`flight_history`).
    settle : float
        Seconds flown before ``t0`` and not counted [s] (default 0): a flight starts at ``t0 - settle`` (warm: from
        the nominal flight's state there) and its maxima and history count from ``t0``, so that the transient of a
        dispersed sample toward its own trim is flown out first (docs/dispersed-flights.md).
    """

    vehicle: object
    variant: str = "rigid-elastic-slosh"
    n_modes: tuple | None = None
    t0: float | None = None
    t_final: float | None = None
    dt: float = 0.05
    rtol: float = 1e-6
    atol: float = 1e-6
    alpha_gate_mps: float | None = None
    metrics_hook: str | None = None
    controller: str = "hold"
    x0: tuple | None = None
    history_points: int = 300
    settle: float = 0.0


CONTROLLERS = ("hold", "classical")


def controller_of(model, controller: str):
    """The feedback law object of ``controller`` (:data:`CONTROLLERS`) for ``model`` (see :class:`FlightSetup`).

    Parameters
    ----------
    model : CoupledModel
        The nominal model.
    controller : str
        ``"hold"`` or ``"classical"``.

    Returns
    -------
    AttitudeHold
        The shipped hold or the classical reference design (a subclass).
    """
    if controller == "hold":
        from rocketflex.design.hold import attitude_hold

        return attitude_hold(model)
    if controller == "classical":
        from rocketflex.analysis.linearize import linearize
        from rocketflex.design.classical import reference_design

        t_end, t_q = float(model.trajectory.times[-1]), float(model.trajectory.time_of_max_q)
        times = sorted({min(10.0, t_end), t_q, max(0.0, t_end - 10.0)})
        return reference_design(model, [linearize(model, t) for t in times])
    raise VehicleError("controller", controller, "one of " + ", ".join(CONTROLLERS))


_WORKER: dict = {}


class _Prepared:
    def __init__(self, setup: FlightSetup):
        from rocketflex.eom.model import build_model

        n_modes = dict(setup.n_modes) if setup.n_modes is not None else None
        self.model = build_model(setup.vehicle, setup.variant, n_modes=n_modes)
        self.hold = controller_of(self.model, setup.controller)
        m = self.model
        self.t_end = float(m.trajectory.times[-1])
        self.t0 = 0.0 if setup.t0 is None else float(setup.t0)
        self.t_final = self.t_end if setup.t_final is None else float(setup.t_final)
        if not 0.0 <= self.t0 < self.t_final <= self.t_end + 1e-9:
            raise VehicleError("flight window", (self.t0, self.t_final), f"0 <= t0 < t_final <= {self.t_end:g} s")
        self.t_start = self.t0 - float(setup.settle)         # where the flight starts (settle: not counted)
        if not (setup.settle >= 0 and self.t_start >= 0.0):
            raise VehicleError("settle", setup.settle, f"0 <= settle <= t0 = {self.t0:g} s")
        h = [m.trajectory.at(float(t))["altitude"] for t in np.linspace(self.t0, self.t_final, 50)]
        self.band = (float(min(h)), float(max(h)))
        self.p_slices = np.array([m.parameters_at(float(t)) for t in m.times])
        from rocketflex.analysis.simulate import step_cap

        # the step cap of the nominal model over the window (what simulate's "auto" computes for it); a dispersed
        # sample's is this / sqrt(stiffness_scale): K s and Dm sqrt(s) scale every elastic omega by sqrt(s) at the
        # same zeta, and no knob changes the elastic block of the mass matrix (docs/dispersed-flights.md, "Cost")
        self.cap = step_cap(m, (self.t_start, self.t_final))


def _prepared(setup: FlightSetup) -> _Prepared:
    key = dataclasses.replace(setup, x0=None, history_points=0)      # the model does not depend on these
    hit = _WORKER.get(key)
    if hit is None:
        _WORKER.clear()                 # one setup at a time per process
        hit = _WORKER[key] = _Prepared(key)
    return hit


def nominal_state(setup: FlightSetup, t0: float) -> tuple:
    """The state of the nominal flight (nominal model and controller, the vehicle's own wind) at ``t0``, flown
    from lift-off: the warm start of a window (model states, then controller states).

    Parameters
    ----------
    setup : FlightSetup
        The flights' setup (model, controller, tolerances, output step).
    t0 : float
        Start time of the window [s] (> 0).

    Returns
    -------
    tuple of float
        The state at t0.

    Raises
    ------
    AnalysisError
        If the nominal flight does not reach t0.
    """
    from rocketflex.analysis.simulate import simulate
    from rocketflex.errors import AnalysisError

    pr = _prepared(setup)
    res = simulate(pr.model, float(t0), t0=0.0, dt=setup.dt, feedback=pr.hold, rtol=setup.rtol, atol=setup.atol,
                   progress=False)
    if res.status != "ok" or abs(float(res.t_end) - t0) > 1e-9:
        raise AnalysisError(f"the nominal flight to the window start t0 = {t0:g} s: {res.status}")
    return tuple(float(x) for x in res.states[-1])


def _sample_model(pr: _Prepared, setup: FlightSetup, s: dict):
    """The model and hold of a sample: the nominal ones, with dispersed data, or rebuilt for a thrust scale."""
    from rocketflex.casadi_tools import time_interpolant

    model, hold, p_slices = pr.model, pr.hold, pr.p_slices
    if s["thrust_scale"] != 1.0:
        from rocketflex.eom.model import build_model

        v = setup.vehicle
        v = dataclasses.replace(v, engines=tuple(dataclasses.replace(e, thrust_vac=e.thrust_vac * s["thrust_scale"])
                                                 for e in v.engines))
        # the dispersed vehicle along the nominal reference ascent, flown by the nominal hold (program and gains)
        model = build_model(v, setup.variant, n_modes=dict(setup.n_modes) if setup.n_modes else None,
                            trajectory=pr.model.trajectory)
        p_slices = np.array([model.parameters_at(float(t)) for t in model.times])
    structural = {k: s[k] for k in KNOBS[:5]}
    bw = s.get("actuator_bandwidth_scale", 1.0)
    if bw != 1.0 or any(structural[k] != (0.0 if k == "cg_shift_m" else 1.0) for k in structural):
        p = np.array([dispersed_parameters(model, row, structural) for row in p_slices])
        if bw != 1.0:                   # the datum actuator_bw_scale (one number) of every slice
            k = model.packer.names.index("actuator_bw_scale")
            p[:, model.packer.offsets[k]] *= bw
        nominal = model
        model = dataclasses.replace(model, params=time_interpolant("params", model.times, p))
        # its mass-matrix Function takes p as an argument: the nominal model's is this model's (no rebuild)
        model.__dict__["mass_matrix"] = nominal.mass_matrix
    return model, hold


def _law(model, hold, s: dict, wind: WindDispersion):
    """The hold, or the hold with the misalignment added to its commands and the wind increment as the
    ``wind_gust`` inputs (a function of the flown altitude output)."""
    import casadi as ca

    from rocketflex.aero.wind import wind_model

    inc = wind.increment(s)
    k = int(s["wind_profile_index"])
    mis = (math.radians(s["thrust_misalignment_pitch_deg"]), math.radians(s["thrust_misalignment_yaw_deg"]))
    if inc is None and k < 0 and mis == (0.0, 0.0):
        return hold
    t = ca.MX.sym("t")
    xc = ca.MX.sym("xc", hold.law.size1_in(1))
    y = ca.MX.sym("y", len(model.output_names))
    xc_dot, cmd = hold.law(t, xc, y)
    h = y[model.output_names.index("altitude")]
    w = ca.MX.zeros(3)
    if inc is not None:
        w = w + inc.casadi_function(h)
    if k >= 0:
        own = wind_model(model.vehicle) if model.vehicle.flight.atmosphere else None
        w = w + wind.profiles[k].model().casadi_function(h)
        if own is not None:
            w = w - own.casadi_function(h)
    u = ca.vertcat(cmd + ca.DM([mis[0], mis[1], 0.0]), w)
    return ca.Function("dispersed_hold", [t, xc, y], [xc_dot, u], ["t", "xc", "y"], ["xc_dot", "u"])


def _counted(res, t0: float):
    """The result from ``t0`` on (the settling seconds before it are not counted)."""
    keep = res.times >= t0 - 1e-9
    return dataclasses.replace(res, times=res.times[keep], states=res.states[keep],
                               accelerations=res.accelerations[keep], inputs=res.inputs[keep],
                               outputs=res.outputs[keep])


def _peak(times, values) -> tuple[float | None, float | None]:
    v = np.asarray(values, dtype=float)
    ok = np.isfinite(v)
    if not ok.any():
        return None, None
    k = int(np.argmax(np.where(ok, v, -np.inf)))
    return float(v[k]), float(times[k])


def flight_metrics(result, model, alpha_gate_mps: float | None = None) -> dict:
    """The maxima of one flight and their times (docs/dispersed-flights.md, "Rows").

    Parameters
    ----------
    result : SimulationResult
        The flight.
    model : CoupledModel
        Its model (output stations).
    alpha_gate_mps : float, optional
        Airspeed gate of alpha and q alpha [m/s] (default the simulation's gate).

    Returns
    -------
    dict
        ``<metric>`` and ``time_of_<metric>`` for each of :data:`METRICS` (None when not defined), and
        ``station_of_max_bending_moment_m``.
    """
    from rocketflex.analysis.simulate import ALPHA_GATE_AIRSPEED
    from rocketflex.eom import layout as lay

    gate = ALPHA_GATE_AIRSPEED if alpha_gate_mps is None else alpha_gate_mps
    tt = result.times
    row: dict = {}
    above = result.signal("airspeed") > gate
    alpha = np.where(above, np.abs(result.signal("alpha_total")), np.nan)
    row["max_alpha_deg"], row["time_of_max_alpha_deg"] = _peak(tt, np.degrees(alpha))
    row["max_q_alpha_pa_rad"], row["time_of_max_q_alpha_pa_rad"] = _peak(tt, result.signal("dynamic_pressure") * alpha)
    names = result.output_names
    recs = [lay.output_record(n, u) for n, u in zip(names, result.output_units, strict=True)]
    my, mz = lay.pick(recs, quantity="load.My"), lay.pick(recs, quantity="load.Mz")
    if my:
        m = np.hypot(result.outputs[:, my], result.outputs[:, mz])           # (n_t, n_stations)
        kt, ks = np.unravel_index(int(np.argmax(m)), m.shape)
        row["max_bending_moment_nm"], row["time_of_max_bending_moment_nm"] = float(m[kt, ks]), float(tt[kt])
        row["station_of_max_bending_moment_m"] = float(model.output_stations[recs[my[ks]].index])
    else:
        row["max_bending_moment_nm"] = row["time_of_max_bending_moment_nm"] = None
        row["station_of_max_bending_moment_m"] = None
    sy, sz = lay.pick(recs, quantity="slosh", axis="y"), lay.pick(recs, quantity="slosh", axis="z")
    if sy:
        row["max_slosh_m"], row["time_of_max_slosh_m"] = _peak(
            tt, np.max(np.hypot(result.outputs[:, sy], result.outputs[:, sz]), axis=1))
    else:
        row["max_slosh_m"] = row["time_of_max_slosh_m"] = None
    ins = result.input_names
    dp, dy = result.inputs[:, ins.index("delta_cmd.pitch")], result.inputs[:, ins.index("delta_cmd.yaw")]
    row["max_gimbal_deg"], row["time_of_max_gimbal_deg"] = _peak(tt, np.degrees(np.hypot(dp, dy)))
    if len(tt) > 1:
        rate = np.hypot(np.gradient(dp, tt), np.gradient(dy, tt))
        row["max_gimbal_rate_deg_s"], row["time_of_max_gimbal_rate_deg_s"] = _peak(tt, np.degrees(rate))
    else:
        row["max_gimbal_rate_deg_s"] = row["time_of_max_gimbal_rate_deg_s"] = None
    err = np.hypot(result.signal("att_err.y"), result.signal("att_err.z"))
    row["max_attitude_error_deg"], row["time_of_max_attitude_error_deg"] = _peak(tt, np.degrees(err))
    return row


#: the signals of the decimated per-flight history (name -> unit): the magnitudes of flight_metrics, against time
HISTORY = {"alpha_deg": "deg", "q_alpha_pa_rad": "Pa rad", "bending_moment_nm": "N m", "slosh_m": "m",
           "gimbal_deg": "deg", "gimbal_rate_deg_s": "deg/s", "attitude_error_deg": "deg"}
#: the per-station loads of a flight's history (name -> unit): maxima over the flight (rocketflex.analysis.loads)
STATION_LOADS = {"max_moment_nm": "N m", "max_shear_n": "N", "max_compression_n": "N"}
#: the figures' axis labels and display scales of HISTORY and STATION_LOADS (the files keep the SI values)
_AXIS = {"alpha_deg": ("angle of attack |α| [deg]", 1.0), "q_alpha_pa_rad": ("q·|α| [Pa rad]", 1.0),
         "bending_moment_nm": ("largest |M| along the body\n(mode displacement) [kN m]", 1e-3),
         "slosh_m": ("largest slosh displacement [m]", 1.0), "gimbal_deg": ("gimbal angle [deg]", 1.0),
         "gimbal_rate_deg_s": ("gimbal rate [deg/s]", 1.0), "attitude_error_deg": ("attitude error [deg]", 1.0),
         "max_moment_nm": ("max |M| over the flight [kN m]", 1e-3),
         "max_shear_n": ("max |V| over the flight [kN]", 1e-3),
         "max_compression_n": ("max axial compression over the flight [kN]", 1e-3)}


def _signals(result, model, gate: float) -> dict:
    """The magnitudes of :data:`HISTORY` against time (NaN where not defined), as :func:`flight_metrics` takes
    their maxima."""
    from rocketflex.eom import layout as lay

    n = len(result.times)
    above = result.signal("airspeed") > gate
    alpha = np.where(above, np.abs(result.signal("alpha_total")), np.nan)
    out = {"alpha_deg": np.degrees(alpha), "q_alpha_pa_rad": result.signal("dynamic_pressure") * alpha}
    recs = [lay.output_record(a, u) for a, u in zip(result.output_names, result.output_units, strict=True)]
    my, mz = lay.pick(recs, quantity="load.My"), lay.pick(recs, quantity="load.Mz")
    out["bending_moment_nm"] = (np.max(np.hypot(result.outputs[:, my], result.outputs[:, mz]), axis=1) if my
                                else np.full(n, np.nan))
    sy, sz = lay.pick(recs, quantity="slosh", axis="y"), lay.pick(recs, quantity="slosh", axis="z")
    out["slosh_m"] = (np.max(np.hypot(result.outputs[:, sy], result.outputs[:, sz]), axis=1) if sy
                      else np.full(n, np.nan))
    ins = result.input_names
    dp, dy = result.inputs[:, ins.index("delta_cmd.pitch")], result.inputs[:, ins.index("delta_cmd.yaw")]
    out["gimbal_deg"] = np.degrees(np.hypot(dp, dy))
    out["gimbal_rate_deg_s"] = (np.degrees(np.hypot(np.gradient(dp, result.times), np.gradient(dy, result.times)))
                                if n > 1 else np.full(n, np.nan))
    out["attitude_error_deg"] = np.degrees(np.hypot(result.signal("att_err.y"), result.signal("att_err.z")))
    return out


def flight_history(result, model, points: int = 300, alpha_gate_mps: float | None = None) -> dict:
    """The decimated history of one flight: the magnitudes of :data:`HISTORY` against time and the per-station
    loads envelope (docs/dispersed-flights.md, "Envelopes against time and station").

    The output grid is cut into consecutive bins of k = ceil(n / points) points; each bin keeps its mean time and
    the **largest** value of each magnitude in it (NaN-aware), so the decimation never lowers a peak: the largest
    value of a history is the flight's maximum of :func:`flight_metrics`. Flights of one run share the output grid
    and hence the bins.

    Parameters
    ----------
    result : SimulationResult
        The flight.
    model : CoupledModel
        Its model (output stations).
    points : int
        Largest number of bins.
    alpha_gate_mps : float, optional
        Airspeed gate of alpha and q alpha [m/s] (default the simulation's gate).

    Returns
    -------
    dict
        ``t_s`` (bin times [s]), one list per :data:`HISTORY` name (None for NaN) and ``stations``:
        ``station_m`` and the :data:`STATION_LOADS` lists (maxima over the flight by force summation,
        :func:`rocketflex.analysis.loads.loads_envelope`; absent when the model has no such outputs).
    """
    from rocketflex.analysis.simulate import ALPHA_GATE_AIRSPEED

    gate = ALPHA_GATE_AIRSPEED if alpha_gate_mps is None else alpha_gate_mps
    sig = _signals(result, model, gate)
    t = np.asarray(result.times, dtype=float)
    k = max(1, math.ceil(len(t) / max(1, int(points))))
    edges = np.arange(0, len(t), k)

    def binned(v):
        out = []
        for a in edges:
            w = v[a:a + k]
            w = w[np.isfinite(w)]
            out.append(float(w.max()) if w.size else None)
        return out

    hist: dict = {"t_s": [float(np.mean(t[a:a + k])) for a in edges]}
    hist.update({name: binned(np.asarray(sig[name], dtype=float)) for name in HISTORY})
    try:
        from rocketflex.analysis.loads import loads_envelope

        env = loads_envelope(result, model)
    except ValueError:                  # a variant without the force-summation loads outputs
        return hist
    hist["stations"] = {"station_m": [float(x) for x in env.stations],
                        "max_moment_nm": [float(x) for x in env.max_moment],
                        "max_shear_n": [float(x) for x in env.max_shear],
                        "max_compression_n": [float(x) for x in env.max_compression]}
    return hist


def _none_row() -> dict:
    """The maxima of a flight without any (failed or lost), as None, in the column order of
    :func:`flight_metrics`: a table's columns do not depend on whether its first flight failed."""
    row = {}
    for k in METRICS:
        row[k] = row["time_of_" + k] = None
        if k == "max_bending_moment_nm":
            row["station_of_max_bending_moment_m"] = None
    return row


def flight_row(job: tuple) -> dict:
    """One flight: ``(setup, seed, index, flight_dispersion) -> row`` (module docstring); never raises for a
    failed flight (its ``status`` says why).

    Parameters
    ----------
    job : tuple
        ``(FlightSetup, seed, index, FlightDispersion)``.

    Returns
    -------
    dict
        ``sample``, the drawn values, ``status``, ``t_end_s``, the maxima (:func:`flight_metrics`) and, for a
        flight with a history, ``history`` (:func:`flight_history`; :func:`dispersed_flights` moves it out of the
        row into :attr:`FlightsResult.histories`).
    """
    from rocketflex.analysis.simulate import simulate

    setup, seed, index, disp = job
    pr = _prepared(setup)
    s = disp.draw(seed, index, pr.band)
    row: dict = {"sample": int(index), **{k: float(v) for k, v in s.items()}}
    try:
        model, hold = _sample_model(pr, setup, s)
        law = _law(model, hold, s, disp.wind)
        cap = "auto" if s["thrust_scale"] != 1.0 or pr.cap is None else pr.cap / math.sqrt(s["stiffness_scale"])
        x0 = None if setup.x0 is None else np.array(setup.x0)
        res = simulate(model, pr.t_final, t0=pr.t_start, dt=setup.dt, x0=x0, feedback=law, rtol=setup.rtol,
                       atol=setup.atol, max_step=cap, progress=False)
        if setup.settle > 0:
            res = _counted(res, pr.t0)
    except (RocketflexError, RuntimeError, ValueError, np.linalg.LinAlgError) as err:
        reason = str(err).splitlines()[0] if str(err) else type(err).__name__
        return row | {"status": f"failed: {reason}", "t_end_s": None} | _none_row()
    row["status"] = res.status
    row["t_end_s"] = float(res.t_end) if len(res.times) else None
    row.update(flight_metrics(res, model, setup.alpha_gate_mps) if len(res.times) else _none_row())
    if len(res.times) and setup.history_points > 0:
        row["history"] = flight_history(res, model, setup.history_points, setup.alpha_gate_mps)
    if setup.metrics_hook:
        import importlib

        mod, fn = setup.metrics_hook.split(":")
        row.update(getattr(importlib.import_module(mod), fn)(res, model))
    return row


def lost_row(job: tuple, reason: str) -> dict:
    """The row of a sample given up because its worker process died every time it ran it
    (:func:`rocketflex.analysis.parallel.map_ordered`, ``on_lost``): a failure status, no maxima.

    Parameters
    ----------
    job : tuple
        ``(FlightSetup, seed, index, FlightDispersion)``.
    reason : str
        Why it was given up.

    Returns
    -------
    dict
        The columns of :func:`flight_row`; the drawn values are the sample's, except the altitudes drawn in the
        default band of the window (NaN: the band needs the model, which this process does not build).
    """
    _setup, seed, index, disp = job
    s = disp.draw(seed, index, (math.nan, math.nan))
    return ({"sample": int(index), **{k: float(v) for k, v in s.items()}, "status": f"failed: {reason}",
             "t_end_s": None} | _none_row())


# ------------------------------------------------------------------------------------------------ statistics
def quantile_confidence(n: int, p: float, confidence: float = 0.95) -> tuple[int | None, int | None]:
    """Order-statistic ranks (1-based) bracketing the p-quantile with at least ``confidence`` (two-sided).

    The number of samples below the true p-quantile is Binomial(n, p), so
    ``P(X_(r) <= q_p < X_(s)) = F(s - 1) - F(r - 1)`` with F the binomial CDF (docs/dispersed-flights.md).
    ``r`` is the largest rank with ``F(r - 1) <= (1 - confidence)/2``, ``s`` the smallest with
    ``F(s - 1) >= (1 + confidence)/2``; None where no rank of the sample qualifies (too few samples).

    Parameters
    ----------
    n : int
        Number of samples.
    p : float
        Quantile level in (0, 1).
    confidence : float
        Two-sided confidence level in (0, 1).

    Returns
    -------
    tuple
        ``(r, s)`` (1-based ranks into the sorted sample), either None.
    """
    from scipy.stats import binom

    a = (1.0 - confidence) / 2.0
    ranks = np.arange(1, n + 1)
    cdf = binom.cdf(ranks - 1, n, p)
    lo = ranks[cdf <= a]
    hi = ranks[cdf >= 1.0 - a]
    return (int(lo[-1]) if lo.size else None, int(hi[0]) if hi.size else None)


def envelope(table, limits: dict | None = None, *, level: float = 0.9973, confidence: float = 0.95) -> dict:
    """Percentile envelopes of the per-flight maxima, exceedance probabilities and the flights that set them.

    Parameters
    ----------
    table : pandas.DataFrame
        The rows (:func:`flight_row`); failed flights count as exceeding every limit.
    limits : dict of str to float, optional
        ``{metric: limit}``: the probability that a flight's maximum exceeds it.
    level : float
        The high percentile (default 0.9973, the 3-sigma level).
    confidence : float
        Confidence of the percentile bounds and of the exceedance upper bound.

    Returns
    -------
    dict
        Per metric: ``n``, ``median``, ``p9973`` (the order statistic of rank ceil(level n)), its ``p9973_low``
        and ``p9973_high`` bounds (None when too few samples), ``max``, ``max_sample`` and, with a limit,
        ``limit``, ``exceed_count``, ``exceed_probability`` and ``exceed_probability_upper`` (Clopper-Pearson).
    """
    from scipy.stats import beta

    limits = limits or {}
    ok = table["status"] == "ok"
    out = {"n_flights": int(len(table)), "n_failed": int((~ok).sum()), "level": level, "confidence": confidence}
    for k in METRICS:
        v = np.array([np.nan if x is None else x for x in table[k]], dtype=float)
        good = np.isfinite(v) & ok.to_numpy()
        x = np.sort(v[good])
        n = int(x.size)
        d: dict = {"n": n, "unit": METRICS[k]}
        if n:
            r, s = quantile_confidence(n, level, confidence)
            d.update(median=float(np.median(x)), p9973=float(x[min(n, math.ceil(level * n)) - 1]),
                     p9973_low=None if r is None else float(x[r - 1]),
                     p9973_high=None if s is None else float(x[s - 1]), max=float(x[-1]),
                     max_sample=int(table["sample"].to_numpy()[good][int(np.argmax(v[good]))]))
        if k in limits:
            m = int(len(table))
            exceed = int(np.sum(~good | (np.nan_to_num(v, nan=np.inf) > limits[k])))
            d.update(limit=float(limits[k]), exceed_count=exceed, exceed_probability=exceed / m if m else None,
                     exceed_probability_upper=float(beta.ppf(confidence, exceed + 1, m - exceed)) if exceed < m
                     else 1.0)
        out[k] = d
    return out


def _order_statistic(x: np.ndarray, level: float) -> np.ndarray:
    """Column-wise order statistic of rank ceil(level n) of the finite values (NaN where a column has none)."""
    out = np.full(x.shape[1], np.nan)
    for j in range(x.shape[1]):
        c = np.sort(x[np.isfinite(x[:, j]), j])
        if c.size:
            out[j] = c[min(c.size, math.ceil(level * c.size)) - 1]
    return out


def _stack(histories: dict, key, sub=None) -> tuple[list, np.ndarray | None]:
    rows, samples = [], []
    for i in sorted(histories):
        h = histories[i] if sub is None else histories[i].get(sub)
        if h is None or key not in h:
            continue
        rows.append([np.nan if v is None else v for v in h[key]])
        samples.append(i)
    if not rows:
        return samples, None
    n = max(len(r) for r in rows)
    keep = [k for k, r in enumerate(rows) if len(r) == n]       # a flight that stopped early has a shorter history
    return [samples[k] for k in keep], np.array([rows[k] for k in keep], dtype=float)


def time_envelope(histories: dict, *, level: float = 0.9973) -> dict:
    """Median and ``level`` envelopes against time of the per-flight histories (:func:`flight_history`).

    Only the flights whose history covers the whole window (every ``ok`` flight of a run) count; at each time bin
    the median and the order statistic of rank ceil(level n) of the n flights' values, and their maximum.

    Parameters
    ----------
    histories : dict of int to dict
        ``{sample: history}`` (:attr:`FlightsResult.histories`).
    level : float
        The high percentile (default 0.9973).

    Returns
    -------
    dict
        ``t_s``, ``n_flights``, ``level`` and per :data:`HISTORY` name ``{"unit", "median", "p9973", "max"}``
        (lists, None where no flight has a value).
    """
    samples, t = _stack(histories, "t_s")
    out: dict = {"n_flights": len(samples), "level": level, "t_s": [] if t is None else [float(x) for x in t[0]]}
    for name, unit in HISTORY.items():
        _, x = _stack({i: histories[i] for i in samples}, name)
        d: dict = {"unit": unit, "median": [], "p9973": [], "max": []}
        if x is not None:
            import warnings

            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)        # all-NaN bins (below the alpha gate)
                med, top = np.nanmedian(x, axis=0), np.nanmax(x, axis=0)
            d.update(median=_listed(med), p9973=_listed(_order_statistic(x, level)), max=_listed(top))
        out[name] = d
    return out


def station_envelope(histories: dict, *, level: float = 0.9973) -> dict:
    """Median, ``level`` and maximum over the flights of the per-station loads maxima (:data:`STATION_LOADS`).

    Parameters
    ----------
    histories : dict of int to dict
        ``{sample: history}`` with their ``stations`` entries (:func:`flight_history`).
    level : float
        The high percentile (default 0.9973).

    Returns
    -------
    dict
        ``station_m``, ``n_flights``, ``level`` and per :data:`STATION_LOADS` name ``{"unit", "median",
        "p9973", "max", "max_sample"}`` (lists; ``max_sample``: the flight that sets the maximum at each station).
    """
    samples, st = _stack(histories, "station_m", "stations")
    out: dict = {"n_flights": len(samples), "level": level,
                 "station_m": [] if st is None else [float(x) for x in st[0]]}
    for name, unit in STATION_LOADS.items():
        _, x = _stack({i: histories[i] for i in samples}, name, "stations")
        d: dict = {"unit": unit, "median": [], "p9973": [], "max": [], "max_sample": []}
        if x is not None:
            d.update(median=_listed(np.median(x, axis=0)), p9973=_listed(_order_statistic(x, level)),
                     max=_listed(np.max(x, axis=0)), max_sample=[int(samples[k]) for k in np.argmax(x, axis=0)])
        out[name] = d
    return out


def _listed(v) -> list:
    return [float(x) if np.isfinite(x) else None for x in np.asarray(v, dtype=float)]


# ------------------------------------------------------------------------------------------------ the run
@dataclass
class FlightsResult:
    """The rows of a dispersed-flight run.

    Attributes
    ----------
    table : pandas.DataFrame
        One row per sample, in sample order (:func:`flight_row`).
    seed : int
        The run's seed.
    setup : FlightSetup
        What every flight shares.
    dispersion : FlightDispersion
        What was dispersed.
    resumed : int
        Rows read back from ``out`` instead of flown.
    histories : dict of int to dict
        ``{sample: history}`` (:func:`flight_history`), saved and read back with the rows.
    """

    table: object
    seed: int
    setup: FlightSetup
    dispersion: FlightDispersion
    resumed: int = 0
    histories: dict = field(default_factory=dict)

    def time_envelope(self) -> dict:
        """:func:`time_envelope` of :attr:`histories`.

        Returns
        -------
        dict
            See :func:`time_envelope`.
        """
        return time_envelope(self.histories)

    def station_envelope(self) -> dict:
        """:func:`station_envelope` of :attr:`histories`.

        Returns
        -------
        dict
            See :func:`station_envelope`.
        """
        return station_envelope(self.histories)

    def envelope(self, limits: dict | None = None) -> dict:
        """:func:`envelope` of :attr:`table`.

        Parameters
        ----------
        limits : dict of str to float, optional
            ``{metric: limit}``.

        Returns
        -------
        dict
            See :func:`envelope`.
        """
        return envelope(self.table, limits)

    def to_csv(self, path) -> None:
        """Write :attr:`table` as CSV at full precision.

        Parameters
        ----------
        path : str or Path
            The CSV file.
        """
        self.table.to_csv(path, index=False, float_format="%.17g")


def run_key(setup: FlightSetup, seed: int, dispersion: FlightDispersion) -> str:
    """A fingerprint of what a run computes (rows of another run in the same folder are refused)."""
    from rocketflex.metadata import vehicle_sha256

    text = repr((vehicle_sha256(setup.vehicle), dataclasses.replace(setup, vehicle=None), seed, dispersion))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _read_rows(folder: Path, key: str, n: int) -> tuple[dict[int, dict], dict[int, dict]]:
    rows, histories = {}, {}
    for f in sorted(folder.glob("sample_*.json")):
        try:
            doc = json.loads(f.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue                    # unreadable: flown again
        if doc.get("format") != ROW_FORMAT or doc.get("run") != key:
            raise ArgumentError("out", folder.parent, f"a folder of this run only ({f.name} is from another run: "
                               "use a new folder)")
        if 0 <= doc["row"]["sample"] < n:
            rows[int(doc["row"]["sample"])] = doc["row"]
            if doc.get("history") is not None:
                histories[int(doc["row"]["sample"])] = doc["history"]
    return rows, histories


class _RowStore:
    """The rows (and histories) of a run: read back from ``out/rows`` and written there as each one finishes."""

    def __init__(self, out, key: str, seed: int, n: int, wanted: list):
        self.key, self.seed, self.folder = key, seed, None
        self.rows: dict[int, dict] = {}
        self.histories: dict[int, dict] = {}
        if out is not None:
            self.folder = Path(out) / "rows"
            self.folder.mkdir(parents=True, exist_ok=True)
            got, hist = _read_rows(self.folder, key, n)
            self.rows = {i: r for i, r in got.items() if i in wanted}
            self.histories = {i: h for i, h in hist.items() if i in wanted}

    def finished(self, _k, row):        # kept as it finishes, written atomically: a stopped run loses nothing
        from rocketflex import files

        row = dict(row)
        hist = row.pop("history", None)
        self.rows[row["sample"]] = row
        if hist is not None:
            self.histories[row["sample"]] = hist
        if self.folder is not None:
            doc = {"format": ROW_FORMAT, "run": self.key, "seed": self.seed, "row": row, "history": hist}
            files.write_text(self.folder / f"sample_{row['sample']:06d}.json", json.dumps(doc, allow_nan=True))


def _run_setup(vehicle, variant, n_modes, t0, t_final, dt, alpha_gate_mps, metrics_hook, controller, warm,
               history_points, settle) -> FlightSetup:
    """The FlightSetup of :func:`dispersed_flights` (with the warm-start state flown here when asked)."""
    if controller not in CONTROLLERS:
        raise VehicleError("controller", controller, "one of " + ", ".join(CONTROLLERS))
    setup = FlightSetup(vehicle, variant, None if n_modes is None else tuple(sorted(n_modes.items())),
                        t0, t_final, float(dt), alpha_gate_mps=alpha_gate_mps, metrics_hook=metrics_hook,
                        controller=controller, history_points=int(history_points), settle=float(settle))
    if warm and t0 is not None and t0 - settle > 0:
        setup = dataclasses.replace(setup, x0=nominal_state(setup, float(t0) - settle))
    return setup


def dispersed_flights(vehicle, n: int, *, seed: int = 0, dispersion: FlightDispersion | None = None,
                      executor=None, out=None, samples=None, variant: str = "rigid-elastic-slosh",
                      n_modes: dict | None = None, t0: float | None = None, t_final: float | None = None,
                      dt: float = 0.05, alpha_gate_mps: float | None = None, metrics_hook: str | None = None,
                      controller: str = "hold", warm: bool = False, history_points: int = 300,
                      settle: float = 0.0, progress: bool | None = None) -> FlightsResult:
    """``n`` dispersed flights of ``vehicle`` on ``executor`` (default in-process), rows saved in ``out``.

    Parameters
    ----------
    vehicle : Vehicle
        The nominal vehicle.
    n : int
        Number of samples.
    seed : int
        The run's seed; sample i depends only on (seed, i).
    dispersion : FlightDispersion, optional
        Default ``FlightDispersion()``.
    executor : concurrent.futures.Executor, optional
        Any executor (:func:`rocketflex.analysis.parallel.executor`: processes or a Dask cluster).
    out : str or Path, optional
        Folder of the row files (``rows/sample_NNNNNN.json``); finished rows found there are not flown again.
    samples : iterable of int, optional
        Fly only these indices (e.g. part of a run); default all of ``range(n)``.
    variant : str
        Model variant.
    n_modes : dict of str to int, optional
        Elastic modes per family.
    t0, t_final : float, optional
        Simulated window [s] (default the whole burn; see :class:`FlightSetup`).
    dt : float
        Output interval [s].
    alpha_gate_mps : float, optional
        Airspeed gate of alpha and q alpha [m/s] (default the simulation's gate).
    metrics_hook : str, optional
        ``"module:function"`` adding entries to every row (see :class:`FlightSetup`).
    controller : str
        ``"hold"`` (default) or ``"classical"`` (:class:`FlightSetup`).
    warm : bool
        For a window that starts after lift-off: start every flight from the nominal flight's state at ``t0``
        (:func:`nominal_state`, flown once in this process) instead of the nominal trajectory's rigid state.
    history_points : int
        Bins of each flight's decimated history (:func:`flight_history`; 0: none).
    settle : float
        Seconds flown before ``t0`` and not counted (:class:`FlightSetup`; with ``warm`` the nominal state is taken
        at ``t0 - settle``).
    progress : bool or None
        Progress bar on stderr (None: on a terminal).

    Returns
    -------
    FlightsResult
        The rows of the flown (or read back) samples, in sample order.
    """
    import pandas as pd

    from rocketflex.analysis.parallel import SerialExecutor, map_ordered

    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise VehicleError("samples", n, "a positive integer")
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise VehicleError("seed", seed, "a non-negative integer")
    dispersion = FlightDispersion() if dispersion is None else dispersion
    setup = _run_setup(vehicle, variant, n_modes, t0, t_final, dt, alpha_gate_mps, metrics_hook, controller, warm,
                       history_points, settle)
    wanted = sorted(set(range(n) if samples is None else samples))
    store = _RowStore(out, run_key(setup, seed, dispersion), seed, n, wanted)
    resumed = len(store.rows)
    todo = [i for i in wanted if i not in store.rows]
    ex = SerialExecutor() if executor is None else executor
    map_ordered(flight_row, [(setup, seed, i, dispersion) for i in todo], ex, progress=progress,
                description="dispersed flights", on_result=store.finished, on_lost=lost_row,
                label=lambda job: f"sample {job[2]}")
    table = pd.DataFrame([store.rows[i] for i in wanted])
    return FlightsResult(table, seed, setup, dispersion, resumed, store.histories)


# ------------------------------------------------------------------------------------------------ CLI
QUICK_HALF_WINDOW = 1.5          # s: --quick flies max q +- this (clipped to the burn), from the nominal state
QUICK_MODES = {"bend_y": 1, "bend_z": 1, "torsion": 0, "axial": 0}


def histograms(table, env: dict, path) -> None:
    """Histograms of the per-flight maxima with the median, the 99.73 % level and any limit (a PNG).

    Parameters
    ----------
    table : pandas.DataFrame
        The rows.
    env : dict
        :func:`envelope` of the rows.
    path : str or Path
        The PNG to write.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    fig, axes = plt.subplots(2, 4, figsize=(14, 6.5))
    for ax, k in zip(axes.ravel(), METRICS, strict=False):
        label, scale = _AXIS.get(k[len("max_"):], (f"{k} [{METRICS[k]}]", 1.0))   # the envelopes' units (kN m)
        v = scale * np.array([np.nan if x is None else x for x in table[k]], dtype=float)
        v = v[np.isfinite(v)]
        ax.set_xlabel(label)                                       # the title says "per-flight maxima"
        if not v.size:              # e.g. alpha of flights that never pass the alpha gate airspeed
            ax.text(0.5, 0.5, "no value", ha="center", va="center", transform=ax.transAxes)
            continue
        ax.hist(v, bins=max(5, min(40, int(np.sqrt(v.size)) + 1)), color="tab:blue", alpha=0.75)
        # plain numbers on four ticks: an offset ("1e6") would sit on the unit of the axis label
        ax.xaxis.set_major_locator(MaxNLocator(4))
        ax.ticklabel_format(axis="x", style="plain", useOffset=False)
        e = env[k]
        for name, tag, style in (("median", "median", "k--"), ("p9973", "99.73 %", "r-"), ("limit", "limit", "m:")):
            if e.get(name) is not None:
                ax.axvline(scale * e[name], color=style[0], linestyle=style[1:], label=f"{tag} {scale * e[name]:.4g}")
        ax.set_ylabel("flights")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    axes.ravel()[-1].axis("off")
    fig.suptitle(f"{env['n_flights']} dispersed flights ({env['n_failed']} failed): per-flight maxima")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def envelope_figures(time_env: dict, station_env: dict, folder, title: str = "") -> list:
    """The envelopes against time (``time_envelope.png``) and against station (``station_envelope.png``).

    Parameters
    ----------
    time_env : dict
        :func:`time_envelope`.
    station_env : dict
        :func:`station_envelope`.
    folder : str or Path
        Where the PNGs go.
    title : str
        Prefix of the figure titles.

    Returns
    -------
    list of Path
        The PNGs written.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from rocketflex.files import savefig

    folder = Path(folder)
    written = []
    pct = f"{100 * time_env['level']:.2f} %"
    fig, axes = plt.subplots(2, 4, figsize=(15, 7), sharex=True)
    t = np.array(time_env["t_s"], dtype=float)
    for ax, name in zip(axes.ravel(), HISTORY, strict=False):
        d = time_env[name]
        if t.size and d["median"]:
            scale = _AXIS[name][1]
            med, top, mx = (scale * np.array([np.nan if v is None else v for v in d[key]], dtype=float)
                            for key in ("median", "p9973", "max"))
            ax.fill_between(t, med, top, color="tab:red", alpha=0.25, label=f"median to {pct}")
            ax.plot(t, med, "k-", lw=1.2, label="median")
            ax.plot(t, top, "r-", lw=1.0, label=pct)
            ax.plot(t, mx, "r:", lw=0.8, label="max")
        else:
            ax.text(0.5, 0.5, "no value", ha="center", va="center", transform=ax.transAxes)
        ax.set_ylabel(_AXIS[name][0], fontsize=8)
        ax.ticklabel_format(axis="y", style="plain", useOffset=False)      # no "1e6" above the unit
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("time of flight [s]")
    axes.ravel()[-1].axis("off")
    fig.suptitle(f"{title}{time_env['n_flights']} flights: envelopes against time (per-bin maxima of each flight)")
    fig.tight_layout()
    written.append(savefig(fig, folder / "time_envelope.png", dpi=100))
    plt.close(fig)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    x = np.array(station_env["station_m"], dtype=float)
    for ax, name in zip(axes, STATION_LOADS, strict=True):
        d = station_env[name]
        if x.size and d["median"]:
            for key, style, label in (("median", "k-", "median"), ("p9973", "r-", pct), ("max", "r:", "max")):
                ax.plot(x, _AXIS[name][1] * np.array([np.nan if v is None else v for v in d[key]], dtype=float),
                        style, label=label)
            ax.legend(fontsize=8)
        else:
            ax.text(0.5, 0.5, "no loads outputs", ha="center", va="center", transform=ax.transAxes)
        ax.set_xlabel("station from the nose [m]")
        ax.set_ylabel(_AXIS[name][0])
        ax.ticklabel_format(axis="y", style="plain", useOffset=False)
        ax.grid(alpha=0.3)
    fig.suptitle(f"{title}{station_env['n_flights']} flights: per-flight maxima of the force-summation loads "
                 "along the body")
    fig.tight_layout()
    written.append(savefig(fig, folder / "station_envelope.png", dpi=100))
    plt.close(fig)
    return written


def write_envelopes(result: FlightsResult, folder) -> dict:
    """Write ``time_envelope.csv`` and ``station_envelope.csv`` (each with its metadata sidecar,
    docs/file-formats.md) and the two envelope figures; return both envelopes.

    Parameters
    ----------
    result : FlightsResult
        The run.
    folder : str or Path
        Where the files go.

    Returns
    -------
    dict
        ``{"time": time_envelope, "station": station_envelope}``.
    """
    import pandas as pd

    from rocketflex import metadata

    folder = Path(folder)
    te, se = result.time_envelope(), result.station_envelope()
    meta = metadata.build("dispersed_flights", vehicle=result.setup.vehicle, variant=result.setup.variant,
                          seed=result.seed, n_flights=te["n_flights"], level=te["level"],
                          controller=result.setup.controller,
                          window_s=[result.setup.t0, result.setup.t_final], warm=result.setup.x0 is not None)
    cols = {"time_s": te["t_s"]}
    units = ["s"]
    for name, d in ((n, te[n]) for n in HISTORY):
        for stat in ("median", "p9973", "max"):
            cols[f"{name}_{stat}"] = d[stat] or [None] * len(te["t_s"])
            units.append(d["unit"])
    path = folder / "time_envelope.csv"
    pd.DataFrame(cols).to_csv(path, index=False, float_format="%.10g")
    metadata.write_sidecar(path, meta, {"names": list(cols), "units": units, "stations_m": [None] * len(cols)})
    cols = {"station_m": se["station_m"]}
    units = ["m"]
    for name in STATION_LOADS:
        d = se[name]
        for stat in ("median", "p9973", "max", "max_sample"):
            cols[f"{name}_{stat}"] = d[stat] or [None] * len(se["station_m"])
            units.append("-" if stat == "max_sample" else d["unit"])
    path = folder / "station_envelope.csv"
    pd.DataFrame(cols).to_csv(path, index=False, float_format="%.10g")
    metadata.write_sidecar(path, meta, {"names": list(cols), "units": units,
                                        "stations_m": [None] * len(cols)})
    envelope_figures(te, se, folder)
    return {"time": te, "station": se}
