r"""The coupled rigid-elastic-slosh model of a vehicle: its data, its CasADi Functions and the builder.

:func:`build_model` computes the modal time slices and their data (module data.py), lays out the signals
(module layout.py) and derives the equations of motion (module assemble.py, from the contributions in the
package ``contributions``) as the Functions of a frozen :class:`CoupledModel`. The nominal trajectory (pitch
program, axial acceleration, initial states) is an argument of the physics (:func:`coupled_model`);
:func:`build_model` defaults it to ``rocketflex.guidance.trajectory.nominal_trajectory``, the one place the plant meets
the guidance.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from rocketflex import progress
from rocketflex.aero.strips import AeroStrips, aero_strips
from rocketflex.casadi_tools import function, time_interpolant
from rocketflex.eom.assemble import model_functions
from rocketflex.eom.context import Context, ModelOptions, ReferenceTrajectory
from rocketflex.eom.contributions.actuators import mixing  # noqa: F401  (public here: the analyses' gimbal mixing)
from rocketflex.eom.data import SliceData, slice_arrays
from rocketflex.eom.layout import Layout, current_mode_labels, eta_name
from rocketflex.eom.pack import Packer
from rocketflex.eom.residualize import residualise, residualised_modes, wrap
from rocketflex.errors import ArgumentError, VehicleError
from rocketflex.interp import interp_rows
from rocketflex.runtime import model_memory_estimate, require_memory
from rocketflex.structure.build import mode_counts, slice_times, tracked_slices
from rocketflex.vehicle.mass import MassModel
from rocketflex.vehicle.schema import Vehicle

if TYPE_CHECKING:
    from rocketflex.guidance.trajectory import NominalTrajectory

VARIANTS = {
    "rigid": (False, False),
    "rigid-elastic": (True, False),
    "rigid-slosh": (False, True),
    "rigid-elastic-slosh": (True, True),
}
DATA_FIELDS = ("vehicle", "variant", "layout", "times", "slices", "packer", "strips", "trajectory", "s_ref",
               "output_stations", "options")


@dataclass(frozen=True, eq=False)
class CoupledModel:
    """The vehicle's equations of motion as named CasADi Functions (see the module docstring).

    Functions (each ``*_p`` variant takes the vehicle data vector p as a last input, the others evaluate
    p = ``params(t)``, or the frozen slice of the reference model, inside)::

        residual(t, x, a, u) -> R           the residual M(x) a - f(x, u, t) (x = coordinates and speeds)
        xdot(t, x, a, u) -> xdot            the kinematics: coordinate rates from speeds, speed rates = a
        outputs(t, x, a, u) -> y            every output signal (names in ``output_names``, units in
                                            ``output_units``)
        energy(t, x, u) -> (T, V, H_L, P_L) diagnostics: kinetic, potential energy, angular and linear momentum
        params(t) -> p                      the vehicle data, linear in time between the modal slices
        mass_matrix(t, x, u, p) -> (M, f)   R = M a - f (derived on first use)

    Models are immutable (:func:`rebuild` gives one with changed data and its Functions derived again) and
    picklable; caches of derived Functions belong to the analyses that use them. Built by
    :func:`build_model`; times in s, SI units throughout (signal units in ``output_units``).

    Attributes
    ----------
    vehicle : Vehicle
        The vehicle modelled.
    variant : str
        ``"rigid"``, ``"rigid-elastic"``, ``"rigid-slosh"`` or ``"rigid-elastic-slosh"``.
    layout : Layout
        Names and order of the coordinates, speeds, states ``x``, inputs ``u`` (module layout.py).
    times : ndarray
        Times of the modal slices [s] (with the slices inserted where modes veer).
    slices : tuple of SliceData
        The vehicle data at each slice time (masses, modes, tanks, aero strips).
    packer : Packer
        Layout of the vehicle data vector ``p``.
    strips : AeroStrips
        Aerodynamic strips along the body.
    trajectory : ReferenceTrajectory
        The reference ascent (a :class:`rocketflex.guidance.trajectory.NominalTrajectory` by default).
    s_ref : float
        Reference station of the body frame [m] (``x_b = s_ref - s``).
    output_stations : ndarray
        Stations of the displacement and load outputs [m].
    options : ModelOptions
        Slosh axial acceleration override, reference-model switch and slice, slosh analog kinds.
    residual, residual_p : casadi.Function
        ``(t, x, a, u[, p]) -> R``, the residual ``M(x) a - f(x, u, t)``.
    xdot, xdot_p : casadi.Function
        ``(t, x, a, u[, p]) -> xdot``, the kinematics.
    outputs, outputs_p : casadi.Function
        ``(t, x, a, u[, p]) -> y``, every output signal.
    energy, energy_p : casadi.Function
        ``(t, x, u[, p]) -> (T, V, H_L, P_L)``: kinetic and potential energy [J], angular [kg m^2/s] and
        linear [kg m/s] momentum in the launch frame.
    params : casadi.Function
        ``t -> p``, the vehicle data vector, linear in time between the slices.
    output_names : tuple of str
        Name of each output signal, in ``y`` order.
    output_units : tuple of str
        Unit of each output signal.
    """

    vehicle: Vehicle
    variant: str
    layout: Layout
    times: np.ndarray
    slices: tuple[SliceData, ...]
    packer: Packer
    strips: AeroStrips
    trajectory: ReferenceTrajectory      # the nominal ascent (rocketflex.guidance.trajectory.NominalTrajectory)
    s_ref: float
    output_stations: np.ndarray
    options: ModelOptions
    residual: ca.Function
    residual_p: ca.Function
    xdot: ca.Function
    xdot_p: ca.Function
    outputs: ca.Function
    outputs_p: ca.Function
    energy: ca.Function
    energy_p: ca.Function
    params: ca.Function
    output_names: tuple[str, ...]
    output_units: tuple[str, ...]

    @property
    def n_x(self) -> int:
        """Number of states ``x`` (coordinates and speeds)."""
        return len(self.layout.states)

    @property
    def n_a(self) -> int:
        """Number of speeds, the size of the accelerations ``a``."""
        return len(self.layout.speeds)

    @property
    def n_u(self) -> int:
        """Number of inputs ``u``."""
        return len(self.layout.inputs)

    def parameters_at(self, t: float) -> np.ndarray:
        """The vehicle data vector p(t) (frozen at the reference slice for the reference model).

        Parameters
        ----------
        t : float
            Time of flight [s].

        Returns
        -------
        ndarray
            ``p`` (layout: :attr:`packer`), SI units.
        """
        if self.options.reference:
            return self.packer.pack(self.slices[self.options.slice_index].arrays)
        return np.array(self.params(t)).ravel()

    def output_subset(self, indices) -> ca.Function:
        """An SX Function (t, x, a, u, p) -> y of the outputs at ``indices`` only (pruned: cheap).

        Parameters
        ----------
        indices : sequence of int
            Positions in :attr:`output_names` of the outputs wanted, in the order wanted.

        Returns
        -------
        casadi.Function
            ``outputs_subset(t, x, a, u, p) -> y``, the selected outputs (units: :attr:`output_units`).
        """
        f = self.outputs_p
        args = [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
        y = f.call(args)[0]
        out = ca.vertcat(*[y[i] for i in indices]) if len(indices) else ca.SX(0, 1)
        return function("outputs_subset", dict(zip(f.name_in(), args, strict=True)), {"y": out})

    @cached_property
    def mass_matrix(self) -> ca.Function:
        """``mass_matrix(t, x, u, p) -> (M, f)`` with ``R = M a - f``, exactly (``R`` is linear in ``a``).

        M = dR/da in reverse mode (one adjoint sweep per row) and common subexpressions eliminated: 97,408
        instructions on the default vehicle instead of 622,773 for ``casadi.jacobian`` (which differentiates
        forward here), 2.3x faster in the VM, the same values to round-off (docs/performance.md). Reverse mode
        also keeps M's structural dependencies to what M depends on: the coordinates and the data, not the
        speeds, inputs or altitude (forward mode carries the speeds and the air data into M as multiplied-out
        zeros), so that a sweep can see from M's sparsity that its parameter cannot change M
        (:func:`rocketflex.analysis.linearize.mass_depends_on`).
        """
        t, x, a, u = (ca.SX.sym(n, k) for n, k in (("t", 1), ("x", self.n_x), ("a", self.n_a), ("u", self.n_u)))
        p = ca.SX.sym("p", self.packer.size)
        r = self.residual_p(t, x, a, u, p)
        zero = ca.DM.zeros(self.n_a)          # R is linear in a: M = dR/da and f = -R(a = 0), exactly
        dr_da = ca.jtimes(r, a, ca.SX.eye(self.n_a), True).T          # row i: the adjoint of R_i
        return function("mass_matrix", {"t": t, "x": x, "u": u, "p": p},
                        {"M": ca.substitute(dr_da, a, zero), "f": -ca.substitute(r, a, zero)}, cse=True)

    def accelerations(self, t: float, x: np.ndarray, u: np.ndarray | None = None) -> np.ndarray:
        """Solve M(x) a = f(x, u, t) numerically.

        Parameters
        ----------
        t : float
            Time of flight [s].
        x : ndarray
            State (coordinates and speeds, :attr:`layout` order).
        u : ndarray, optional
            Inputs; default zero.

        Returns
        -------
        ndarray
            Accelerations ``a`` (time derivatives of the speeds; m/s^2, rad/s^2, modal units per s^2).
        """
        u = np.zeros(self.n_u) if u is None else u
        out = self.mass_matrix(t, x, u, self.parameters_at(t))
        return np.linalg.solve(np.array(out[0]), np.array(out[1]).ravel())

    def initial_state(self, t: float = 0.0) -> np.ndarray:
        """State on the nominal trajectory at time t: attitude and velocity from it, no elastic/slosh motion.

        Parameters
        ----------
        t : float
            Time of flight [s].

        Returns
        -------
        ndarray
            ``x`` (:attr:`layout` order): attitude quaternion, position [m] and body velocity [m/s] and pitch
            rate [rad/s] of the reference trajectory; elastic and slosh coordinates and speeds zero.
        """
        L = self.layout
        nc = len(L.coords)
        x = np.zeros(self.n_x)
        nom = self.trajectory.at(t)
        theta = nom["pitch"]
        x[L.sl("q")] = [np.cos(theta / 2), 0.0, 0.0, np.sin(theta / 2)]
        x[L.sl("r_L")] = [nom["altitude"] - self.vehicle.flight.launch_altitude, nom["downrange"], 0.0]
        vl = interp_rows(t, self.trajectory.times, self.trajectory.velocity)
        c, s = np.cos(theta), np.sin(theta)
        v, om = (slice(nc + g.start, nc + g.stop) for g in (L.sl("v_b"), L.sl("omega_b")))
        x[v] = [c * vl[0] + s * vl[1], -s * vl[0] + c * vl[1], 0.0]
        x[om] = [0.0, 0.0, self.trajectory.pitch_rate(t)]        # pitch rate about z_b
        return x


@progress.timed(lambda vehicle, variant="rigid-elastic-slosh", **k: f"build the {variant} model of {vehicle.name}")
def build_model(vehicle: Vehicle, variant: str = "rigid-elastic-slosh", *, n_modes: dict[str, int] | None = None,
                times=None, n_slices: int = 16, output_stations=None, slosh_axial_accel: float | None = None,
                reference: bool = False, slice_index: int = 0, trajectory: NominalTrajectory | None = None,
                residualize_above_hz: float | None = None) -> CoupledModel:
    """Build the coupled model of ``vehicle`` for a variant along ``trajectory``.

    Variants: ``rigid``, ``rigid-elastic``, ``rigid-slosh``, ``rigid-elastic-slosh``. The trajectory is by
    default the vehicle's nominal trajectory (``rocketflex.guidance.trajectory.nominal_trajectory``, computed
    here only).

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle.
    variant : str
        Which dynamics the model has (above).
    n_modes : dict of str to int, optional
        Elastic modes per family (default ``DEFAULT_MODES``); ignored by the rigid variants.
    times : array_like, optional
        Modal time slices [s] (default: ``n_slices`` over the burn plus each cutoff).
    n_slices : int
        Number of evenly spread slices when ``times`` is not given.
    output_stations : array_like, optional
        Stations [m] of the displacement and load outputs (default: 26 along the body).
    slosh_axial_accel : float, optional
        A fixed apparent axial acceleration [m/s^2] for the slosh stiffness (the conservative validation
        configuration); default: the rigid specific force from the applied loads.
    reference : bool
        Build the reference particle-sum model at ``times[slice_index]`` instead of the production model
        from inertia invariants (tests only: cost grows with the number of beam nodes).
    slice_index : int
        The slice of the reference model.
    trajectory : NominalTrajectory, optional
        The reference ascent (pitch program, axial acceleration, initial states).
    residualize_above_hz : float, optional
        Modal truncation with static correction: the elastic modes whose frequency is above this [Hz] at every
        slice are residualised (no states: their static deflection under the loads of the retained motion feeds
        the aerodynamics, loads and sensors; outputs ``eta.<mode>``; docs/structure.md, "Residualised modes").
        Default None: every mode is a state.

    Returns
    -------
    CoupledModel
        The equations of motion as named CasADi Functions (SI units).

    Raises
    ------
    VehicleError
        For an unknown ``variant``.
    ArgumentError
        For a ``residualize_above_hz`` that is not a positive number.
    """
    if variant not in VARIANTS:
        raise VehicleError("variant", variant, "one of " + ", ".join(VARIANTS))
    if residualize_above_hz is not None and not (np.isfinite(residualize_above_hz) and residualize_above_hz > 0):
        raise ArgumentError("residualize_above_hz", residualize_above_hz, "a positive frequency [Hz]")
    mm = MassModel(vehicle)
    if trajectory is None:
        from rocketflex.guidance.trajectory import nominal_trajectory

        trajectory = nominal_trajectory(vehicle, mass_model=mm)
    return coupled_model(vehicle, variant, trajectory, n_modes=n_modes, times=times, n_slices=n_slices,
                         output_stations=output_stations, slosh_axial_accel=slosh_axial_accel, reference=reference,
                         slice_index=slice_index, mass_model=mm, residualize_above_hz=residualize_above_hz)


def coupled_model(vehicle: Vehicle, variant: str, trajectory: ReferenceTrajectory, *,
                  n_modes: dict[str, int] | None = None, times=None, n_slices: int = 16, output_stations=None,
                  slosh_axial_accel: float | None = None, reference: bool = False, slice_index: int = 0,
                  mass_model: MassModel | None = None, residualize_above_hz: float | None = None) -> CoupledModel:
    """The coupled model of ``vehicle`` for a variant along a reference trajectory (its pitch program gives the
    attitude-error outputs, its axial acceleration the modal slices, its state ``initial_state``).

    Parameters
    ----------
    n_modes : modes per family (default ``DEFAULT_MODES``); ignored by the rigid variants.
    times : modal time slices [s] (default: ``n_slices`` over the burn plus each cutoff).
    output_stations : stations [m] of the displacement and load outputs (default: 26 along the body).
    slosh_axial_accel : if given, a fixed apparent axial acceleration [m/s^2] for the slosh stiffness (the
        conservative validation configuration); default: the rigid specific force from the applied loads.
    reference : build the reference particle-sum model at ``times[slice_index]`` instead of the production
        model from inertia invariants (tests only: cost grows with the number of beam nodes).
    residualize_above_hz : modal truncation with static correction above this frequency [Hz] (:func:`build_model`).
    """
    if variant not in VARIANTS:
        raise VehicleError("variant", variant, "one of " + ", ".join(VARIANTS))
    elastic, slosh = VARIANTS[variant]
    mm = MassModel(vehicle) if mass_model is None else mass_model
    times = slice_times(vehicle, n_slices) if times is None else np.atleast_1d(np.asarray(times, dtype=float))
    counts = mode_counts(vehicle, n_modes)
    if not elastic:
        counts = {k: 0 for k in counts}
    n_elastic = sum(counts.values())
    require_memory(model_memory_estimate(n_elastic), f"the coupled model with {n_elastic} elastic modes")
    strips = aero_strips(vehicle)
    out_st = np.linspace(0.0, vehicle.length, 26) if output_stations is None else np.asarray(output_stations, float)
    modal, beams, tanks_t = tracked_slices(vehicle, times, counts, slosh, mm,
                                           lambda t: np.interp(t, trajectory.times, trajectory.axial_accel))
    times = modal.times
    bases = list(modal.bases)
    slices = tuple(slice_arrays(vehicle, b, basis, tk, strips, slosh, out_st, float(t))
                   for t, b, basis, tk in zip(times, beams, bases, tanks_t, strict=True))
    modes = tuple(f"{m.family}.{m.index}" for m in bases[0].modes)
    slosh_names = tuple(f"{ts.name}.{k + 1}" for ts in tanks_t[0] for k in range(len(ts.model.slosh_masses))) \
        if slosh else ()
    gimbals = tuple(e.name for e in vehicle.engines if e.gimballed)
    data = {"vehicle": vehicle, "variant": variant, "layout": Layout(modes, slosh_names, gimbals), "times": times,
            "slices": slices, "packer": Packer.from_arrays(slices[0].arrays), "strips": strips,
            "trajectory": trajectory, "s_ref": beams[0].s_ref, "output_stations": out_st,
            "options": ModelOptions(slosh_axial_accel, reference, slice_index,
                                    {ts.name: ts.model.kind for ts in tanks_t[0]},
                                    tuple(current_mode_labels(b.modes) for b in bases), residualize_above_hz)}
    full = CoupledModel(**data, **_derive(data))
    residual = residualised_modes(full, residualize_above_hz) if residualize_above_hz is not None else ()
    if not residual:
        return full
    opts, keep = data["options"], [j for j, m in enumerate(modes) if m not in residual]
    data["options"] = dataclasses.replace(opts, residual_modes=residual, full_modes=modes,
                                          mode_labels=tuple(tuple(lb[j] for j in keep) for lb in opts.mode_labels))
    data["layout"] = Layout(tuple(modes[j] for j in keep), slosh_names, gimbals)
    return CoupledModel(**data, **_derive(data))


def rebuild(model: CoupledModel, **changes) -> CoupledModel:
    """The model with some of its data replaced (e.g. ``strips``) and its Functions derived again from them."""
    data = {k: getattr(model, k) for k in DATA_FIELDS} | changes
    return CoupledModel(**data, **_derive(data))


def _derive(data: dict) -> dict:
    """The Functions, output names and units of the model data ``data`` (the fields of :class:`CoupledModel`)."""
    opts: ModelOptions = data["options"]
    slices = data["slices"]
    packer = data["packer"]
    params = time_interpolant("params", data["times"], np.array([packer.pack(s.arrays) for s in slices]))
    frozen = slices[opts.slice_index] if opts.reference else None
    layout = data["layout"]
    if opts.residual_modes:          # the full model's equations, then the residualised modes made static
        layout = Layout(opts.full_modes, layout.slosh, layout.gimbals)
    ctx = Context(data["vehicle"], layout, packer, data["strips"], opts, data["trajectory"], data["s_ref"],
                  data["output_stations"], particles=frozen.particles if frozen else None)
    fns = model_functions(ctx, params, packer.pack(frozen.arrays) if frozen else None)
    if not opts.residual_modes:
        return fns
    sx, _ = residualise({k: fns[k] for k in ("residual_p", "xdot_p", "outputs_p", "energy_p")}, layout,
                        opts.residual_modes)
    return fns | wrap(sx, params, packer.pack(frozen.arrays) if frozen else None) | {
        "output_names": fns["output_names"] + tuple(eta_name(m) for m in opts.residual_modes),
        "output_units": fns["output_units"] + ("m",) * len(opts.residual_modes)}
