"""Frozen-time operating points, trim, exact linearisation and state-space export.

Operating point. At a time of flight T the reference state is the nominal trajectory's (altitude,
velocity, attitude, pitch rate) with the mass properties, modes and slosh parameters of T (the vehicle data
vector ``model.parameters_at(T)``, or a given one: ``p=``, e.g. a dispersed vehicle's). Trim solves,
with Newton's method and the exact Jacobian, for the gimbal commands (pitch, yaw, roll) and the static modal
and slosh deflections that make the angular, modal and slosh accelerations vanish; the translational
acceleration is left free (an ascending rocket is not in equilibrium). Without gimballed engines the angular
accelerations are left free too.

Linearisation. The perturbation state is z = (phi, eta, sigma, delta, v, omega, eta_dot, sigma_dot,
delta_dot) with the attitude as a 3-parameter error phi (q = q_ref (x) [sqrt(1 - |phi|^2/4), phi/2]); the
launch-frame position is dropped (it enters only through the slow altitude dependence of the atmosphere).
With the residual R(x, a, u) = 0 solved for the accelerations, exactly, by the implicit-function theorem,

    dz/dt = A dz + B du,   A = [K_z; -R_a^-1 R_x X_z],   B = [0; -R_a^-1 R_u],
    dy = C dz + D du,      C = Y_x X_z + Y_a da/dz,      D = Y_u + Y_a da/du,

all Jacobians by CasADi AD at the reference accelerations (docs/theory-linear.md section 1: that is where the geometric
stiffness of the axial load and the slosh restoring force live). The reference drift dz_ref/dt (the
vehicle accelerates) is dropped: the frozen-time approximation.
"""

from __future__ import annotations

import json
import weakref
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from rocketflex import metadata as meta_
from rocketflex import progress
from rocketflex.analysis.labels import mode_labels_at
from rocketflex.casadi_tools import on_backend, quat_multiply, resolve_backend
from rocketflex.eom import layout as lay
from rocketflex.eom.model import CoupledModel, mixing
from rocketflex.errors import AnalysisError, ArgumentError, VehicleError

DEFAULT_OUTPUTS = ("alpha", "beta", "q_alpha", "q_beta", "att_err.", "omega_b.", "sensor.", "load.My.", "load.Mz.")


@dataclass
class OperatingPoint:
    """A frozen flight condition: full state, accelerations, inputs and vehicle data at time ``time``.

    Attributes
    ----------
    time : float
        Time of flight [s].
    x : ndarray
        Full state (the model's layout order: coordinates, then speeds).
    a : ndarray
        Accelerations at the point (time derivatives of the speeds).
    u : ndarray
        Inputs (trim gimbal commands [rad] when trimmed).
    p : ndarray
        Vehicle data vector p(time) (:meth:`CoupledModel.parameters_at`).
    conditions : dict of str to float
        ``altitude`` [m], ``airspeed`` [m/s], ``mach`` [-], ``dynamic_pressure`` [Pa], ``axial_accel``
        [m/s^2], ``alpha``, ``beta`` [rad], ``mass`` [kg].
    trimmed : bool
        Whether the point was trimmed.
    """

    time: float
    x: np.ndarray
    a: np.ndarray
    u: np.ndarray
    p: np.ndarray
    conditions: dict = field(default_factory=dict)
    trimmed: bool = False


def reference_state(model: CoupledModel, time: float, speed: float | None = None) -> np.ndarray:
    """Nominal state at ``time``; with ``speed``, the air-relative speed scaled to it (direction kept)."""
    x = model.initial_state(time)
    if speed is not None:
        nc = len(model.layout.coords)
        v = x[nc:nc + 3]
        norm = np.linalg.norm(v)
        direction = v / norm if norm > 1e-9 else np.array([1.0, 0.0, 0.0])
        x[nc:nc + 3] = speed * direction
    return x


def operating_point(model: CoupledModel, time: float | None = None, *, speed: float | None = None,
                    trim: bool = True, x: np.ndarray | None = None, tol: float = 1e-10,
                    p: np.ndarray | None = None) -> OperatingPoint:
    """Operating point at ``time`` (default: time of maximum dynamic pressure), trimmed by default.

    Parameters
    ----------
    model : CoupledModel
        The equations of motion.
    time : float, optional
        Time of flight [s] in ``[0, end of the trajectory]``; default :attr:`NominalTrajectory.time_of_max_q`.
    speed : float, optional
        Air-relative speed [m/s] to scale the reference velocity to (direction kept); default the nominal.
    trim : bool
        Trim the gimbal commands and the static modal and slosh deflections (module docstring).
    x : ndarray, optional
        Reference state to start from instead of the nominal one.
    tol : float
        Newton tolerance of the trim on the residual (forces and moments), relative to the vehicle's mass
        in kg (:class:`TrimSolver`).
    p : ndarray, optional
        The vehicle data vector to use instead of the nominal ``model.parameters_at(time)`` (e.g. a dispersed
        one, :mod:`rocketflex.analysis.dispersion`); the trim, accelerations and conditions are those at ``p``.

    Returns
    -------
    OperatingPoint
        State, accelerations, inputs, vehicle data and flight conditions at ``time``.

    Raises
    ------
    ArgumentError
        If ``time`` is outside the trajectory.
    AnalysisError
        If the trim fails (no convergence, or a gimbal angle beyond its limit).
    """
    time = model.trajectory.time_of_max_q if time is None else float(time)
    t_end = float(model.trajectory.times[-1])
    if not 0.0 <= time <= t_end:
        raise ArgumentError("time", time, f"a time of flight in [0, {t_end:g}] s")
    x = reference_state(model, time, speed) if x is None else np.asarray(x, dtype=float).copy()
    u = np.zeros(model.n_u)
    p = model.parameters_at(time) if p is None else np.array(p, dtype=float).ravel()
    if p.size != model.packer.size:
        raise VehicleError("p", f"{p.size} values", f"a data vector of the model's {model.packer.size}")
    if trim:
        with progress.step(f"trim at t = {time:g} s"):
            x, a, u = _trim(model, time, x, u, p, tol)
    else:
        a = accelerations(model, time, x, u, p)
    y = np.array(model.outputs_p(time, x, a, u, p)).ravel()
    names = model.output_names
    cond = {k: float(y[names.index(k)]) for k in ("altitude", "airspeed", "mach", "dynamic_pressure",
                                                   "axial_accel", "alpha", "beta", "mass", "cg_station")}
    return OperatingPoint(time, x, a, u, p, cond, trim)


