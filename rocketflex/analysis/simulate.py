"""Nonlinear time simulation of a CoupledModel with CasADi IDAS.

The DAE is semi-explicit index 1: differential states x = (coordinates, speeds[, controller states]),
algebraic variables a = accelerations, with dx/dt = xdot(t, x, a, u) and 0 = R(t, x, a, u). IDAS integrates
:data:`CHUNK_TIME` of output intervals per call without a restart (one integrator object per call length, time
shifted by a parameter); a failure or a stop condition ends the run with everything computed up to that output
time. Consistent initial accelerations come from a numeric solve of M(x) a = f (never a symbolic inverse), once.
The model is evaluated compiled or in CasADi's VM (``backend``); the settings and their measured effect are in
docs/performance.md.

Inputs: ``None`` (zero commands, no gust), a CasADi Function ``u(t)`` (continuous, inside the DAE), a Python
callable ``u(t)`` (held constant over each output interval), or a feedback law (a CasADi Function
``(t, xc, y) -> (xc_dot, u)`` on the model outputs, e.g. :func:`rocketflex.design.hold.attitude_hold`), whose
controller states are integrated with the vehicle's.
"""

from __future__ import annotations

import functools
import math
import time
import weakref
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np
import scipy.linalg
import scipy.optimize

from rocketflex import files, signals
from rocketflex import metadata as meta_
from rocketflex import progress as progress_
from rocketflex.casadi_tools import CompileError, compiled, resolve_backend, use_compiled, vm_fallback
from rocketflex.eom import layout as lay
from rocketflex.eom.model import CoupledModel
from rocketflex.errors import ArgumentError
from rocketflex.runtime import limit_blas_threads

#: m/s: the angle-of-attack gate. Below this airspeed the angles of attack are not reported: in the exports
#: (``history.csv``, ``history.npz``, :meth:`SimulationResult.to_dataframe`) the columns ``GATED_ANGLES`` are NaN
#: there, and the summary's ``max_abs_alpha_deg`` and ``max_q_alpha_pa_rad`` count only the samples above it. On
#: the pad the ground wind alone gives alpha_total = 90 deg at a dynamic pressure of ~15 Pa; at 50 m/s the sea-level
#: dynamic pressure is 1.5 kPa, under 4 % of the default vehicle's max q (41.9 kPa), so the angles left out carry
#: no significant load. Because alpha falls as the airspeed outgrows the wind, the largest gated alpha of a flight
#: from lift-off is often the first sample above the gate; the summary's ``time_of_max_alpha_s`` and
#: ``airspeed_at_max_alpha_mps`` say where it is (docs/conventions.md, "Angle-of-attack gate").
ALPHA_GATE_AIRSPEED = 50.0
GATED_ANGLES = ("alpha", "beta", "alpha_total")
#: deg: the largest total angle of attack of the aerodynamic model's validity. The strip normal force is the
#: slender-body one, linear in the cross-flow velocity with the slope C_N_alpha(M) of the tables at alpha -> 0
#: (docs/aero.md); it leaves out the viscous cross-flow force, which grows as sin^2(alpha) and is no longer small
#: beside the linear term past 10 to 15 deg on slender bodies (docs/simulation.md, "Validity"). Samples at or below
#: the angle-of-attack gate are not counted (there alpha is large and the load small).
ALPHA_VALIDITY_DEG = 15.0
#: m: a flight is below the pad when its altitude falls this far under the launch altitude. 1000 times the
#: default absolute tolerance of the states (1e-6 m); a vehicle that cannot lift off sinks by g t^2 / 2, 1 mm in
#: 14 ms (there is no ground model: below the pad the flight means nothing).
BELOW_PAD_M = 1e-3


