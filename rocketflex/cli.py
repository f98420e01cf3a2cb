"""The ``rocketflex`` command. Every command works on the built-in default vehicle when no file is given.

User mistakes (a bad vehicle file, a bad option value) print one line and exit with status 2. Option values are
checked before any work (:func:`validate`: choices, numbers, output paths), and the values that depend on the
vehicle (a time of flight, a fill fraction) right after the vehicle is loaded, before any model is built.

Ctrl-C (SIGINT) and SIGTERM stop a command promptly: the processes it started are ended, a simulation's history so
far is written (status ``interrupted``), an output folder left incomplete says so (its ``INCOMPLETE`` file), and the
exit status is 128 + the signal's number (130, 143), with one line and no traceback (docs/cli.md).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from rocketflex import signals
from rocketflex.errors import ArgumentError, RocketflexError, VehicleError
from rocketflex.runtime import configure as configure_runtime

VEHICLE_HELP = "vehicle TOML file or built-in name (default: the built-in default vehicle)"

#: the flag that feeds each library argument, for errors raised in the library's terms (``ArgumentError``): the
#: one-line message names what the user typed (``sweep``'s ``parameter`` and ``values`` come from ``--param`` and
#: ``--range``, ``LinearModel.save``'s ``path`` from ``linearize --out``, ``operating_point``'s ``time`` from
#: ``--time``)
OPTION_OF = {"parameter": "--param", "values": "--range", "path": "--out", "out": "--out", "time": "--time",
             "residualize_above_hz": "--residualize-above"}


def _vehicle(args):
    """The vehicle of the command, with the option values that depend on it checked (before any model is built)."""
    from rocketflex.vehicle.io import load_vehicle

    vehicle = load_vehicle(args.vehicle)
    if args.command in ("linearize", "sweep", "flutter", "margins"):
        _check_flight_time(vehicle, args.time)
    if getattr(args, "param", None) is not None:
        _check_sweep_range(vehicle, args.param, args.range)
    if args.command == "simulate" and args.t_final is not None and not 0 < args.t_final <= _flight_end(vehicle):
        raise VehicleError("--t-final", args.t_final, f"a time in (0, {_flight_end(vehicle):g}] s")
    return vehicle


def _flight_end(vehicle) -> float:
    """End of the nominal ascent: ``flight.t_final``, else the last engine cutoff (``nominal_trajectory``)."""
    return float(vehicle.t_final)


def _check_flight_time(vehicle, t: float | None) -> float | None:
    """``--time`` of the model commands, against the nominal ascent of the vehicle (None: max q, later)."""
    t_end = _flight_end(vehicle)
    if t is not None and not 0.0 <= t <= t_end:
        raise VehicleError("--time", t, f"a time of flight in [0, {t_end:g}] s")
    return t


def dump_json(obj) -> None:
    """Print ``obj`` as strict indented JSON on stdout (the ``--json`` documents)."""
    print(json.dumps(obj, indent=2, allow_nan=False))


def _check_time(vehicle, t: float) -> float:
    t_end = vehicle.t_final
    if not 0.0 <= t <= max(t_end, 0.0):
        raise VehicleError("--time", t, f"a time of flight in [0, {t_end:g}] s")
    return t


# ------------------------------------------------------------------------------------------------ commands
def cmd_check(args) -> int:
    from rocketflex.vehicle.mass import MassModel

    v = _vehicle(args)
    mp = MassModel(v).at(0.0)
    if v.modes is not None:                    # the [modes] files, as a model reads them (docs/modal-import.md)
        from rocketflex.structure.imported import check_slice_files

        n_files = check_slice_files(v)
    print(f"ok: {args.vehicle}: '{v.name}', {len(v.segments)} segments, {len(v.tanks)} tanks, "
          f"{len(v.engines)} engines, {len(v.boosters)} boosters, lift-off mass {mp.mass:.1f} kg")
    if v.modes is not None:
        print(f"ok: {n_files} modal slice file(s) read and checked against the vehicle's mass and stiffness")
    if getattr(args, "export", None):
        print(f"wrote {_export_vehicle(args.vehicle, args.export)}")
    return 0


def cmd_mass(args) -> int:
    from rocketflex.vehicle.mass import mass_table

    v = _vehicle(args)
    table = mass_table(v).to_dict()
    if args.json:
        dump_json(table)
        return 0
    print(f"{v.name}: mass properties (frozen liquid), body axes about the CG")
    print(f"{'t [s]':>8} {'mass [kg]':>12} {'CG station [m]':>15} {'Ixx':>11} {'Iyy':>11} {'Izz [kg m^2]':>13}")
    for t, m, s, inertia in zip(table["times"], table["mass_kg"], table["cg_station_m"], table["inertia_kgm2"],
                                strict=True):
        print(f"{t:8.1f} {m:12.1f} {s:15.3f} {inertia[0]:11.4g} {inertia[1]:11.4g} {inertia[2]:13.4g}")
    return 0


def cmd_modes(args) -> int:
    from rocketflex.structure.build import modes_summary

    v = _vehicle(args)
    if getattr(args, "export", None):          # `summary` calls this without the flag
        from rocketflex.structure.imported import export_modes

        files = export_modes(v, args.export, _check_time(v, args.time))
        print(f"{v.name}: wrote {len(files)} file(s): " + ", ".join(str(f) for f in files))
        return 0
    summary = modes_summary(v, _check_time(v, args.time))
    out = summary.to_dict()
    if args.json:
        dump_json(out)
        return 0
    print(f"{v.name}: free-free modes at t = {args.time:g} s, {summary.description}; generalized mass "
          "for a unit peak translation (torsion: unit peak twist)")
    for fam, modes in out["families"].items():
        for m in modes:
            print(f"  {fam + '.' + str(m['index']):<12} {m['frequency_hz']:9.4f} Hz   zeta {m['damping_ratio']:.4f}"
                  f"   m_gen {m['generalized_mass']:.4g} {m['generalized_mass_unit']}")
    return 0


def cmd_slosh(args) -> int:
    from rocketflex.slosh.tanks import slosh_summary

    v = _vehicle(args)
    out = slosh_summary(v, _check_time(v, args.time)).to_dict()
    if args.json:
        dump_json(out)
        return 0
    print(f"{v.name}: slosh analogs at t = {args.time:g} s")
    for tk in out["tanks"]:
        print(f"  {tk['name']:<10} fill {tk['fill_height_m']:6.3f} m  liquid {tk['liquid_mass_kg']:10.1f} kg  "
              f"a_x {tk['axial_accel_mps2']:6.2f} m/s^2  fixed {tk['fixed_mass_kg']:10.1f} kg at "
              f"{tk['fixed_mass_station_m']:.3f} m")
        for k, md in enumerate(tk["modes"], 1):
            print(f"      mode {k}: {md['frequency_hz']:.4f} Hz, {md['slosh_mass_kg']:.1f} kg at "
                  f"{md['station_m']:.3f} m, L {md['pendulum_length_m']:.3f} m, zeta {md['damping_ratio']:.2e}")
    return 0


def cmd_summary(args) -> int:
    for fn in (cmd_check, cmd_mass, cmd_modes, cmd_slosh):
        fn(args)
        print()
    return 0


def cmd_simulate(args) -> int:
    v = _vehicle(args)
    from rocketflex.analysis.simulate import SimulationInterrupted, simulate
    from rocketflex.design.hold import attitude_hold
    from rocketflex.eom.model import build_model

    t_final = _flight_end(v) if args.t_final is None else args.t_final
    model = build_model(v, args.variant, residualize_above_hz=args.residualize_above)
    feedback = None if args.open_loop else attitude_hold(model)
    interrupted = None
    try:
        result = simulate(model, t_final, dt=args.dt, feedback=feedback, rtol=args.rtol, atol=args.atol,
                          backend=args.backend)           # progress: rocketflex.progress (silenced by --json)
    except SimulationInterrupted as err:      # keep the history so far, marked interrupted; exit 128 + signal
        result, interrupted = err.result, err
    if args.out:
        result.write(args.out, stations=model.output_stations)
    summary = result.summary()
    if args.json:
        dump_json(summary)
    else:
        for k, val in summary.items():
            print(f"{k:>28}: {val}")
        if args.out:
            print(f"wrote {Path(args.out) / 'history.csv'} (units: history.csv.json), history.npz, summary.json and "
                  "the loads envelope (loads_envelope.csv, loads_envelope.json, q_alpha.csv, loads_envelope.png)")
    if interrupted is not None:
        print(f"rocketflex simulate: {result.status}", file=sys.stderr)
        return interrupted.exit_status
    return 0 if result.status == "ok" else 1          # a failure, or a history outside the model's validity


def _model(args, vehicle):
    from rocketflex.eom.model import build_model

    hz = getattr(args, "residualize_above", None)
    return build_model(vehicle, args.variant) if hz is None else build_model(vehicle, args.variant,
                                                                             residualize_above_hz=hz)


def _check_sweep_range(vehicle, param: str, values) -> None:
    """``--range`` of a time or fill sweep, against the vehicle's flight (without building its model)."""
    lo, hi = values
    if param == "time":
        t_end = _flight_end(vehicle)
        if not 0.0 <= lo < hi <= t_end:
            raise VehicleError("--range", (lo, hi), f"times of flight in [0, {t_end:g}] s")
    elif param == "fill":
        from rocketflex.vehicle.mass import PropellantTimeline

        # the fill of the largest core tank (rocketflex.analysis.stability.time_of_fill), over the ascent
        tanks = vehicle.tanks
        core = [i for i, t in enumerate(tanks) if t.body == "core"] or list(range(len(tanks)))
        if not core:
            raise VehicleError("--param", "fill", "a vehicle with tanks")
        i = max(core, key=lambda k: tanks[k].capacity)
        fills = PropellantTimeline(vehicle).tank_masses(np.linspace(0.0, _flight_end(vehicle), 2001))[:, i]
        fills = fills / tanks[i].capacity
        f_lo, f_hi = float(fills.min()), float(fills.max())
        if not f_lo - 1e-12 <= lo < hi <= f_hi + 1e-12:
            raise VehicleError("--range", (lo, hi), f"fill fractions reached in flight, within [{f_lo:.4g}, "
                               f"{f_hi:.4g}] (largest core tank '{tanks[i].name}')")


