"""Reproducible studies: each is ``studies/<name>/study.py`` (beside the package, at the repo root) with a
``run(vehicle, out, quick) -> dict`` that writes its PNGs and ``summary.json`` into ``out`` and returns the summary.
The ``studies/`` folder is installed inside the package as ``rocketflex.study_modules`` (``pyproject.toml``), so
a plain ``pip install .`` runs them; study ``NAME`` is the module ``rocketflex.study_modules.NAME.study``.

``rocketflex study NAME [VEHICLE] [--out DIR] [--quick]`` runs one; ``rocketflex study --list`` lists them. The
command is added to the CLI by :func:`add_study_command`.
"""

from __future__ import annotations

import json
from importlib import import_module
from pathlib import Path

from rocketflex.errors import RocketflexError, VehicleError

#: the folder of the study packages (the repository's studies/, or its installed copy)
STUDIES_DIR = Path(import_module("rocketflex.study_modules").__file__).resolve().parent

#: name -> (module path relative to the repo root, one-line description)
STUDIES = {
    "rigid_vs_coupled": ("studies/rigid_vs_coupled/study.py",
                         "rigid vs rigid-elastic-slosh on one flight: alpha, loads, rates, aero damping (seed 5-8)"),
    "aeroelasticity": ("studies/aeroelasticity/study.py",
                       "mode shapes, generalized coordinates and elastic aero loads of the flight (seed Figs. 9-12)"),
    "coupling": ("studies/coupling/study.py",
                 "bending with/without slosh, slosh generalized forces against the elastic terms (seed Figs. 16-18)"),
    "sloshing": ("studies/sloshing/study.py",
                 "slosh displacement, force and moment vs aero force, measured vs analog frequency (seed 13-15)"),
    "variants": ("studies/variants/study.py",
                 "the four model variants on the same flight: alpha, bending, slosh, first modal frequencies"),
    "flutter_with_slosh": ("studies/flutter_with_slosh/study.py",
                           "flutter4 reduced model with and without slosh: synthetic case and the vehicle"),
    "flutter_boundary": ("studies/flutter_boundary/study.py",
                         "full-model (rigid-elastic) V-g/V-f and elastic stability against fill and time"),
    "gust_response": ("studies/gust_response/study.py",
                      "closed-loop flight through the shear and 1-cosine gust: do bending and slosh decay?"),
    "control_design": ("studies/control_design/study.py",
                       "classical attitude design: margins against time, Nichols/Bode at max q, LQR, nonlinear gust "
                       "check"),
    "monte_carlo": ("studies/monte_carlo/study.py",
                    "Monte Carlo dispersions at max q: histograms of loop margins and closed-loop elastic damping, "
                    "sample table"),
    "dispersed_flights": ("studies/dispersed_flights/study.py",
                          "dispersed nonlinear flights through max q: envelopes against time and station, "
                          "exceedance probabilities"),
    "optimal_manoeuvre": ("studies/optimal_manoeuvre/study.py",
                          "optimal gimbal program for a pitch manoeuvre: peak slosh and bending moment against "
                          "manoeuvre time"),
}


def _load(name: str):
    if name not in STUDIES:
        raise VehicleError("study", name, "one of " + ", ".join(STUDIES))
    try:
        return import_module(f"rocketflex.study_modules.{name}.study")
    except ModuleNotFoundError as err:
        if err.name is not None and err.name.startswith("rocketflex.study_modules"):
            raise RocketflexError(f"study {name!r}: module {err.name} not installed") from err
        raise


def run_study(name: str, vehicle=None, out=".", quick: bool = False) -> dict:
    """Run study ``name`` on ``vehicle`` (a Vehicle, a file or built-in name, default the built-in vehicle).

    Parameters
    ----------
    name : str
        A key of :data:`STUDIES` (``rocketflex study --list``).
    vehicle : Vehicle, str or Path, optional
        The vehicle, or a vehicle file or built-in name; default the built-in ``"default"``.
    out : str or Path
        Output folder (created if missing) for the PNGs and ``summary.json``.
    quick : bool
        The study's quick mode (coarser, shorter: what the tests run).

    Returns
    -------
    dict
        The study's summary (as written to ``summary.json``; units in the key names), with ``metadata``
        (docs/file-formats.md).

    Raises
    ------
    VehicleError
        For an unknown study name.
    """
    from rocketflex.vehicle.io import load_vehicle

    module = _load(name)
    if vehicle is None or isinstance(vehicle, (str, Path)):
        vehicle = load_vehicle("default" if vehicle is None else str(vehicle))
    out = Path(out)
    from rocketflex import files, progress

    # the folder says INCOMPLETE until the study has written everything (docs/cli.md, "Output folders"); rows/ is
    # the resume store of the dispersed flights (rocketflex.analysis.flights), not an output: a rerun reads it back
    with files.ResultFolder(out, f"rocketflex study {name}", ("summary.json",), keep=("rows",)), \
            progress.step(f"study {name}{' (quick)' if quick else ''}"):
        summary = module.run(vehicle, out, bool(quick))
        return _stamp(out / "summary.json", summary, name, vehicle, bool(quick))


def _stamp(path: Path, summary: dict, name: str, vehicle, quick: bool) -> dict:
    """Add the ``metadata`` key (:mod:`rocketflex.metadata`: format version, rocketflex version, vehicle name and
    hash, study, quick) to the study's summary and to its ``summary.json`` (the file as the study wrote it, the key
    added); the study's own keys are unchanged."""
    from rocketflex import files, metadata

    info = metadata.build("study_summary", vehicle=vehicle, study=name, quick=quick)
    if path.is_file():
        written = json.loads(path.read_text())
        files.write_json(path, metadata.with_metadata(written, info))
    return metadata.with_metadata(summary, info) if isinstance(summary, dict) else summary


