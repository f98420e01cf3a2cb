"""Nonlinear time simulation of a CoupledModel with CasADi IDAS.

The DAE is semi-explicit index 1: differential states x = (coordinates, speeds[, controller states]),
algebraic variables a = accelerations, with dx/dt = xdot(t, x, a, u) and 0 = R(t, x, a, u). IDAS integrates
one output interval at a time (one integrator object, time shifted by a parameter), so that a failure or a
stop condition ends the run with everything computed up to that output time. Consistent initial
accelerations come from a numeric solve of M(x) a = f (never a symbolic inverse).

Inputs: ``None`` (zero commands, no gust), a CasADi Function ``u(t)`` (continuous, inside the DAE), a Python
callable ``u(t)`` (held constant over each output interval), or a feedback law (a CasADi Function
``(t, xc, y) -> (xc_dot, u)`` on the model outputs, e.g. :func:`rocketflex.design.hold.attitude_hold`), whose
controller states are integrated with the vehicle's.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np
from tqdm import tqdm

from rocketflex.eom.model import CoupledModel

CHUNK_TIME = 2.5         # s of flight per IDAS call by default (at least 50 output intervals)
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
        ``"ok"``, or ``"failed: ..."`` with the reason and time (stop condition, integrator error, non-finite
        state); the arrays hold everything up to the last good output time.
    variant : str
        The model's variant.
    info : dict
        Further information (empty from :func:`simulate`).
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

    @property
    def ok(self) -> bool:
        """Whether the run reached ``t_final`` (``status == "ok"``)."""
        return self.status == "ok"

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
        """Every state and output whose name starts with ``prefix``.

        Parameters
        ----------
        prefix : str
            Start of the names (``"slosh."``, ``"load.My."``).

        Returns
        -------
        dict of str to ndarray
            Name -> time history at :attr:`times` (states first, then outputs; a name in both once).
        """
        out = {}
        for names, data in ((self.state_names, self.states), (self.output_names, self.outputs)):
            for i, n in enumerate(names):
                if n.startswith(prefix) and n not in out:
                    out[n] = data[:, i]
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
        """Write :meth:`to_dataframe` as CSV (``NaN`` for the gated samples).

        Parameters
        ----------
        path : str or Path
            The CSV file to write.
        """
        self.to_dataframe().to_csv(path, index=False, na_rep="NaN")

    def to_npz(self, path) -> None:
        """Write the arrays, names, units, status and the gate airspeed as a NumPy ``.npz`` archive.

        Parameters
        ----------
        path : str or Path
            The file to write (outputs gated as :meth:`gated_outputs`).
        """
        np.savez(path, times=self.times, states=self.states, accelerations=self.accelerations, inputs=self.inputs,
                 outputs=self.gated_outputs(), state_names=np.array(self.state_names),
                 acceleration_names=np.array(self.acceleration_names), input_names=np.array(self.input_names),
                 output_names=np.array(self.output_names), output_units=np.array(self.output_units),
                 status=np.array(self.status), alpha_gate_airspeed_mps=np.array(ALPHA_GATE_AIRSPEED))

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
            ``time_of_max_alpha_s`` [s], ``airspeed_at_max_alpha_mps`` [m/s].
        """
        def peak(prefix: str) -> float:
            cols = [i for i, n in enumerate(self.output_names) if n.startswith(prefix)]
            return float(np.max(np.abs(self.outputs[:, cols]))) if cols else 0.0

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
        cols_y = [i for i, n in enumerate(self.output_names) if n.startswith("disp.y.")]
        cols_z = [i for i, n in enumerate(self.output_names) if n.startswith("disp.z.")]
        if cols_y:
            bend = float(np.max(np.hypot(self.outputs[:, cols_y], self.outputs[:, cols_z])))
        my = [i for i, n in enumerate(self.output_names) if n.startswith("load.My.")]
        mz = [i for i, n in enumerate(self.output_names) if n.startswith("load.Mz.")]
        moment = float(np.max(np.hypot(self.outputs[:, my], self.outputs[:, mz]))) if my else 0.0
        sy = [i for i, n in enumerate(self.output_names) if n.startswith("slosh.") and n.endswith(".y")]
        sz = [i for i, n in enumerate(self.output_names) if n.startswith("slosh.") and n.endswith(".z")]
        slosh = float(np.max(np.hypot(self.outputs[:, sy], self.outputs[:, sz]))) if sy else 0.0
        return {"variant": self.variant, "t_final": self.t_end, "status": self.status,
                "max_abs_alpha_deg": alpha_stats["max_abs_alpha_deg"],
                "max_q_alpha_pa_rad": alpha_stats["max_q_alpha_pa_rad"],
                "max_bending_deflection_m": bend, "max_bending_moment_nm": moment,
                "max_slosh_displacement_m": slosh,
                "max_quat_norm_error": peak("quat_norm_error"),
                "alpha_gate_airspeed_mps": ALPHA_GATE_AIRSPEED,
                "time_of_max_alpha_s": alpha_stats["time_of_max_alpha_s"],
                "airspeed_at_max_alpha_mps": alpha_stats["airspeed_at_max_alpha_mps"]}

    def write(self, folder) -> Path:
        """Write ``history.csv``, ``history.npz`` and ``summary.json`` into ``folder``.

        Parameters
        ----------
        folder : str or Path
            Output folder (created if missing).

        Returns
        -------
        Path
            The folder.
        """
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        self.to_csv(folder / "history.csv")
        self.to_npz(folder / "history.npz")
        (folder / "summary.json").write_text(json.dumps(self.summary(), indent=2, allow_nan=False))
        return folder


