"""Propellant slosh on the study flight of the rigid-elastic-slosh model (attitude hold on, the vehicle's wind,
shear and gust): slosh displacement in the two tanks with the largest slosh masses at max q, the slosh inertial
force and moment, and the slosh inertial force against the aerodynamic force (seed paper Figs. 13-15); the dominant
slosh frequency measured from the response against the frequency of the tank's slosh analog.

The flight is :func:`rocketflex.studies.nominal_flight` (quick: max q +- 3 s from the nominal state there, liquid at
rest in the tanks; full: the whole burn from lift-off). ``force.slosh_inertia`` is the inertial force of the slosh
masses' motion relative to the body frame (relative and Coriolis accelerations, tank elastic motion included),
about the CG. The dominant frequency of a tank is the peak of the amplitude spectrum of its first slosh mode's
lateral displacement (y and z together; linear trend removed, Hann window, zero-padded), in the whole quick window
or, in full mode, in max q +- 5 s and in successive 10 s windows over the burn (compared where the spectral
amplitude is at least 1 mm), searched between 0.5 and 2 times the
analog's first-mode frequency (:func:`rocketflex.slosh.tanks.slosh_summary`) at the window's centre and compared with it
(below that band the slosh masses follow the closed-loop rigid attitude motion, about 0.2 Hz: a forced response,
not the slosh frequency).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

import rocketflex as rf
from rocketflex.plots import time_histories
from rocketflex.studies import nominal_flight

VARIANT = "rigid-elastic-slosh"
HALF_WINDOW = 5.0             # s, full mode: frequency windows of 2 x this
MAXQ_HALF_WINDOW = 5.0        # s, full mode: spectrum window around max q
MIN_AMPLITUDE_CM = 0.1        # frequency windows compared with the analog only where the slosh oscillates
SLOSH_BAND = (0.5, 2.0)       # the dominant slosh frequency is searched in these multiples of the analog's


def amplitude_spectrum(t: np.ndarray, x: np.ndarray, pad: int = 16384) -> tuple[np.ndarray, np.ndarray]:
    """One-sided amplitude spectrum of a uniformly sampled signal: linear trend removed, Hann window, zero-padded
    to ``pad`` points; scaled so that a sinusoid of amplitude A shows a peak of height A."""
    x = np.asarray(x, float) - np.polyval(np.polyfit(t, x, 1), t)
    w = np.hanning(len(x))
    n = max(pad, len(x))
    return np.fft.rfftfreq(n, float(t[1] - t[0])), np.abs(np.fft.rfft(x * w, n)) * 2.0 / w.sum()


def dominant_frequency(t: np.ndarray, y: np.ndarray, z: np.ndarray | None, band) -> tuple[float, float]:
    """(frequency [Hz], amplitude) of the largest local maximum of the amplitude spectrum of y (and z, combined)
    inside ``band`` (Hz; a maximum at the band's edge is not a peak); (nan, 0) if there is none."""
    f, amp = amplitude_spectrum(t, y)
    if z is not None:
        amp = np.hypot(amp, amplitude_spectrum(t, z)[1])
    inside = (f[1:-1] >= band[0]) & (f[1:-1] <= band[1]) & (amp[1:-1] > amp[:-2]) & (amp[1:-1] >= amp[2:])
    k = np.flatnonzero(inside) + 1
    if len(k) == 0:
        return float("nan"), 0.0
    k = k[np.argmax(amp[k])]
    return float(f[k]), float(amp[k])


def _analog(vehicle, t: float) -> dict:
    """Tank name -> first slosh mode (frequency_hz, slosh_mass_kg, ...) of the analog at time t."""
    return {ts.name: ts.mode_dicts()[0] for ts in rf.slosh_summary(vehicle, t).tanks if ts.mode_dicts()}


def _intervals(t: np.ndarray, mask: np.ndarray) -> list[list[float]]:
    """[start, end] times of the runs where mask is true."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
    return [[float(t[a]), float(t[b - 1])] for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _rms(x) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def run(vehicle, out, quick: bool = False) -> dict:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t_q = float(rf.nominal_trajectory(vehicle).time_of_max_q)
    at_q = _analog(vehicle, t_q)
    if len(at_q) < 2:           # checked before the flight is flown
        raise rf.RocketflexError(f"study sloshing: the vehicle has {len(at_q)} sloshing tank(s) at max q; two needed")
    model, res = nominal_flight(vehicle, VARIANT, quick)
    t = res.times
    simulated = {s.rsplit(".", 1)[0] for s in model.layout.slosh}
    tanks = sorted((n for n in at_q if n in simulated), key=lambda n: -at_q[n]["slosh_mass_kg"])[:2]
    win_q = np.ones_like(t, bool) if quick else (t >= t_q - MAXQ_HALF_WINDOW) & (t <= t_q + MAXQ_HALF_WINDOW)

    def disp(tank, ax):
        return res.signal(f"slosh.{tank}.1.{ax}")

    per_tank = {}
    for name in tanks:
        y, z = disp(name, "y"), disp(name, "z")
        f_an = at_q[name]["frequency_hz"]
        f_dom, _ = dominant_frequency(t[win_q], y[win_q], z[win_q], (SLOSH_BAND[0] * f_an, SLOSH_BAND[1] * f_an))
        per_tank[name] = {
            "slosh_mass_kg_at_max_q": at_q[name]["slosh_mass_kg"],
            "peak_displacement_cm": {"y": 100 * float(np.abs(y).max()), "z": 100 * float(np.abs(z).max()),
                                     "lateral": 100 * float(np.hypot(y, z).max())},
            "analog_frequency_hz_at_max_q": f_an, "dominant_frequency_hz_at_max_q": f_dom,
            "relative_frequency_offset": (f_dom - f_an) / f_an,
        }
    all_peaks = {s: 100 * float(np.hypot(disp(s, "y"), disp(s, "z")).max()) for s in sorted(simulated)}
    # frequency against time (full mode): successive windows over the burn
    windows = []
    if not quick:
        centres = np.arange(t[0] + HALF_WINDOW, t[-1] - HALF_WINDOW + 1e-9, 2 * HALF_WINDOW)
        for tc in centres:
            w = (t >= tc - HALF_WINDOW) & (t <= tc + HALF_WINDOW)
            an = _analog(vehicle, float(tc))
            lat = [np.hypot(res.signal(f"force.{src}.y")[w], res.signal(f"force.{src}.z")[w]).max()
                   for src in ("slosh_inertia", "aero")]
            row = {"t_center_s": float(tc), "slosh_to_aero_lateral_peak_ratio": float(lat[0] / max(lat[1], 1e-300))}
            for name in tanks:
                if name not in an:          # tank empty or not sloshing at tc
                    row[name] = {"measured_hz": None, "amplitude_cm": None, "analog_hz": None}
                    continue
                f_an = an[name]["frequency_hz"]
                f_dom, a_dom = dominant_frequency(t[w], disp(name, "y")[w], disp(name, "z")[w],
                                                  (SLOSH_BAND[0] * f_an, SLOSH_BAND[1] * f_an))
                row[name] = {"measured_hz": None if np.isnan(f_dom) else f_dom, "amplitude_cm": 100 * a_dom,
                             "analog_hz": f_an}
            windows.append(row)
    for name in tanks:
        offs = [w[name]["measured_hz"] / w[name]["analog_hz"] - 1 for w in windows
                if w[name]["measured_hz"] and w[name]["amplitude_cm"] >= MIN_AMPLITUDE_CM]
        per_tank[name]["windows_oscillating"] = len(offs)
        per_tank[name]["max_abs_relative_frequency_offset_over_windows"] = max(map(abs, offs)) if offs else None
        per_tank[name]["mean_relative_frequency_offset_over_windows"] = float(np.mean(offs)) if offs else None
    # forces and moments
    fs = {a: res.signal(f"force.slosh_inertia.{a}") for a in "yz"}
    fa = {a: res.signal(f"force.aero.{a}") for a in "yz"}
    ms = {a: res.signal(f"moment.slosh_inertia.{a}") for a in "xyz"}
    lat_s, lat_a = np.hypot(fs["y"], fs["z"]), np.hypot(fa["y"], fa["z"])
    exceeds = lat_s > lat_a
    summary = {
        "study": "sloshing", "vehicle": vehicle.name, "quick": quick, "variant": VARIANT,
        "window_s": [float(t[0]), float(t[-1])], "time_of_max_q": t_q, "dt": float(t[1] - t[0]),
        "status": res.status, "tanks": tanks, "per_tank": per_tank, "peak_lateral_displacement_cm_all_tanks": all_peaks,
        "peak_slosh_force_kn": {**{a: float(np.abs(fs[a]).max()) / 1e3 for a in "yz"},
                                "lateral": float(lat_s.max()) / 1e3},
        "peak_slosh_moment_knm": {a: float(np.abs(ms[a]).max()) / 1e3 for a in "xyz"},
        "peak_aero_force_kn": {**{a: float(np.abs(fa[a]).max()) / 1e3 for a in "yz"},
                               "lateral": float(lat_a.max()) / 1e3},
        "slosh_to_aero_peak_ratio": {**{a: float(np.abs(fs[a]).max() / np.abs(fa[a]).max()) for a in "yz"},
                                     "lateral": float(lat_s.max() / lat_a.max())},
        "slosh_to_aero_rms_ratio": {**{a: _rms(fs[a]) / _rms(fa[a]) for a in "yz"},
                                    "lateral": _rms(lat_s) / _rms(lat_a)},
        "slosh_y_to_z_peak_displacement_ratio": {n: per_tank[n]["peak_displacement_cm"]["y"]
                                                 / per_tank[n]["peak_displacement_cm"]["z"] for n in tanks},
        "slosh_force_exceeds_aero_force": {"time_fraction": float(exceeds.mean()),
                                           "intervals_s": _intervals(t, exceeds)},
        "frequency_windows": windows,
    }
    _plots(out, quick, t_q, res, tanks, per_tank, win_q, windows)
    (out / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False))
    return summary


def _plots(out, quick, t_q, res, tanks, per_tank, win_q, windows) -> None:
    t = res.times
    mode = "quick: max q +- 3 s" if quick else "whole burn"
    marks = [(t_q, "max q")]
    sig = res.signal
    fig = time_histories([(f"{n} slosh [cm]", {f"{n}.1.{a}": (t, 100 * sig(f"slosh.{n}.1.{a}")) for a in "yz"})
                          for n in tanks],
                         title=f"slosh-mass displacement relative to the tank, body axes ({mode})", marks=marks)
    fig.savefig(out / "sloshing_displacement.png", dpi=110)
    fig = time_histories([("slosh inertial force y [kN]", {"y": (t, sig("force.slosh_inertia.y") / 1e3)}),
                          ("slosh inertial force z [kN]", {"z": (t, sig("force.slosh_inertia.z") / 1e3)}),
                          ("slosh inertial moment [kN m]",
                           {f"moment {a}": (t, sig(f"moment.slosh_inertia.{a}") / 1e3) for a in "xyz"})],
                         title=f"slosh inertial force and moment about the CG, all tanks ({mode})", marks=marks)
    fig.savefig(out / "sloshing_force_moment.png", dpi=110)
    fig = time_histories([(f"force {a} [kN]", {"slosh inertial": (t, sig(f"force.slosh_inertia.{a}") / 1e3),
                                                "aerodynamic": (t, sig(f"force.aero.{a}") / 1e3)}) for a in "yz"],
                         title=f"slosh inertial force against aerodynamic force, body axes ({mode})", marks=marks,
                         legend_panel=0)
    fig.savefig(out / "sloshing_vs_aero.png", dpi=110)
    ncol = 1 if quick else 2
    fig = Figure(figsize=(8.0 if quick else 11.0, 4.4))
    axes = fig.subplots(1, ncol, squeeze=False)[0]
    ax = axes[0]
    tw = t[win_q]
    for k, n in enumerate(tanks):
        f, ay = amplitude_spectrum(tw, sig(f"slosh.{n}.1.y")[win_q])
        _, az = amplitude_spectrum(tw, sig(f"slosh.{n}.1.z")[win_q])
        band = (f > 0.05) & (f < 3.0)
        ax.plot(f[band], 100 * np.hypot(ay, az)[band], color=f"C{k}", lw=1.3, label=f"{n} response")
        ax.axvline(per_tank[n]["analog_frequency_hz_at_max_q"], color=f"C{k}", lw=0.9, ls=":",
                   label=f"{n} analog {per_tank[n]['analog_frequency_hz_at_max_q']:.3f} Hz")
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("slosh amplitude [cm]")
    ax.set_title(f"spectrum of the slosh displacement, t = {tw[0]:.1f} to {tw[-1]:.1f} s", fontsize=10)
    ax.grid(True, lw=0.4, alpha=0.6)
    ax.legend(fontsize=8, loc="upper right")
    if not quick:
        ax = axes[1]
        tc = [w["t_center_s"] for w in windows]
        def col(n, key):
            return [np.nan if w[n][key] is None else w[n][key] for w in windows]

        for k, n in enumerate(tanks):
            ax.plot(tc, col(n, "measured_hz"), "o", color=f"C{k}", ms=4, label=f"{n} measured")
            ax.plot(tc, col(n, "analog_hz"), "-", color=f"C{k}", lw=1.0, label=f"{n} analog")
        ax.set_xlabel("time of flight [s]")
        ax.set_ylabel("first slosh frequency [Hz]")
        ax.set_title(f"dominant slosh frequency in {2 * HALF_WINDOW:g} s windows", fontsize=10)
        ax.grid(True, lw=0.4, alpha=0.6)
        ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    fig.savefig(out / "sloshing_frequency.png", dpi=110)