def _time_or_max_q(model, t):
    t_end = float(model.trajectory.times[-1])
    if t is None:
        return model.trajectory.time_of_max_q
    if not 0.0 <= t <= t_end:
        raise VehicleError("--time", t, f"a time of flight in [0, {t_end:g}] s")
    return t


def cmd_linearize(args) -> int:
    v = _vehicle(args)                   # first: its checks come before the heavy imports
    from rocketflex.analysis.linearize import linearize
    from rocketflex.analysis.stability import eigenmodes

    model = _model(args, v)
    lm = linearize(model, _time_or_max_q(model, args.time))
    if args.out:
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        lm.save(out)                                    # atomically (rocketflex.files)
    modes = eigenmodes(lm)
    out = {"time": lm.time, "states": list(lm.states), "inputs": list(lm.inputs), "outputs": list(lm.outputs),
           "eigenvalues": [{"label": e.label, "real": e.eigenvalue.real, "imag": e.eigenvalue.imag,
                            "frequency_hz": e.frequency_hz, "damping_ratio": e.damping_ratio} for e in modes]}
    if args.json:
        dump_json(out)
        return 0
    c = lm.op.conditions
    mq = model.trajectory.max_q
    print(f"{v.name} ({args.variant}) linearised at t = {lm.time:.2f} s (trimmed operating point, air-relative "
          f"with the vehicle's wind profile): altitude {c['altitude']:.0f} m, Mach {c['mach']:.2f}, q "
          f"{c['dynamic_pressure']:.0f} Pa; {len(lm.states)} states, {len(lm.inputs)} inputs, {len(lm.outputs)} "
          f"outputs. Nominal ascent (no wind): max q {mq.dynamic_pressure:.0f} Pa at t = {mq.time:.2f} s, Mach "
          f"{mq.mach:.2f}")
    for e in modes:
        if e.eigenvalue.imag >= 0:
            print(f"  {e.label:<26} {e.eigenvalue.real:11.4f} {e.eigenvalue.imag:+11.4f}j   {e.frequency_hz:8.4f} Hz"
                  f"   zeta {e.damping_ratio:+.4f}")
    if args.out:
        print(f"wrote {args.out}")
    return 0


def _gains(args, model):
    if not args.closed_loop:
        return None
    from rocketflex.design.hold import attitude_hold

    return attitude_hold(model)


def cmd_sweep(args) -> int:
    v = _vehicle(args)
    from rocketflex.analysis.stability import sweep

    model = _model(args, v)
    t = _time_or_max_q(model, args.time)
    lo, hi = args.range
    # an ArgumentError names its flag in main() (OPTION_OF); progress bars: rocketflex.progress
    sw = sweep(model, args.param, np.linspace(lo, hi, args.points), time=t, closed_loop_gains=_gains(args, model))
    bounds = sw.boundaries()
    fs = sw.flutter
    out = {"time": t, "parameter": args.param, "holds": sw.holds, "closed_loop": bool(args.closed_loop),
           "values": [float(x) for x in sw.values],
           "modes": [{"label": fs.labels[j], "real": fs.eigenvalues[:, j].real.tolist(),
                      "imag": fs.eigenvalues[:, j].imag.tolist(), "frequency_hz": fs.frequencies_hz[:, j].tolist(),
                      "damping_ratio": fs.damping_ratios[:, j].tolist()}
                     for j in fs.distinct_modes],
           "boundaries": bounds}
    if args.out:
        out["written"] = _written(args.out, SWEEP_FILES)
        _write_sweep(args.out, sw, bounds, out)
    if args.json:
        dump_json(out)
        return 0
    print(f"{v.name}: sweep of {args.param} from {lo:g} to {hi:g} ({args.points} points) at t = {t:.2f} s; "
          f"holds fixed: {sw.holds}")
    for b in bounds:
        where = (("unstable throughout the range" if b["unstable_throughout"] else f"unstable from {args.param} = "
                  f"{b[args.param]:.6g}") if b["unstable_from_start"] else f"{args.param} = {b[args.param]:.6g}")
        print(f"  {b['kind']:<18} {b['label']:<24} {where}   {b['frequency_hz']:.4f} Hz")
    if not any(not b["unstable_from_start"] for b in bounds):
        print("  no stability boundary in the range")
    if args.out:
        _print_written(out["written"])
    return 0