def cmd_study(args) -> int:
    if args.list or args.name is None:
        if args.name is None and not args.list:
            raise VehicleError("NAME", None, "a study name (or --list): " + ", ".join(STUDIES))
        if getattr(args, "json", False):
            print(json.dumps({k: d for k, (_, d) in STUDIES.items()}, indent=2))
        else:
            for k, (_, d) in STUDIES.items():
                print(f"  {k:<20} {d}")
        return 0
    out = Path(args.out) if args.out else Path("out") / args.name
    summary = run_study(args.name, args.vehicle, out, args.quick)
    if getattr(args, "json", False):
        print(json.dumps(summary, indent=2, allow_nan=False))
    else:
        print(f"study {args.name} ({'quick' if args.quick else 'full'}): wrote {out / 'summary.json'} and "
              f"{', '.join(sorted(p.name for p in out.glob('*.png')))}")
    return 0


def add_study_command(subparsers):
    """Add ``study NAME [VEHICLE] [--out DIR] [--quick]`` and ``study --list`` to the CLI's subparsers."""
    help_ = "run a reproducible study (PNGs and summary.json); --list lists them"
    sp = subparsers.add_parser("study", help=help_, description=help_)
    sp.add_argument("name", nargs="?", default=None, help="study name (see --list)")
    sp.add_argument("vehicle", nargs="?", default="default",
                    help="vehicle TOML file or built-in name (default: the built-in default vehicle)")
    sp.add_argument("--out", default=None, help="output folder (default out/NAME)")
    sp.add_argument("--quick", action="store_true", help="short windows and few points (a minute or so)")
    sp.add_argument("--list", action="store_true", help="list the studies and exit")
    sp.add_argument("--json", action="store_true", help="print the summary as JSON")
    sp.set_defaults(func=cmd_study)
    return sp


# ------------------------------------------------------------------------------------------------ shared flights
QUICK_HALF_WINDOW = 3.0      # s: quick-mode flights are max q +- this, from the nominal state there
STUDY_DT = 0.01             # s: output step of the study flights (Nyquist 50 Hz, above every modelled mode)

_FLIGHTS: dict = {}


def nominal_flight(vehicle, variant: str, quick: bool, *, dt: float = STUDY_DT):
    """The study flight of one model variant: attitude hold on, through the vehicle's wind, shear and gust.

    quick: a ``2 QUICK_HALF_WINDOW`` s window centred on max q, started from the nominal state there; full: the
    whole burn from lift-off. Returns ``(model, result)``; memoised per process on (vehicle data, variant, quick,
    dt) so that the studies (and the report) that look at the same flight simulate it once. The result is shared:
    treat it as read-only.
    """
    from rocketflex.analysis.simulate import simulate
    from rocketflex.design.hold import attitude_hold
    from rocketflex.eom.model import build_model

    key = (vehicle, variant, bool(quick), float(dt))         # vehicles are frozen dataclasses: equal data, one hit
    hit = _FLIGHTS.get(key)
    if hit is not None:
        return hit[1], hit[2]
    model = build_model(vehicle, variant)
    t_q = float(model.trajectory.time_of_max_q)
    t_end = float(model.trajectory.times[-1])
    t0, t1 = (max(t_q - QUICK_HALF_WINDOW, 0.0), min(t_q + QUICK_HALF_WINDOW, t_end)) if quick else (0.0, t_end)
    result = simulate(model, t1, t0=t0, feedback=attitude_hold(model), dt=dt)
    _FLIGHTS[key] = (vehicle, model, result)
    return model, result


def _flight_task(vehicle, variant: str, quick: bool, dt: float):
    return nominal_flight(vehicle, variant, quick, dt=dt)[1]


def prefetch_flights(vehicle, variants, quick: bool, *, dt: float = STUDY_DT, workers: int = 2) -> None:
    """Simulate the study flights of ``variants`` in ``workers`` processes (the slowest first) and keep them in
    :func:`nominal_flight`'s cache (models rebuilt here: a few seconds each); ``workers <= 1`` runs them here."""
    from concurrent.futures import as_completed

    from rocketflex import progress
    from rocketflex.analysis.parallel import executor
    from rocketflex.eom.model import build_model

    todo = [v for v in variants if (vehicle, v, bool(quick), float(dt)) not in _FLIGHTS]
    if workers <= 1 or len(todo) <= 1:
        with progress.bar(total=len(todo), desc="flights", unit="flight", tick=True) as bar:
            for v in todo:
                bar.set_postfix_str(v)
                nominal_flight(vehicle, v, quick, dt=dt)
                bar.update(1)
        return
    cost = {"rigid-elastic-slosh": 4, "rigid-elastic": 3, "rigid-slosh": 2, "rigid": 1}
    todo.sort(key=lambda v: -cost.get(v, 0))
    with executor(min(workers, len(todo))) as pool:          # spawned, single-threaded BLAS
        futures = {v: pool.submit(_flight_task, vehicle, v, quick, dt) for v in todo}
        # the parent shows the progress: one bar over the flights as they finish (the workers show none)
        with progress.bar(total=len(todo), desc=f"flights ({min(workers, len(todo))} processes)",
                          unit="flight", tick=True) as bar:
            for fut in as_completed(futures.values()):
                fut.result()
                bar.update(1)
        for v, fut in futures.items():
            _FLIGHTS[(vehicle, v, bool(quick), float(dt))] = (vehicle, build_model(vehicle, v), fut.result())
