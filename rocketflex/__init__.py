"""rocketflex: coupled rigid-body, elastic and propellant-slosh dynamics of liquid rockets on CasADi.

The pipeline's verbs and nouns (``import rocketflex as rf``)::

    vehicle = rf.load_vehicle(path_or_builtin)      # Vehicle (frozen, validated dataclasses)
    rf.MassModel(vehicle).at(t)                     # mass properties at a time of flight
    rf.mass_table(vehicle)                          # MassTable over the burn (to_dict, to_dataframe)
    rf.modes_at(vehicle, t)                         # ModalBasis (free-free beam modes, all families)
    rf.modes_summary(vehicle, t)                    # ModesSummary per family (to_dict, to_dataframe)
    rf.tank_states(vehicle, t, a_x)                 # slosh analog of every tank (TankState)
    rf.slosh_summary(vehicle, t)                    # SloshSummary on the nominal ascent (to_dict, to_dataframe)
    rf.nominal_trajectory(vehicle)                  # point-mass nominal ascent
    model = rf.build_model(vehicle, variant)        # CoupledModel: CasADi equations of motion
    hold = rf.attitude_hold(model)                  # AttitudeHold: controller(t), closed_loop(lm), law
    rf.simulate(model, t_final, feedback=hold)
    lm = rf.linearize(model, t)                     # exact LinearModel at a trimmed operating_point
    rf.sweep(model, "speed", speeds, time=t)        # tracked eigenvalues, flutter/divergence boundaries
    rf.loop_margins(lm, rf.attitude_hold(model))    # attitude-loop margins with flex and slosh
    rf.classical_design(model, ...), rf.lqr_design(lm, Q, R), rf.pitch_manoeuvre(model, dtheta, T)
    rf.monte_carlo(vehicle, n, seed=..., executor=...)   # dispersions on any concurrent.futures Executor
    rf.dispersed_flights(vehicle, n, seed=..., out=...)  # dispersed nonlinear flights through dispersed winds
    rf.run_study(name, vehicle, out), rf.build_report(vehicle, out)
"""

from importlib import import_module
from importlib.metadata import PackageNotFoundError, version

from rocketflex.errors import AnalysisError, ArgumentError, RocketflexError, VehicleError
from rocketflex.vehicle.io import load_vehicle, save_vehicle
from rocketflex.vehicle.mass import MassModel
from rocketflex.vehicle.schema import Vehicle

#: lazily imported names (``import rocketflex`` stays fast): name -> module
_LAZY = {
    "modes_at": "rocketflex.structure.build", "modal_slices": "rocketflex.structure.build",
    "tank_states": "rocketflex.slosh.tanks", "nominal_trajectory": "rocketflex.guidance.trajectory",
    "mass_table": "rocketflex.vehicle.mass", "MassTable": "rocketflex.vehicle.mass",
    "modes_summary": "rocketflex.structure.build", "ModesSummary": "rocketflex.structure.build",
    "slosh_summary": "rocketflex.slosh.tanks", "SloshSummary": "rocketflex.slosh.tanks",
    "TankState": "rocketflex.slosh.tanks",
    "build_model": "rocketflex.eom.model", "simulate": "rocketflex.analysis.simulate",
    "attitude_hold": "rocketflex.design.hold", "AttitudeHold": "rocketflex.design.hold",
    "operating_point": "rocketflex.analysis.linearize",
    "linearize": "rocketflex.analysis.linearize", "sweep": "rocketflex.analysis.stability",
    "eigenmodes": "rocketflex.analysis.stability", "flutter4_speed": "rocketflex.models.flutter4",
    "loop_margins": "rocketflex.design.margins", "classical_design": "rocketflex.design.classical",
    "reference_design": "rocketflex.design.classical", "Filter": "rocketflex.design.filters",
    "mode_frequency_schedule": "rocketflex.design.classical", "lqr_design": "rocketflex.design.lqr",
    "state_weights": "rocketflex.design.lqr", "pitch_plane_states": "rocketflex.design.lqr",
    "control_name": "rocketflex.analysis.linearize",
    "pitch_manoeuvre": "rocketflex.design.optimal", "duration_sweep": "rocketflex.design.optimal",
    "monte_carlo": "rocketflex.analysis.dispersion", "Dispersion": "rocketflex.analysis.dispersion",
    "dispersed_flights": "rocketflex.analysis.flights", "FlightDispersion": "rocketflex.analysis.flights",
    "WindDispersion": "rocketflex.aero.wind_dispersion", "read_wind_profile": "rocketflex.aero.wind_dispersion",
    "executor": "rocketflex.analysis.parallel", "run_study": "rocketflex.studies", "build_report": "rocketflex.report",
    "loads_envelope": "rocketflex.analysis.loads", "LoadsEnvelope": "rocketflex.analysis.loads",
}

try:
    __version__ = version("rocketflex")
except PackageNotFoundError:          # a source tree on sys.path without an install
    __version__ = "0+unknown"

__all__ = ["AnalysisError", "ArgumentError", "RocketflexError", "VehicleError", "Vehicle", "load_vehicle",
           "save_vehicle", "MassModel", *_LAZY]


def __dir__():
    """The eager and the lazily imported public names (``dir(rocketflex)``)."""
    return sorted(set(globals()) | set(_LAZY))


def __getattr__(name):
    if name in _LAZY:
        return getattr(import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'rocketflex' has no attribute {name!r}")