def _written(folder, names) -> dict:
    """The ``written`` entry of a command's JSON: the result folder and the files written into it."""
    return {"folder": str(Path(folder)), "files": list(names)}


def _print_written(written: dict) -> None:
    print(f"wrote {written['folder']}: " + ", ".join(written["files"]) + " (formats: docs/file-formats.md)")


SWEEP_FILES = ("sweep.csv", "sweep.csv.json", "sweep.json", "vg_vf.png", "boundaries.json")


def _write_sweep(folder, sw, bounds, document) -> None:
    from rocketflex import files, metadata
    from rocketflex.analysis.stability import PARAMETER_UNITS
    from rocketflex.plots import vg_vf

    folder = Path(folder)
    with files.ResultFolder(folder, "rocketflex sweep", SWEEP_FILES):
        table = sw.to_dataframe()
        with files.atomic_path(folder / "sweep.csv") as tmp:
            table.to_csv(tmp, index=False)
        # the columns of FlutterSweep.to_dataframe, the first renamed to the parameter (docs/file-formats.md)
        units = {sw.parameter: PARAMETER_UNITS[sw.parameter], "mode": "-", "label": "", "distinct": "-",
                 "eig_real": "1/s", "eig_imag": "1/s", "frequency_hz": "Hz", "damping_ratio": "-", "correlation": "-"}
        metadata.write_sidecar(folder / "sweep.csv", sw.metadata, {"names": list(table.columns), "units": [
            units.get(c, "") for c in table.columns], "stations_m": [None] * len(table.columns)})
        files.write_json(folder / "sweep.json", metadata.with_metadata(document, sw.metadata))
        # the slosh and elastic roots, the rigid-body, actuator and controller ones left out with a note (plots.vg_vf)
        files.savefig(vg_vf(sw, boundaries=bounds), folder / "vg_vf.png", dpi=110)
        files.write_json(folder / "boundaries.json", bounds)


def cmd_flutter(args) -> int:
    v = _vehicle(args)
    from rocketflex.analysis.stability import sweep

    model = _model(args, v)
    t = _time_or_max_q(model, args.time)
    nominal = float(np.interp(t, model.trajectory.times, model.trajectory.speed))
    vmax = args.max_speed if args.max_speed is not None else 3 * max(nominal, 50.0)
    sw = sweep(model, "speed", np.linspace(1.0, vmax, args.points), time=t, closed_loop_gains=_gains(args, model))
    rho = _density(model, t)
    # a mode unstable from 1 m/s is listed at 1 m/s and flagged (unstable_from_start / unstable_throughout)
    every = sw.boundaries()
    found = [b for b in every if b.get("unstable_side", "above") == "above"]
    bounds = [{"label": b["label"], "kind": b["kind"], "speed_mps": b["speed"],
               "dynamic_pressure_pa": 0.5 * rho * b["speed"] ** 2, "frequency_hz": b["frequency_hz"],
               "unstable_from_start": bool(b["unstable_from_start"]),
               "unstable_throughout": bool(b.get("unstable_throughout", False))} for b in found]
    from rocketflex.design.requirements import check_flutter

    req = check_flutter(bounds, model.trajectory.max_q.dynamic_pressure, v.requirements)
    doc = {"time": t, "boundaries": bounds, "requirements": req}
    if args.out:
        doc["written"] = _written(args.out, FLUTTER_FILES)
        _write_flutter(args.out, sw, every, rho, doc)
    if args.json:
        dump_json(doc)
        return 0
    print(f"{v.name}: flutter/divergence search at the frozen condition of t = {t:.2f} s, speed 1 to {vmax:.0f} m/s "
          f"({'closed loop' if args.closed_loop else 'open loop'})")
    for b, full in zip(bounds, found, strict=True):
        if full["unstable_from_start"]:
            span = "throughout the range" if full["unstable_throughout"] else "from 1 m/s (recovers above)"
            print(f"  {b['kind']:<18} {b['label']:<24} unstable {span}  {b['frequency_hz']:.4f} Hz")
        else:
            print(f"  {b['kind']:<18} {b['label']:<24} V = {b['speed_mps']:9.2f} m/s  "
                  f"q = {b['dynamic_pressure_pa']:10.1f} Pa  {b['frequency_hz']:.4f} Hz")
    if not any(not b["unstable_from_start"] for b in found):
        print("  no flutter or divergence boundary up to the maximum speed")
    _print_requirements(req)
    if args.out:
        _print_written(doc["written"])
    return 0


FLUTTER_FILES = ("flutter.csv", "flutter.csv.json", "flutter.json", "vg_vf.png", "vg_vf_rigid.png")


def _write_flutter(folder, sw, bounds, rho: float, document) -> None:
    """``flutter --out``: the tracked roots (CSV + sidecar, with the dynamic pressure at the frozen density), the
    JSON document with its metadata, the V-g/V-f figure of the slosh and elastic roots and the one with the
    rigid-body column (docs/file-formats.md, format ``flutter``)."""
    from rocketflex import files, metadata
    from rocketflex.plots import vg_vf

    folder = Path(folder)
    meta = metadata.restamp(sw.metadata, "flutter")
    with files.ResultFolder(folder, "rocketflex flutter", FLUTTER_FILES):
        table = sw.to_dataframe()
        table.insert(1, "dynamic_pressure", 0.5 * rho * table["speed"].to_numpy() ** 2)
        with files.atomic_path(folder / "flutter.csv") as tmp:
            table.to_csv(tmp, index=False)
        units = {"speed": "m/s", "dynamic_pressure": "Pa", "mode": "-", "label": "", "distinct": "-",
                 "eig_real": "1/s", "eig_imag": "1/s", "frequency_hz": "Hz", "damping_ratio": "-", "correlation": "-"}
        metadata.write_sidecar(folder / "flutter.csv", {**meta, "density_kg_m3": rho}, {
            "names": list(table.columns), "units": [units.get(c, "") for c in table.columns],
            "stations_m": [None] * len(table.columns)})
        files.write_json(folder / "flutter.json", metadata.with_metadata(document, {**meta, "density_kg_m3": rho}))
        for name, rigid in (("vg_vf.png", "omit"), ("vg_vf_rigid.png", "panel")):
            files.savefig(vg_vf(sw, boundaries=bounds, rigid=rigid), folder / name, dpi=110)


