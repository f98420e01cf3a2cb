"""Closed-loop flight through the vehicle's wind shear and 1-cosine gust near max q (rigid-elastic-slosh model,
shipped attitude hold): angle of attack, bending deflection and slosh through the gust, and whether the bending
and slosh oscillations decay after it.

The oscillation amplitude of a signal is its deviation from a 1 s moving average (the quasi-static response to
the steady wind is not an oscillation); it is compared in the 2 s after the gust and in the last 2 s of the run.
The run starts before the gust (quick 4 s, full 8 s) from the trimmed state (static deflections, gimbal angles,
controller command at the trim value). quick: to 6 s after the gust's end; full: to 15 s after.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

import rocketflex as rf

DT = 0.02


def _oscillation(x: np.ndarray, dt: float) -> np.ndarray:
    n = max(1, int(round(1.0 / dt)))
    kernel = np.ones(n) / n
    mean = np.convolve(np.pad(x, (n // 2, n - 1 - n // 2), mode="edge"), kernel, mode="valid")
    return x - mean


def _bending(result) -> np.ndarray:
    cy = [i for i, n in enumerate(result.output_names) if n.startswith("disp.y.")]
    cz = [i for i, n in enumerate(result.output_names) if n.startswith("disp.z.")]
    return np.hypot(result.outputs[:, cy], result.outputs[:, cz])[:, 0]      # at the nose (station 0)


def run(vehicle, out, quick: bool = False) -> dict:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    gust = vehicle.flight.wind.gust
    model = rf.build_model(vehicle, "rigid-elastic-slosh")
    traj = model.trajectory
    if gust is None:
        raise ValueError("gust_response: the vehicle has no flight.wind.gust")
    t_in = float(np.interp(gust.altitude, traj.altitude, traj.times))
    t_out = float(np.interp(gust.altitude + 2 * gust.thickness, traj.altitude, traj.times))
    t0, t1 = t_in - (4.0 if quick else 8.0), t_out + (6.0 if quick else 15.0)
    # start from the trimmed state (static elastic and slosh deflections, gimbal angles) with the controller's
    # command state at the trim command, so that the run shows the gust, not a start transient
    op = rf.operating_point(model, t0)
    x0 = np.concatenate([op.x, op.u[:3]])
    res = rf.simulate(model, t1, t0=t0, x0=x0, dt=DT, feedback=rf.attitude_hold(model))
    t = res.times
    bend = _bending(res)
    slosh_names = [n for n in res.output_names if n.startswith("slosh.core_lox.1.")]
    slosh = np.hypot(res.signal(slosh_names[0]), res.signal(slosh_names[1])) if slosh_names else 0 * t
    alpha = np.degrees(res.signal("alpha_total"))
    osc_b, osc_s = _oscillation(bend, DT), _oscillation(slosh, DT)
    after = (t >= t_out) & (t <= t_out + 2.0)
    end = t >= t[-1] - 2.0
    summary = {
        "status": res.status, "t_start_s": t0, "t_end_s": float(t[-1]), "gust_in_s": t_in, "gust_out_s": t_out,
        "gust_peak_mps": gust.speed, "max_alpha_deg": float(alpha.max()),
        "max_q_alpha_pa_rad": float(np.max(res.signal("dynamic_pressure") * np.radians(alpha))),
        "max_nose_bending_deflection_m": float(bend.max()),
        "bending_oscillation_after_gust_m": float(np.abs(osc_b[after]).max()),
        "bending_oscillation_at_end_m": float(np.abs(osc_b[end]).max()),
        "slosh_core_lox_oscillation_after_gust_m": float(np.abs(osc_s[after]).max()),
        "slosh_core_lox_oscillation_at_end_m": float(np.abs(osc_s[end]).max()),
    }
    summary["bending_decay_ratio"] = summary["bending_oscillation_at_end_m"] / max(
        summary["bending_oscillation_after_gust_m"], 1e-300)
    summary["slosh_decay_ratio"] = summary["slosh_core_lox_oscillation_at_end_m"] / max(
        summary["slosh_core_lox_oscillation_after_gust_m"], 1e-300)
    fig = Figure(figsize=(8, 7.5))
    axes = fig.subplots(3, 1, sharex=True)
    for ax, y, label in ((axes[0], alpha, "total angle of attack [deg]"),
                         (axes[1], 100 * bend, "nose bending deflection [cm]"),
                         (axes[2], 100 * slosh, "core LOX slosh displacement [cm]")):
        ax.plot(t, y, lw=1.2)
        ax.axvspan(t_in, t_out, color="tab:orange", alpha=0.2, label="1-cosine gust")
        ax.set_ylabel(label)
        ax.grid(True, lw=0.4, alpha=0.6)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[2].set_xlabel("time of flight [s]")
    axes[0].set_title(f"through the {gust.speed:g} m/s gust at {gust.altitude / 1000:g} km, attitude hold on")
    fig.tight_layout()
    fig.savefig(out / "gust_response.png", dpi=110)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary
