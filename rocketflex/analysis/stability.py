"""Eigenvalue stability of the linearised vehicle: labelled modes, parameter sweeps, boundaries.

Labels. Each eigenvalue is labelled by :mod:`rocketflex.analysis.labels` (participation factors, repeated
roots re-based, unique assignment; docs/theory-linear.md section 8): ``rigid.pitch``, ``bend_y.1``,
``slosh.core_lox.1.y``, ``actuator.core_1.pitch``, ``control.pitch``; the functions are re-exported here.

Sweeps. ``speed`` and ``dynamic_pressure`` sweeps hold the frozen condition of a time of flight fixed:
altitude (density, speed of sound), mass properties, modes, slosh parameters, thrust, the trim of the
nominal point (not re-trimmed) and the attitude; only the air-relative speed changes (so dynamic pressure,
Mach, the axial aerodynamic force and with it the rigid specific force a_x, the geometric stiffness and the
slosh stiffness follow). ``time`` sweeps re-trim at every point; ``fill`` sweeps the fill fraction of the
largest core tank along the nominal draining (the time at which it has that fill), re-trimmed.
``stiffness_scale`` scales every modal stiffness and ``slosh_damping_scale`` every slosh damping ratio at the
frozen point. The grid points are linearised in bulk (one CasADi ``map`` call for all exact Jacobian blocks,
batched numeric elimination); the root finder's extra points one at a time. Boundaries are located
by the bracketing root finder of :mod:`rocketflex.analysis.flutter` on the tracked modes; a root counts as
unstable only beyond its numerical resolution (so the nearly defective zero roots of the free rigid body are
neutral). Each boundary is labelled by the eigenvector of its tracked mode at the grid point on the stable side
of its bracket (where two modes that coalesce into flutter are still distinct), not by the column label of the
nominal point, which can belong to another physical mode; a complex root crossing is ``flutter``, a real one
``divergence``, and either is ``rigid-instability`` when that eigenvector is rigid-body dominated (a ``rigid.*``
label: e.g. the static aerodynamic instability of a vehicle whose centre of pressure is ahead of its CG). A mode
that is unstable at the first sweep point is reported once (a conjugate pair is one mode) at that point, flagged
``unstable_from_start`` (and ``unstable_throughout`` if it stays unstable over the whole range), not as a
boundary.

Vacuum. Without atmosphere no force depends on the body velocity ``v_b``: its columns of the state matrix
vanish outside its own rows, so ``v_b`` is driven by the other states and drives none of them, and the roots do
not depend on the flight speed (the ``speed`` and ``dynamic_pressure`` sweeps have no boundary). ``v_b`` then
does not characterise a mode: the sweep's state matrix (``flutter.model.A``) and eigenvectors measure it in units
of ``1/sqrt(eps)`` (a similarity, the same roots), so that it neither enters the labels, except where the rest of
an eigenvector is round-off (a pure velocity drift), nor the tracking; with air it enters the labels as the flow
angle ``v_b / V``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from concurrent.futures import Executor
from dataclasses import dataclass, field

import numpy as np

from rocketflex import metadata as meta_
from rocketflex import progress as progress_
from rocketflex.analysis.flutter import FirstOrderModel, FlutterSweep, flutter_sweep, is_real_root, summary_line
from rocketflex.analysis.labels import (  # noqa: F401  (the labels, re-exported for this module's callers)
    RIGID,
    Eigenmode,
    eigenmodes,
    group_of,
    label_modes,
    mode_labels_at,
    plane_of,
    state_scales,
)
from rocketflex.analysis.linearize import (
    LinearModel,
    OperatingPoint,
    lean_evaluators,
    linearize_points,
    mass_depends_on,
    operating_point,
    reference_state,
    state_labels,
)
from rocketflex.eom import layout as lay
from rocketflex.eom.model import CoupledModel
from rocketflex.errors import ArgumentError, VehicleError

SWEEP_PARAMETERS = ("speed", "dynamic_pressure", "time", "fill", "stiffness_scale", "slosh_damping_scale")


def closed_loop(lm: LinearModel, model: CoupledModel | None, gains) -> LinearModel:
    """Close the rigid attitude hold around a linear model at its time.

    :meth:`rocketflex.design.hold.AttitudeHold.closed_loop` of ``AttitudeHold.from_gains(gains)``: the
    three channels on the rigid ``att_err.*`` and ``omega_b.*`` outputs, one roll-off state each.

    Parameters
    ----------
    lm : LinearModel
        The open-loop linear model (with the ``att_err.*`` and ``omega_b.*`` outputs).
    model : CoupledModel or None
        Unused (kept for the callers).
    gains : AttitudeHold or object
        The hold, or anything with its gain schedule (``times``, ``kp``, ``kd``, ``tau``).

    Returns
    -------
    LinearModel
        States ``lm.states`` + ``controller.<channel>.0``, inputs ``lm.inputs`` without the commands.
    """
    from rocketflex.design.hold import AttitudeHold

    return AttitudeHold.from_gains(gains).closed_loop(lm)


def _hold_states() -> tuple[str, ...]:
    """State names of the closed attitude hold: one roll-off state per channel."""
    return tuple(lay.controller_state_name(c, 0) for c in lay.CHANNELS)


@dataclass
class StabilitySweep:
    """A parameter sweep of the linearised vehicle with tracked, labelled modes.

    Attributes
    ----------
    parameter : str
        The swept parameter, one of :data:`SWEEP_PARAMETERS`.
    values : ndarray
        The parameter values, in the parameter's unit (speed [m/s], dynamic pressure [Pa], time [s], fill
        fraction, scale factors [-]).
    time : float
        Time of flight of the frozen condition [s].
    holds : str
        What the sweep holds fixed, in words (module docstring).
    flutter : FlutterSweep
        The tracked roots (its ``speeds`` are the parameter values).
    closed : bool
        Whether the rigid attitude hold closes the loop.
    labeller : callable or None
        ``(value, roots, eigenvectors) -> labels`` of all roots of one sweep point; None: the column labels.
    op : OperatingPoint or None
        The frozen condition the sweep holds (for ``time`` and ``fill``: the one of :attr:`time`).
    metadata : dict
        What files written from the sweep carry (:mod:`rocketflex.metadata`, docs/file-formats.md).
    """

    parameter: str
    values: np.ndarray
    time: float
    holds: str
    flutter: FlutterSweep
    closed: bool
    # labels of all roots of one sweep point: (value, roots, eigenvectors) -> labels (default: the column labels)
    labeller: Callable | None = field(default=None, repr=False, compare=False)
    op: OperatingPoint | None = field(default=None, repr=False, compare=False)
    metadata: dict = field(default_factory=dict, repr=False, compare=False)

    def __repr__(self) -> str:
        v = self.values
        unit = PARAMETER_UNITS.get(self.parameter, "")
        who = self.metadata.get("vehicle", {}).get("name")
        lines = [f"StabilitySweep of {self.parameter} from {v[0]:g} to {v[-1]:g} {unit} ({len(v)} points) at "
                 f"t = {self.time:g} s, {'closed' if self.closed else 'open'} loop" + (f", {who}" if who else ""),
                 f"  holds: {self.holds}",
                 "  " + summary_line(self.flutter),
                 "  boundaries(), to_dataframe(), flutter (the tracked roots)"]
        return "\n".join(lines)

    def to_dataframe(self):
        """Long table of the tracked roots (:meth:`FlutterSweep.to_dataframe`), named for the parameter.

        The ``speed`` column is renamed to :attr:`parameter`.

        Returns
        -------
        pandas.DataFrame
            One row per parameter value and tracked column.
        """
        df = self.flutter.to_dataframe()
        return df.rename(columns={"speed": self.parameter})

    def labels_at(self, value: float, roots: np.ndarray, vectors: np.ndarray) -> list[str]:
        """Labels of the tracked roots ``roots`` (eigenvectors ``vectors``) at the parameter value ``value``.

        Parameters
        ----------
        value : float
            Parameter value of the sweep point.
        roots : ndarray
            The tracked eigenvalues at that point [1/s].
        vectors : ndarray
            Their eigenvectors (columns).

        Returns
        -------
        list of str
            One label per root (module docstring).
        """
        return list(self.flutter.labels) if self.labeller is None else self.labeller(value, roots, vectors)

    def boundaries(self, target_damping: float = 0.0, *, labels: tuple[str, ...] | None = None) -> list[dict]:
        """Stability boundaries and the modes unstable from the first point.

        A boundary is labelled by the eigenvector of its mode at the grid point on the stable side of its bracket
        (module docstring); ``kind`` is ``flutter`` (complex root) or ``divergence`` (real root), or
        ``rigid-instability`` if that eigenvector is rigid-body dominated; ``unstable_side`` says whether the mode
        is unstable above or below the value (a flutter speed: above; a stiffness scale: below). A mode already
        unstable at the first point is one entry at that point (a conjugate pair is one mode), labelled and
        classified there, with ``unstable_from_start`` and, if it is unstable at every point of the sweep,
        ``unstable_throughout``: it is not a boundary.

        Parameters
        ----------
        target_damping : float
            Damping ratio that defines the boundary [-] (0: neutral stability).
        labels : tuple of str, optional
            Label kinds, families or prefixes (``("elastic",)``, ``("bend_y",)``, ``("bend_",)``;
            :func:`rocketflex.eom.layout.label_selected`) of the modes to report; the crossings of the other
            modes are not located at all (the root finder's cost is per crossing). Default: every mode.

        Returns
        -------
        list of dict
            Per entry ``label``, ``kind``, the parameter's name -> its value at the boundary (parameter unit),
            ``frequency_hz`` [Hz], ``unstable_from_start``, ``unstable_throughout`` and, for a boundary,
            ``unstable_side`` (``"above"`` or ``"below"``).
        """
        fs = self.flutter
        unstable = fs.unstable(target_damping)
        out = []
        at: dict[int, list[str]] = {}

        def labels_of(k: int) -> list[str]:              # the labels of all tracked roots at grid point k
            if k not in at:
                at[k] = self.labels_at(float(fs.speeds[k]), fs.eigenvalues[k], fs.eigenvectors[k])
            return at[k]

        def wanted(label: str) -> bool:
            return labels is None or lay.label_selected(label, labels)

        def stable_side(c) -> int:                     # the grid point on the stable side of a crossing's bracket
            return c.index + (0 if c.onset else 1)

        lam0 = fs.eigenvalues[0]
        labels0 = labels_of(0)
        scale = max(float(np.max(np.abs(lam0), initial=0.0)), np.finfo(float).tiny)
        upper: list[int] = []                              # listed complex roots whose partner is not yet seen
        for j in sorted(np.flatnonzero(unstable[0]), key=lambda j: lam0[j].imag < 0):
            if lam0[j].imag < 0:
                i = next((i for i in upper if abs(lam0[i] - np.conj(lam0[j])) <= 1e-8 * scale), None)
                if i is not None:                          # the conjugate partner of a mode already listed
                    upper.remove(i)
                    continue
            elif lam0[j].imag > 0:
                upper.append(int(j))
            if not wanted(labels0[j]):
                continue
            out.append({"label": labels0[j], "kind": _kind(labels0[j], lam0[j], lam0), self.parameter:
                        float(self.values[0]), "frequency_hz": float(abs(lam0[j].imag) / (2 * np.pi)),
                        "unstable_from_start": True, "unstable_throughout": bool(unstable[:, j].all())})
        select = None if labels is None else (lambda c: wanted(labels_of(stable_side(c))[c.mode_index]))
        for b in fs.boundaries(target_damping, select=select):
            k = int(np.searchsorted(fs.speeds, b.bracket[0])) + (0 if b.onset else 1)      # stable side
            label = labels_of(k)[b.mode_index]
            kind = "rigid-instability" if lay.label_kind(label) == lay.RIGID else b.kind
            out.append({"label": label, "kind": kind, self.parameter: float(b.speed),
                        "frequency_hz": float(b.frequency_hz), "unstable_from_start": False,
                        "unstable_throughout": False, "unstable_side": "above" if b.onset else "below"})
        return out


def _kind(label: str, lam: complex, roots: np.ndarray) -> str:
    if lay.label_kind(label) == lay.RIGID:
        return "rigid-instability"
    return "divergence" if is_real_root(complex(lam), roots) else "flutter"


def sweep(model: CoupledModel, parameter: str, values, *, time: float | None = None, closed_loop_gains=None,
          executor: Executor | None = None, progress: bool | None = None, op: OperatingPoint | None = None
          ) -> StabilitySweep:
    """Sweep ``parameter`` (one of ``SWEEP_PARAMETERS``) at the frozen condition of ``time``.

    Parameters
    ----------
    model : CoupledModel
        The equations of motion.
    parameter : str
        ``"speed"``, ``"dynamic_pressure"``, ``"time"``, ``"fill"``, ``"stiffness_scale"`` or
        ``"slosh_damping_scale"`` (what each holds: module docstring).
    values : array_like
        Parameter values: speed [m/s], dynamic pressure [Pa], time of flight [s], fill fraction [-] of the
        largest core tank, or a scale factor [-].
    time : float, optional
        Time of flight of the frozen condition [s]; default :attr:`NominalTrajectory.time_of_max_q`.
    closed_loop_gains : AttitudeHold, optional
        Close the rigid attitude hold (``times``, ``kp``, ``kd``, ``tau``) around each linear model.
    executor : concurrent.futures.Executor, optional
        Runs the tracking's extra points (:func:`rocketflex.executor`).
    progress : bool or None
        Show progress bars on stderr (the linearisation points, then the eigenvalues); None (default): on a
        terminal (:func:`rocketflex.progress.active`).
    op : OperatingPoint, optional
        The frozen condition itself (default: the trimmed ``operating_point(model, time)``), e.g. one at
        dispersed vehicle data (:mod:`rocketflex.analysis.dispersion`); every point is linearised at its data ``op.p``.
        Only for the parameters that hold the condition (not ``time`` and ``fill``, which re-trim at the
        nominal data).

    Returns
    -------
    StabilitySweep
        Tracked, labelled roots [1/s] over ``values`` and their stability boundaries.

    Raises
    ------
    ArgumentError
        For an unknown ``parameter`` (or a fill outside the flight's range).
    """
    if parameter not in SWEEP_PARAMETERS:
        raise ArgumentError("parameter", parameter, "one of " + ", ".join(SWEEP_PARAMETERS))
    values = np.asarray(values, dtype=float)
    op, time = _frozen_condition(model, parameter, time, op)
    pts = _SweepPoints(model, parameter, op, time, closed_loop_gains)
    pts.solve_grid(values, progress)
    fo = FirstOrderModel(pts.A_of, pts.state_names)
    fs = flutter_sweep(fo, values, coordinate_names=pts.state_names, groups=group_of, executor=executor,
                       progress=progress, speed_label=_label(parameter))
    # label the tracked modes where the vehicle is nominal (the nominal speed, q, time, fill, or scale 1), not at
    # the first sweep point, where (e.g. at a tiny stiffness scale) the modes can be unrecognisable mixtures
    k_ref = int(np.argmin(np.abs(values - _nominal_value(model, parameter, op, time))))
    labels = pts.labeller(float(values[k_ref]), fs.eigenvalues[k_ref], fs.eigenvectors[k_ref])
    fs = dataclasses.replace(fs, labels=tuple(labels))
    holds = _holds(model, parameter)
    info = meta_.build("sweep", model=model, op=op, parameter=parameter,
                       parameter_unit=PARAMETER_UNITS[parameter], holds=holds,
                       closed_loop=closed_loop_gains is not None)
    return StabilitySweep(parameter, values, time, holds, fs, closed_loop_gains is not None, pts.labeller, op, info)


#: unit of each sweep parameter's values
PARAMETER_UNITS = {"speed": "m/s", "dynamic_pressure": "Pa", "time": "s", "fill": "-", "stiffness_scale": "-",
                   "slosh_damping_scale": "-"}




#: what each sweep holds fixed (``StabilitySweep.holds``)
HOLDS = {"speed": "altitude, mass, modes, slosh, thrust, trim and attitude of the time point; not re-trimmed",
         "dynamic_pressure": "as for speed (speed from q = rho V^2/2 at the point's density); not re-trimmed",
         "time": "nothing: each point is the nominal condition of its time of flight, re-trimmed",
         "fill": "nothing: each point is the nominal condition of the time at which the largest core tank "
                 "has that fill fraction (all tanks drain along the nominal burn), re-trimmed",
         "stiffness_scale": "the whole trimmed operating point; modal stiffness scaled",
         "slosh_damping_scale": "the whole trimmed operating point; slosh damping ratios scaled"}


def _holds(model: CoupledModel, parameter: str) -> str:
    holds = HOLDS[parameter]
    if not model.vehicle.flight.atmosphere and parameter in ("speed", "dynamic_pressure"):
        holds += "; no atmosphere: the roots do not depend on the speed"
    return holds


def _frozen_condition(model: CoupledModel, parameter: str, time, op):
    """The operating point a sweep holds (given, or trimmed at ``time``, default max q) and its time."""
    if op is None:
        time = model.trajectory.time_of_max_q if time is None else float(time)
        return operating_point(model, time), time
    if parameter in ("time", "fill"):
        raise VehicleError("op", f"an operating point with parameter {parameter!r}",
                           "a sweep that holds the condition (speed, dynamic_pressure, stiffness_scale, "
                           "slosh_damping_scale)")
    return op, op.time


def _nominal_value(model: CoupledModel, parameter: str, op, time: float) -> float:
    """The parameter's value at the nominal vehicle (the fill looked up only for a fill sweep: a vehicle without
    tanks has none)."""
    if parameter == "speed":
        return op.conditions["airspeed"]
    if parameter == "dynamic_pressure":
        return op.conditions["dynamic_pressure"]
    if parameter == "time":
        return time
    return fill_at(model, time) if parameter == "fill" else 1.0


class _SweepPoints:
    """The linearisation points of a sweep: their state matrices and their labels.

    The points are linearised by the lean linearisation (:func:`rocketflex.analysis.linearize.linearize_points`;
    docs/performance.md): the grid in bulk (one mapped Jacobian evaluation per chunk of points, the inputs the
    points share passed once), the root finder's extra points one at a time. Where the swept parameter cannot
    change the mass matrix (detected from its structure, :func:`rocketflex.analysis.linearize.mass_depends_on`:
    speed, dynamic pressure, stiffness and slosh damping scales on the default vehicle, not time or fill) it is
    evaluated and factorised once and the reference accelerations need the residual only."""

    OUTPUTS = ("alpha", "beta", "att_err.", "omega_b.")

    def __init__(self, model: CoupledModel, parameter: str, op, time: float, gains):
        self.model, self.parameter, self.op, self.time, self.gains = model, parameter, op, time, gains
        self.out_idx = _indices(model, self.OUTPUTS)
        self.ev = lean_evaluators(model, self.out_idx)
        self.names = state_labels(model)
        self.state_names = self.names + (_hold_states() if gains else ())
        self.rho = None
        if parameter == "dynamic_pressure":
            q, v = _output(model, op, "dynamic_pressure"), max(_output(model, op, "airspeed"), 1e-9)
            self.rho = max(q / v**2 * 2, 1e-12)
        self.K_index = _param_slice(model, "K")
        self.zeta_idx = [_param_slice(model, name) for name in lay.slosh_damping_parameters(model.packer.names)]
        self.airspeed: dict[float, float] = {}          # airspeed of each point solved (for the labels)
        self.grid_A: dict[float, np.ndarray] = {}
        self.vacuum = not model.vehicle.flight.atmosphere
        # vacuum: v_b drives no other state (module docstring), but its eigenvector entries grow with the speed
        # and would dominate the tracking (it then swaps the two branches of a coalesced flutter pair) and the
        # labels; the sweep measures v_b in units of 1/sqrt(eps) instead, the similarity D A D^-1 (the same
        # roots), so that v_b carries a share of eps of an eigenvector and names a mode only where every other
        # entry is round-off (a velocity drift)
        self.w = np.ones(len(self.state_names))
        self.w[lay.pick(map(lay.state_record, self.state_names), quantity="v_b")] = np.sqrt(np.finfo(float).eps)
        nc = len(model.layout.coords)
        self.v_index = np.arange(nc, nc + 3)
        if parameter in ("speed", "dynamic_pressure"):
            wind = op.x[nc:nc + 3] - reference_state(model, time, op.conditions["airspeed"])[nc:nc + 3]
            v_air = op.x[nc:nc + 3] - wind
            self.wind, self.v_dir = wind, v_air / np.linalg.norm(v_air)
        #: the mass matrix of the held condition, shared by every point, where the parameter cannot change it
        self.mass = None
        if self.holds_mass():
            self.mass = np.asarray(self.ev.mass(time, op.x, op.u, op.p)[0].full())

    def varied(self) -> dict:
        """What the parameter changes between points: time (bool) and entries of x, u and p
        (:func:`mass_depends_on`'s arguments); None where each point is another operating point (re-trimmed)."""
        if self.parameter in ("speed", "dynamic_pressure"):
            return {"x": self.v_index}
        if self.parameter == "stiffness_scale":
            return {"p": np.arange(self.K_index.start, self.K_index.stop)}
        if self.parameter == "slosh_damping_scale":
            return {"p": np.concatenate([np.arange(sl.start, sl.stop) for sl in self.zeta_idx] or [[]])}
        return None

    def holds_mass(self) -> bool:
        """Whether the mass matrix is the same at every point (detected from its structure, never assumed)."""
        varied = self.varied()
        return varied is not None and not mass_depends_on(self.model, **varied)

    def point(self, value: float):
        """(t, x, u, p, a) of the linearisation point of one parameter value; ``a`` None where the point's
        accelerations are those of the held condition's data (solved in bulk by the lean linearisation)."""
        model, op, parameter = self.model, self.op, self.parameter
        t, x, u, p = self.time, op.x, op.u, op.p
        self.airspeed[value] = float(op.conditions["airspeed"])
        if parameter in ("speed", "dynamic_pressure"):
            speed = value if parameter == "speed" else np.sqrt(2 * max(value, 0.0) / self.rho)
            x = op.x.copy()
            x[self.v_index] = self.wind + max(speed, 1e-3) * self.v_dir
            self.airspeed[value] = float(max(speed, 1e-3))
        elif parameter in ("time", "fill"):
            o = operating_point(model, value if parameter == "time" else time_of_fill(model, value))
            self.airspeed[value] = float(o.conditions["airspeed"])
            return o.time, o.x, o.u, o.p, o.a
        elif parameter == "stiffness_scale":
            p = p.copy()
            p[self.K_index] *= value
        else:
            p = p.copy()
            for sl in self.zeta_idx:
                p[sl] *= value
        return t, x, u, p, None

    def linearise(self, values, progress: bool | None = False) -> list[np.ndarray]:
        """The state matrices of the parameter values (one bulk lean linearisation)."""
        what = "re-trimmed points" if self.parameter in ("time", "fill") else "points"
        desc = f"{_label(self.parameter).split(' [')[0]} sweep: {what}"
        pts = [self.point(float(v)) for v in progress_.bar(values, desc=desc, unit="point", progress=progress)]
        if not pts:
            return []
        n = len(pts)

        def stacked(i, shared):                 # one value for all points, or one column per point
            return shared if all(pt[i] is shared for pt in pts) else np.stack([pt[i] for pt in pts], axis=-1)

        op = self.op
        t = stacked(0, self.time) if all(pt[0] == self.time for pt in pts) else np.array([pt[0] for pt in pts])
        x, u, p = stacked(1, op.x), stacked(2, op.u), stacked(3, op.p)
        if pts[0][4] is not None:               # re-trimmed points: their own accelerations and mass matrices
            a = np.stack([pt[4] for pt in pts], axis=1)
            res = linearize_points(self.ev, t, x, u, p, a=a)
        else:                                   # the accelerations at the held condition's data
            res = linearize_points(self.ev, t, x, u, p, p_acc=op.p if p is not op.p else None, mass=self.mass)
        A, B, C, D = res[:4]
        return [self.to_A(pts[k][0], (A[k], B[k], C[k], D[k])) for k in range(n)]

    def to_A(self, t: float, abcd) -> np.ndarray:
        A, B, C, D = abcd
        if self.gains is None:
            return A
        lm = LinearModel(A, B, C, D, self.names, self.model.layout.inputs.names, self.OUTPUTS, t)
        return closed_loop(_full_outputs(lm, self.model, None), self.model, self.gains).A

    def solve_grid(self, values, progress: bool | None = None) -> None:
        """Every grid point's state matrix, in bulk (the points, re-trimmed for time and fill, with a bar)."""
        for v, A in zip(values, self.linearise(values, progress), strict=True):
            self.grid_A[float(v)] = A

    def A_of(self, value: float) -> np.ndarray:
        if float(value) in self.grid_A:
            A = self.grid_A[float(value)]
        else:
            A = self.linearise([float(value)])[0]
        return self.w[:, None] * A / self.w[None, :] if self.vacuum else A

    def labeller(self, value: float, lam: np.ndarray, vec: np.ndarray) -> list[str]:
        # in vacuum the eigenvectors are already in the scaled coordinates (speed 1: no further v_b scaling); the
        # modal coordinates are labelled by the mode they stand for at the point's time of flight
        parameter = self.parameter
        t = float(value) if parameter == "time" else time_of_fill(self.model, value) if parameter == "fill" \
            else self.time
        speed = 1.0 if self.vacuum else self.airspeed.get(float(value), self.op.conditions["airspeed"])
        return label_modes(lam, vec, self.state_names, speed, mode_labels=mode_labels_at(self.model, t))


def _largest_core_tank(model) -> int:
    tanks = model.vehicle.tanks
    core = [i for i, t in enumerate(tanks) if t.body == "core"] or list(range(len(tanks)))
    if not core:
        raise ArgumentError("parameter", "fill", "a vehicle with tanks (a fill sweep follows the largest core tank)")
    return max(core, key=lambda i: tanks[i].capacity)


def fill_at(model, t: float) -> float:
    """Fill fraction of the largest core tank at time t on the nominal burn."""
    from rocketflex.vehicle.mass import PropellantTimeline

    i = _largest_core_tank(model)
    return float(PropellantTimeline(model.vehicle).tank_masses(t)[i] / model.vehicle.tanks[i].capacity)


def time_of_fill(model, fill: float) -> float:
    """The time of flight at which the largest core tank has fill fraction ``fill`` (nominal draining)."""
    from rocketflex.vehicle.mass import PropellantTimeline

    i = _largest_core_tank(model)
    tl = PropellantTimeline(model.vehicle)
    t_end = float(model.trajectory.times[-1])
    times = np.linspace(0.0, t_end, 2001)
    fills = tl.tank_masses(times)[:, i] / model.vehicle.tanks[i].capacity
    if not fills.min() - 1e-12 <= fill <= fills.max() + 1e-12:
        raise ArgumentError("values", fill,
                            f"a fill fraction reached in flight, [{fills.min():.4g}, {fills.max():.4g}]")
    return float(np.interp(fill, fills[::-1], times[::-1]))


def _full_outputs(lm: LinearModel, model, fn) -> LinearModel:
    out_names = tuple(model.output_names[i] for i in _indices(model, ("alpha", "beta", "att_err.", "omega_b.")))
    return LinearModel(lm.A, lm.B, lm.C, lm.D, lm.states, lm.inputs, out_names, lm.time)


def _label(parameter: str) -> str:
    return {"speed": "speed [m/s]", "dynamic_pressure": "dynamic pressure [Pa]", "time": "time of flight [s]",
            "fill": "fill fraction of the largest core tank [-]",
            "stiffness_scale": "stiffness scale [-]", "slosh_damping_scale": "slosh damping scale [-]"}[parameter]


def _indices(model, outputs):
    from rocketflex.analysis.linearize import select_outputs

    return select_outputs(model, outputs)


def _output(model, op, name: str) -> float:
    return float(op.conditions[name])


def _param_slice(model, name: str) -> slice:
    k = model.packer.names.index(name)
    off = model.packer.offsets[k]
    r, c = model.packer.shapes[k]
    return slice(off, off + r * c)
