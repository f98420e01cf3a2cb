"""Aeroelasticity of the flying vehicle (rigid-elastic-slosh model, shipped attitude hold; seed Figs. 9-12).

* the first four free-free mode shapes of each family (bend_y, bend_z, torsion, axial, booster) at max q, with the
  slosh masses out of the beam as in the rigid-elastic-slosh model (``modes_at(vehicle, t_q, slosh=True)``);
* the generalized coordinates ``eta.<family>.<k>`` of the flight (every mode the model carries: four per bending
  plane, two torsion, two axial, three booster by default), their RMS and peak, and the dominant mode of each
  family (largest RMS; the shapes are normalised to a largest core translation of 1 m, torsion to 1 rad, so within
  a family the coordinates compare as deflection amplitudes);
* the aerodynamic force and moment caused by elastic deformation and motion (``force|moment.aero_elastic.*``)
  and their elastic-velocity ("damping") part (``force|moment.aero_elastic_damping.*``), peaks and the ratio of the
  peaks to those of the whole aerodynamic force and moment.

quick: the ``nominal_flight`` window (max q +- 3 s, from the nominal state there); full: the whole burn from lift-off.
Both are sampled every 0.01 s (Nyquist 50 Hz, above every modelled mode; the flights are shared with
studies/coupling through ``nominal_flight``'s memo).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

import rocketflex as rf
from rocketflex.plots import mode_shapes, time_histories
from rocketflex.studies import nominal_flight

VARIANT = "rigid-elastic-slosh"
SHAPE_FAMILIES = ("bend_y", "bend_z", "torsion", "axial", "booster")
N_SHAPES = 4
DT = 0.01               # s, output step (Nyquist 50 Hz: above every modelled mode); the same in studies/coupling


def _frequencies(vehicle, model, t: float, a_x: float) -> tuple[dict, object]:
    """Frequencies [Hz] of each family at time t (the first N_SHAPES, or as many as the model carries), and the
    basis."""
    present = [f for f in SHAPE_FAMILIES if f != "booster" or vehicle.boosters]
    counts = {f: max(N_SHAPES, sum(1 for n in model.layout.modes if n.startswith(f + "."))) for f in present}
    basis = rf.modes_at(vehicle, t, n_per_family=counts, slosh=True, axial_accel=a_x)
    return {f: [float(x) for x in basis.frequencies_hz(f)] for f in present}, basis


def _coordinates(result, model, freqs: dict) -> dict:
    """RMS, standard deviation and peak of every generalized coordinate, grouped by family, and the dominant mode.

    ``frequency_hz`` is the k-th frequency of the family at max q (``freqs``); ``resolved`` says whether it is below
    the Nyquist frequency of the output grid (otherwise the sampled peak and oscillation are unreliable).
    """
    nyquist = 0.5 / float(result.times[1] - result.times[0])
    fams: dict = {}
    for name in model.layout.modes:
        fam, k = name.rsplit(".", 1)
        x = result.signal(f"eta.{name}")
        f_k = freqs[fam][int(k) - 1]
        fams.setdefault(fam, {})[k] = {"rms": float(np.sqrt(np.mean(x ** 2))), "std": float(np.std(x)),
                                       "peak": float(np.max(np.abs(x))), "frequency_hz": f_k,
                                       "resolved": bool(f_k < nyquist)}
    out = {}
    for fam, modes in fams.items():
        modes = dict(sorted(modes.items(), key=lambda kv: int(kv[0])))
        dom = max(modes, key=lambda k: modes[k]["rms"])
        rms = sorted((m["rms"] for m in modes.values()), reverse=True)
        out[fam] = {"modes": modes, "dominant_mode": int(dom),
                    "dominance_ratio": rms[0] / rms[1] if len(rms) > 1 and rms[1] > 0 else None}
    return out


def _peak(x: np.ndarray) -> float:
    return float(np.max(np.abs(x)))


def _loads(result) -> dict:
    """Peaks of the elastic aerodynamic force/moment, their damping part and the whole aerodynamic load; ratios."""
    out = {}
    for kind, unit in (("force", "n"), ("moment", "nm")):
        sig = {src: {ax: result.signal(f"{kind}.{src}.{ax}") for ax in "xyz"}
               for src in ("aero", "aero_elastic", "aero_elastic_damping")}
        block = {}
        for ax in ("x", "y", "z", "lateral"):
            peaks = {src: _peak(np.hypot(s["y"], s["z"]) if ax == "lateral" else s[ax]) for src, s in sig.items()}
            p_tot, p_el, p_d = peaks["aero"], peaks["aero_elastic"], peaks["aero_elastic_damping"]
            block[ax] = {f"peak_aero_{unit}": p_tot, f"peak_aero_elastic_{unit}": p_el,
                         f"peak_aero_elastic_damping_{unit}": p_d,
                         "elastic_to_aero_peak_ratio": p_el / p_tot if p_tot > 0 else None,
                         "damping_to_elastic_peak_ratio": p_d / p_el if p_el > 0 else None}
        out[kind] = block
    return out


def run(vehicle, out, quick: bool = False) -> dict:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    model, res = nominal_flight(vehicle, VARIANT, quick, dt=DT)
    traj = model.trajectory
    t_q = float(traj.time_of_max_q)
    a_x = float(np.interp(t_q, traj.times, traj.axial_accel))
    freqs, basis = _frequencies(vehicle, model, t_q, a_x)
    coords = _coordinates(res, model, freqs)
    loads = _loads(res)
    summary = {
        "study": "aeroelasticity", "vehicle": vehicle.name, "variant": VARIANT, "quick": quick,
        "status": res.status, "output_dt_s": float(res.times[1] - res.times[0]),
        "window_s": [float(res.times[0]), float(res.times[-1])], "time_of_max_q": t_q,
        "modal_frequencies_hz_at_max_q": freqs,
        "model_modes_per_family": {f: len(c["modes"]) for f, c in coords.items()},
        "generalized_coordinates": coords,
        "dominant_mode": {f: c["dominant_mode"] for f, c in coords.items()},
        "elastic_aero_loads": loads,
    }
    _plots(out, basis, res, model, t_q, quick)
    (out / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False))
    return summary


def _plots(out: Path, basis, res, model, t_q: float, quick: bool) -> None:
    window = "max q \u00b1 3 s" if quick else "whole burn"
    fig = mode_shapes(basis, [f for f in SHAPE_FAMILIES if basis.family(f)], n=N_SHAPES,
                      title=f"first {N_SHAPES} free-free modes per family at max q (t = {t_q:.1f} s), "
                            "slosh masses out of the beam")
    fig.savefig(out / "aeroelasticity_mode_shapes.png", dpi=110)

    t = res.times
    marks = [(t_q, "max q")]
    panels = []
    units = {"torsion": ("[µrad]", 1e6)}
    for fam in ("bend_y", "bend_z", "axial", "torsion", "booster"):
        names = sorted((n for n in model.layout.modes if n.startswith(fam + ".")), key=lambda n: int(n.split(".")[1]))
        if not names:
            continue
        unit, scale = units.get(fam, ("[mm]", 1e3))
        panels.append((f"eta.{fam}.k {unit}",
                       {f"k = {n.split('.')[1]}": (t, scale * res.signal(f"eta.{n}")) for n in names}))
    fig = time_histories(panels, title=f"generalized coordinates, {VARIANT}, attitude hold on ({window})",
                         marks=marks, panel_height=1.9)
    for ax in fig.axes:
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.set_size_inches(9.0, fig.get_size_inches()[1])
    fig.tight_layout()
    fig.savefig(out / "aeroelasticity_generalized_coordinates.png", dpi=110)

    for kind, unit, scale, fname in (("force", "kN", 1e-3, "aeroelasticity_elastic_aero_force.png"),
                                     ("moment", "kN m", 1e-3, "aeroelasticity_elastic_aero_moment.png")):
        panels = []
        for src, label in (("aero_elastic", "elastic"), ("aero_elastic_damping", "elastic velocity"),
                           ("aero", "whole")):
            panels.append((f"{label} [{unit}]",
                           {f"{ax} axis": (t, scale * res.signal(f"{kind}.{src}.{ax}")) for ax in "xyz"}))
        fig = time_histories(panels, title=f"aerodynamic {kind}" + (" about the CG" if kind == "moment" else "")
                             + f", body axes ({window}): the part caused by elastic deformation and motion,\n"
                             f"its elastic-velocity (damping) part, and the whole aerodynamic {kind}",
                             marks=marks, legend_panel=0, width=8.5)
        fig.savefig(out / fname, dpi=110)