@dataclass
class SimulationResult:
    """Time histories with named signals (states, accelerations, inputs, outputs).

    Every array has one row per output time; SI units (the outputs' units in ``output_units``).

    Attributes
    ----------
    times : (n,) ndarray
        Output times [s].
    states : (n, n_x + n_c) ndarray
        States (coordinates, speeds, then any controller states ``controller.<i>``).
    accelerations : (n, n_a) ndarray
        Accelerations (time derivatives of the speeds).
    inputs : (n, n_u) ndarray
        Inputs applied (commands and gust), feedback commands included.
    outputs : (n, n_y) ndarray
        Output signals (angles of attack not gated; :meth:`gated_outputs` gates them).
    state_names, acceleration_names, input_names, output_names : tuple of str
        Name of each column of the arrays above.
    output_units : tuple of str
        Unit of each output.
    status : str
        ``"ok"``; ``"outside the model's validity: ..."`` (the run reached its end time but left the range the
        model holds in, see :attr:`validity`); ``"failed: ..."`` with the reason and time (stop condition, below
        the pad, integrator error, non-finite state or input, an exception of the inputs or feedback law, quoted);
        ``"interrupted (SIGINT) at t = ..."``. The arrays hold everything up to the last good output time
        (docs/simulation.md, "Statuses").
    variant : str
        The model's variant.
    info : dict
        What ran (from :func:`simulate`): ``backend``, ``max_step``, ``build_seconds``, ``build_cpu_seconds``,
        ``integrator_calls``, ``integrator_steps``, ``calc_ic_retries``, ``residual_modes``.
    metadata : dict
        What the files written carry (:mod:`rocketflex.metadata`, docs/file-formats.md): vehicle name and hash,
        variant, and the outputs' units and stations (set by :func:`simulate`).
    validity : dict
        Whether the history stays where the model holds (:func:`validity_checks`): ``valid`` and one entry per
        check (``slosh_within_tank``, ``alpha_within_aero_model``) with its value, limit and ``ok``.
    """

    times: np.ndarray
    states: np.ndarray
    accelerations: np.ndarray
    inputs: np.ndarray
    outputs: np.ndarray
    state_names: tuple[str, ...]
    acceleration_names: tuple[str, ...]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    output_units: tuple[str, ...]
    status: str = "ok"
    variant: str = ""
    info: dict = field(default_factory=dict)
    validity: dict = field(default_factory=dict)
    metadata: dict = field(default_factory=dict, repr=False)

    def __repr__(self) -> str:
        n = len(self.times)
        span = f"t = {self.times[0]:g} to {self.times[-1]:g} s, {n} samples" if n else "no samples"
        who = self.metadata.get("vehicle", {}).get("name")
        lines = [f"SimulationResult {self.variant or '(no variant)'}" + (f" of {who}" if who else "")
                 + f": {self.status}, {span}",
                 f"  {len(self.state_names)} states, {len(self.acceleration_names)} accelerations, "
                 f"{len(self.input_names)} inputs, {len(self.output_names)} outputs",
                 "  signal(name), signals(prefix), to_dataframe(), summary(), write(folder)"]
        if self.info:
            lines.insert(2, "  " + ", ".join(f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}"
                                           for k, v in self.info.items() if not isinstance(v, dict)))
        return "\n".join(lines)

    def signal_tables(self) -> dict:
        """The unit and station of every signal, from the signal layout's records (:mod:`rocketflex.eom.layout`).

        Returns
        -------
        dict
            ``{"states", "accelerations", "inputs", "outputs"}``, each ``{"names", "units", "stations_m"}`` (a
            station [m] for the outputs along the body and the sensors, None elsewhere).
        """
        units = dict(zip(self.output_names, self.output_units, strict=True))
        outputs = meta_.select_table(self.metadata.get("signals", {}).get("outputs"), self.output_names,
                                     lambda n: lay.output_record(n, units[n]))
        return {"states": meta_.signal_table(lay.state_record(n) for n in self.state_names),
                "accelerations": meta_.signal_table(lay.state_record(n) for n in self.acceleration_names),
                "inputs": meta_.signal_table(lay.input_record(n) for n in self.input_names), "outputs": outputs}

    def file_metadata(self, fmt: str = "simulation_history") -> dict:
        """The metadata of a file written from this result (:func:`rocketflex.metadata.build`).

        Parameters
        ----------
        fmt : str
            ``"simulation_history"`` (with the signal tables) or ``"simulation_summary"``.

        Returns
        -------
        dict
            Format, versions, vehicle name and hash, variant, status, gate airspeed [m/s] (docs/file-formats.md).
        """
        m = meta_.restamp(self.metadata, fmt) if self.metadata else meta_.build(fmt, variant=self.variant)
        m = {**m, "status": self.status, "alpha_gate_airspeed_mps": ALPHA_GATE_AIRSPEED}
        if fmt == "simulation_history":
            m["signals"] = self.signal_tables()
        else:
            m.pop("signals", None)
        return m

    @property
    def ok(self) -> bool:
        """Whether the run reached ``t_final``.

        ``status`` is ``"ok"``, or says that the history left the model's validity (:attr:`valid` tells them apart).
        """
        return self.status == "ok" or self.status.startswith(INVALID_PREFIX)

    @property
    def valid(self) -> bool:
        """Whether every validity check passed (:attr:`validity`; True when none was made)."""
        return bool(self.validity.get("valid", True))

    @property
    def t_end(self) -> float:
        """The last output time [s] (``t_final`` for a run that is :attr:`ok`)."""
        return float(self.times[-1])

    def signal(self, name: str) -> np.ndarray:
        """The time history of one named signal.

        Parameters
        ----------
        name : str
            An output, state, acceleration or input name (looked up in that order).

        Returns
        -------
        (n,) ndarray
            The signal at :attr:`times`, in its unit (outputs: :attr:`output_units`); not gated.

        Raises
        ------
        KeyError
            If no signal has that name.
        """
        for names, data in ((self.output_names, self.outputs), (self.state_names, self.states),
                            (self.acceleration_names, self.accelerations), (self.input_names, self.inputs)):
            if name in names:
                return data[:, names.index(name)]
        raise KeyError(f"no signal named {name!r}")

    def signals(self, prefix: str) -> dict[str, np.ndarray]:
        """Every state and output below a path prefix of their names.

        Parameters
        ----------
        prefix : str
            A path prefix (``"slosh."``, ``"load.My."``: every name below it), or a name or whole leading fields
            (``"eta"``: ``eta.*``, not ``eta_dot.*``); the matching is the layout's
            (:func:`rocketflex.eom.layout.matches`).

        Returns
        -------
        dict of str to ndarray
            Name -> time history at :attr:`times` (states first, then outputs; a name in both once).
        """
        out = {}
        for names, data in ((self.state_names, self.states), (self.output_names, self.outputs)):
            for i in lay.select(names, [prefix]):
                out.setdefault(names[i], data[:, i])
        return out

    @property
    def above_alpha_gate(self) -> np.ndarray:
        """Boolean per output time: airspeed above :data:`ALPHA_GATE_AIRSPEED`."""
        return self.signal("airspeed") > ALPHA_GATE_AIRSPEED

    def gated_outputs(self) -> np.ndarray:
        """The outputs as exported: the :data:`GATED_ANGLES` columns NaN at or below the angle-of-attack gate.

        Returns
        -------
        (n, n_y) ndarray
            A copy of :attr:`outputs` with ``alpha``, ``beta``, ``alpha_total`` [rad] NaN where the airspeed is
            at most :data:`ALPHA_GATE_AIRSPEED` [m/s].
        """
        out = np.array(self.outputs, dtype=float, copy=True)
        if "airspeed" not in self.output_names:
            return out
        below = ~self.above_alpha_gate
        for i, n in enumerate(self.output_names):
            if n in GATED_ANGLES:
                out[below, i] = np.nan
        return out

    def to_dataframe(self):
        """Every named signal, one column each, as exported (angles of attack gated, see ``gated_outputs``).

        Returns
        -------
        pandas.DataFrame
            Column ``time`` [s], then states, accelerations, inputs and gated outputs by name (a name once).
        """
        import pandas as pd

        cols = {"time": self.times}
        for names, data in ((self.state_names, self.states), (self.acceleration_names, self.accelerations),
                            (self.input_names, self.inputs), (self.output_names, self.gated_outputs())):
            for i, n in enumerate(names):
                if n not in cols:
                    cols[n] = data[:, i]
        return pd.DataFrame(cols)

    def to_csv(self, path) -> None:
        """Write :meth:`to_dataframe` as CSV (``NaN`` for the gated samples) and its metadata sidecar.

        The CSV is plain (``pandas.read_csv(path)`` reads it); the sidecar ``<path>.json``
        (:func:`rocketflex.metadata.sidecar_path`) has the format version, vehicle, variant and status under
        ``metadata`` and the unit and station of every column, in order, under ``columns`` (docs/file-formats.md).

        Parameters
        ----------
        path : str or Path
            The CSV file to write.
        """
        with files.atomic_path(path) as tmp:
            self.to_dataframe().to_csv(tmp, index=False, na_rep="NaN")
        tables = self.signal_tables()
        cols = {"names": ["time"], "units": ["s"], "stations_m": [None]}
        for group in ("states", "accelerations", "inputs", "outputs"):
            for n, u, st in zip(*(tables[group][k] for k in ("names", "units", "stations_m")), strict=True):
                if n not in cols["names"]:                      # a name once, as in to_dataframe
                    cols["names"].append(n)
                    cols["units"].append(u)
                    cols["stations_m"].append(st)
        meta = self.file_metadata()
        meta.pop("signals")
        meta_.write_sidecar(path, meta, cols)

    def to_npz(self, path) -> None:
        """Write the arrays, names, units, status and the gate airspeed as a NumPy ``.npz`` archive.

        Beside them: ``metadata`` (a JSON string: format version, vehicle, variant, status and the signal tables),
        ``state_units``, ``acceleration_units``, ``input_units``, ``output_units`` and the ``*_stations_m``
        arrays (NaN: no station); docs/file-formats.md.

        Parameters
        ----------
        path : str or Path
            The file to write (outputs gated as :meth:`gated_outputs`).
        """
        path = Path(path)
        if path.suffix != ".npz":        # np.savez appends .npz to any other name
            path = path.with_name(path.name + ".npz")
        with files.atomic_path(path) as tmp:
            self._savez(tmp)

    def _savez(self, path) -> None:
        data = dict(times=self.times, states=self.states, accelerations=self.accelerations, inputs=self.inputs,
                    outputs=self.gated_outputs(), state_names=np.array(self.state_names),
                    acceleration_names=np.array(self.acceleration_names), input_names=np.array(self.input_names),
                    output_names=np.array(self.output_names), output_units=np.array(self.output_units),
                    status=np.array(self.status), alpha_gate_airspeed_mps=np.array(ALPHA_GATE_AIRSPEED))
        np.savez(path, **(meta_.array_entries(self.file_metadata()) | data))     # the keys above as they were

    def summary(self) -> dict:
        """The key numbers (the CLI's JSON).

        The angle-of-attack numbers count only the samples above the gate (:data:`ALPHA_GATE_AIRSPEED`); with
        no sample above it they are None (JSON null).

        Returns
        -------
        dict
            ``variant``, ``t_final`` [s], ``status``, ``max_abs_alpha_deg`` [deg], ``max_q_alpha_pa_rad``
            [Pa rad], ``max_bending_deflection_m`` [m], ``max_bending_moment_nm`` [N m],
            ``max_slosh_displacement_m`` [m], ``max_quat_norm_error`` [-], ``alpha_gate_airspeed_mps`` [m/s],
            ``time_of_max_alpha_s`` [s], ``airspeed_at_max_alpha_mps`` [m/s], ``validity`` (:attr:`validity`).
            A number that is not finite (a run started from a non-finite state) is None (JSON null).
        """
        recs = [lay.output_record(n, u) for n, u in zip(self.output_names, self.output_units, strict=True)]

        def cols(**fields) -> list[int]:
            return lay.pick(recs, **fields)

        def peak(name: str) -> float:
            k = lay.select(self.output_names, [name])
            return float(np.max(np.abs(self.outputs[:, k]))) if k else 0.0

        # total angle of attack (between the body axis and the air-relative velocity of the CG), gated
        gate = self.above_alpha_gate
        alpha = np.abs(self.signal("alpha_total"))
        q = self.signal("dynamic_pressure")
        if gate.any():
            k = int(np.argmax(np.where(gate, alpha, -np.inf)))
            alpha_stats = {"max_abs_alpha_deg": float(np.degrees(alpha[k])),
                           "max_q_alpha_pa_rad": float(np.max((q * alpha)[gate])),
                           "time_of_max_alpha_s": float(self.times[k]),
                           "airspeed_at_max_alpha_mps": float(self.signal("airspeed")[k])}
        else:
            alpha_stats = dict.fromkeys(("max_abs_alpha_deg", "max_q_alpha_pa_rad", "time_of_max_alpha_s",
                                         "airspeed_at_max_alpha_mps"))
        bend = 0.0
        cols_y, cols_z = cols(quantity="disp", axis="y"), cols(quantity="disp", axis="z")
        if cols_y:
            bend = float(np.max(np.hypot(self.outputs[:, cols_y], self.outputs[:, cols_z])))
        my, mz = cols(quantity="load.My"), cols(quantity="load.Mz")
        moment = float(np.max(np.hypot(self.outputs[:, my], self.outputs[:, mz]))) if my else 0.0
        sy, sz = cols(quantity="slosh", axis="y"), cols(quantity="slosh", axis="z")
        slosh = float(np.max(np.hypot(self.outputs[:, sy], self.outputs[:, sz]))) if sy else 0.0
        return _finite_or_none({"variant": self.variant, "t_final": self.t_end, "status": self.status,
                "max_abs_alpha_deg": alpha_stats["max_abs_alpha_deg"],
                "max_q_alpha_pa_rad": alpha_stats["max_q_alpha_pa_rad"],
                "max_bending_deflection_m": bend, "max_bending_moment_nm": moment,
                "max_slosh_displacement_m": slosh,
                "max_quat_norm_error": peak("quat_norm_error"),
                "alpha_gate_airspeed_mps": ALPHA_GATE_AIRSPEED,
                "time_of_max_alpha_s": alpha_stats["time_of_max_alpha_s"],
                "airspeed_at_max_alpha_mps": alpha_stats["airspeed_at_max_alpha_mps"],
                "validity": self.validity})

    def write(self, folder, stations=None) -> Path:
        """Write ``history.csv``, ``history.npz`` and ``summary.json`` (and the loads envelope) into ``folder``.

        With ``stations``, also the loads envelope: ``loads_envelope.csv``, ``q_alpha.csv``,
        ``loads_envelope.json`` and the figure ``loads_envelope.png`` (module rocketflex.analysis.loads).

        Each file is written under a temporary name and renamed (:mod:`rocketflex.files`); the folder holds an
        ``INCOMPLETE`` marker until the three are in place, the files an older run left there are removed first,
        and two writers of one folder take turns (a lock), so the folder is always the complete output of one run
        or says it is not.

        Parameters
        ----------
        folder : str or Path
            Output folder (created if missing).
        stations : array_like, optional
            The model's output stations [m] (``model.output_stations``) for the loads envelope.

        Returns
        -------
        Path
            The folder.
        """
        folder = Path(folder)
        with files.ResultFolder(folder, "rocketflex simulate", RESULT_FILES):
            self.to_csv(folder / "history.csv")
            self.to_npz(folder / "history.npz")
            summary = meta_.with_metadata(self.summary(), self.file_metadata("simulation_summary"))
            files.write_json(folder / "summary.json", summary)
            if stations is not None:
                from rocketflex.analysis.loads import write_envelope

                write_envelope(self, stations, folder)
        return folder


