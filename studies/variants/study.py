"""The four model variants on the same flight (attitude hold on): max angle of attack, max bending deflection,
max slosh displacement and the first modal frequencies; alpha and bending-deflection histories overlaid.

quick: a 6 s window centred on max q (from the nominal state there); full: the whole burn from lift-off.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

import rocketflex as rf
from rocketflex.analysis.simulate import ALPHA_GATE_AIRSPEED
from rocketflex.eom.model import VARIANTS
from rocketflex.studies import nominal_flight


def _bending_history(result) -> np.ndarray:
    cy = [i for i, n in enumerate(result.output_names) if n.startswith("disp.y.")]
    cz = [i for i, n in enumerate(result.output_names) if n.startswith("disp.z.")]
    if not cy:
        return np.zeros(len(result.times))
    return np.max(np.hypot(result.outputs[:, cy], result.outputs[:, cz]), axis=1)


def _first_frequencies(model, t: float, elastic: bool, slosh: bool) -> dict:
    """First free-free bending/torsion frequency of the variant's own modal basis (liquid frozen in the
    elastic variant, slosh masses taken out of the beam in the elastic-slosh variant, as in ``build_model``)
    and the lowest slosh frequency, at time t."""
    vehicle = model.vehicle
    a_x = float(np.interp(t, model.trajectory.times, model.trajectory.axial_accel))
    out = {"first_bending_hz": None, "first_torsion_hz": None, "first_slosh_hz": None, "first_slosh_tank": None}
    if elastic:
        basis = rf.modes_at(vehicle, t, slosh=slosh, axial_accel=a_x)
        f = {fam: [m.omega / (2 * np.pi) for m in basis.modes if m.family == fam]
             for fam in ("bend_y", "bend_z", "torsion")}
        out["first_bending_hz"] = float(min(f["bend_y"] + f["bend_z"]))
        out["first_torsion_hz"] = float(min(f["torsion"])) if f["torsion"] else None
    if slosh:
        tanks = [(float(f), ts.name) for ts in rf.slosh_summary(vehicle, t).tanks for f in ts.model.frequencies_hz]
        if tanks:
            out["first_slosh_hz"], out["first_slosh_tank"] = min(tanks)
    return out


def run(vehicle, out, quick: bool = False) -> dict:
    out = Path(out)
    rows, hist = [], {}
    t_mid = None
    for variant, (elastic, slosh) in VARIANTS.items():
        model, res = nominal_flight(vehicle, variant, quick)       # shared with the other flight studies
        t_mid = float(model.trajectory.time_of_max_q)
        t0 = float(res.times[0])
        s = res.summary()
        alpha = np.degrees(np.hypot(res.signal("alpha"), res.signal("beta")))
        alpha = np.where(res.signal("airspeed") > ALPHA_GATE_AIRSPEED, alpha, np.nan)
        hist[variant] = (res.times, alpha, _bending_history(res))
        row = {"variant": variant, "status": s["status"], "t0": t0, "t_final": s["t_final"],
               "max_alpha_deg": s["max_abs_alpha_deg"], "max_bending_deflection_m": s["max_bending_deflection_m"],
               "max_bending_moment_nm": s["max_bending_moment_nm"],
               "max_slosh_displacement_m": s["max_slosh_displacement_m"],
               "n_elastic_modes": len(model.layout.modes), "n_slosh_modes": len(model.layout.slosh)}
        row.update(_first_frequencies(model, t_mid, elastic, slosh))
        rows.append(row)
    ref = rows[0]["max_alpha_deg"]
    # max alpha is None when no sample is above the angle-of-attack gate (e.g. a quick window on a vacuum vehicle)
    spread = max((abs(r["max_alpha_deg"] - ref) / ref for r in rows if r["max_alpha_deg"] is not None),
                 default=0.0) if ref else 0.0
    summary = {"study": "variants", "vehicle": vehicle.name, "quick": quick, "time_of_max_q": t_mid,
               "window_s": [rows[0]["t0"], rows[0]["t_final"]], "variants": rows,
               "max_alpha_relative_spread": spread,
               "elastic_variants_bend": [r["variant"] for r in rows if r["max_bending_deflection_m"] > 0.0],
               "slosh_variants_slosh": [r["variant"] for r in rows if r["max_slosh_displacement_m"] > 0.0]}
    _plot(hist, out / "variants_alpha_bending.png", quick, t_mid)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def _plot(hist, path, quick, t_q) -> None:
    fig = Figure(figsize=(8.0, 6.5))
    ax_a, ax_b = fig.subplots(2, 1, sharex=True)
    styles = {"rigid": ("k", "-", 2.4), "rigid-elastic": ("C0", "--", 1.6), "rigid-slosh": ("C1", "-.", 1.6),
              "rigid-elastic-slosh": ("C3", ":", 2.0)}
    for variant, (t, alpha, bend) in hist.items():
        c, ls, lw = styles[variant]
        ax_a.plot(t, alpha, color=c, ls=ls, lw=lw, label=variant)
        ax_b.plot(t, bend * 100.0, color=c, ls=ls, lw=lw, label=variant)
    for ax in (ax_a, ax_b):
        ax.axvline(t_q, color="0.5", lw=0.8, ls=":")
        ax.grid(True, lw=0.4, alpha=0.6)
        ax.legend(fontsize=8, loc="best")
    ax_a.set_ylabel("total angle of attack [deg]")
    ax_b.set_ylabel("max bending deflection [cm]")
    ax_b.set_xlabel("time of flight [s]" + ("  (dotted: max q)" if t_q is not None else ""))
    ax_a.set_title(("quick: window around max q" if quick else "whole burn") + ", attitude hold on", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