def accelerations(model: CoupledModel, time: float, x: np.ndarray, u: np.ndarray, p: np.ndarray) -> np.ndarray:
    """The accelerations at the data ``p``: M(x) a = f(x, u, t) solved numerically (``model.accelerations`` at the
    nominal data)."""
    M, f = model.mass_matrix(time, x, u, p)
    return np.linalg.solve(np.array(M), np.array(f).ravel())


class TrimSolver:
    """Newton trim at a frozen time: the gimbal commands and the static modal and slosh deflections that zero the
    angular, modal and slosh accelerations, the translational accelerations (and the angular ones of channels
    without authority) left free, from the state ``x0`` and inputs ``u0``.

    The vehicle data p (and ``n_extra`` further parameters of a custom ``residual(t, x, a, u, p, e)``, e.g. an
    aerodynamic blend factor) are parameters of one rootfinder, so one solver serves many data vectors
    (:mod:`rocketflex.analysis.dispersion`); ``p_scale`` (a data vector) sets the absolute tolerance from the
    structure's mass (the residual rows are forces and moments).
    """

    def __init__(self, model: CoupledModel, time: float, x0: np.ndarray, u0: np.ndarray, p_scale: np.ndarray, *,
                 residual=None, n_extra: int = 0, tol: float = 1e-10, what: str = "the vehicle"):
        L = model.layout
        n, ns = L.n_modes, L.n_slosh
        self.model, self.time, self.x0, self.u0, self.what = model, float(time), x0, u0, what
        gimballed = [e for e in model.vehicle.engines if e.gimballed]
        mix = mixing(model.vehicle)
        # channels with authority: pitch and yaw with any gimballed engine, roll only with off-axis ones; the
        # angular accelerations of the others are left free, like the translational ones
        channels = [c for c in range(3) if gimballed and (c < 2 or any(e.radial_offset > 0 for e in gimballed))]
        free_rot = [c for c in range(3) if c not in channels]
        # command channel c balances the moment about body axis: pitch -> z (row 5), yaw -> y (4), roll -> x (3)
        axis_of = {0: 2, 1: 1, 2: 0}
        free_axes = sorted(axis_of[c] for c in free_rot)
        n_cmd = len(channels)
        self.n_z = n_cmd + n + ns + 3 + len(free_axes)
        self.i_acc = n_cmd + n + ns
        z = ca.SX.sym("z", self.n_z)
        p = ca.SX.sym("p", model.packer.size)
        e = ca.SX.sym("e", n_extra)
        x = ca.SX(ca.DM(x0))
        a = ca.SX.zeros(model.n_a)
        u = ca.SX(ca.DM(u0))
        cmd = ca.SX.zeros(3)
        for j, c in enumerate(channels):
            cmd[c] = z[j]
        u[0:3] = cmd
        for k, eng in enumerate(gimballed):
            d = ca.mtimes(ca.DM(mix[eng.name]), cmd)
            x[L.sl_delta.start + 2 * k] = d[0]
            x[L.sl_delta.start + 2 * k + 1] = d[1]
        i = n_cmd
        x[L.sl_eta] = z[i:i + n]
        x[L.sl_slosh] = z[i + n:i + n + ns]
        i += n + ns
        a[0:3] = z[i:i + 3]
        for j, ax in enumerate(free_axes):
            a[3 + ax] = z[i + 3 + j]
        r = model.residual_p(time, x, a, u, p) if residual is None else residual(time, x, a, u, p, e)
        self.g = ca.Function("trim_g", [z, p, e], [r[0:6 + n + ns]])
        mass_scale = max(1.0, float(model.packer.unpack(np.asarray(p_scale))["m"][0, 0]))
        self.solver = ca.rootfinder("trim", "newton", self.g,
                                    {"abstol": tol * mass_scale, "max_iter": 50, "error_on_fail": False})
        self.xs = ca.Function("xs", [z], [x])
        self.us = ca.Function("us", [z], [u])
        self.limit = min((np.radians(eng.actuator.angle_limit_deg) for eng in gimballed), default=None)

    def __call__(self, p: np.ndarray, extra=(), accel_guess: np.ndarray | None = None):
        """Trimmed ``(x, u)`` at data p (and extra parameters); ``accel_guess`` starts the free accelerations."""
        t, L = self.time, self.model.layout
        e = np.asarray(extra, dtype=float).ravel()
        z0 = np.zeros(self.n_z)
        if accel_guess is not None:
            z0[self.i_acc:self.i_acc + 3] = np.asarray(accel_guess)[0:3]
        sol = np.array(self.solver(z0, p, e)).ravel()
        res = np.array(self.g(sol, p, e)).ravel()
        scale = float(np.max(np.abs(np.array(self.g(np.zeros(self.n_z), p, e)).ravel()))) or 1.0
        if not self.solver.stats()["success"] and np.max(np.abs(res)) > 1e-8 * scale:
            raise AnalysisError(f"trim failed at t = {t:g} s: residual {np.max(np.abs(res)):.3g} after Newton "
                                f"({self.solver.stats().get('return_status', '')}); {self.what} may lack control "
                                "authority")
        xs, us = np.array(self.xs(sol)).ravel(), np.array(self.us(sol)).ravel()
        if self.limit is not None and np.max(np.abs(xs[L.sl_delta])) > self.limit:
            worst = np.degrees(np.max(np.abs(xs[L.sl_delta])))
            raise AnalysisError(f"trim failed at t = {t:g} s: gimbal angle {worst:.2f} deg exceeds the limit "
                                f"{np.degrees(self.limit):.2f} deg")
        return xs, us