#: the files :meth:`SimulationResult.write` writes
RESULT_FILES = ("history.csv", "history.csv.json", "history.npz", "summary.json", "loads_envelope.csv",
                "loads_envelope.csv.json", "loads_envelope.json", "q_alpha.csv", "q_alpha.csv.json",
                "loads_envelope.png")
#: status of a run that reached its end time outside the model's validity
INVALID_PREFIX = "outside the model's validity: "


def _finite_or_none(obj):
    """``obj`` with every non-finite float replaced by None (strict JSON)."""
    if isinstance(obj, dict):
        return {k: _finite_or_none(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite_or_none(v) for v in obj]
    if isinstance(obj, (float, np.floating)) and not math.isfinite(float(obj)):
        return None
    return obj


class SimulationInterrupted(signals.Interrupted):
    """:func:`simulate` was stopped by a signal (Ctrl-C, SIGTERM). ``result`` is the history up to the last
    completed output time, with the status ``"interrupted (SIGINT) at t = ... s"``."""

    def __init__(self, signum: int, result: SimulationResult):
        super().__init__(signum)
        self.result = result

    def __reduce__(self):                 # across processes (a flight in a worker that is interrupted)
        return type(self), (self.signum, self.result)


def simulate(model: CoupledModel, t_final: float | None = None, *, t0: float = 0.0, dt: float = 0.1,
             x0: np.ndarray | None = None, inputs: ca.Function | Callable | None = None,
             feedback=None, rtol: float = 1e-6, atol: float = 1e-6, stop: dict[str, float] | None = None,
             max_step: float | str | None = "auto", progress: bool | None = None, chunk: int | None = None,
             backend: str | None = None, integrator_options: dict | None = None) -> SimulationResult:
    """Integrate ``model`` from ``t0`` to ``t_final`` on an output grid of step ``dt``.

    Parameters
    ----------
    model : CoupledModel
        The equations of motion.
    t_final : float, optional
        End time [s]; default the end of the model's trajectory.
    t0 : float
        Start time [s].
    dt : float
        Output interval [s] (``t_final`` is added when it is not on the grid).
    x0 : ndarray, optional
        Initial state (default: the nominal trajectory's state at t0, no elastic or slosh motion); may
        include the controller states after the model's.
    inputs : casadi.Function, callable or None, optional
        None (zero commands, no gust), a CasADi Function ``u(t)`` (continuous, inside the DAE) or a Python
        callable ``u(t)`` (held constant over each output interval); see the module docstring.
    feedback : casadi.Function or object, optional
        A feedback law ``(t, xc, y) -> (xc_dot, u)`` or an object with a ``law`` attribute
        (:class:`rocketflex.design.hold.AttitudeHold`); its commands drive the first inputs, ``inputs`` (if a
        Function of t) is added.
    rtol, atol : float
        IDAS relative and absolute tolerances.
    stop : dict of str to float, optional
        ``{output name: limit}``; the run stops when ``|signal| > limit`` at an output time.
    max_step : float, "auto" or None
        Largest IDAS step [s]. ``"auto"`` (default) caps it below the BDF5 instability band of the model's fastest
        elastic mode over the flown time (:func:`step_cap`; it binds only at loose tolerances), or below that of
        the order ``integrator_options["max_order"]`` limits IDAS to (none for orders 1 and 2, which are
        A-stable); None: no cap. The modes a model residualises (``build_model(..., residualize_above_hz=HZ)``)
        are not states and do not count: the cap follows the fastest retained mode (docs/structure.md, section
        14).
    progress : bool or None
        Show a progress bar on stderr; None (default): on a terminal (:func:`rocketflex.progress.active`).
    chunk : int, optional
        Output intervals per IDAS call; default :data:`CHUNK_TIME` s of flight. The integrator is not restarted
        inside a call; between calls the run checks the stop conditions, updates the progress bar and can be
        interrupted (Ctrl-C).
    backend : {"auto", "compiled", "vm"}, optional
        ``"compiled"``: the model's residual and outputs as generated C, compiled once per model structure and
        cached (:func:`rocketflex.casadi_tools.compiled`); ``"vm"``: CasADi's virtual machine, the integrator's
        functions expanded; ``"auto"``: compiled where the cache already holds this structure, else the VM (it
        never compiles). Default ``$ROCKETFLEX_BACKEND``, else ``"auto"``.
    integrator_options : dict, optional
        IDAS options that replace the defaults (e.g. ``{"linear_solver": "qr"}``, ``{"expand": False}``); for
        measurements. docs/performance.md has the measured effect of every setting.

    Returns
    -------
    SimulationResult
        Named time histories to the end time or the first failure (``status`` says which); its ``info`` says
        what ran: ``backend``, ``max_step``, ``max_order``, ``build_seconds`` and ``build_cpu_seconds`` (wall and
        CPU time before the first step: compiled Functions loaded, first integrator built, initial accelerations),
        ``integrator_calls``, ``integrator_steps``, ``calc_ic_retries`` (calls repeated without IDACalcIC,
        :meth:`_Run.advance`) and ``residual_modes`` (the model's residualised modes).
    """
    t_final = t_final if t_final is not None else float(model.trajectory.times[-1])
    law = _check_arguments(model, t_final, t0, dt, x0, inputs, feedback, rtol, atol, stop or {}, max_step, chunk)
    _max_order(integrator_options or {})
    with limit_blas_threads(), signals.interruptible():
        result = _simulate(model, t_final, t0, dt, x0, inputs, feedback, law, rtol, atol, stop or {}, max_step,
                           progress, chunk, resolve_backend(backend), integrator_options or {})
    result.metadata = meta_.build("simulation_history", model=model, signals={
        "outputs": meta_.signal_table(lay.model_output_records(model))})
    return result


def _real(name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ArgumentError(name, value, "a number") from None
    if not math.isfinite(v):
        raise ArgumentError(name, value, "a finite number")
    return v


def _check_arguments(model, t_final, t0, dt, x0, inputs, feedback, rtol, atol, stop, max_step, chunk):
    """Raise ArgumentError for an argument :func:`simulate` cannot run with; the feedback law (a Function) or None."""
    real = _real
    t0 = real("t0", t0)
    if real("t_final", t_final) <= t0:
        raise ArgumentError("t_final", t_final, f"an end time after t0 = {t0:g} s")
    for name, value in (("dt", dt), ("rtol", rtol), ("atol", atol)):
        if real(name, value) <= 0:
            raise ArgumentError(name, value, "a positive finite number")
    if max_step not in (None, "auto") and (isinstance(max_step, str) or real("max_step", max_step) <= 0):
        raise ArgumentError("max_step", max_step, "a positive step [s], 'auto' or None")
    if chunk is not None and (isinstance(chunk, bool) or not isinstance(chunk, (int, np.integer)) or chunk < 1):
        raise ArgumentError("chunk", chunk, "a positive whole number of output intervals")
    if not isinstance(stop, dict):
        raise ArgumentError("stop", stop, "a dict {output name: limit}")
    for name, limit in stop.items():
        if name not in model.output_names:
            close = [n for n in model.output_names if name.lower() in n.lower()][:5]
            raise ArgumentError("stop", name, "an output name of the model" + (
                f" (such as {', '.join(close)})" if close else " (SimulationResult.output_names)"))
        if real(f"stop[{name!r}]", limit) < 0:
            raise ArgumentError(f"stop[{name!r}]", limit, "a limit >= 0")
    return _check_signals(model, x0, inputs, feedback)


def _check_signals(model, x0, inputs, feedback):
    """The checks of :func:`_check_arguments` on the inputs, the feedback law and x0; the law or None."""
    if inputs is not None and not isinstance(inputs, ca.Function) and not callable(inputs):
        raise ArgumentError("inputs", inputs, "None, a CasADi Function u(t) or a Python callable u(t)")
    if isinstance(inputs, ca.Function) and (inputs.n_in() != 1 or inputs.size1_out(0) != model.n_u):
        raise ArgumentError("inputs", inputs, f"a Function of t alone with {model.n_u} outputs (the model's inputs)")
    law = getattr(feedback, "law", feedback)
    if law is not None and not isinstance(law, ca.Function):
        raise ArgumentError("feedback", feedback, "a CasADi Function (t, xc, y) -> (xc_dot, u) or an object with "
                            "such a 'law' (rocketflex.design.hold.attitude_hold); a Python function of t goes to "
                            "'inputs'")
    if law is not None and (law.n_in() != 3 or law.n_out() != 2 or law.size1_in(2) != len(model.output_names)):
        raise ArgumentError("feedback", feedback, f"a Function (t, xc, y) -> (xc_dot, u), y the model's "
                            f"{len(model.output_names)} outputs")
    if x0 is not None:
        nc = law.size1_in(1) if law is not None else 0
        try:
            x = np.asarray(x0, dtype=float).ravel()
        except (TypeError, ValueError):
            raise ArgumentError("x0", x0, "an array of numbers") from None
        sizes = sorted({model.n_x, model.n_x + nc})
        if len(x) not in sizes:
            raise ArgumentError("x0", f"{len(x)} values", "the model's " + " or ".join(map(str, sizes)) +
                                " states (SimulationResult.state_names)")
        if not np.all(np.isfinite(x)):
            bad = int(np.flatnonzero(~np.isfinite(x))[0])
            raise ArgumentError("x0", f"{x[bad]} at index {bad}", "finite initial states")
    return law


def _simulate(model, t_final, t0, dt, x0, inputs, feedback, law, rtol, atol, stop, max_step, progress, chunk,
              backend, extra_options) -> SimulationResult:
    t_build, c_build = time.perf_counter(), time.process_time()
    run = _Run(model, t_final, t0, dt, x0, inputs, feedback, stop, chunk, backend)
    order = _max_order(extra_options)
    cap = step_cap(model, (t0, t_final), order=order) if max_step == "auto" else max_step
    run.opts = _integrator_options(run.fns.backend, rtol, atol, cap) | dict(extra_options)
    build = {}

    def result(status: str) -> SimulationResult:
        info = {"backend": run.fns.backend, "max_step": cap, "max_order": order, **build,
                "integrator_calls": run.calls, "calc_ic_retries": run.ic_retries,
                "integrator_steps": run.steps, "residual_modes": list(model.options.residual_modes)}
        return run.rec.result(status, run.nc, info)

    try:
        status = run.start()
        build.update(build_seconds=time.perf_counter() - t_build, build_cpu_seconds=time.process_time() - c_build)
        with progress_.bar(total=len(run.grid) - 1, desc=f"simulate {model.variant}", unit="step",
                           progress=progress) as bar:
            run.bar = bar
            while run.k < len(run.grid) - 1 and status == "ok":
                status = run.next_call() or "ok"
    except (KeyboardInterrupt, RuntimeError) as err:   # Ctrl-C, SIGTERM (rocketflex.signals): keep what was computed
        # a signal that arrives inside any CasADi call (an output or acceleration evaluation on the grid, not only
        # the integrator) comes out as CasADi's RuntimeError: it is an interrupt when a signal is pending
        signum = signals.interrupt_signal(err)
        if signum is None or not run.rec.size:
            raise
        partial = result(f"interrupted ({signals.signal_name(signum)}) at t = {run.rec.rows['t'][-1]:.3f} s")
        raise SimulationInterrupted(signum, partial) from None
    return result(status)


class _Run:
    """The state of one simulation: the output grid, the integrators by call length, the current output index
    ``k`` with its state and accelerations, and the recorded history."""

    def __init__(self, model, t_final, t0, dt, x0, inputs, feedback, stop, chunk, backend):
        self.model, self.inputs, self.dt = model, inputs, dt
        law = getattr(feedback, "law", feedback)
        self.nc = law.size1_in(1) if law is not None else 0
        self.fns = _Evaluators.of(model, backend)
        self.dae, self.u_fun, self.alg_fun, self.signal_fun = _dae(model, self.fns, inputs, law)
        self.chunk_n = max(1, int(round(CHUNK_TIME / dt))) if chunk is None else int(chunk)
        grid = np.arange(t0, t_final + 1e-9 * dt, dt)
        self.grid = np.append(grid, t_final) if grid[-1] < t_final - 1e-9 else grid
        x = model.initial_state(t0) if x0 is None else np.asarray(x0, dtype=float).copy()
        self.x = np.concatenate([x, np.zeros(self.nc)]) if len(x) == model.n_x else x
        self.rec = _Recorder(model, self.fns, self.u_fun, stop, feedback)
        self.feedback, self.has_law = feedback, law is not None
        self.integrators: dict[tuple, ca.Function] = {}
        self.opts: dict = {}
        self.k, self.calls, self.steps, self.bar = 0, 0, 0, None
        self.ic_retries, self.last, self._ode0 = 0, None, None

    def held_inputs(self, tk: float) -> np.ndarray:
        """The Python inputs u(tk) (zeros for None or a Function); a user error becomes :class:`_UserError`."""
        if self.inputs is None or isinstance(self.inputs, ca.Function):
            return np.zeros(self.model.n_u)
        try:
            u = self.inputs(tk)
        except Exception as err:                 # the user's code: quote it in the status, keep the history
            raise _UserError(f"failed: inputs(t) raised {type(err).__name__}: {_first_line(err)} at "
                             f"t = {tk:.3f} s") from err
        try:
            u = np.asarray(u, dtype=float).reshape(self.model.n_u)
        except (TypeError, ValueError):
            raise _UserError(f"failed: inputs(t) returned {_short(u)} at t = {tk:.3f} s: expected "
                             f"{self.model.n_u} numbers (the model's inputs)") from None
        bad = np.flatnonzero(~np.isfinite(u))
        if len(bad):
            raise _UserError(f"failed: non-finite input {self.model.layout.inputs.names[bad[0]]} = {u[bad[0]]} "
                             f"from inputs(t) at t = {tk:.3f} s")
        return u

    def check_signals(self, t: float, held: np.ndarray) -> str | None:
        """The inputs (the Function inputs and the feedback commands) and the feedback law's state derivatives at
        time t and the current state: a failure naming the first non-finite one or quoting the law's error, or
        None. Run before every IDAS call and after a failed one, so that a NaN or an exception of the user's law
        stops the run at once instead of making IDAS shrink its step for minutes."""
        try:
            u, xc_dot = (np.array(v, dtype=float).ravel()
                         for v in self.signal_fun(0.0, t, held, self.x, self.a))
        except RuntimeError as err:
            signals.reraise_if_interrupted(err)
            who = "the feedback law" if self.has_law else "the inputs Function"
            return f"failed: {who} raised an error at t = {t:.3f} s: {_casadi_message(err)}"
        bad = np.flatnonzero(~np.isfinite(u))
        if len(bad):
            src = "the feedback law" if self.has_law else "inputs"
            if self.has_law and isinstance(self.inputs, ca.Function):      # both drive it: which one is it
                own = np.array(self.inputs(t), dtype=float).ravel()
                src = "inputs" if not np.isfinite(own[bad[0]]) else src
            return (f"failed: non-finite input {self.model.layout.inputs.names[bad[0]]} = {u[bad[0]]} from {src} "
                    f"at t = {t:.3f} s")
        bad = np.flatnonzero(~np.isfinite(xc_dot))
        if len(bad):
            name = _law_states(self.feedback, self.nc)[bad[0]]
            return (f"failed: non-finite derivative of the feedback law's state {name} = {xc_dot[bad[0]]} at "
                    f"t = {t:.3f} s")
        return None

    def _call_times(self, n_steps: int) -> tuple[float, list]:
        """(the output interval, the output times from 0) of an IDAS call over n_steps intervals from index k."""
        step = (self.grid[self.k + n_steps] - self.grid[self.k]) / n_steps
        return step, list(step * np.arange(1, n_steps + 1))

    def integrator(self, n_steps: int) -> ca.Function:
        """The IDAS integrator over the n_steps output intervals from the current index (built once per length)."""
        step, times = self._call_times(n_steps)
        key = (n_steps, round(step, 12))
        if key not in self.integrators:
            self.integrators[key] = ca.integrator("sim", "idas", self.dae, 0.0, times, self.opts)
        return self.integrators[key]

    def start(self) -> str:
        """Consistent accelerations at t0 (once), the first record and the first integrator; the status."""
        t0 = self.grid[0]
        try:
            held = self.held_inputs(t0)
        except _UserError as err:
            raise ArgumentError("inputs", self.inputs, f"a callable u(t) that works at t0 ({err.status})") from None
        self.a = np.zeros(self.model.n_a)
        status = self.check_signals(t0, held)
        if status is not None:
            raise ArgumentError("feedback" if self.has_law else "inputs", self.feedback or self.inputs,
                                f"a law that works at t0 ({status})")
        self.a = _consistent_accelerations(self.model, self.alg_fun, self.u_fun, t0, self.x, held)
        status = self.rec.first(t0, self.x, self.a, held)
        if status == "ok" and len(self.grid) > 1:     # built before the clock of the flight starts
            self.integrator(min(self.chunk_n, len(self.grid) - 1))
        return status

    def next_call(self) -> str | None:
        """One IDAS call over a chunk of equal output intervals (no restart inside); if it fails, the part it passed
        again in one call and the rest one interval at a time, so that everything up to the last good output time
        is kept. None or the failure."""
        k = self.k
        n_chunk = min(self.chunk_n, len(self.grid) - 1 - k)
        while n_chunk > 1 and not np.allclose(np.diff(self.grid[k:k + n_chunk + 1]), self.dt, rtol=0, atol=1e-9):
            n_chunk -= 1
        outcome = self.advance(n_chunk)
        if outcome == "retry":
            n_ok = self.reached(n_chunk)
            outcome = self.advance(n_ok) if n_ok > 0 else None
            outcome = None if outcome == "retry" else outcome
            while outcome is None and self.k < k + n_chunk:
                outcome = self.advance(1)
        return outcome

    def advance(self, n_steps: int) -> str | None:
        """Integrate n_steps output intervals in one IDAS call and record them; None, "retry" or a failure."""
        k, tk = self.k, self.grid[self.k]
        try:
            u_seq = np.array([self.held_inputs(self.grid[k + i]) for i in range(n_steps)]).T
        except _UserError as err:
            # stop where the inputs failed: integrate the intervals before it (their inputs were good), then stop
            bad = next((i for i in range(n_steps) if not self._inputs_ok(self.grid[k + i])), 0)
            outcome = self.advance(bad) if bad else None
            return outcome or err.status
        failure = self.check_signals(tk, u_seq[:, 0])
        if failure:
            return failure
        integ = self.last = self.integrator(n_steps)
        self.calls += 1
        try:
            try:
                sol = integ(x0=self.x, z0=self.a, p=tk, u=u_seq)
            except RuntimeError as err:
                signals.reraise_if_interrupted(err)
                if CALC_IC_FAILURE not in str(err):
                    raise
                # IDACalcIC can fail on values that are consistent already (its line search, measured on a
                # dispersed whole-burn flight; docs/performance.md): the same call again without it, from x'
                # evaluated here
                integ = self.last = self.without_calc_ic(n_steps, tk, u_seq[:, 0])
                self.ic_retries += 1
                sol = integ(x0=self.x, z0=self.a, p=tk, u=u_seq)
        except RuntimeError as err:
            signals.reraise_if_interrupted(err)     # CasADi turns Ctrl-C into a RuntimeError
            found = self.probe(n_steps, u_seq)
            if found:                                # the user's signal failed: keep the intervals before it
                failure, t_ok = found
                n_good = int(np.searchsorted(self.grid[k + 1:k + 1 + n_steps], t_ok + 1e-9 * self.dt, side="right"))
                n_good = min(n_good, n_steps - 1)
                outcome = self.advance(n_good) if n_good else None
                return outcome if outcome not in (None, "retry") else failure
            if n_steps > 1:
                return "retry"
            return f"failed: integrator error between t = {tk:.3f} s and {self.grid[k + 1]:.3f} s ({_reason(err)})"
        self.steps += int(integ.stats().get("nsteps", 0))
        xs_out = np.array(sol["xf"]).reshape(self.model.n_x + self.nc, n_steps)
        zs_out = np.array(sol["zf"]).reshape(self.model.n_a, n_steps)
        n_rows = self.rec.size
        outcome, n_ok = self.rec.batch(self.grid[k + 1:k + 1 + n_steps], xs_out, zs_out, u_seq)
        stopped = outcome is not None and (outcome.startswith(STOP_PREFIX) or outcome.startswith(BELOW_PAD_PREFIX))
        if stopped and n_ok < n_steps:
            # stopped inside the call: integrate again up to the stop time alone, so that the history is the one
            # of a run that ends there (the last call of a run ends on its final time)
            self.rec.truncate(n_rows)
            return self.advance(n_ok)
        if n_ok:
            self.k, self.x, self.a = k + n_ok, xs_out[:, n_ok - 1].copy(), zs_out[:, n_ok - 1].copy()
            if self.bar is not None:
                self.bar.update(n_ok)
        return outcome

    def without_calc_ic(self, n_steps: int, tk: float, held: np.ndarray) -> ca.Function:
        """The IDAS integrator of :meth:`integrator` without IDACalcIC, started from the state derivatives x'
        of the current (consistent) state and accelerations at tk (built for this one call: x'(t0) is an option
        of the integrator, not an input)."""
        if self._ode0 is None:
            d = self.dae
            self._ode0 = ca.Function("ode0", [d["t"], d["p"], d["u"], d["x"], d["z"]], [d["ode"]])
        xdot = np.array(self._ode0(0.0, tk, held, self.x, self.a), dtype=float).ravel()
        return ca.integrator("sim", "idas", self.dae, 0.0, self._call_times(n_steps)[1],
                             self.opts | {"calc_ic": False, "init_xdot": list(xdot)})

    def _inputs_ok(self, t: float) -> bool:
        try:
            self.held_inputs(t)
        except _UserError:
            return False
        return True

    def probe(self, n_steps: int, u_seq: np.ndarray) -> tuple[str, float] | None:
        """After a failed IDAS call: the signals at the current state at the time IDAS reached and at the output
        times of the call (a NaN or an exception of the inputs or the law there is the cause, not the integrator).
        (the failure, the last time probed without one) or None."""
        reached = float(self.last.stats().get("tcur", 0.0)) + self.grid[self.k]
        times = sorted({*(float(t) for t in self.grid[self.k:self.k + n_steps + 1]), reached})
        t_ok = float(self.grid[self.k])
        for t in times:
            i = min(int(np.searchsorted(self.grid[self.k:self.k + n_steps], t, side="right")) - 1, n_steps - 1)
            failure = self.check_signals(t, u_seq[:, max(i, 0)])
            if failure:
                return failure, t_ok
            t_ok = t
        return None

    def reached(self, n_steps: int) -> int:
        """Output intervals the last (failed) IDAS call of n_steps passed (from the time IDAS had reached)."""
        t_reached = float(self.last.stats().get("tcur", 0.0)) + self.grid[self.k]
        passed = self.grid[self.k + 1:self.k + n_steps]
        return int(np.searchsorted(passed, t_reached - 1e-9 * self.dt, side="right"))


#: s of flight per IDAS call by default. A call restarts the integrator (step size and order ramp up again from
#: a first step of ~1e-6 s): on the default vehicle a restart costs what ~0.8 s of flight costs (measured: 8
#: calls instead of 1 over 20 s, +28 %), so 20 s calls cost ~4 % on a whole burn and give the progress bar, the
#: stop conditions and Ctrl-C a chance every ~1.3 s of wall time (docs/performance.md).
CHUNK_TIME = 20.0
#: how CasADi reports a failed IDACalcIC at the start of an integrator call
CALC_IC_FAILURE = "IDACalcIC returned"
STOP_PREFIX = "failed: stop condition "
BELOW_PAD_PREFIX = "failed: below the pad: "


@dataclass(frozen=True)
class _Evaluators:
    """The model Functions the simulation evaluates, for one backend: the residual (in the integrator, with its
    Jacobian at fixed vehicle data) and the outputs (on the output grid, outside the integrator)."""

    backend: str
    residual_p: ca.Function
    outputs_p: ca.Function

    @staticmethod
    def of(model: CoupledModel, backend: str) -> _Evaluators:
        if use_compiled(backend, (model.residual_p, True, ("p",)), (model.outputs_p, False, ())):
            try:
                return _Evaluators("compiled", compiled(model.residual_p, jacobian=True, frozen=("p",)),
                                   compiled(model.outputs_p))
            except CompileError as err:
                vm_fallback(str(err))
        return _Evaluators("vm", model.residual_p, model.outputs_p)


def _max_order(extra_options: dict) -> int:
    """The highest BDF order IDAS may use: ``integrator_options["max_order"]`` (1-5), default 5. The automatic step
    cap is that order's (:func:`step_cap`): BDF1 and BDF2 are A-stable and need none."""
    order = extra_options.get("max_order", BDF_ORDER)
    if isinstance(order, bool) or not isinstance(order, (int, float)) or order != int(order) or not 1 <= order <= 5:
        raise ArgumentError("integrator_options['max_order']", order, "an integer from 1 to 5 (the BDF order)")
    return int(order)


def _integrator_options(backend: str, rtol: float, atol: float, max_step: float | None) -> dict:
    """IDAS options (docs/performance.md has the measured effect of each).

    * a NaN or infinity in the residual is an error at once (``regularity_check``), not a reason for IDAS to shrink
      its step for minutes (a NaN from a feedback law or an inputs Function: the run then names the signal);
    * the accelerations are excluded from the error test (``suppress_algebraic``; index-1 DAE: they follow from
      the states); consistent initial values from IDACalcIC at the start of each call (``calc_ic``: one Newton
      step on the accelerations given at t0, which are consistent already);
    * VM: ``expand`` turns the MX graph into one SX graph, so IDAS differentiates the residual only with respect
      to states and accelerations, never through the vehicle data (Jacobian 26 -> 2 ms);
    * compiled: the Jacobian comes from the generated code (with the data frozen), and the sparse direct solver
      ``csparse`` factorises it faster than the default QR (1.34x per simulated second); on the VM the two are
      equally fast and QR stays.
    """
    opts = {"abstol": atol, "reltol": rtol, "calc_ic": True, "max_num_steps": 100000, "suppress_algebraic": True,
            "regularity_check": True}
    if backend == "vm":
        opts["expand"] = True
    else:
        opts["linear_solver"] = "csparse"
    if max_step:
        opts["max_step_size"] = float(max_step)
    return opts


def _dae(model: CoupledModel, fns: _Evaluators, inputs, law):
    """The DAE of the integrator (an MX graph: the vehicle data p(t) interpolated once per evaluation, the physics
    in ``fns``), the full input u(tau, p, uh, x, a) and the residual with its Jacobian in the accelerations."""
    nx, na, nu = model.n_x, model.n_a, model.n_u
    nc = law.size1_in(1) if law is not None else 0
    tau = ca.MX.sym("tau")
    p = ca.MX.sym("p", 1)                   # time offset of the integrator call
    uh = ca.MX.sym("u", nu)                 # held inputs, piecewise constant on the output grid
    xs = ca.MX.sym("x", nx + nc)
    a = ca.MX.sym("a", na)
    t = p[0] + tau
    data = model.params(t) if not model.options.reference else ca.DM(model.parameters_at(0.0))
    u = uh
    if isinstance(inputs, ca.Function):
        u = u + inputs(t)
    if law is not None:
        # evaluate only the outputs the law depends on (its Jacobian sparsity), the rest as zeros
        used = sorted(set(law.sparsity_jac(2, 0).get_col()) | set(law.sparsity_jac(2, 1).get_col()))
        y_used = model.output_subset(used)(t, xs[:nx], a, u, data)
        y0 = ca.MX.zeros(len(model.output_names))
        for j, i in enumerate(used):
            y0[i] = y_used[j]
        res = law(t, xs[nx:], y0)
        xc_dot, cmd = res[0], res[1]
        u = ca.vertcat(u[:cmd.shape[0]] + cmd, u[cmd.shape[0]:])
    ode = model.xdot_p(t, xs[:nx], a, u, data)
    if law is not None:
        ode = ca.vertcat(ode, xc_dot)
    alg = fns.residual_p(t, xs[:nx], a, u, data)
    dae = {"x": xs, "z": a, "p": p, "u": uh, "t": tau, "ode": ode, "alg": alg}
    u_fun = ca.Function("u_full", [tau, p, uh, xs, a], [u])
    # the full input and the controller-state derivatives, evaluated outside the integrator (_Run.check_signals)
    signal_fun = ca.Function("signals", [tau, p, uh, xs, a], [u, xc_dot if law is not None else ca.MX(0, 1)])
    alg_fun = None
    if ca.depends_on(u, a):               # a law on acceleration outputs: the commands depend on a
        alg0, jac0 = (ca.substitute(e, tau, ca.MX(0)) for e in (alg, ca.jacobian(alg, a)))
        alg_fun = ca.Function("alg", [p, uh, xs, a], [alg0, jac0])
        alg_fun = alg_fun.expand() if fns.backend == "vm" else alg_fun
    return dae, u_fun, alg_fun, signal_fun


def _consistent_accelerations(model, alg_fun, u_fun, t0, x, held) -> np.ndarray:
    """The accelerations at t0 with the closed loop's residual zero, computed once: a = M^-1 f (numeric solve,
    exact when the commands do not depend on a), then, if a law on acceleration outputs makes them depend on a,
    Newton steps on the full residual until it is at round-off (1e-13 of f)."""
    nx = model.n_x
    full_u = np.array(u_fun(0.0, t0, held, x, np.zeros(model.n_a))).ravel()
    mass, force = (np.array(v) for v in model.mass_matrix(t0, x[:nx], full_u, model.parameters_at(t0)))
    a = np.linalg.solve(mass, force.ravel())
    if alg_fun is None:
        return a
    scale = max(1.0, float(np.max(np.abs(force))))
    for _ in range(8):
        r, jac = (np.array(v) for v in alg_fun(t0, held, x, a))
        if np.max(np.abs(r)) <= 1e-13 * scale:
            break
        a = a - np.linalg.solve(jac, r.ravel())
    return a


class _Recorder:
    """The recorded history: one row per output time (inputs and outputs of a batch in one mapped evaluation)."""

    def __init__(self, model, fns: _Evaluators, u_fun, stop, feedback):
        self.model, self.fns, self.u_fun, self.stop, self.feedback = model, fns, u_fun, stop, feedback
        self.stop_idx = {k: model.output_names.index(k) for k in stop}
        names = model.output_names
        self.altitude_idx = names.index("altitude") if "altitude" in names else None
        self.pad = float(model.vehicle.flight.launch_altitude)
        self.rows: dict[str, list] = {"t": [], "x": [], "a": [], "u": [], "y": []}
        self.maps: dict[int, tuple[ca.Function, ca.Function]] = {}

    def _outputs(self, n: int) -> tuple[ca.Function, ca.Function]:
        if n not in self.maps:
            m = self.model
            t, x, a, u = ca.MX.sym("t"), ca.MX.sym("x", m.n_x), ca.MX.sym("a", m.n_a), ca.MX.sym("u", m.n_u)
            data = m.params(t) if not m.options.reference else ca.DM(m.parameters_at(0.0))
            y = ca.Function("outputs", [t, x, a, u], [self.fns.outputs_p(t, x, a, u, data)])
            self.maps[n] = (self.u_fun.map(n), y.map(n))
        return self.maps[n]

    def _hit(self, y, tk) -> str | None:
        hit = [name for name, idx in self.stop_idx.items() if abs(y[idx]) > self.stop[name]]
        if hit:
            return f"{STOP_PREFIX}|{hit[0]}| > {self.stop[hit[0]]:g} at t = {tk:.3f} s"
        if self.altitude_idx is not None and y[self.altitude_idx] < self.pad - BELOW_PAD_M:
            return (f"{BELOW_PAD_PREFIX}altitude {y[self.altitude_idx] - self.pad:.4g} m under the launch altitude at "
                    f"t = {tk:.3f} s (no ground model; a vehicle that cannot lift off sinks)")
        return None

    @property
    def size(self) -> int:
        return len(self.rows["t"])

    def truncate(self, n: int) -> None:
        for v in self.rows.values():
            del v[n:]

    def _append(self, tk, xk, ak, uk, yk) -> None:
        for name, v in zip("txauy", (tk, xk, ak, uk, yk), strict=True):
            self.rows[name].append(v)

    def first(self, tk, xk, ak, uk) -> str:
        """Record the initial time; the status ("ok" or the stop condition it violates)."""
        full_u, ys = self._eval(np.array([tk]), xk[:, None], np.asarray(ak)[:, None], uk[:, None])
        self._append(tk, xk.copy(), np.asarray(ak).ravel().copy(), full_u[:, 0], ys[:, 0])
        return self._hit(ys[:, 0], tk) or "ok"

    def _eval(self, ts, xs_, as_, us_):
        n = len(ts)
        u_map, y_map = self._outputs(n)
        t_row = np.asarray(ts, dtype=float).reshape(1, n)
        full_u = np.array(u_map(0.0, t_row, us_, xs_, as_))
        ys = np.array(y_map(t_row, xs_[:self.model.n_x], as_, full_u))
        return full_u, ys

    def batch(self, ts, xs_out, zs_out, u_seq) -> tuple[str | None, int]:
        """Record the finite columns up to the first non-finite one or stop condition; (outcome, n recorded)."""
        n_steps = len(ts)
        finite = np.all(np.isfinite(xs_out), axis=0)
        n_ok = n_steps if finite.all() else int(np.argmin(finite))
        if not n_ok:
            return f"failed: non-finite state at t = {ts[0]:.3f} s", 0
        full_u, ys = self._eval(ts[:n_ok], xs_out[:, :n_ok], zs_out[:, :n_ok], u_seq[:, :n_ok])
        for i in range(n_ok):
            self._append(ts[i], xs_out[:, i].copy(), zs_out[:, i].copy(), full_u[:, i].copy(), ys[:, i].copy())
            hit = self._hit(ys[:, i], ts[i])
            if hit:
                return hit, i + 1
        if n_ok < n_steps:
            return f"failed: non-finite state at t = {ts[n_ok]:.3f} s", n_ok
        return None, n_ok

    def result(self, status: str, nc: int, info: dict) -> SimulationResult:
        m, r = self.model, self.rows
        res = SimulationResult(np.array(r["t"]), np.array(r["x"]), np.array(r["a"]), np.array(r["u"]),
                               np.array(r["y"]), m.layout.states.names + _law_states(self.feedback, nc),
                               m.layout.accelerations.names, m.layout.inputs.names, m.output_names,
                               m.output_units, status, m.variant, info)
        res.validity = validity_checks(res, m.vehicle)
        if status == "ok" and not res.validity["valid"]:
            res.status = INVALID_PREFIX + "; ".join(c["reason"] for c in res.validity["checks"].values()
                                                    if not c["ok"])
        return res


def validity_checks(result: SimulationResult, vehicle) -> dict:
    """Whether a history stays where the model holds (docs/simulation.md, "Validity").

    * ``slosh_within_tank``: every slosh analog's lateral displacement (``slosh.<tank>.<k>.y/z``) within its tank's
      radius (the analogs are small-motion models of the liquid: a mass displaced past the wall means nothing);
    * ``alpha_within_aero_model``: the total angle of attack above the angle-of-attack gate at most
      :data:`ALPHA_VALIDITY_DEG` (the linear slender-body normal force, docs/aero.md).

    Parameters
    ----------
    result : SimulationResult
        The history.
    vehicle : Vehicle
        Its vehicle (the tank radii).

    Returns
    -------
    dict
        ``valid`` (bool) and ``checks``: name -> ``{"ok", "value", "limit", "unit", "where", "reason"}`` (a check
        without its signals is left out).
    """
    checks = {}
    radius = {t.name: float(t.radius) for t in vehicle.tanks}
    names = result.output_names
    worst = None
    for mode, i, j in lay.slosh_output_pairs(names):
        tank = lay.slosh_tank(mode)
        if tank not in radius or not len(result.times):
            continue
        disp = np.hypot(result.outputs[:, i], result.outputs[:, j])
        k = int(np.nanargmax(disp)) if np.isfinite(disp).any() else 0
        ratio = float(disp[k]) / radius[tank]
        if worst is None or ratio > worst[0]:
            worst = (ratio, mode, float(disp[k]), radius[tank], float(result.times[k]))
    if worst is not None:
        ratio, mode, value, limit, t = worst
        checks["slosh_within_tank"] = {
            "ok": bool(value <= limit), "value": value, "limit": limit, "unit": "m", "where": f"slosh.{mode}",
            "time_s": t, "reason": f"slosh.{mode} displaced {value:.3g} m {'<=' if value <= limit else '>'} "
                      f"tank radius {limit:.3g} m at t = {t:.1f} s"}
    if "alpha_total" in names and "airspeed" in names and len(result.times):
        gate = result.above_alpha_gate
        alpha = np.degrees(np.abs(result.signal("alpha_total")))
        if gate.any():
            k = int(np.argmax(np.where(gate, alpha, -np.inf)))
            value = float(alpha[k])
            t = float(result.times[k])
            checks["alpha_within_aero_model"] = {
                "ok": bool(value <= ALPHA_VALIDITY_DEG), "value": value, "limit": ALPHA_VALIDITY_DEG, "unit": "deg",
                "where": "alpha_total", "time_s": t,
                "reason": f"alpha_total {value:.3g} deg {'<=' if value <= ALPHA_VALIDITY_DEG else '>'} "
                          f"{ALPHA_VALIDITY_DEG:g} deg (linear aerodynamics) at "
                          f"t = {t:.1f} s"}
    return {"valid": all(c["ok"] for c in checks.values()), "checks": checks}


# ------------------------------------------------------------------------------------------------ step cap
#: the BDF order whose instability band the step cap avoids (IDAS's highest order)
BDF_ORDER = 5
#: damping ratio floor of the band: below it the band's lower edge goes to zero (an undamped oscillator is weakly
#: unstable under BDF3-5 at any step: the method's own truncation error, which the error test controls)
BAND_ZETA_FLOOR = 1e-3


def _bdf_coefficients(order: int) -> np.ndarray:
    """sum_j (1/j) nabla^j y_{n+1} = h f_{n+1} of BDF ``order`` in powers of xi^-1: coefficient i of xi^(order - i)."""
    coeffs = np.zeros(order + 1, dtype=complex)
    for j in range(1, order + 1):
        for i in range(j + 1):
            coeffs[i] += (-1) ** i * math.comb(j, i) / j
    return coeffs


#: angles phi of the unit-circle roots xi = e^(i phi) scanned for the boundary locus: geometric towards 0 and 2 pi
#: (for lightly damped modes the band's lower edge is where the locus leaves the imaginary axis, at small phi)
_LOCUS_PHI = np.concatenate([np.geomspace(1e-9, 0.1, 4000, endpoint=False),
                             np.linspace(0.1, 2.0 * np.pi - 0.1, 20000, endpoint=False),
                             2.0 * np.pi - np.geomspace(0.1, 1e-9, 4000)])


@functools.lru_cache(maxsize=1024)
def bdf_instability_band(zeta: float, order: int = BDF_ORDER) -> tuple[float, float] | None:
    """The range (lo, hi) of h*omega where the fixed-step BDF of ``order`` is unstable for a mode of natural
    frequency omega and damping ratio ``zeta`` (eigenvalue lambda = omega (-zeta + i sqrt(1 - zeta^2))): some
    root xi of the characteristic polynomial rho(xi) - h lambda sigma(xi) has |xi| > 1. None if there is none.

    By the boundary locus: a root is on the unit circle, xi = e^(i phi), exactly when
    h lambda = z(phi) = sum_j (1 - e^(-i phi))^j / j, so the edges of the band are where the ray h lambda = s d
    (d = lambda / omega) crosses the curve z: the zeros of Im(z(phi) conj(d)) with Re(z conj(d)) = s > 0, each
    refined to round-off; the stretches between consecutive crossings are classified by the roots at their middle.
    BDF5 at zeta = 0.5 %: (0.752, 9.35), as quoted in issue 14 for the default vehicle's torsion.2 mode. A few ms a
    call (a step cap over the whole burn takes hundreds of damping ratios; docs/performance.md).
    """
    zeta = max(float(zeta), BAND_ZETA_FLOOR)
    if zeta >= 1.0:
        return None
    d = complex(-zeta, math.sqrt(1.0 - zeta * zeta))

    def along(phi):                       # z(phi) conj(d): real part s along the ray, imaginary part off it
        w = 1.0 - np.exp(-1j * phi)
        return sum(w ** j / j for j in range(1, order + 1)) * d.conjugate()

    v = along(_LOCUS_PHI).imag
    s = []
    for i in np.flatnonzero(np.sign(v[:-1]) * np.sign(v[1:]) < 0):
        root = scipy.optimize.brentq(lambda phi: float(along(phi).imag), _LOCUS_PHI[i], _LOCUS_PHI[i + 1],
                                     xtol=1e-16, rtol=4 * np.finfo(float).eps)
        if (proj := float(along(root).real)) > 0:
            s.append(proj)
    coeffs = _bdf_coefficients(order)

    def unstable(x: float) -> bool:
        c = coeffs.copy()
        c[0] -= x * d
        return bool(np.max(np.abs(np.roots(c))) > 1.0)

    edges = [0.0, *sorted(s), math.inf]
    bad = [k for k in range(len(edges) - 1)
           if unstable(0.5 * (edges[k] + edges[k + 1]) if k + 2 < len(edges) else 2.0 * edges[k] + 1.0)]
    if not bad:
        return None
    return edges[bad[0]], edges[bad[-1] + 1]


def modal_frequencies(model: CoupledModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(slice times, omega [rad/s], zeta), omega and zeta (n_slices, n_modes): the elastic modes at every slice
    time, from the generalized eigenproblem of the modal stiffness K and the elastic block of the model's own mass
    matrix M = dR/da (at the nominal state of that time, the other coordinates held), damping ratios from the
    modal damping Dm on those eigenvectors. In vacuo, without the geometric stiffness of the axial load. No modes
    (zero columns) for the rigid variants; residualised modes (``residualize_above_hz``) are not states and not
    among them, so the step cap follows the fastest retained mode. Computed once per model."""
    hit = _MODAL_CACHE.get(model)
    if hit is not None:
        return hit
    rows = model.layout.sl("eta_dot")
    n = rows.stop - rows.start
    omegas, zetas = np.zeros((len(model.times), n)), np.zeros((len(model.times), n))
    full = model.options.full_modes or model.layout.modes   # the retained modes only (docs/structure.md)
    kept = [full.index(m) for m in model.layout.modes]
    for k, (t, sl) in enumerate(zip(model.times, model.slices, strict=True)):
        if not n:
            break
        x = model.initial_state(float(t))
        mass = np.array(model.mass_matrix(float(t), x, np.zeros(model.n_u), model.parameters_at(float(t)))[0])
        m_ee = mass[rows, rows]
        stiff, damp = (np.diag(np.asarray(sl.arrays[key], dtype=float).ravel()[kept]) for key in ("K", "Dm"))
        w2, phi = scipy.linalg.eigh(stiff, 0.5 * (m_ee + m_ee.T))        # phi^T M phi = I
        omegas[k] = np.sqrt(np.maximum(w2, 0.0))
        zetas[k] = np.einsum("ik,ij,jk->k", phi, damp, phi) / np.maximum(2.0 * omegas[k], 1e-300)
    out = (np.asarray(model.times, dtype=float), omegas, zetas)
    _MODAL_CACHE[model] = out
    return out


_MODAL_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def step_cap(model: CoupledModel, span: tuple[float, float] | None = None, order: int = BDF_ORDER) -> float | None:
    """The largest step [s] that keeps every elastic mode of ``model`` below its BDF instability band over the
    time ``span`` (default: the whole flight): min over the modes and the slices of lo(zeta) / omega
    (:func:`bdf_instability_band`, :func:`modal_frequencies`), the slices taken from the last one at or before the
    start to the first one at or after the end (the data are linear in time between them). None without elastic
    modes.

    At tight tolerances the error test keeps the steps below this anyway; at loose ones (rtol 1e-6) the step
    would grow into the band of the fastest mode (default vehicle at lift-off: torsion.2, 28.5 Hz, zeta 0.5 %:
    band 0.752 < h omega < 9.35, 4.2 ms; late in the burn the fastest mode is 33.3 Hz, zeta 1 %: 3.6 ms), where
    BDF5 is unstable and the error test fights the growth with rejected steps and order changes: uncapped rtol 1e-6
    is slower than capped (docs/performance.md)."""
    times, omega, zeta = modal_frequencies(model)
    if not omega.size:
        return None
    first, last = 0, len(times) - 1
    if span is not None:
        first = max(0, int(np.searchsorted(times, span[0], side="right")) - 1)
        last = min(len(times) - 1, int(np.searchsorted(times, span[1], side="left")))
    caps = [band[0] / w for w, z in zip(omega[first:last + 1].ravel(), zeta[first:last + 1].ravel(), strict=True)
            if w > 0 and (band := bdf_instability_band(round(float(z), 6), order)) is not None]
    return float(min(caps)) if caps else None


class _UserError(Exception):
    """The user's inputs(t) failed; ``status`` says how (the run stops with it)."""

    def __init__(self, status: str):
        super().__init__(status)
        self.status = status


def _first_line(err: BaseException) -> str:
    text = str(err).strip()
    return (text.splitlines()[0] if text else "(no message)")[:200]


def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _casadi_message(err: Exception) -> str:
    """The user's own message in a CasADi error (the last line, without CasADi's ``file.cpp:123:`` prefix)."""
    import re

    lines = [ln.strip() for ln in str(err).strip().splitlines() if ln.strip()]
    last = lines[-1] if lines else type(err).__name__
    return re.sub(r"^\S+:\d+:\s*", "", last)[:200]


def _reason(err: Exception) -> str:
    text = str(err).strip().splitlines()
    msg = next((ln for ln in reversed(text) if "IDA" in ln or "flag" in ln.lower()), text[-1] if text else "")
    return msg.strip()[:200]


def _law_states(feedback, n: int) -> tuple[str, ...]:
    """Names of the feedback law's states: its own (``state_names``) or ``controller.<i>``."""
    from rocketflex.eom.layout import law_state_names

    names = tuple(getattr(feedback, "state_names", None) or ())
    return names if len(names) == n else law_state_names(n)
