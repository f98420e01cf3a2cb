"""The reduced four-DOF flutter model (flutter4: bending y, bending z, torsion, slosh) with and without slosh,
on the synthetic flared vehicle and on the vehicle at max q: flutter speed and frequency, or (no flutter) the
damping trends; one V-g/V-f figure per case with the frozen liquid (left) and with slosh (right).

Reduced against full (seed Fig. 20): the roots of flutter4 at the vehicle's max-q speed against the labelled
roots of the full linearised ``rigid-elastic-slosh`` model at the same frozen time (closed under the shipped
attitude hold, since the open-loop rigid body diverges), and the free responses of both to the same initial
first-bending displacement. Flutter response with and without the slosh inertial force (seed Fig. 21): flutter4
on the synthetic case just above its flutter speed, y, z and torsion coordinates, slosh free against frozen.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from scipy.linalg import expm

import rocketflex as rf
from rocketflex.analysis.eigen import eig_first_order, label_eigenvectors, modal_properties
from rocketflex.models.flutter4 import flutter4_matrices, params_from_vehicle, synthetic_params, time_response
from rocketflex.plots import time_histories, vg_vf

Q0 = 0.01               # initial first-bending coordinate (unit-peak-translation shapes: ~1 cm at the nose)


def _case(params, n: int, v_max: float | None = None) -> tuple[dict, dict]:
    res = {s: rf.flutter4_speed(params, slosh=s, v_max=v_max, n=n) for s in (False, True)}
    rows = {}
    for s, r in res.items():
        rows["with_slosh" if s else "frozen_liquid"] = {
            "kind": r["kind"], "flutter_speed_mps": r["flutter_speed_mps"], "frequency_hz": r["frequency_hz"],
            "dynamic_pressure_pa": r["dynamic_pressure_pa"], "mechanism": r["mechanism"], "message": r["message"],
            "v_max_mps": r["v_max"],
            "damping_trends": [{k: t[k] for k in ("label", "frequency_hz_0", "frequency_hz_vmax", "damping_ratio_0",
                                                  "damping_ratio_vmax", "min_damping_ratio", "speed_of_min_mps")}
                               for t in r["damping_trends"]]}
    fr, ws = rows["frozen_liquid"], rows["with_slosh"]
    effect = {"flutters_frozen": fr["flutter_speed_mps"] is not None,
              "flutters_with_slosh": ws["flutter_speed_mps"] is not None,
              "delta_flutter_speed_mps": None, "relative_flutter_speed_change": None, "delta_frequency_hz": None}
    if effect["flutters_frozen"] and effect["flutters_with_slosh"]:
        dv = ws["flutter_speed_mps"] - fr["flutter_speed_mps"]
        effect.update(delta_flutter_speed_mps=dv, relative_flutter_speed_change=dv / fr["flutter_speed_mps"],
                      delta_frequency_hz=ws["frequency_hz"] - fr["frequency_hz"])
    rows["slosh_effect"] = effect
    return rows, res


def _figure(res: dict, title: str, path: Path) -> None:
    fig = Figure(figsize=(13.0, 7.0))
    axes = fig.subplots(2, 2, sharex=True)
    for col, s in enumerate((False, True)):
        r = res[s]
        sw = r["sweep"]
        ax_g, ax_f = axes[0, col], axes[1, col]
        vg_vf(sw, ax_g, ax_f)
        ax_g.set_title(("with slosh" if s else "frozen liquid") + ": " +
                       (f"{r['kind']} at {r['flutter_speed_mps']:.0f} m/s, {r['frequency_hz']:.3f} Hz"
                        if r["flutter_speed_mps"] is not None else f"no boundary up to {r['v_max']:.0f} m/s"),
                       fontsize=10)
        ax_g.set_xlabel("")
        ax_f.set_xlabel("flight speed V [m/s] (density, Mach, thrust frozen)")
        ax_g.legend(fontsize=7, loc="upper left")      # one legend per column: the panels share the colours
        if ax_f.get_legend() is not None:
            ax_f.get_legend().remove()
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def run(vehicle, out, quick: bool = False) -> dict:
    out = Path(out)
    n = 150 if quick else 400
    syn = synthetic_params()
    syn_rows, syn_res = _case(syn, n)
    _figure(syn_res, "flutter4, synthetic flared vehicle (tank at mid-body, 4000 kg, 0.5 Hz)",
            out / "vgvf_synthetic.png")
    pv = params_from_vehicle(vehicle)
    veh_rows, veh_res = _case(pv, n)
    _figure(veh_res, f"flutter4, {vehicle.name} at max q (t = {pv.time:.1f} s, V = {pv.reference_speed:.0f} m/s), "
            f"slosh tank {pv.tank}", out / "vgvf_vehicle.png")
    summary = {"study": "flutter_with_slosh", "vehicle": vehicle.name, "quick": quick, "sweep_points": n,
               "synthetic": syn_rows,
               "vehicle_case": {"time_s": pv.time, "reference_speed_mps": pv.reference_speed, "tank": pv.tank,
                                **veh_rows},
               "reduced_vs_full": _reduced_vs_full(vehicle, pv, out, 3.0 if quick else 6.0),
               "flutter_response": _flutter_response(syn, syn_rows, out)}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def _roots(M, C, K, names):
    lam, vec = eig_first_order(M, C, K)
    labels = label_eigenvectors(vec, names, n_q=len(names))
    f, z = modal_properties(lam)
    return {lab: (float(fi), float(zi)) for lab, fi, zi, li in sorted(zip(labels, f, z, lam, strict=True),
                                                                       key=lambda r: -r[3].imag) if li.imag > 0}


def _freq_and_decay(t, y):
    """Mean frequency from the zero crossings and the decay rate from the log of the successive peaks."""
    s = np.signbit(y)
    cross = np.flatnonzero(s[1:] != s[:-1])
    if len(cross) < 3:
        return None, None
    tc = t[cross] - y[cross] * (t[cross + 1] - t[cross]) / (y[cross + 1] - y[cross])
    f = (len(tc) - 1) / (2.0 * (tc[-1] - tc[0]))
    peaks = [np.max(np.abs(y[a:b])) for a, b in zip(cross[:-1], cross[1:], strict=True)]
    tp = 0.5 * (tc[:-1] + tc[1:])
    rate = -np.polyfit(tp, np.log(peaks), 1)[0] if len(peaks) > 2 else None
    return float(f), (None if rate is None else float(rate))


def _reduced_vs_full(vehicle, pv, out, t_final):
    from rocketflex.analysis.stability import closed_loop

    V = pv.reference_speed
    names = pv.names(True)
    red = _roots(*flutter4_matrices(pv, V, True), names)
    model = rf.build_model(vehicle, "rigid-elastic-slosh")
    lm = closed_loop(rf.linearize(model, pv.time), model, rf.attitude_hold(model))
    full = {}
    for m in rf.eigenmodes(lm):
        if m.eigenvalue.imag > 0:
            full.setdefault(m.label, (m.frequency_hz, m.damping_ratio))
    rows = []
    for lab, (f_r, z_r) in red.items():
        key = lab.removeprefix("eta.")
        f_f, z_f = full.get(key, (None, None))
        rows.append({"mode": key, "reduced_frequency_hz": f_r, "full_frequency_hz": f_f,
                     "reduced_damping_ratio": z_r, "full_damping_ratio": z_f,
                     "relative_frequency_difference": None if f_f is None else (f_r - f_f) / f_f})
    # free responses from the same initial first-bending coordinate
    t, q = time_response(pv, V, [Q0 if nm == "eta.bend_y.1" else 0.0 for nm in names], t_final, True, 601)
    x0 = np.zeros(lm.A.shape[0])
    x0[lm.states.index("eta.bend_y.1")] = Q0
    step = expm(lm.A * (t[1] - t[0]))
    X = np.empty((t.size, x0.size))
    X[0] = x0
    for k in range(1, t.size):
        X[k] = step @ X[k - 1]
    resp = {}
    panels = []
    for nm, unit, scale in (("eta.bend_y.1", "[mm]", 1e3), (f"slosh.{pv.tank}.1.y", "[mm]", 1e3)):
        y_red, y_full = q[:, names.index(nm)], X[:, lm.states.index(nm)]
        if nm == "eta.bend_y.1":        # a clean damped oscillation: its frequency and decay rate
            (f_red, r_red), (f_full, r_full) = _freq_and_decay(t, y_red), _freq_and_decay(t, y_full)
            resp["bend_y.1_oscillation"] = {"reduced_frequency_hz": f_red, "full_frequency_hz": f_full,
                                            "reduced_decay_rate_1ps": r_red, "full_decay_rate_1ps": r_full}
        resp[nm] = {"peak_reduced": float(np.abs(y_red).max()),
                    "peak_full": float(np.abs(y_full).max()),
                    "relative_rms_difference": float(np.sqrt(np.mean((y_red - y_full) ** 2) / np.mean(y_full ** 2)))}
        panels.append((f"{nm} {unit}", {"flutter4 (reduced)": (t, scale * y_red),
                                        "full linear model, attitude hold": (t, scale * y_full)}))
    fig = time_histories(panels, xlabel=f"time after the initial condition [s] (frozen at t = {pv.time:.1f} s)",
                         title=f"{vehicle.name} at max q: free response to eta.bend_y.1 = {Q0:g}, reduced vs full",
                         legend_panel=0)
    fig.savefig(out / "reduced_vs_full.png", dpi=100)
    return {"speed_mps": V, "roots": rows, "response": resp, "full_model_states": len(lm.states)}


def _flutter_response(syn, syn_rows, out):
    v_f = syn_rows["frozen_liquid"]["flutter_speed_mps"]
    v_s = syn_rows["with_slosh"]["flutter_speed_mps"]
    if v_f is None or v_s is None:
        return {"speed_mps": None, "message": "the synthetic case has no flutter"}
    V = 0.5 * (v_f + v_s)          # between the two flutter speeds: one model flutters, the other does not
    res, panels = {}, []
    traces = {}
    for slosh in (True, False):
        names = syn.names(slosh)
        q0 = [Q0 if nm == "eta.bend_y.1" else (0.2 * Q0 if nm in ("eta.bend_z.1", "eta.torsion.1") else 0.0)
              for nm in names]
        t, q = time_response(syn, V, q0, 10.0, slosh, 1001)
        traces[slosh] = (t, q, names)
        growth = {}
        for nm in ("eta.bend_y.1", "eta.bend_z.1", "eta.torsion.1"):
            y = q[:, names.index(nm)]
            half = len(t) // 2
            growth[nm] = float(np.abs(y[half:]).max() / max(np.abs(y[:half]).max(), 1e-300))
        res["with_slosh" if slosh else "frozen_liquid"] = {"growth_second_half_over_first": growth}
    for nm, label, fn in (("eta.bend_y.1", "|bend_y.1| [mm], log", np.abs), ("eta.bend_z.1", "bend_z.1 [mm]", None),
                          ("eta.torsion.1", "torsion.1 coord. [1e-3]", None)):
        f = fn or np.asarray
        panels.append((label, {("with slosh" if s else "slosh frozen"): (tr[0], 1e3 * f(tr[1][:, tr[2].index(nm)]))
                               for s, tr in traces.items()}))
    fig = time_histories(panels, xlabel="time [s]", legend_panel=0,
                         title=f"flutter4, synthetic case at V = {V:.0f} m/s: between the flutter speeds\n"
                               f"with slosh ({v_s:.0f} m/s) and with the liquid frozen ({v_f:.0f} m/s)")
    fig.axes[0].set_yscale("log")
    fig.savefig(out / "flutter_response.png", dpi=100)
    return {"speed_mps": V, "flutter_speed_with_slosh_mps": v_s, "flutter_speed_frozen_mps": v_f, **res}