def _print_requirements(req: dict) -> None:
    """One line per requirement check (docs/requirements.md), then the verdict."""
    print("\nrequirements (vehicle [requirements], docs/requirements.md):")
    for c in req["checks"]:
        value = "n/a (no crossing)" if c["value"] is None else f"{c['value']:.4g} {c['unit']}"
        print(f"  {'PASS' if c['passed'] else 'FAIL'}  {c['what']}: {value} (required {c['sense']} {c['limit']:.4g} "
              f"{c['unit']})")
    print(f"  {'all requirements met' if req['passed'] else 'requirements NOT met'}")


def cmd_margins(args) -> int:
    v = _vehicle(args)
    from rocketflex.analysis.linearize import linearize
    from rocketflex.design.hold import attitude_hold
    from rocketflex.design.margins import loop_margins, python_control_margins

    if args.out:
        check_output("--out", args.out, "folder")
        if args.times < 2:
            raise VehicleError("--times", args.times, "at least 2 flight times")
    model = _model(args, v)
    t = _time_or_max_q(model, args.time)
    lm = linearize(model, t)
    if args.design == "classical":
        from rocketflex.design.classical import reference_design

        t_end = float(model.trajectory.times[-1])
        lms = [lm if abs(x - t) < 1e-9 else linearize(model, x) for x in sorted({10.0, float(t), t_end - 10.0})]
        design = reference_design(model, lms)

        def margins_of(lm_, channel):
            return design.margins(lm_, channel=channel)
    else:
        law = attitude_hold(model)

        def margins_of(lm_, channel):
            return loop_margins(lm_, law, channel=channel)
    m = margins_of(lm, args.channel)
    out = m.to_dict()
    from rocketflex.design.requirements import check_margins

    out["requirements"] = check_margins(out, v.requirements)
    pc = python_control_margins(m)
    if args.out:
        written = _write_margins(Path(args.out), v, model, lm, m, {**out, "python_control": pc}, margins_of, args)
    if args.json:
        dump_json(out)
        return 0
    design = "shipped attitude hold" if args.design == "hold" else "classical reference design (docs/control-design.md)"
    print(f"{v.name} ({args.variant}): {args.channel} loop broken at the actuator command, {design}, t = {t:.2f} s")
    print(m.table())

    def s(x):
        return "n/a" if x is None else f"{x:.2f}"

    print("python-control stability_margins (control.frd on the same grid; docs/margins.md): rigid loop GM "
          f"{s(pc['rigid_loop']['gain_margin_db'])} dB, PM {s(pc['rigid_loop']['phase_margin_deg'])} deg; full loop "
          f"GM {s(pc['full_loop']['gain_margin_db'])} dB, PM {s(pc['full_loop']['phase_margin_deg'])} deg, aero GM "
          f"{s(pc['full_loop']['aero_gain_margin_db'])} dB")
    _print_requirements(out["requirements"])
    if args.out:
        print(f"wrote {args.out}: " + ", ".join(written))
    return 0


#: what ``margins --out`` writes at the top of its folder (docs/file-formats.md, format ``margins``)
MARGINS_FILES = ("margins.json", "margins.csv", "margins.csv.json", "margins_modes.csv", "margins_modes.csv.json",
                 "margins_against_time.png", "loop_pitch_max_q.png", "loop_yaw_max_q.png")
#: columns of margins.csv and margins_modes.csv with their units
MARGINS_COLUMNS = {"time_s": "s", "channel": "", "gain_margin_db": "dB", "phase_margin_deg": "deg",
                   "aero_gain_margin_db": "dB", "least_flex_gain_margin_db": "dB", "least_flex_mode": "",
                   "requirements_passed": "-"}
MARGINS_MODE_COLUMNS = {"time_s": "s", "channel": "", "label": "", "frequency_hz": "Hz", "gain_margin_db": "dB",
                        "phase_margin_deg": "deg", "stabilisation": "", "passed": "-"}