#: trim solvers of each model by (time, start state, start inputs, tolerance), a few (they live as long as the model)
_TRIM_CACHE: weakref.WeakKeyDictionary[CoupledModel, dict] = weakref.WeakKeyDictionary()
TRIM_CACHE_SIZE = 4


def trim_solver(model: CoupledModel, time: float, x0: np.ndarray, u0: np.ndarray, tol: float = 1e-10) -> TrimSolver:
    """The :class:`TrimSolver` of ``operating_point`` from ``(x0, u0)`` at ``time``, its tolerance scaled by the
    nominal data at ``time``; built once per model and key (building it costs as much as many solves, so the data
    vectors of a Monte Carlo share one), the most recently used few kept."""
    key = (float(time), np.asarray(x0, dtype=float).tobytes(), np.asarray(u0, dtype=float).tobytes(), float(tol))
    cache = _TRIM_CACHE.setdefault(model, {})
    solver = cache.pop(key, None)
    if solver is None:
        solver = TrimSolver(model, time, np.array(x0, dtype=float), np.array(u0, dtype=float),
                            model.parameters_at(time), tol=tol)
    cache[key] = solver                       # most recently used last
    while len(cache) > TRIM_CACHE_SIZE:
        cache.pop(next(iter(cache)))
    return solver


def _trim(model: CoupledModel, time: float, x0: np.ndarray, u0: np.ndarray, p: np.ndarray, tol: float):
    xs, us = trim_solver(model, time, x0, u0, tol)(p, accel_guess=accelerations(model, time, x0, u0, p))
    return xs, accelerations(model, time, xs, us, p), us


def control_name(name: str) -> str:
    """The python-control signal name of a rocketflex signal ('.' is reserved there).

    Parameters
    ----------
    name : str
        A rocketflex signal name (``omega_b.z``, ``eta.bend_y.1``, ``delta_cmd.pitch``).

    Returns
    -------
    str
        The name with every '.' replaced by '_' (``omega_b_z``), as in :meth:`LinearModel.to_statespace`.
    """
    return lay.python_control_name(name)