def simulate(model: CoupledModel, t_final: float | None = None, *, t0: float = 0.0, dt: float = 0.1,
             x0: np.ndarray | None = None, inputs: ca.Function | Callable | None = None,
             feedback=None, rtol: float = 1e-6, atol: float = 1e-6, stop: dict[str, float] | None = None,
             max_step: float | None = None, progress: bool = False, chunk: int | None = None) -> SimulationResult:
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
    max_step : float, optional
        Largest IDAS step [s].
    progress : bool
        Show a progress bar.
    chunk : int, optional
        Output intervals per IDAS call (the integrator is not restarted inside a chunk); default
        ``max(50, CHUNK_TIME / dt)``: each restart costs a ramp-up of the step size, so fine output grids
        get longer chunks (dt = 0.01 s: 250 intervals, 30 % faster than 50).

    Returns
    -------
    SimulationResult
        Named time histories to the end time or the first failure (``status`` says which).
    """
    t_final = t_final if t_final is not None else float(model.trajectory.times[-1])
    law = getattr(feedback, "law", feedback)
    nx, na, nu = model.n_x, model.n_a, model.n_u
    nc = law.size1_in(1) if law is not None else 0
    # MX graph: the vehicle data p(t) are interpolated once per evaluation, the physics are SX Functions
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
    alg = model.residual_p(t, xs[:nx], a, u, data)
    dae = {"x": xs, "z": a, "p": p, "u": uh, "t": tau, "ode": ode, "alg": alg}
    # the accelerations are excluded from the error test (index-1 DAE: they follow from the states)
    opts = {"abstol": atol, "reltol": rtol, "calc_ic": True, "max_num_steps": 100000, "suppress_algebraic": True}
    if max_step:
        opts["max_step_size"] = max_step
    integrators: dict[int, ca.Function] = {}
    chunk_n = max(50, int(round(CHUNK_TIME / dt))) if chunk is None else int(chunk)

    def integrator_for(n_steps: int, step: float) -> ca.Function:
        key = (n_steps, round(step, 12))
        if key not in integrators:
            integrators[key] = ca.integrator("sim", "idas", dae, 0.0, list(step * np.arange(1, n_steps + 1)), opts)
        return integrators[key]

    u_fun = ca.Function("u_full", [tau, p, uh, xs, a], [u])
    grid = np.arange(t0, t_final + 1e-9 * dt, dt)
    if grid[-1] < t_final - 1e-9:
        grid = np.append(grid, t_final)
    x = model.initial_state(t0) if x0 is None else np.asarray(x0, dtype=float).copy()
    x = np.concatenate([x, np.zeros(nc)]) if len(x) == nx else x
    held = np.zeros(nu)

    def held_inputs(tk):
        if inputs is None or isinstance(inputs, ca.Function):
            return np.zeros(nu)
        return np.asarray(inputs(tk), dtype=float).reshape(nu)

    def consistent_a(tk, xk, uk):
        full_u = np.array(u_fun(0.0, tk, uk, xk, np.zeros(na))).ravel()
        return model.accelerations(tk, xk[:nx], full_u)

    held = held_inputs(t0)
    a_k = consistent_a(t0, x, held)
    rows_x, rows_a, rows_u, rows_y, times = [], [], [], [], []
    status = "ok"
    stop = stop or {}
    stop_idx = {k: model.output_names.index(k) for k in stop}

    def record(tk, xk, ak, uk):
        full_u = np.array(u_fun(0.0, tk, uk, xk, ak)).ravel()
        y = np.array(model.outputs(tk, xk[:nx], ak, full_u)).ravel()
        times.append(tk)
        rows_x.append(xk.copy())
        rows_a.append(np.asarray(ak).ravel().copy())
        rows_u.append(full_u)
        rows_y.append(y)
        return y

    batch_fns: dict[int, tuple[ca.Function, ca.Function]] = {}

    def record_batch(ts, xs_, as_, us_):
        """Inputs and outputs of n output times in one mapped evaluation each (columns are times)."""
        n = len(ts)
        if n not in batch_fns:
            batch_fns[n] = (u_fun.map(n), model.outputs.map(n))
        u_map, y_map = batch_fns[n]
        t_row = np.asarray(ts, dtype=float).reshape(1, n)
        full_u = np.array(u_map(0.0, t_row, us_, xs_, as_))
        ys = np.array(y_map(t_row, xs_[:nx], as_, full_u))
        return full_u, ys

    y0_out = record(t0, x, a_k, held)
    hit0 = [name for name, idx in stop_idx.items() if abs(y0_out[idx]) > stop[name]]
    if hit0:
        status = f"failed: stop condition |{hit0[0]}| > {stop[hit0[0]]:g} at t = {t0:.3f} s"
    bar = tqdm(total=len(grid) - 1, disable=not progress, desc=f"simulate {model.variant}", unit="step")
    state = {"k": 0, "x": x, "a": a_k}

    def advance(n_steps: int) -> str | None:
        """Integrate n_steps output intervals in one IDAS call and record them; None, "retry" or a failure."""
        k = state["k"]
        tk = grid[k]
        u_seq = np.array([held_inputs(grid[k + i]) for i in range(n_steps)]).T
        try:
            sol = integrator_for(n_steps, (grid[k + n_steps] - tk) / n_steps)(x0=state["x"], z0=state["a"], p=tk,
                                                                                u=u_seq)
        except RuntimeError as err:
            if n_steps > 1:
                return "retry"
            return f"failed: integrator error between t = {tk:.3f} s and {grid[k + 1]:.3f} s ({_reason(err)})"
        xs_out = np.array(sol["xf"]).reshape(nx + nc, n_steps)
        zs_out = np.array(sol["zf"]).reshape(na, n_steps)
        finite = np.all(np.isfinite(xs_out), axis=0)
        n_ok = n_steps if finite.all() else int(np.argmin(finite))
        ts = grid[k + 1:k + 1 + n_ok]
        if n_ok:
            full_u, ys = record_batch(ts, xs_out[:, :n_ok], zs_out[:, :n_ok], u_seq[:, :n_ok])
        for i in range(n_ok):
            y_i = ys[:, i]
            times.append(ts[i])
            rows_x.append(xs_out[:, i].copy())
            rows_a.append(zs_out[:, i].copy())
            rows_u.append(full_u[:, i].copy())
            rows_y.append(y_i.copy())
            state.update(k=k + i + 1, x=xs_out[:, i].copy(), a=zs_out[:, i].copy())
            bar.update(1)
            hit = [name for name, idx in stop_idx.items() if abs(y_i[idx]) > stop[name]]
            if hit:
                return f"failed: stop condition |{hit[0]}| > {stop[hit[0]]:g} at t = {ts[i]:.3f} s"
        if n_ok < n_steps:
            return f"failed: non-finite state at t = {grid[k + n_ok + 1]:.3f} s"
        return None

    while state["k"] < len(grid) - 1 and status == "ok":
        # one IDAS call per chunk of equal output intervals (no restart inside); if it fails, redo the chunk
        # one interval at a time so that everything up to the last good output time is kept
        k = state["k"]
        n_chunk = min(chunk_n, len(grid) - 1 - k)
        while n_chunk > 1 and not np.allclose(np.diff(grid[k:k + n_chunk + 1]), dt, rtol=0, atol=1e-9):
            n_chunk -= 1
        outcome = advance(n_chunk)
        if outcome == "retry":
            for _ in range(n_chunk):
                outcome = advance(1)
                if outcome is not None:
                    break
        status = outcome or "ok"
    bar.close()
    return SimulationResult(np.array(times), np.array(rows_x), np.array(rows_a), np.array(rows_u), np.array(rows_y),
                            model.layout.states.names + _law_states(feedback, nc),
                            model.layout.accelerations.names, model.layout.inputs.names, model.output_names,
                            model.output_units, status, model.variant)


def _reason(err: Exception) -> str:
    text = str(err).strip().splitlines()
    msg = next((ln for ln in reversed(text) if "IDA" in ln or "flag" in ln.lower()), text[-1] if text else "")
    return msg.strip()[:200]


def _law_states(feedback, n: int) -> tuple[str, ...]:
    """Names of the feedback law's states: its own (``state_names``) or ``controller.<i>``."""
    from rocketflex.eom.layout import law_state_names

    names = tuple(getattr(feedback, "state_names", None) or ())
    return names if len(names) == n else law_state_names(n)