def _write_margins(folder: Path, v, model, lm, m, document, margins_of, args) -> list[str]:
    """``margins --out``: margins against time for both channels (CSV, figure), Bode and Nichols at max q per
    channel, and the ``--json`` document with its metadata and the per-time results (margins.json)."""
    import csv

    from rocketflex import files, metadata, plots, progress
    from rocketflex.analysis.linearize import linearize
    from rocketflex.design.requirements import check_margins
    from rocketflex.eom import layout as lay

    traj = model.trajectory
    t_end = float(traj.times[-1])
    t_cut = min(v.gimballed_burn_end or t_end, t_end)           # thrust-vector control ends
    t_q = float(traj.time_of_max_q)
    times = sorted({*np.round(np.linspace(10.0, t_cut - 2.0, args.times), 6).tolist(), t_q, float(lm.time)})
    channels = ("pitch", "yaw")
    with files.ResultFolder(folder, "rocketflex margins", MARGINS_FILES):
        lms = {float(lm.time): lm}
        at_q = {}
        rows, mode_rows, against = [], [], {c: [] for c in channels}
        for x in progress.bar(times, desc="margins: flight times", unit="time"):
            lm_x = lms[x] if x in lms else linearize(model, x)
            for c in channels:
                mx = m if (abs(x - lm.time) < 1e-9 and c == m.channel) else margins_of(lm_x, c)
                if abs(x - t_q) < 1e-9:
                    at_q[c] = mx
                d = mx.to_dict()
                d["requirements"] = check_margins(d, v.requirements)
                against[c].append(d)
                flex = [md for md in d["modes"] if md["stabilisation"] == "gain" and md["gain_margin_db"] is not None
                        and lay.label_kind(md["label"]) != lay.SLOSH]
                least = min(flex, key=lambda md: md["gain_margin_db"], default=None)
                rows.append([x, c, d["rigid"]["gain_margin_db"], d["rigid"]["phase_margin_deg"],
                             d["rigid"]["aero_gain_margin_db"], least and least["gain_margin_db"],
                             least and least["label"], d["requirements"]["passed"]])
                # check_margins: the three rigid checks, then one per mode in the order of d["modes"]
                for md, fr, ck in zip(d["modes"], mx.mode_freqs, d["requirements"]["checks"][3:], strict=True):
                    mode_rows.append([x, c, md["label"], fr, md["gain_margin_db"], md["phase_margin_deg"],
                                      md["stabilisation"], ck["passed"]])
        meta = metadata.build("margins", model=model, op=lm.op, channel=args.channel, design=args.design,
                              times_s=times, time_of_max_q_s=t_q, channels=list(channels))
        for name, header, body in (("margins.csv", MARGINS_COLUMNS, rows),
                                   ("margins_modes.csv", MARGINS_MODE_COLUMNS, mode_rows)):
            with files.atomic_path(folder / name) as tmp, open(tmp, "w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow(list(header))
                w.writerows([["" if c is None else c for c in r] for r in body])
            metadata.write_sidecar(folder / name, meta, {"names": list(header), "units": list(header.values()),
                                                         "stations_m": [None] * len(header)})
        doc = {**document, "against_time": [{"channel": c, **d} for c in channels for d in against[c]],
               "files": list(MARGINS_FILES)}
        files.write_json(folder / "margins.json", metadata.with_metadata(doc, meta))
        files.savefig(plots.margins_against_time(np.array(times), against, mark_time=t_q,
                                                 requirements=v.requirements),
                      folder / "margins_against_time.png", dpi=100)
        for c in channels:
            fig = plots.loop_frequency_response(at_q[c], requirements=v.requirements,
                                                title=f"{v.name}: {c} loop ({args.design}) at max q (t = {t_q:.1f} s)")
            files.savefig(fig, folder / f"loop_{c}_max_q.png", dpi=90)
    return list(MARGINS_FILES)


# ------------------------------------------------------------------ dispersion (rocketflex.analysis.flights)
def _parse_limits(items) -> dict:
    from rocketflex.analysis.flights import METRICS

    out = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        if not sep or name not in METRICS:
            raise VehicleError("--limit", item, "NAME=VALUE with NAME one of " + ", ".join(METRICS))
        try:
            out[name] = float(value)
        except ValueError:
            raise VehicleError("--limit", item, "NAME=VALUE with a number VALUE") from None
    return out


#: the files ``dispersion --out`` writes at the top of its folder (``rows/`` is the resume store, kept across runs)
DISPERSION_FILES = ("flights.csv", "flights.csv.json", "envelope.json", "histograms.png", "time_envelope.csv",
                    "time_envelope.csv.json", "time_envelope.png", "station_envelope.csv",
                    "station_envelope.csv.json", "station_envelope.png")


def cmd_dispersion(args) -> int:
    """``rocketflex dispersion``: dispersed flights, rows in ``--out/rows``, the table, envelope and histograms.

    The whole run, flights included, is one result folder (rocketflex/files.py, docs/cli.md "Output folders"):
    ``INCOMPLETE`` from the first flight to the last file, a second run into the folder refused, the manifest
    listing the final files. ``rows/`` is kept out of it (``keep``): the rows outlive every run, finished or not,
    and the next run with the same arguments reads them back.
    """
    from rocketflex import files
    from rocketflex.aero.wind_dispersion import WindDispersion, read_wind_profile
    from rocketflex.analysis.flights import (
        METRICS,
        QUICK_HALF_WINDOW,
        QUICK_MODES,
        FlightDispersion,
        dispersed_flights,
        histograms,
        write_envelopes,
    )
    from rocketflex.analysis.parallel import executor

    if args.samples < 1:
        raise VehicleError("--samples", args.samples, "a positive number of flights")
    if args.seed < 0:
        raise VehicleError("--seed", args.seed, "a non-negative integer")
    check_output("--out", args.out, "folder")
    limits = _parse_limits(args.limit)
    profiles = tuple(read_wind_profile(p) for p in args.wind_profile or ())
    vehicle = _vehicle(args)
    kw: dict = {}
    if args.quick:
        from rocketflex.eom.model import build_model

        traj = build_model(vehicle, "rigid").trajectory
        t_end, t_q = float(traj.times[-1]), float(traj.time_of_max_q)
        t0 = max(0.0, min(t_q - QUICK_HALF_WINDOW, t_end - 2 * QUICK_HALF_WINDOW))
        kw = {"t0": t0, "t_final": min(t_end, t0 + 2 * QUICK_HALF_WINDOW), "n_modes": QUICK_MODES}
    if args.warm and not args.quick:
        raise VehicleError("--warm", "without --quick", "--quick (the whole burn starts at lift-off)")
    disp = FlightDispersion(wind=WindDispersion(profiles=profiles))
    run = {"seed": args.seed, "dispersion": disp, "out": args.out, "controller": args.controller,
           "warm": bool(args.warm), **kw}
    out = Path(args.out)
    if any((out / "rows").glob("sample_*.json")):
        # rows of another run are refused before the folder is touched (its finished results stay as they are);
        # no sample asked: this only reads the rows back (with --warm it flies the nominal flight to t0 once more)
        dispersed_flights(vehicle, args.samples, samples=(), **run)
    with files.ResultFolder(out, "rocketflex dispersion", DISPERSION_FILES, wait=False, keep=("rows",)):
        with executor(args.workers, args.scheduler) as ex:
            res = dispersed_flights(vehicle, args.samples, executor=ex, **run)
        env = res.envelope(limits)
        with files.atomic_path(out / "flights.csv") as tmp:
            res.to_csv(tmp)
        from rocketflex import metadata

        meta = metadata.build("dispersed_flights", vehicle=vehicle, variant=res.setup.variant, seed=args.seed,
                              controller=args.controller, warm=bool(args.warm))
        n_col = len(res.table.columns)
        metadata.write_sidecar(out / "flights.csv", meta, {"names": list(res.table.columns),
                                                           "units": [None] * n_col, "stations_m": [None] * n_col})
        doc = {"samples": args.samples, "seed": args.seed, "quick": bool(args.quick), "resumed": res.resumed,
               "t0_s": kw.get("t0", 0.0), "t_final_s": kw.get("t_final", float(vehicle.t_final)),
               "controller": args.controller, "warm": bool(args.warm), "envelope": env}
        files.write_json(out / "envelope.json", metadata.with_metadata(doc, meta))
        with files.atomic_path(out / "histograms.png") as tmp:
            histograms(res.table, env, tmp)
        write_envelopes(res, out)
    if args.json:
        dump_json(doc)
    else:
        print(f"{env['n_flights']} flights ({env['n_failed']} failed, {res.resumed} read back from {out / 'rows'})")
        for k in METRICS:
            e = env[k]
            if e.get("n"):
                print(f"{k:>24}: median {e['median']:.4g}  99.73% {e['p9973']:.4g}  max {e['max']:.4g} "
                      f"(sample {e['max_sample']})" + (f"  P(> {e['limit']:g}) = {e['exceed_probability']:.3g}"
                                                      if "limit" in e else ""))
        print(f"wrote {out / 'flights.csv'}, envelope.json, histograms.png, time_envelope.csv/.png and "
              "station_envelope.csv/.png")
    return 0 if env["n_failed"] == 0 else 1


def add_dispersion_command(subparsers):
    """Add ``dispersion [VEHICLE] --samples N --seed S [--scheduler ADDR] [--out DIR] [--json] [--quick]``.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        The CLI's subcommands.

    Returns
    -------
    argparse.ArgumentParser
        The subcommand's parser.
    """
    help_ = "dispersed nonlinear flights (Monte Carlo of the coupled simulation through dispersed winds)"
    sp = subparsers.add_parser("dispersion", help=help_, description=help_)
    sp.add_argument("vehicle", nargs="?", default="default", metavar="VEHICLE",
                    help="vehicle TOML file or built-in name (default: the built-in default vehicle)")
    sp.add_argument("--samples", type=int, default=20, metavar="N", help="number of flights, >= 1 (default 20)")
    sp.add_argument("--seed", type=int, default=0, metavar="S", help="seed, >= 0 (default 0)")
    sp.add_argument("--workers", type=int, default=1, metavar="N", help="local processes (default 1)")
    sp.add_argument("--scheduler", default=None, metavar="ADDR", help="Dask scheduler address (tcp://host:port)")
    sp.add_argument("--out", default="dispersion", metavar="DIR",
                    help="folder for rows/ (one file per finished flight: a rerun resumes), flights.csv, "
                    "envelope.json, histograms.png, time_envelope.csv/.png and station_envelope.csv/.png "
                    "(default ./dispersion); DIR/INCOMPLETE while the run writes it (docs/cli.md, Output folders)")
    sp.add_argument("--quick", action="store_true", help="max q +- 1.5 s windows with one bending mode per plane")
    sp.add_argument("--warm", action="store_true",
                    help="with --quick: start every window from the nominal flight's state at its start (flown once) "
                    "instead of cold from the trajectory's rigid state")
    sp.add_argument("--controller", default="hold", choices=("hold", "classical"),
                    help="hold (the shipped attitude hold, default) or classical (the reference design of "
                    "docs/control-design.md with gyro blend, lead, notch, low-pass, delay)")
    sp.add_argument("--wind-profile", action="append", metavar="CSV",
                    help="measured wind profile (altitude_m,speed_mps,direction_deg); repeat for a set to sample")
    sp.add_argument("--limit", action="append", metavar="NAME=VALUE",
                    help="a requirement on a per-flight maximum, e.g. max_alpha_deg=8 (repeatable)")
    sp.add_argument("--json", action="store_true", help="print machine-readable JSON")
    sp.set_defaults(func=cmd_dispersion)
    return sp


def cmd_report(args) -> int:
    from rocketflex.report import build_report

    v = _vehicle(args)
    out = Path(args.out)
    log = None if args.json else (lambda line: print(line, flush=True))
    summary = build_report(v, out, source=args.vehicle, quick=args.quick, workers=args.workers, log=log)
    if args.json:
        print((out / "report.json").read_text())
    else:
        print(f"wrote {out / 'report.md'} and {out / 'report.html'} ({summary['timings_s']['total']:.0f} s)")
    return 0


def _density(model, t: float) -> float:
    from rocketflex.aero.atmosphere import us76

    if not model.vehicle.flight.atmosphere:
        return 0.0
    return float(us76(float(np.interp(t, model.trajectory.times, model.trajectory.altitude))).density)


def _export_vehicle(source: str, file: str) -> Path:
    """Write the TOML text of ``source`` (a built-in vehicle: its packaged, commented file) to ``file``."""
    from importlib import resources

    from rocketflex.vehicle.io import BUILTIN

    if source in BUILTIN:
        text = resources.files("rocketflex.data").joinpath(BUILTIN[source]).read_text()
    else:
        text = Path(source).read_text(encoding="utf-8")
    from rocketflex.files import atomic_path

    path = Path(file)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
        if path.exists():                  # never overwrite (validate checked it does not exist)
            raise VehicleError("--export", path, "a file that does not exist yet (an existing file is not "
                               "overwritten)")
    return path


# ------------------------------------------------------------------------------------------------ validation
#: output options: command -> (kind, suffixes); kind "folder" (created with its parents) or "file"
OUTPUTS = {"simulate": ("folder", ()), "sweep": ("folder", ()), "flutter": ("folder", ()), "report": ("folder", ()),
           "study": ("folder", ()), "linearize": ("file", (".mat", ".npz"))}
#: the names of rocketflex.eom.model.VARIANTS and rocketflex.analysis.stability.SWEEP_PARAMETERS, here so that a
#: wrong value is found without importing CasADi (tests/test_cli_validation.py checks that they agree)
VARIANT_NAMES = ("rigid", "rigid-elastic", "rigid-slosh", "rigid-elastic-slosh")
SWEEP_PARAMETER_NAMES = ("speed", "dynamic_pressure", "time", "fill", "stiffness_scale", "slosh_damping_scale")
CHANNELS = ("pitch", "yaw")
DESIGNS = ("hold", "classical")
#: rocketflex.casadi_tools.BACKENDS, here for the same reason (tests/test_compiled.py checks that they agree)
BACKENDS = ("auto", "compiled", "vm")
#: sweep parameters whose values cannot be negative (a speed, a pressure, a scale factor)
NON_NEGATIVE_PARAMS = ("speed", "dynamic_pressure", "stiffness_scale", "slosh_damping_scale")


#: most sweep points: the boundaries are refined by a root finder between points, so the points need only separate
#: the crossings; 10,000 is more than the pixels across a figure (1e11 asked numpy for 745 GiB, issue 16)
MAX_POINTS = 10_000
#: highest --max-speed [m/s]: about nine times the Earth's escape speed (11.2 km/s), beyond any flight in an
#: atmosphere; 1e300 made the dynamic pressure overflow to inf inside the eigen-solver (issue 16)
MAX_SPEED = 1.0e5


def validate(args) -> None:
    """Check every option value that needs no vehicle and no computation; raise VehicleError naming the flag.

    Runs before the vehicle is loaded. The values that depend on the vehicle (``--time``, ``--t-final``, the
    ``--range`` of a time or fill sweep) are checked as soon as it is loaded (:func:`_vehicle`), before any model is
    built.
    """
    def choice(flag: str, value, allowed) -> None:
        if value not in allowed:
            raise VehicleError(flag, value, "one of " + ", ".join(allowed))

    def positive(flag: str, value, expected: str = "a positive finite number") -> None:
        if value is not None and not (math.isfinite(value) and value > 0):
            raise VehicleError(flag, value, expected)

    for name, allowed in (("variant", VARIANT_NAMES), ("param", SWEEP_PARAMETER_NAMES), ("channel", CHANNELS),
                          ("design", DESIGNS), ("backend", BACKENDS)):
        if getattr(args, name, None) is not None:
            choice("--" + name, getattr(args, name), allowed)
    if getattr(args, "range", None) is not None:
        lo, hi = args.range
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise VehicleError("--range", (lo, hi), "two finite numbers A < B")
        if args.param in NON_NEGATIVE_PARAMS and lo < 0:
            raise VehicleError("--range", (lo, hi), f"values >= 0 for {args.param}")
        if args.param == "fill" and not 0.0 <= lo < hi <= 1.0:
            raise VehicleError("--range", (lo, hi), "fill fractions in [0, 1]")
    if getattr(args, "points", None) is not None and not 2 <= args.points <= MAX_POINTS:
        raise VehicleError("--points", args.points, f"a whole number of sweep points >= 2 and <= {MAX_POINTS}")
    if getattr(args, "workers", None) is not None and args.workers < 1:
        raise VehicleError("--workers", args.workers, "a positive number of processes")
    for flag in ("t_final", "dt", "rtol", "atol"):
        positive("--" + flag.replace("_", "-"), getattr(args, flag, None))
    max_speed = getattr(args, "max_speed", None)
    if max_speed is not None and not (math.isfinite(max_speed) and 1.0 < max_speed <= MAX_SPEED):
        raise VehicleError("--max-speed", max_speed, f"a finite speed above 1 m/s and at most {MAX_SPEED:g} m/s")
    if getattr(args, "export", None):              # modes --export overwrites its files (docs/cli.md)
        modes = args.command == "modes"
        check_output("--export", args.export, "file", (".csv", ".op2", ".toml") if modes else (".toml",),
                      new=not modes)
    out = getattr(args, "out", None)
    if args.command == "study" and out is None and args.name and not args.list:
        out = str(Path("out") / args.name)                    # the study's default folder (rocketflex.studies)
    if out is not None and args.command in OUTPUTS:
        check_output("--out", out, *OUTPUTS[args.command])


def check_output(flag: str, value: str, kind: str, suffixes: tuple = (), new: bool = False) -> None:
    """An output path can be written: a file name with one of ``suffixes`` (``new``: that does not exist yet) or a
    folder, whose missing parents can be created (the nearest existing one is a writable folder)."""
    path = Path(value)
    if kind == "file":
        if suffixes and path.suffix.lower() not in suffixes:
            raise VehicleError(flag, path, "a file name ending in " + " or ".join(suffixes))
        if path.is_dir():
            raise VehicleError(flag, path, "a file name (this is an existing folder)")
        if path.exists() and new:
            raise VehicleError(flag, path, "a file that does not exist yet (an existing file is not overwritten)")
        if path.exists() and not os.access(path, os.W_OK):
            raise VehicleError(flag, path, "a file you can write (this one is read-only)")
        folder = path.parent
    else:
        if path.exists() and not path.is_dir():
            raise VehicleError(flag, path, "a folder (this is an existing file)")
        folder = path
    existing = folder
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        raise VehicleError(flag, path, f"a path that can be created ({existing} is a file, not a folder)")
    try:        # a real probe (os.access says yes to root on a read-only or virtual file system)
        with tempfile.TemporaryFile(dir=existing):
            pass
    except OSError as err:
        raise VehicleError(flag, path, f"a path you can write to (cannot create a file in {existing}: "
                           f"{err.strerror or err})") from None


# ------------------------------------------------------------------------------------------------ parser
class _Parser(argparse.ArgumentParser):
    """argparse with one-line usage errors (plain argparse prints the usage block too); exit status 2."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def _model_flags(sp, variant_help: str) -> None:
    """``--variant`` and ``--residualize-above`` of the commands that build one model and fly or linearise it."""
    sp.add_argument("--variant", default="rigid-elastic-slosh", metavar="V", help=variant_help)
    sp.add_argument("--residualize-above", type=float, default=None, metavar="HZ",
                    help="residualise the elastic modes above HZ [Hz] at every slice: no states, their static "
                    "deflection kept (outputs eta.<mode>); the step cap follows the fastest retained mode "
                    "(default: every mode a state; docs/structure.md)")


def build_parser() -> argparse.ArgumentParser:  # noqa: PLR0915 (one add_argument per option)
    p = _Parser(prog="rocketflex", description="Coupled rigid-elastic-slosh dynamics of liquid "
                "rockets: vehicle data, modes, slosh, simulation, linearisation, stability, control margins, "
                "studies and a report of the whole chain. Every command takes an optional VEHICLE (a TOML file or "
                "a built-in name; default: the built-in vehicle).",
                epilog="Start with 'rocketflex summary' (a second) or 'rocketflex report' (the whole chain: about 3 "
                "minutes, a minute with --quick). 'rocketflex COMMAND --help' lists a command's options "
                "(docs/cli.md).")
    from rocketflex import __version__

    p.add_argument("--version", action="version", version=f"rocketflex {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    from rocketflex.vehicle.io import BUILTIN

    vehicle_help = f"{VEHICLE_HELP}; built-in names: {', '.join(BUILTIN)}"

    def add(name, fn, help_, json_=True, time_default=None):
        sp = sub.add_parser(name, help=help_, description=help_)
        sp.add_argument("vehicle", nargs="?", default="default", metavar="VEHICLE", help=vehicle_help)
        if json_:
            sp.add_argument("--json", action="store_true", help="print machine-readable JSON")
        if time_default is not None:
            sp.add_argument("--time", type=float, default=time_default, metavar="T",
                            help="time of flight [s] in [0, end of the burn] (default 0)")
        sp.set_defaults(func=fn)
        return sp

    ck = add("check", cmd_check, "validate a vehicle file (or a built-in vehicle)", json_=False)
    ck.add_argument("--export", metavar="FILE.toml", default=None,
                    help="also write the vehicle's TOML to FILE.toml, a new file (a built-in vehicle: its commented "
                    "data file), to start your own vehicle from")
    add("mass", cmd_mass, "mass, CG and inertia against time of flight")
    add("modes", cmd_modes, "free-free elastic modes per family at a time of flight", time_default=0.0
        ).add_argument("--export", metavar="FILE", default=None,
                    help="write the vehicle's own beam modes instead of listing them: FILE.csv (modal CSV) or "
                    "FILE.op2 (NASTRAN, with FILE.bdf and FILE.eig.csv; needs pyNastran) the modes at --time; "
                    "FILE.toml the slices of both mass models over the flight (FILE-removed-NN.csv, "
                    "FILE-frozen-NN.csv) and the vehicle file importing them (docs/modal-import.md)")
    add("slosh", cmd_slosh, "slosh analog of every tank at a time of flight", time_default=0.0)
    s = add("summary", cmd_summary, "mass, modes and slosh of a vehicle in one listing", json_=False)
    s.set_defaults(time=0.0, json=False)
    variant_help = "rigid, rigid-elastic, rigid-slosh or rigid-elastic-slosh (default)"
    time_help = "time of flight [s] within the burn (default: time of maximum dynamic pressure)"
    sim = add("simulate", cmd_simulate, "nonlinear flight simulation (IDAS) of a model variant")
    _model_flags(sim, variant_help)
    sim.add_argument("--t-final", type=float, default=None, metavar="T",
                     help="end time [s], in (0, end of the burn] (default: end of the burn)")
    sim.add_argument("--open-loop", action="store_true", help="gimbals held at zero (no attitude hold)")
    sim.add_argument("--out", default=None, metavar="DIR",
                     help="folder for history.csv (with its sidecar history.csv.json: the unit and station of every "
                     "column), history.npz, summary.json and the loads envelope (loads_envelope.csv|json|png, "
                     "q_alpha.csv) (created if missing; formats: docs/file-formats.md)")
    sim.add_argument("--dt", type=float, default=0.1, help="output time step [s] (default 0.1)")
    for kind in ("relative", "absolute"):
        sim.add_argument(f"--{kind[0]}tol", type=float, default=1e-6, help=f"IDAS {kind} tolerance (default 1e-6)")
    sim.add_argument("--backend", default=None, metavar="B",
                     help="evaluation of the model: auto (the compiled C where this model structure was compiled "
                     "before, else the VM; never compiles), compiled (generated C, compiled once per model structure "
                     "- minutes - and cached) or vm (CasADi's virtual machine); default $ROCKETFLEX_BACKEND, else "
                     "auto; see docs/performance.md")
    lin = add("linearize", cmd_linearize, "exact linear model and labelled eigenvalues at a frozen flight time")
    lin.add_argument("--time", type=float, default=None, metavar="T", help=time_help)
    lin.add_argument("--out", default=None, metavar="FILE",
                     help="export file, FILE.mat (MATLAB) or FILE.npz (its folder is created if missing)")
    _model_flags(lin, variant_help)
    sw = add("sweep", cmd_sweep, "eigenvalue sweep of a parameter at a frozen flight time, with boundaries")
    sw.add_argument("--time", type=float, default=None, metavar="T", help=time_help)
    sw.add_argument("--param", required=True, metavar="P", help="speed, dynamic_pressure, time, fill, "
                    "stiffness_scale or slosh_damping_scale")
    sw.add_argument("--range", type=float, nargs=2, required=True, metavar=("A", "B"),
                    help="parameter range, A < B (fill: fractions the flight reaches; time: within the burn)")
    sw.add_argument("--points", type=int, default=40, metavar="N",
                    help="number of sweep points, 2 to 10000 (default 40)")
    sw.add_argument("--closed-loop", action="store_true", help="rigid-body DOFs under the attitude hold")
    sw.add_argument("--out", default=None, metavar="DIR",
                    help="folder for sweep.csv (with its sidecar sweep.csv.json: units, vehicle, operating point), "
                    "sweep.json (the --json document with its metadata), vg_vf.png and boundaries.json (created if "
                    "missing)")
    sw.add_argument("--variant", default="rigid-elastic-slosh", metavar="V", help=variant_help)
    fl = add("flutter", cmd_flutter, "flutter and divergence boundaries against flight speed at a frozen time")
    fl.add_argument("--time", type=float, default=None, metavar="T", help=time_help)
    fl.add_argument("--max-speed", type=float, default=None, metavar="V",
                    help="top of the speed sweep [m/s], above 1 and at most 1e5 (default: three times the nominal "
                         "speed at --time)")
    fl.add_argument("--points", type=int, default=40, metavar="N",
                    help="number of sweep points, 2 to 10000 (default 40)")
    fl.add_argument("--closed-loop", action="store_true", help="rigid-body DOFs under the attitude hold")
    fl.add_argument("--out", default=None, metavar="DIR",
                    help="folder for flutter.csv (the tracked roots against speed and dynamic pressure, with its "
                    "sidecar flutter.csv.json), flutter.json (the --json document with its metadata), vg_vf.png "
                    "(slosh and elastic roots) and vg_vf_rigid.png (with the rigid-body roots) (created if missing)")
    fl.add_argument("--variant", default="rigid-elastic-slosh", metavar="V", help=variant_help)
    mg = add("margins", cmd_margins, "gain and phase margins of the attitude loop with flex and slosh modes")
    mg.add_argument("--time", type=float, default=None, metavar="T", help=time_help)
    mg.add_argument("--channel", default="pitch", help="pitch (default) or yaw")
    mg.add_argument("--variant", default="rigid-elastic-slosh", metavar="V", help=variant_help)
    mg.add_argument("--design", default="hold",
                    help="hold (the shipped rigid attitude hold, default) or classical (the reference design with "
                    "gyro blend, lead, notch, low-pass, delay and sampling)")
    mg.add_argument("--out", default=None, metavar="DIR",
                    help="also write into DIR (created if missing): margins.json (the --json document with its "
                    "metadata and the margins at every time), margins.csv and margins_modes.csv (per time and "
                    "channel, with sidecars), margins_against_time.png and loop_<channel>_max_q.png (Bode and "
                    "Nichols at max q), with the requirement lines")
    mg.add_argument("--times", type=int, default=8, metavar="N",
                    help="with --out: flight times from 10 s to 2 s before the end of thrust-vector control, >= 2 "
                    "(default 8), plus max q and --time")
    from rocketflex.studies import add_study_command

    add_study_command(sub)
    add_dispersion_command(sub)
    rp = add("report", cmd_report, "the whole chain on one vehicle: a Markdown and HTML report with figures")
    rp.add_argument("--out", default="report", metavar="DIR", help="output folder (default ./report)")
    rp.add_argument("--quick", action="store_true", help="the studies' quick modes (max q +- 3 s flights)")
    rp.add_argument("--workers", type=int, default=2, metavar="N",
                    help="processes for the four flights, >= 1 (default 2)")
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    with signals.interruptible():          # SIGINT and SIGTERM raise, so that every finally block runs
        return _run(args)


def _run(args) -> int:
    try:
        configure_runtime()                # BLAS in one thread (ROCKETFLEX_BLAS_THREADS), rocketflex/runtime.py
        validate(args)
        from rocketflex import progress

        with progress.silenced(bool(getattr(args, "json", False))):      # --json: no progress bar at all
            return args.func(args)
    except KeyboardInterrupt as err:       # Ctrl-C or SIGTERM: workers ended and folders marked on the way out
        return _interrupted(args, signals.interrupt_signal(err))
    except ArgumentError as err:          # said in the library's terms: name the flag instead
        flag = OPTION_OF.get(err.argument)
        print(f"rocketflex {args.command}: error: {err.named(flag) if flag else err}", file=sys.stderr)
        return 2
    except RocketflexError as err:
        print(f"rocketflex {args.command}: error: {err}", file=sys.stderr)
        return 2
    except BrokenPipeError:            # output piped into `head` or similar: stop quietly, no traceback
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 1
    except OSError as err:             # writing an output failed after all (disk full, a folder removed meanwhile)
        if signals.pending() is not None:
            return _interrupted(args, signals.pending())
        print(f"rocketflex {args.command}: error: {err}", file=sys.stderr)
        return 2
    except Exception:
        if signals.pending() is not None:       # CasADi reports an interrupt as its own RuntimeError
            return _interrupted(args, signals.pending())
        raise


def _interrupted(args, signum: int | None) -> int:
    signum = int(signals.signal.SIGINT) if signum is None else signum
    out = getattr(args, "out", None)
    where = f"; {out} is incomplete (see its INCOMPLETE file)" if out and (Path(out) / "INCOMPLETE").exists() else ""
    print(f"rocketflex {args.command}: interrupted ({signals.signal_name(signum)}){where}", file=sys.stderr)
    return 128 + signum


if __name__ == "__main__":
    sys.exit(main())
