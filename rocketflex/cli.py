"""The ``rocketflex`` command. Every command works on the built-in default vehicle when no file is given.

User mistakes (a bad vehicle file, a bad option value) print one line and exit with status 2.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

from rocketflex.errors import RocketflexError, VehicleError
from rocketflex.runtime import configure as configure_runtime

VEHICLE_HELP = "vehicle TOML file or built-in name (default: the built-in default vehicle)"


def _vehicle(args):
    from rocketflex.vehicle.io import load_vehicle

    return load_vehicle(args.vehicle)


def _dump(obj) -> None:
    print(json.dumps(obj, indent=2, allow_nan=False))


def _check_time(vehicle, t: float) -> float:
    t_end = vehicle.flight.t_final or max((e.cutoff_time for e in vehicle.engines), default=0.0)
    if not 0.0 <= t <= max(t_end, 0.0):
        raise VehicleError("--time", t, f"a time of flight in [0, {t_end:g}] s")
    return t


# ------------------------------------------------------------------------------------------------ commands
def cmd_check(args) -> int:
    from rocketflex.vehicle.mass import MassModel

    v = _vehicle(args)
    mp = MassModel(v).at(0.0)
    print(f"ok: {args.vehicle}: '{v.name}', {len(v.segments)} segments, {len(v.tanks)} tanks, "
          f"{len(v.engines)} engines, {len(v.boosters)} boosters, lift-off mass {mp.mass:.1f} kg")
    return 0


def mass_table(vehicle, step: float = 5.0) -> dict:
    from rocketflex.vehicle.mass import MassModel

    mm = MassModel(vehicle)
    t_end = vehicle.flight.t_final or max((e.cutoff_time for e in vehicle.engines), default=0.0)
    times = np.unique(np.concatenate([np.arange(0.0, t_end, step), [t_end],
                                      [e.cutoff_time for e in vehicle.engines if e.cutoff_time <= t_end]]))
    props = [mm.at(float(t)) for t in times]
    return {"times": [float(t) for t in times], "mass_kg": [p.mass for p in props],
            "cg_station_m": [p.cg_station for p in props],
            "inertia_kgm2": [[float(v) for v in np.diag(p.inertia)] for p in props]}


def cmd_mass(args) -> int:
    v = _vehicle(args)
    table = mass_table(v)
    if args.json:
        _dump(table)
        return 0
    print(f"{v.name}: mass properties (frozen liquid), body axes about the CG")
    print(f"{'t [s]':>8} {'mass [kg]':>12} {'CG station [m]':>15} {'Ixx':>11} {'Iyy':>11} {'Izz [kg m^2]':>13}")
    for t, m, s, inertia in zip(table["times"], table["mass_kg"], table["cg_station_m"], table["inertia_kgm2"],
                                strict=True):
        print(f"{t:8.1f} {m:12.1f} {s:15.3f} {inertia[0]:11.4g} {inertia[1]:11.4g} {inertia[2]:13.4g}")
    return 0


#: ``mass_model`` of a modal basis: how each tank's liquid enters the beam (rocketflex/structure/build.py)
MASS_MODELS = {
    "slosh-masses-removed": "slosh masses out of the beam, each tank's fixed mass in it (the slosh masses are "
                            "degrees of freedom of their own): the basis of the rigid-elastic-slosh model",
    "liquid-frozen": "liquid frozen into the beam, slosh masses at rest in it: the basis of the rigid-elastic model",
}


def mass_model_name(slosh: bool) -> str:
    """The ``mass_model`` key of the modal basis built with ``slosh`` (as ``modes_at(..., slosh=slosh)``)."""
    return "slosh-masses-removed" if slosh else "liquid-frozen"


def generalized_mass_unit(family: str) -> str:
    """Unit of a mode's generalized mass: torsion shapes are scaled to a peak twist of 1 rad (kg m^2), the other
    families to a peak translation of 1 m (kg) (docs/structure.md, section 8)."""
    return "kg m^2" if family == "torsion" else "kg"


def modes_summary(vehicle, t: float, slosh: bool = True) -> dict:
    """Free-free modes at ``t``; ``slosh``: the slosh masses are taken out of the beam (the basis of the
    rigid-elastic-slosh model, the default) or, with False, frozen into it (the rigid-elastic model's basis)."""
    from rocketflex.structure.build import modes_at

    basis = modes_at(vehicle, t, slosh=slosh)
    families: dict[str, list] = {f: [] for f in ("bend_y", "bend_z", "torsion", "axial")}
    for m in basis.modes:
        families.setdefault(m.family, []).append(
            {"index": m.index, "frequency_hz": m.omega / (2 * np.pi), "damping_ratio": m.damping_ratio,
             "generalized_mass": m.generalized_mass, "generalized_mass_unit": generalized_mass_unit(m.family)})
    return {"time": t, "families": families, "mass_model": mass_model_name(slosh)}


def cmd_modes(args) -> int:
    v = _vehicle(args)
    out = modes_summary(v, _check_time(v, args.time))
    if args.json:
        _dump(out)
        return 0
    print(f"{v.name}: free-free modes at t = {args.time:g} s, {MASS_MODELS[out['mass_model']]}; generalized mass "
          "for a unit peak translation (torsion: unit peak twist)")
    for fam, modes in out["families"].items():
        for m in modes:
            print(f"  {fam + '.' + str(m['index']):<12} {m['frequency_hz']:9.4f} Hz   zeta {m['damping_ratio']:.4f}"
                  f"   m_gen {m['generalized_mass']:.4g} {m['generalized_mass_unit']}")
    return 0


def slosh_summary(vehicle, t: float) -> dict:
    from rocketflex.propellant import tank_states
    from rocketflex.trajectory import nominal_trajectory

    traj = nominal_trajectory(vehicle)
    a_x = float(np.interp(t, traj.times, traj.axial_accel))
    tanks = []
    for ts in tank_states(vehicle, t, a_x):
        m = ts.model
        modes = [{"frequency_hz": float(m.frequencies_hz[k]), "slosh_mass_kg": float(m.slosh_masses[k]),
                  "station_m": float(ts.slosh_stations[k]), "pendulum_length_m": float(m.pendulum_lengths[k]),
                  "hinge_station_m": float(ts.hinge_stations[k]), "damping_ratio": float(m.damping_ratios[k])}
                 for k in range(len(m.slosh_masses))]
        tanks.append({"name": ts.name, "radius_m": ts.tank.radius, "fill_height_m": ts.fill_height,
                      "liquid_mass_kg": ts.liquid_mass, "axial_accel_mps2": a_x, "modes": modes,
                      "fixed_mass_kg": float(m.fixed_mass), "fixed_mass_station_m": ts.fixed_station})
    return {"time": t, "tanks": tanks}


def cmd_slosh(args) -> int:
    v = _vehicle(args)
    out = slosh_summary(v, _check_time(v, args.time))
    if args.json:
        _dump(out)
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
    from rocketflex.analysis.simulate import simulate
    from rocketflex.control import attitude_hold
    from rocketflex.eom.model import VARIANTS, build_model

    v = _vehicle(args)
    if args.variant not in VARIANTS:
        raise VehicleError("--variant", args.variant, "one of " + ", ".join(VARIANTS))
    t_end = v.flight.t_final or max((e.cutoff_time for e in v.engines), default=10.0)
    t_final = t_end if args.t_final is None else args.t_final
    if not 0 < t_final <= t_end:
        raise VehicleError("--t-final", t_final, f"a time in (0, {t_end:g}] s")
    model = build_model(v, args.variant)
    feedback = None if args.open_loop else attitude_hold(model)
    result = simulate(model, t_final, dt=args.dt, feedback=feedback, rtol=args.rtol, atol=args.atol,
                      progress=not args.json, backend=args.backend)
    if args.out:
        result.write(args.out)
    summary = result.summary()
    if args.json:
        _dump(summary)
    else:
        for k, val in summary.items():
            print(f"{k:>28}: {val}")
        if args.out:
            print(f"wrote {Path(args.out) / 'history.csv'}, history.npz and summary.json")
    return 0 if result.ok else 1


def _model(args, vehicle):
    from rocketflex.eom.model import VARIANTS, build_model

    if args.variant not in VARIANTS:
        raise VehicleError("--variant", args.variant, "one of " + ", ".join(VARIANTS))
    return build_model(vehicle, args.variant)


def _time_or_max_q(model, t):
    t_end = float(model.trajectory.times[-1])
    if t is None:
        return model.trajectory.time_of_max_q
    if not 0.0 <= t <= t_end:
        raise VehicleError("--time", t, f"a time of flight in [0, {t_end:g}] s")
    return t


def cmd_linearize(args) -> int:
    from rocketflex.analysis.linearize import linearize
    from rocketflex.analysis.stability import eigenmodes

    v = _vehicle(args)
    model = _model(args, v)
    lm = linearize(model, _time_or_max_q(model, args.time))
    if args.out:
        lm.save(args.out)
    modes = eigenmodes(lm)
    out = {"time": lm.time, "states": list(lm.states), "inputs": list(lm.inputs), "outputs": list(lm.outputs),
           "eigenvalues": [{"label": e.label, "real": e.eigenvalue.real, "imag": e.eigenvalue.imag,
                            "frequency_hz": e.frequency_hz, "damping_ratio": e.damping_ratio} for e in modes]}
    if args.json:
        _dump(out)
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
    from rocketflex.control import attitude_hold

    return attitude_hold(model)


def cmd_sweep(args) -> int:
    from rocketflex.analysis.stability import sweep

    v = _vehicle(args)
    model = _model(args, v)
    t = _time_or_max_q(model, args.time)
    lo, hi = args.range
    if not (np.isfinite(lo) and np.isfinite(hi) and hi > lo) or args.points < 2:
        raise VehicleError("--range/--points", (lo, hi, args.points), "A < B and at least 2 points")
    sw = sweep(model, args.param, np.linspace(lo, hi, args.points), time=t, closed_loop_gains=_gains(args, model),
               progress=not args.json)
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
        _write_sweep(args.out, sw, bounds)
    if args.json:
        _dump(out)
        return 0
    print(f"{v.name}: sweep of {args.param} from {lo:g} to {hi:g} ({args.points} points) at t = {t:.2f} s; "
          f"holds fixed: {sw.holds}")
    for b in bounds:
        print(f"  {b['kind']:<18} {b['label']:<24} {args.param} = {b[args.param]:.6g}   {b['frequency_hz']:.4f} Hz")
    if not bounds:
        print("  no stability boundary in the range")
    return 0


def _write_sweep(folder, sw, bounds) -> None:
    from rocketflex.plots import vg_vf

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    sw.to_dataframe().to_csv(folder / "sweep.csv", index=False)
    # draw the roots that matter: lightly damped or unstable somewhere in the sweep (not the well-damped
    # actuator and stable real rigid roots)
    zeta = sw.flutter.damping_ratios
    columns = [j for j in sw.flutter.distinct_modes if np.min(zeta[:, j]) < 0.2]
    fig = vg_vf(sw.flutter, columns=columns)
    fig.savefig(folder / "vg_vf.png", dpi=120)
    (folder / "boundaries.json").write_text(json.dumps(bounds, indent=2))


def cmd_flutter(args) -> int:
    from rocketflex.analysis.stability import sweep

    v = _vehicle(args)
    model = _model(args, v)
    t = _time_or_max_q(model, args.time)
    nominal = float(np.interp(t, model.trajectory.times, model.trajectory.speed))
    vmax = args.max_speed if args.max_speed is not None else 3 * max(nominal, 50.0)
    if not vmax > 1.0:
        raise VehicleError("--max-speed", vmax, "a speed above 1 m/s")
    sw = sweep(model, "speed", np.linspace(1.0, vmax, args.points), time=t, closed_loop_gains=_gains(args, model),
               progress=not args.json)
    rho = _density(model, t)
    bounds = [{"label": b["label"], "kind": b["kind"], "speed_mps": b["speed"],
               "dynamic_pressure_pa": 0.5 * rho * b["speed"] ** 2, "frequency_hz": b["frequency_hz"]}
              for b in sw.boundaries() if b.get("unstable_side", "above") == "above"]
    if args.json:
        _dump({"time": t, "boundaries": bounds})
        return 0
    print(f"{v.name}: flutter/divergence search at the frozen condition of t = {t:.2f} s, speed 1 to {vmax:.0f} m/s "
          f"({'closed loop' if args.closed_loop else 'open loop'})")
    for b in bounds:
        print(f"  {b['kind']:<18} {b['label']:<24} V = {b['speed_mps']:9.2f} m/s  "
              f"q = {b['dynamic_pressure_pa']:10.1f} Pa  {b['frequency_hz']:.4f} Hz")
    if not bounds:
        print("  no flutter or divergence boundary up to the maximum speed")
    return 0


def cmd_margins(args) -> int:
    from rocketflex.analysis.linearize import linearize
    from rocketflex.control import attitude_hold
    from rocketflex.design.margins import loop_margins

    v = _vehicle(args)
    model = _model(args, v)
    t = _time_or_max_q(model, args.time)
    if args.channel not in ("pitch", "yaw"):
        raise VehicleError("--channel", args.channel, "pitch or yaw")
    if args.design not in ("hold", "classical"):
        raise VehicleError("--design", args.design, "hold or classical")
    lm = linearize(model, t)
    if args.design == "classical":
        from rocketflex.design.classical import reference_design

        t_end = float(model.trajectory.times[-1])
        lms = [lm if abs(x - t) < 1e-9 else linearize(model, x) for x in sorted({10.0, float(t), t_end - 10.0})]
        m = reference_design(model, lms).margins(lm, channel=args.channel)
    else:
        m = loop_margins(lm, attitude_hold(model), channel=args.channel)
    out = m.to_dict()
    if args.json:
        _dump(out)
        return 0
    design = "shipped attitude hold" if args.design == "hold" else "classical reference design (docs/control-design.md)"
    print(f"{v.name} ({args.variant}): {args.channel} loop broken at the actuator command, {design}, t = {t:.2f} s")
    print(m.table())
    return 0


def cmd_report(args) -> int:
    from rocketflex.report import build_report

    v = _vehicle(args)
    if args.workers < 1:
        raise VehicleError("--workers", args.workers, "a positive number of processes")
    out = Path(args.out)
    log = None if args.json else (lambda line: print(line, flush=True))
    summary = build_report(v, out, source=args.vehicle, quick=args.quick, workers=args.workers, log=log)
    if args.json:
        print((out / "report.json").read_text())
    else:
        print(f"wrote {out / 'report.md'} and {out / 'report.html'} ({summary['timings_s']['total']:.0f} s)")
    return 0


def _density(model, t: float) -> float:
    from rocketflex.atmosphere import us76

    if not model.vehicle.flight.atmosphere:
        return 0.0
    return float(us76(float(np.interp(t, model.trajectory.times, model.trajectory.altitude))).density)


# ------------------------------------------------------------------------------------------------ parser
class _Parser(argparse.ArgumentParser):
    """argparse with one-line usage errors (plain argparse prints the usage block too); exit status 2."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="rocketflex", description="Coupled rigid-elastic-slosh dynamics of liquid "
                "rockets: vehicle data, modes, slosh, simulation, linearisation, stability, control margins, "
                "studies and a report of the whole chain.")
    sub = p.add_subparsers(dest="command", required=True)

    def add(name, fn, help_, vehicle_required=False, json_=True, time_default=None):
        sp = sub.add_parser(name, help=help_, description=help_)
        if vehicle_required:
            sp.add_argument("vehicle", help="vehicle TOML file or built-in name")
        else:
            sp.add_argument("vehicle", nargs="?", default="default", help=VEHICLE_HELP)
        if json_:
            sp.add_argument("--json", action="store_true", help="print machine-readable JSON")
        if time_default is not None:
            sp.add_argument("--time", type=float, default=time_default, help="time of flight [s] (default 0)")
        sp.set_defaults(func=fn)
        return sp

    add("check", cmd_check, "validate a vehicle file", vehicle_required=True, json_=False)
    add("mass", cmd_mass, "mass, CG and inertia against time of flight")
    add("modes", cmd_modes, "free-free elastic modes per family at a time of flight", time_default=0.0)
    add("slosh", cmd_slosh, "slosh analog of every tank at a time of flight", time_default=0.0)
    s = add("summary", cmd_summary, "mass, modes and slosh of a vehicle in one listing", json_=False)
    s.set_defaults(time=0.0, json=False)
    sim = add("simulate", cmd_simulate, "nonlinear flight simulation (IDAS) of a model variant")
    sim.add_argument("--variant", default="rigid-elastic-slosh",
                     help="rigid, rigid-elastic, rigid-slosh or rigid-elastic-slosh (default)")
    sim.add_argument("--t-final", type=float, default=None, help="end time [s] (default: end of the burn)")
    sim.add_argument("--open-loop", action="store_true", help="gimbals held at zero (no attitude hold)")
    sim.add_argument("--out", default=None, help="folder for history.csv, history.npz and summary.json")
    sim.add_argument("--dt", type=float, default=0.1, help="output time step [s] (default 0.1)")
    sim.add_argument("--rtol", type=float, default=1e-6, help="IDAS relative tolerance (default 1e-6)")
    sim.add_argument("--atol", type=float, default=1e-6, help="IDAS absolute tolerance (default 1e-6)")
    sim.add_argument("--backend", default=None, choices=("compiled", "vm"),
                     help="evaluation of the model: compiled (generated C, compiled once per model structure and "
                     "cached; the default where a C compiler exists) or vm (CasADi's virtual machine); default "
                     "$ROCKETFLEX_BACKEND, see docs/performance.md")
    variant_help = "rigid, rigid-elastic, rigid-slosh or rigid-elastic-slosh (default)"
    time_help = "time of flight [s] (default: time of maximum dynamic pressure)"
    lin = add("linearize", cmd_linearize, "exact linear model and labelled eigenvalues at a frozen flight time")
    lin.add_argument("--time", type=float, default=None, help=time_help)
    lin.add_argument("--out", default=None, help="export file, FILE.mat (MATLAB) or FILE.npz")
    lin.add_argument("--variant", default="rigid-elastic-slosh", help=variant_help)
    sw = add("sweep", cmd_sweep, "eigenvalue sweep of a parameter at a frozen flight time, with boundaries")
    sw.add_argument("--time", type=float, default=None, help=time_help)
    sw.add_argument("--param", required=True, help="speed, dynamic_pressure, time, fill, stiffness_scale or "
                    "slosh_damping_scale")
    sw.add_argument("--range", type=float, nargs=2, required=True, metavar=("A", "B"), help="parameter range")
    sw.add_argument("--points", type=int, default=40, help="number of sweep points (default 40)")
    sw.add_argument("--closed-loop", action="store_true", help="rigid-body DOFs under the attitude hold")
    sw.add_argument("--out", default=None, help="folder for sweep.csv, vg_vf.png and boundaries.json")
    sw.add_argument("--variant", default="rigid-elastic-slosh", help=variant_help)
    fl = add("flutter", cmd_flutter, "flutter and divergence boundaries against flight speed at a frozen time")
    fl.add_argument("--time", type=float, default=None, help=time_help)
    fl.add_argument("--max-speed", type=float, default=None,
                    help="top of the speed sweep [m/s] (default: three times the nominal speed at --time)")
    fl.add_argument("--points", type=int, default=40, help="number of sweep points (default 40)")
    fl.add_argument("--closed-loop", action="store_true", help="rigid-body DOFs under the attitude hold")
    fl.add_argument("--variant", default="rigid-elastic-slosh", help=variant_help)
    from rocketflex.studies import add_study_command

    add_study_command(sub)
    mg = add("margins", cmd_margins, "gain and phase margins of the attitude loop with flex and slosh modes")
    mg.add_argument("--time", type=float, default=None, help=time_help)
    mg.add_argument("--channel", default="pitch", help="pitch (default) or yaw")
    mg.add_argument("--variant", default="rigid-elastic-slosh", help=variant_help)
    mg.add_argument("--design", default="hold",
                    help="hold (the shipped rigid attitude hold, default) or classical (the reference design with "
                    "gyro blend, lead, notch, low-pass, delay and sampling)")
    rp = add("report", cmd_report, "the whole chain on one vehicle: a Markdown and HTML report with figures")
    rp.add_argument("--out", default="report", help="output folder (default ./report)")
    rp.add_argument("--quick", action="store_true", help="the studies' quick modes (max q +- 3 s flights)")
    rp.add_argument("--workers", type=int, default=2, help="processes for the four flights (default 2)")
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        configure_runtime()                # BLAS in one thread (ROCKETFLEX_BLAS_THREADS), rocketflex/runtime.py
        return args.func(args)
    except RocketflexError as err:
        print(f"rocketflex {args.command}: error: {err}", file=sys.stderr)
        return 2
    except BrokenPipeError:            # output piped into `head` or similar: stop quietly, no traceback
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 1


if __name__ == "__main__":
    sys.exit(main())