@dataclass
class LinearModel:
    """dz/dt = A z + B u, y = C z + D u with named signals, at one operating point.

    The perturbation state ``z`` is ``(phi, eta, sigma, delta, v, omega, eta_dot, sigma_dot, delta_dot)``
    (module docstring); SI units, angles in rad.

    Attributes
    ----------
    A : (n_z, n_z) ndarray
        State matrix [1/s].
    B : (n_z, n_u) ndarray
        Input matrix.
    C : (n_y, n_z) ndarray
        Output matrix.
    D : (n_y, n_u) ndarray
        Feedthrough matrix.
    states, inputs, outputs : tuple of str
        Signal names of ``z``, ``u`` and ``y``.
    time : float
        Time of flight of the operating point [s].
    op : OperatingPoint or None
        The operating point (restored by :meth:`load` from files written by rocketflex >= format version 1).
    second_order : dict or None
        With ``linearize(..., second_order=True)``: ``M``, ``C``, ``K`` of ``M a + C z_speeds + K z_coords``
        (the residual's Jacobians), ``coordinates`` and ``speeds`` names.
    mode_labels : dict or None
        ``{coordinate label: label at this time}`` of the modal coordinates whose mode has changed family or
        rank (:func:`rocketflex.analysis.labels.mode_labels_at`); None or {}: the coordinates' own names.
    metadata : dict or None
        What :meth:`save` writes beside the matrices (:mod:`rocketflex.metadata`, docs/file-formats.md): the
        vehicle's name and hash, the variant, the operating point and the outputs' units and stations.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    time: float
    op: OperatingPoint | None = None
    second_order: dict | None = None
    #: labels of the modal coordinates at this time where the mode they stand for has changed family or rank
    #: (:func:`rocketflex.analysis.labels.mode_labels_at`); None or {}: the coordinates' own names
    mode_labels: dict | None = None
    metadata: dict | None = field(default=None, repr=False)

    def __repr__(self) -> str:
        return _linear_repr(self)

    def signal_tables(self) -> dict:
        """The unit and station of every signal, from the signal layout's records (:mod:`rocketflex.eom.layout`).

        Returns
        -------
        dict
            ``{"states", "inputs", "outputs"}``, each ``{"names", "units", "stations_m"}`` (the outputs' units and
            stations as the model gave them; a station [m] or None).
        """
        outputs = meta_.select_table((self.metadata or {}).get("signals", {}).get("outputs"), self.outputs,
                                     lay.output_record)
        return {"states": meta_.signal_table(lay.state_record(n) for n in self.states),
                "inputs": meta_.signal_table(lay.input_record(n) for n in self.inputs), "outputs": outputs}

    @property
    def units(self) -> dict[str, str]:
        """Unit of every state, input and output by name (:meth:`signal_tables`).

        Returns
        -------
        dict of str to str
            Signal name -> unit.
        """
        return {n: u for t in self.signal_tables().values() for n, u in zip(t["names"], t["units"], strict=True)}

    def to_statespace(self):
        """python-control ``StateSpace`` with the signal names.

        python-control reserves '.' for subsystem paths, so every '.' of a rocketflex name becomes '_' there
        (``omega_b.z`` -> ``omega_b_z``, ``eta.bend_y.1`` -> ``eta_bend_y_1``); :func:`control_name` maps a name.

        Returns
        -------
        control.StateSpace
            ``(A, B, C, D)`` with the state, input and output names, named ``rocketflex_t<time>``.
        """
        import control

        return control.ss(self.A, self.B, self.C, self.D, states=[control_name(n) for n in self.states],
                          inputs=[control_name(n) for n in self.inputs],
                          outputs=[control_name(n) for n in self.outputs],
                          name=control_name(f"rocketflex_t{self.time:g}"))

    def save(self, path) -> None:
        """Write ``.mat`` (scipy.io, loadable by MATLAB) or ``.npz`` at full precision, self-describing.

        Parameters
        ----------
        path : str or Path
            File name ending in ``.mat`` or ``.npz``; holds ``A``, ``B``, ``C``, ``D``, ``time`` [s], the
            ``states``, ``inputs``, ``outputs`` names, their ``state_units``, ``input_units``, ``output_units`` and
            ``*_stations_m`` (NaN: no station), the operating point (``op_x``, ``op_a``, ``op_u``, ``op_p``) and
            ``metadata``, a JSON string (format version, rocketflex version, vehicle name and hash, variant,
            operating point with its units; docs/file-formats.md).

        Raises
        ------
        ArgumentError
            For another file extension.
        """
        path = str(path)
        if not path.endswith((".mat", ".npz")):
            raise ArgumentError("path", path, "a file name ending in .mat or .npz")
        meta = meta_.restamp(self.metadata or meta_.build("linear_model"), "linear_model")
        meta["signals"] = self.signal_tables()
        meta["time"] = float(self.time)
        if self.mode_labels:
            meta["mode_labels"] = dict(self.mode_labels)
        if self.op is not None and "operating_point" not in meta:
            meta["operating_point"] = meta_.operating_point_info(self.op)
        mat = path.endswith(".mat")
        text = object if mat else str
        data = {"A": self.A, "B": self.B, "C": self.C, "D": self.D, "time": np.array(self.time),
                "states": np.array(self.states, dtype=text), "inputs": np.array(self.inputs, dtype=text),
                "outputs": np.array(self.outputs, dtype=text)}
        data |= {k: (v.astype(object) if mat and v.dtype.kind == "U" and v.ndim else v)
                 for k, v in meta_.array_entries(meta).items()}
        if self.op is not None:
            data |= {"op_x": self.op.x, "op_a": self.op.a, "op_u": self.op.u, "op_p": self.op.p}
        from rocketflex.files import atomic_path

        with atomic_path(path) as tmp:          # never a half-written export (docs/cli.md, "Output folders")
            if mat:
                import scipy.io

                scipy.io.savemat(tmp, data, do_compression=False)
            else:
                np.savez(tmp, **data)

    @classmethod
    def load(cls, path) -> LinearModel:
        """Read a model written by :meth:`save`.

        Parameters
        ----------
        path : str or Path
            A ``.mat`` file, or else an ``.npz`` file.

        Returns
        -------
        LinearModel
            Matrices, names, time, the operating point ``op`` (state, accelerations, inputs, vehicle data,
            conditions, trimmed) and ``metadata``; without ``second_order``. A file written before format
            version 1 gives ``op`` and ``metadata`` None.
        """
        path = str(path)
        if path.endswith(".mat"):
            import scipy.io

            d = scipy.io.loadmat(path)

            def names(key):
                return tuple(str(np.ravel(s)[0]).strip() for s in np.ravel(d[key]))

            def text(key):
                return str(np.ravel(d[key])[0])
        else:
            d = dict(np.load(path))

            def names(key):
                return tuple(str(s) for s in d[key])

            def text(key):
                return str(d[key])
        meta = json.loads(text("metadata")) if "metadata" in d else None
        op = None
        if meta is not None and "op_x" in d:
            o = meta.get("operating_point", {})
            op = OperatingPoint(float(o.get("time", np.ravel(d["time"])[0])), *(np.ravel(d[k]).astype(float)
                                for k in ("op_x", "op_a", "op_u", "op_p")),
                                dict(o.get("conditions", {})), bool(o.get("trimmed", False)))
        labels = (meta or {}).get("mode_labels")
        return cls(d["A"], d["B"], d["C"], d["D"], names("states"), names("inputs"), names("outputs"),
                   float(np.ravel(d["time"])[0]), op, None, labels, meta)


def _linear_repr(lm: LinearModel) -> str:
    """A few lines: size, time, vehicle, operating point, the first names of each signal group."""
    def head(names, n=4):
        names = list(names)
        return ", ".join(names[:n]) + (f", ... ({len(names)})" if len(names) > n else f" ({len(names)})")

    m = lm.metadata or {}
    who = m.get("vehicle", {}).get("name")
    lines = [f"LinearModel at t = {lm.time:g} s: {len(lm.states)} states, {len(lm.inputs)} inputs, "
             f"{len(lm.outputs)} outputs" + (f" ({who}, {m['variant']})" if who and m.get("variant") else "")]
    if lm.op is not None and lm.op.conditions:
        c = lm.op.conditions
        lines.append("  operating point" + (" (trimmed)" if lm.op.trimmed else "") + ": " + ", ".join(
            f"{k} {c[k]:.4g}" for k in ("altitude", "mach", "dynamic_pressure", "airspeed") if k in c)
            + "  [m, -, Pa, m/s]")
    lines += [f"  states:  {head(lm.states)}", f"  inputs:  {head(lm.inputs)}", f"  outputs: {head(lm.outputs)}"]
    if lm.A.size:
        lam = np.linalg.eigvals(lm.A)
        lines.append(f"  max Re(eig A) = {lam.real.max():.4g} 1/s; use to_statespace() or save()")
    return "\n".join(lines)


def state_labels(model: CoupledModel) -> tuple[str, ...]:
    """State names of the linear models (attitude error phi, the other coordinates, the speeds)."""
    return model.layout.linear_states.names


def linearize(model: CoupledModel, op: OperatingPoint | float | None = None, *, outputs=DEFAULT_OUTPUTS,
              second_order: bool = False, p: np.ndarray | None = None, backend: str | None = None) -> LinearModel:
    """Exact linear model at an operating point (or a time of flight, trimmed).

    Parameters
    ----------
    model : CoupledModel
        The equations of motion.
    op : OperatingPoint, float or None, optional
        The operating point, or a time of flight [s] to trim at (:func:`operating_point`); None: max q.
    outputs : sequence of str
        Output names, or prefixes ending in ``.`` (``"sensor."``), of the rows of ``C`` and ``D``.
    second_order : bool
        Also keep the second-order matrices ``M``, ``C``, ``K`` (:attr:`LinearModel.second_order`).
    p : ndarray, optional
        Vehicle data vector for the trim when ``op`` is a time (see :func:`operating_point`); an operating
        point carries its own data.
    backend : str, optional
        ``"auto"``, ``"compiled"`` or ``"vm"`` for the linearisation's Functions (:func:`lean_evaluators`;
        compiled once per model structure and output selection, cached; "auto" uses a cached library and never
        compiles); default ``$ROCKETFLEX_BACKEND``, else ``"auto"`` (docs/performance.md).

    Returns
    -------
    LinearModel
        ``(A, B, C, D)`` by CasADi AD (one Jacobian Function, :func:`lean_function`) with the accelerations
        eliminated numerically (SI units, angles in rad).

    Raises
    ------
    VehicleError
        For an output name or prefix the model does not have.
    ArgumentError
        For ``p`` given with an operating point.
    """
    if isinstance(op, OperatingPoint) and p is not None:
        raise ArgumentError("p", "a data vector", "none with an operating point (it carries its own, op.p)")
    t_desc = op.time if isinstance(op, OperatingPoint) else (model.trajectory.time_of_max_q if op is None else op)
    at = f" at t = {t_desc:g} s" if isinstance(t_desc, (int, float)) else ""
    with progress.step(f"linearise{at} (trim, exact Jacobians)"):
        if not isinstance(op, OperatingPoint):
            op = operating_point(model, op, p=p)
        idx = select_outputs(model, outputs)
        ev = lean_evaluators(model, idx, backend)
        t, x, a, u, p = (np.asarray(v, dtype=float).reshape(-1, 1) for v in (op.time, op.x, op.a, op.u, op.p))
        M = _mapped(ev, ev.mass, [t, x, u, p], 1)[0]
        J = _mapped(ev, ev.jacobian, [t, x, a, u, p], 1)[0]
    A, B, C, D = (m_[0] for m_ in eliminate(J, M, ev.n_z, model.n_a, ev.n_kin))
    M, J = M[0], J[0]
    so = None
    if second_order:                            # R_z = [K, C]: the coordinate and speed columns of dR/dz
        nq = ev.n_kin
        so = {"M": M, "C": J[:model.n_a, nq:ev.n_z], "K": J[:model.n_a, :nq], "coordinates": state_labels(model)[:nq],
              "speeds": model.layout.speeds.names}
    names = tuple(model.output_names[i] for i in idx)
    records = lay.model_output_records(model)
    info = meta_.build("linear_model", model=model, op=op,
                       signals={"outputs": meta_.signal_table(records[i] for i in idx)})
    return LinearModel(A, B, C, D, state_labels(model), model.layout.inputs.names, names, op.time, op, so,
                       mode_labels_at(model, op.time), info)


def assemble(blocks):
    """(A, B, C, D) from the Jacobian blocks; works on stacked blocks (leading axis = sweep points)."""
    Ra, Rz, Ru, Kz, Ka, Ku, Yz, Ya, Yu = blocks[:9]
    dadz = -np.linalg.solve(Ra, Rz)
    dadu = -np.linalg.solve(Ra, Ru)
    A = np.concatenate([Kz + Ka @ dadz, dadz], axis=-2)
    B = np.concatenate([Ku + Ka @ dadu, dadu], axis=-2)
    return A, B, Yz + Ya @ dadz, Yu + Ya @ dadu


def select_outputs(model: CoupledModel, outputs) -> list[int]:
    """Output indices of names and prefixes (``"sensor."``, :func:`rocketflex.eom.layout.matches`); prefixes of
    the default list may match nothing."""
    idx = []
    for pat in outputs:
        hits = lay.select(model.output_names, [pat])
        if not hits and (outputs is not DEFAULT_OUTPUTS or not lay.is_prefix_pattern(pat)):
            raise VehicleError("outputs", pat, "an output name or prefix of the model")
        idx += [i for i in hits if i not in idx]
    return idx


_select = select_outputs          # the former private name (rocketflex.analysis.stability still imports it)

#: the linearisation Functions of each model, by output selection (they live as long as the model)
_LINEAR_CACHE: weakref.WeakKeyDictionary[CoupledModel, dict] = weakref.WeakKeyDictionary()


def linear_function(model: CoupledModel, out_idx: list[int]) -> ca.Function:
    """CasADi Function (t, x_ref, a_ref, u_ref, p) -> the exact Jacobian blocks (mappable over points).

    The accelerations are eliminated numerically by :func:`assemble` (never a symbolic inverse)."""
    key = ("linear", tuple(out_idx))
    cache = _LINEAR_CACHE.setdefault(model, {})
    if key in cache:
        return cache[key]
    L = model.layout
    nc = len(L.coords)
    nw = len(L.speeds)
    t = ca.SX.sym("t")
    xr = ca.SX.sym("x_ref", model.n_x)
    ar = ca.SX.sym("a_ref", model.n_a)
    ur = ca.SX.sym("u_ref", model.n_u)
    p = ca.SX.sym("p", model.packer.size)
    nq = 3 + nc - 7
    zq = ca.SX.sym("zq", nq)
    zw = ca.SX.sym("zw", nw)
    da = ca.SX.sym("da", nw)
    du = ca.SX.sym("du", model.n_u)
    phi = zq[0:3]
    q_ref = xr[3:7]
    dq = ca.vertcat(ca.sqrt(1 - ca.dot(phi, phi) / 4), phi / 2)
    q = quat_multiply(q_ref, dq)
    x = ca.vertcat(xr[0:3], q, xr[7:nc] + zq[3:], xr[nc:] + zw)
    a = ar + da
    u = ur + du
    R = model.residual_p(t, x, a, u, p)
    xdot = model.xdot_p(t, x, a, u, p)
    qdot = xdot[3:7]
    q_ref_conj = ca.vertcat(q_ref[0], -q_ref[1:4])
    phidot = 2 * quat_multiply(q_ref_conj, qdot)[1:4]
    kin = ca.vertcat(phidot, xdot[7:nc])
    y = model.output_subset(out_idx)(t, x, a, u, p)
    z = ca.vertcat(zq, zw)
    syms = [zq, zw, da, du]
    zeros = [ca.DM.zeros(s_.shape[0]) for s_ in syms]

    def at_ref(expr):
        return ca.substitute([expr], syms, zeros)[0]

    Ra, Rz, Ru = at_ref(ca.jacobian(R, da)), at_ref(ca.jacobian(R, z)), at_ref(ca.jacobian(R, du))
    Kz, Ka, Ku = at_ref(ca.jacobian(kin, z)), at_ref(ca.jacobian(kin, da)), at_ref(ca.jacobian(kin, du))
    Yz, Ya, Yu = at_ref(ca.jacobian(y, z)), at_ref(ca.jacobian(y, da)), at_ref(ca.jacobian(y, du))
    C2, K2 = at_ref(ca.jacobian(R, zw)), at_ref(ca.jacobian(R, zq))
    names = ["Ra", "Rz", "Ru", "Kz", "Ka", "Ku", "Yz", "Ya", "Yu", "C2", "K2"]
    fn = ca.Function("linear_blocks", [t, xr, ar, ur, p], [Ra, Rz, Ru, Kz, Ka, Ku, Yz, Ya, Yu, C2, K2],
                     ["t", "x_ref", "a_ref", "u_ref", "p"], names)
    cache[key] = fn
    return fn


# ----------------------------------------------------------------------------------------------------
# The lean linearisation (issue 14; docs/performance.md): one Jacobian Function, the mass matrix factorised once
# where the points cannot change it, the points' shared inputs broadcast, compiled on the compiled backend
# ----------------------------------------------------------------------------------------------------
#: points per mapped evaluation of the lean linearisation (bounds the memory of the stacked Jacobians: 128 points
#: of the default vehicle's sweep Jacobian, 103 x 150, are 16 MB)
LEAN_CHUNK = 128


def _perturbed(model: CoupledModel, name: str = ""):
    """The symbols of the reference point, the perturbations and the perturbed state, rates, residual, outputs."""
    L = model.layout
    nc, nw = len(L.coords), len(L.speeds)
    t = ca.SX.sym("t")
    xr = ca.SX.sym("x_ref", model.n_x)
    ar = ca.SX.sym("a_ref", model.n_a)
    ur = ca.SX.sym("u_ref", model.n_u)
    p = ca.SX.sym("p", model.packer.size)
    zq = ca.SX.sym("zq", 3 + nc - 7)
    zw = ca.SX.sym("zw", nw)
    da = ca.SX.sym("da", nw)
    du = ca.SX.sym("du", model.n_u)
    phi = zq[0:3]
    q_ref = xr[3:7]
    q = quat_multiply(q_ref, ca.vertcat(ca.sqrt(1 - ca.dot(phi, phi) / 4), phi / 2))
    x = ca.vertcat(xr[0:3], q, xr[7:nc] + zq[3:], xr[nc:] + zw)
    a, u = ar + da, ur + du
    xdot = model.xdot_p(t, x, a, u, p)
    phidot = 2 * quat_multiply(ca.vertcat(q_ref[0], -q_ref[1:4]), xdot[3:7])[1:4]
    return (t, xr, ar, ur, p), (zq, zw, da, du), x, ca.vertcat(phidot, xdot[7:nc]), model.residual_p(t, x, a, u, p)


def lean_function(model: CoupledModel, out_idx: list[int]) -> ca.Function:
    """CasADi Function (t, x_ref, a_ref, u_ref, p) -> J, the one Jacobian of the lean linearisation.

    J (dense) is d(R, kin, y)/d(z, da, du) at the reference point: rows the residual R (n_a), the coordinate
    rates kin of the perturbation state and the outputs y at ``out_idx``; columns the perturbation state z, the
    accelerations and the inputs. The block dR/da, the mass matrix M, is left out (zero): it comes from
    ``model.mass_matrix``, once for all points where they cannot change it (:func:`linearize_points`). Rows in
    reverse mode (one adjoint sweep per row, fewer rows than columns) and common subexpressions eliminated: on
    the default vehicle's sweep outputs 363,126 instructions, against 2,322,983 for the blocks of
    :func:`linear_function` (docs/performance.md)."""
    key = ("lean", tuple(out_idx))
    cache = _LINEAR_CACHE.setdefault(model, {})
    if key in cache:
        return cache[key]
    (t, xr, ar, ur, p), (zq, zw, da, du), x, kin, R = _perturbed(model)
    y = model.output_subset(out_idx)(t, x, ar + da, ur + du, p)
    z = ca.vertcat(zq, zw)

    def rows(expr, wrt):                      # d expr / d wrt, one adjoint per row
        return ca.jtimes(expr, wrt, ca.SX.eye(expr.shape[0]), True).T if expr.shape[0] else ca.SX(0, wrt.shape[0])

    JR = rows(R, ca.vertcat(z, du))
    nz = z.shape[0]
    JR = ca.horzcat(JR[:, :nz], ca.SX(R.shape[0], da.shape[0]), JR[:, nz:])
    J = ca.vertcat(JR, rows(ca.vertcat(kin, y), ca.vertcat(z, da, du)))
    syms = [zq, zw, da, du]
    J = ca.densify(ca.substitute([J], syms, [ca.DM.zeros(s_.shape[0]) for s_ in syms])[0])
    fn = ca.Function("lean_jacobian", [t, xr, ar, ur, p], [J], ["t", "x_ref", "a_ref", "u_ref", "p"], ["J"],
                     {"cse": True})
    cache[key] = fn
    return fn


def forces_function(model: CoupledModel) -> ca.Function:
    """CasADi Function (t, x, u, p) -> f = -R(t, x, 0, u, p), the right-hand side of M a = f (the residual alone:
    the reference accelerations of points that share one factorised mass matrix)."""
    cache = _LINEAR_CACHE.setdefault(model, {})
    if "forces" not in cache:
        t, x, u = ca.SX.sym("t"), ca.SX.sym("x", model.n_x), ca.SX.sym("u", model.n_u)
        p = ca.SX.sym("p", model.packer.size)
        f = -model.residual_p(t, x, ca.DM.zeros(model.n_a), u, p)
        cache["forces"] = ca.Function("forces", [t, x, u, p], [f], ["t", "x", "u", "p"], ["f"], {"cse": True})
    return cache["forces"]


def mass_depends_on(model: CoupledModel, *, t: bool = False, x=(), u=(), p=()) -> bool:
    """Whether the mass matrix M(t, x, u, p) depends structurally on the time (``t``) or on any of the given
    entries of the state, inputs and data vector: from the sparsity of dM/d(t, x, u, p) of ``model.mass_matrix``,
    not from values. False means that M is the same expression whatever those entries are, so one factorisation
    serves every point that differs only there (a speed sweep: M does not depend on the body velocity)."""
    cache = _LINEAR_CACHE.setdefault(model, {})
    if "mass_deps" not in cache:
        mm = model.mass_matrix
        cache["mass_deps"] = {name: np.diff(np.asarray(mm.sparsity_jac(name, "M").colind())) > 0
                              for name in ("t", "x", "u", "p")}
    deps = cache["mass_deps"]
    idx = {"x": np.asarray(x, dtype=int).ravel(), "u": np.asarray(u, dtype=int).ravel(),
           "p": np.asarray(p, dtype=int).ravel()}
    return bool((t and deps["t"][0]) or any(deps[k][v].any() for k, v in idx.items()))


@dataclass(frozen=True)
class LeanEvaluators:
    """The Functions of the lean linearisation on one backend (:func:`lean_evaluators`)."""

    backend: str
    jacobian: ca.Function       # lean_function
    mass: ca.Function           # model.mass_matrix
    forces: ca.Function         # forces_function
    n_z: int                    # perturbation states
    n_kin: int                  # their coordinate rows (phi, eta, sigma, delta)
    n_y: int                    # outputs
    batches: dict = field(default_factory=dict, repr=False, compare=False)   # mapped evaluators (_Batch)


def lean_evaluators(model: CoupledModel, out_idx: list[int], backend: str | None = None) -> LeanEvaluators:
    """The lean linearisation's Functions, compiled on the compiled backend (:func:`rocketflex.casadi_tools.
    on_backend`: once per model structure, cached on disk), else CasADi's VM; built once per model, outputs and
    backend."""
    key = ("lean-evaluators", tuple(out_idx), resolve_backend(backend))
    cache = _LINEAR_CACHE.setdefault(model, {})
    if key not in cache:
        fns = [lean_function(model, out_idx), model.mass_matrix, forces_function(model)]
        done = [on_backend(f, key[2]) for f in fns]
        used = "compiled" if all(b == "compiled" for _, b in done) else "vm"
        if used == "vm":
            done = [(f, "vm") for f in fns]
        nc = len(model.layout.coords)
        n_kin = 3 + nc - 7
        cache[key] = LeanEvaluators(used, *(f for f, _ in done), n_kin + model.n_a, n_kin, len(out_idx))
    return cache[key]


def _columns(v, n: int, size: int) -> tuple[np.ndarray, bool]:
    """(v as a (size, n) or (size, 1) array, whether it is shared by the n points)."""
    v = np.asarray(v, dtype=float)
    if v.ndim <= 1 and v.size == size:
        return v.reshape(size, 1), True
    return v.reshape(size, n), False


class _Batch:
    """``fn`` mapped over n points, the inputs ``shared`` by them passed once (CasADi ``map`` with them as
    ``reduce_in``), evaluated through CasADi's buffer interface: NumPy arrays in and out without the per-element
    conversion of a DM (which cost more than the compiled evaluation itself: 1.0 s of 3.8 s for 128 points)."""

    def __init__(self, fn: ca.Function, n: int, shared: tuple[int, ...]):
        self.n = n
        self.f = fn if n == 1 else fn.map(fn.name() + "_map", "serial", n, list(shared), [])
        self.buf, self.run = self.f.buffer()
        self.res = []
        for i in range(self.f.n_out()):
            sp = self.f.sparsity_out(i)
            out = np.zeros(sp.nnz())
            self.buf.set_res(i, memoryview(out))
            self.res.append((out, sp))

    def __call__(self, *args) -> list[np.ndarray]:
        """The outputs per point: (n, rows, cols) for each output of ``fn``."""
        keep = [np.asfortranarray(a, dtype=float).ravel(order="F") for a in args]    # column-major, as CasADi
        for i, a in enumerate(keep):
            self.buf.set_arg(i, memoryview(a))
        self.run()
        outs = []
        for out, sp in self.res:
            rows, cols = sp.size1(), sp.size2() // self.n
            if sp.nnz() == sp.numel():               # dense: column-major (rows, n * cols)
                outs.append(out.reshape(self.n, cols, rows).transpose(0, 2, 1).copy())
            else:
                dense = np.zeros((sp.size2(), rows))
                r, c = sp.get_triplet()
                dense[np.asarray(c), np.asarray(r)] = out
                outs.append(dense.reshape(self.n, cols, rows).transpose(0, 2, 1).copy())
        return outs


def _mapped(ev: LeanEvaluators, fn: ca.Function, args: list, n: int) -> list[np.ndarray]:
    """``fn`` at n points (:class:`_Batch`, kept per Function, n and shared inputs in ``ev``)."""
    shared = tuple(i for i, a in enumerate(args) if a.shape[1] == 1 and n > 1)
    key = (fn.name(), n, shared)
    if key not in ev.batches:
        ev.batches[key] = _Batch(fn, n, shared)
    return ev.batches[key](*args)


def linearize_points(ev: LeanEvaluators, t, x, u, p, *, a=None, p_acc=None, mass=None, chunk: int = LEAN_CHUNK):
    """(A, B, C, D) stacked over N points (leading axis), by the lean linearisation.

    Parameters
    ----------
    ev : LeanEvaluators
        The Functions (:func:`lean_evaluators`).
    t, x, u, p : float or ndarray
        Time, state, inputs and data of the points: one value shared by all points (a scalar, a 1-D array of
        the vector's size) or one column per point ((size, N) arrays; ``t`` of shape (N,)).
    a : ndarray, optional
        The reference accelerations ((n_a, N)); default: solved from M a = f at the data ``p_acc``.
    p_acc : ndarray, optional
        Data of the reference accelerations (default ``p``).
    mass : ndarray, optional
        The mass matrix shared by all points (factorised once; the caller has made sure that the points cannot
        change it, :func:`mass_depends_on`); default: each point's own.
    chunk : int
        Points per mapped evaluation.

    Returns
    -------
    tuple of ndarray
        ``A`` (N, n_z, n_z), ``B`` (N, n_z, n_u), ``C`` (N, n_y, n_z), ``D`` (N, n_y, n_u); with the
        accelerations ``a`` (n_a, N) as a fifth entry and the mass matrices (N, n_a, n_a) or the shared one as
        a sixth.
    """
    import scipy.linalg

    n_a = ev.forces.size1_out(0)
    sizes = (1, ev.mass.size1_in(1), ev.mass.size1_in(2), ev.mass.size1_in(3))
    given = [(v, s) for v, s in zip((t, x, u, p, a), (*sizes, n_a), strict=True) if v is not None]
    n = max(np.asarray(v).reshape(s, -1).shape[1] for v, s in given)
    cols = [_columns(v, n, s)[0] for v, s in zip((t, x, u, p), sizes, strict=True)]
    cols_acc = cols[:3] + [cols[3] if p_acc is None else _columns(p_acc, n, sizes[3])[0]]
    lu = None if mass is None else scipy.linalg.lu_factor(np.asarray(mass, dtype=float))
    out = ([], [], [], [], [], [])
    for k0 in range(0, n, chunk):
        k1 = min(n, k0 + chunk)
        m = k1 - k0
        part = [c if c.shape[1] == 1 else c[:, k0:k1] for c in cols]
        part_acc = [c if c.shape[1] == 1 else c[:, k0:k1] for c in cols_acc]
        M, f = _mapped(ev, ev.mass, part_acc, m) if lu is None else (None, None)
        if a is not None:
            acc = np.asarray(a, dtype=float).reshape(n_a, n)[:, k0:k1]
        elif lu is None:
            acc = np.linalg.solve(M, f)[:, :, 0].T
        else:
            acc = scipy.linalg.lu_solve(lu, _mapped(ev, ev.forces, part_acc, m)[0][:, :, 0].T)
        if p_acc is not None and lu is None:            # the Jacobian's mass matrix is that of the data p
            M = _mapped(ev, ev.mass, part, m)[0]
        J = _mapped(ev, ev.jacobian, part[:2] + [acc] + part[2:], m)[0]
        res = eliminate(J, M if lu is None else lu, ev.n_z, n_a, ev.n_kin)
        for lst, v in zip(out, (*res, acc, M), strict=True):
            lst.append(v)
    A, B, C, D = (np.concatenate(v, axis=0) for v in out[:4])
    masses = np.asarray(mass, dtype=float) if lu is not None else np.concatenate(out[5], axis=0)
    return A, B, C, D, np.concatenate(out[4], axis=1), masses


def eliminate(J: np.ndarray, mass, n_z: int, n_a: int, n_kin: int):
    """(A, B, C, D) from the stacked lean Jacobians J (N, rows, cols) and the mass matrices: (N, n_a, n_a) per
    point, or ``scipy.linalg.lu_factor`` of one shared by all (one solve for every point's right-hand sides)."""
    import scipy.linalg

    N = J.shape[0]
    rhs = np.concatenate([J[:, :n_a, :n_z], J[:, :n_a, n_z + n_a:]], axis=2)       # [R_z, R_u]
    if isinstance(mass, tuple):
        w = rhs.shape[2]
        sol = scipy.linalg.lu_solve(mass, rhs.transpose(1, 0, 2).reshape(n_a, N * w))
        sol = -sol.reshape(n_a, N, w).transpose(1, 0, 2)
    else:
        sol = -np.linalg.solve(mass, rhs)
    dadz, dadu = sol[:, :, :n_z], sol[:, :, n_z:]
    K, Y = J[:, n_a:n_a + n_kin], J[:, n_a + n_kin:]

    def through(G, d, block):                 # G_block + G_a d (G_a skipped where it is structurally zero)
        Ga = G[:, :, n_z:n_z + n_a]
        return block + Ga @ d if Ga.any() else block.copy()

    A = np.concatenate([through(K, dadz, K[:, :, :n_z]), dadz], axis=1)
    B = np.concatenate([through(K, dadu, K[:, :, n_z + n_a:]), dadu], axis=1)
    return A, B, through(Y, dadz, Y[:, :, :n_z]), through(Y, dadu, Y[:, :, n_z + n_a:])
