"""Coupling of elasticity and slosh in flight (attitude hold on; seed Figs. 16-18).

* the first bending coordinates ``eta.bend_y.1``, ``eta.bend_z.1`` of the rigid-elastic and the rigid-elastic-slosh
  flights (both ``nominal_flight``), and the relative change of their RMS, oscillation (standard deviation) and
  peak with slosh. The two variants have their own modal bases (frozen liquid in the beam, or the slosh masses taken
  out of it), both normalised to a largest core translation of 1 m, so the coordinates compare as deflections;
* the generalized forces on the slosh coordinates ``Q.slosh.<tank>.<k>.y|z`` (gravity on the slosh mass, the
  analog's spring and damper: every applied force of the slosh equation);
* the elastic terms of the slosh equations ``slosh_elastic.<tank>.<k>.y|z`` (the part of d/dt(dT/d sigma_dot) from
  the elastic accelerations and velocities: the inertial forcing of the slosh mass by the bending of its tank
  station) against those generalized forces: RMS and peak ratios per tank and direction, the ratio to the
  oscillating part of the generalized force (its deviation from a 4 s centred moving average, which removes the
  slowly growing lateral component of gravity and keeps the 0.8-1 Hz slosh oscillation within 6 %), and the
  frequency content of both (amplitude spectra of the
  detrended signals over a window around max q, with the first bending and the tank's slosh frequency marked).

quick: the ``nominal_flight`` window (max q +- 3 s, from the nominal state there); full: the whole burn from lift-off.
Both are sampled every 0.01 s (the elastic terms weight the higher modes by omega^2: a 0.05 s grid would alias the
10-30 Hz modes into the spectra); the spectra use max q +- 3 s (quick) or max q +- 10 s (full).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

import rocketflex as rf
from rocketflex.plots import time_histories
from rocketflex.studies import nominal_flight

DT = 0.01               # s, output step (Nyquist 50 Hz: above every modelled mode); the same in studies/aeroelasticity
SPECTRUM_HALF_WINDOW_FULL = 10.0     # s, full mode: spectra over max q +- this
BAND = 0.15             # relative half-width of the frequency bands around the bending and slosh frequencies
VISIBLE = 0.1           # a band is "visible" in a spectrum when its peak is at least this fraction of the largest
SLOW_WINDOW = 4.0       # s, centred moving average taken as the slow (non-oscillating) part of a signal


def _stats(x: np.ndarray) -> dict:
    return {"rms": float(np.sqrt(np.mean(x ** 2))), "std": float(np.std(x)), "peak": float(np.max(np.abs(x)))}


def _oscillation(x: np.ndarray, dt: float) -> np.ndarray:
    """Deviation from a SLOW_WINDOW centred moving average; the ends are padded by odd reflection (which keeps a
    linear trend linear, so a ramp has no oscillation)."""
    n = max(1, int(round(SLOW_WINDOW / dt)))
    h = min(n // 2, len(x) - 1)
    xp = np.concatenate([2 * x[0] - x[h:0:-1], x, 2 * x[-1] - x[-2:-h - 2:-1]])
    mean = np.convolve(xp, np.ones(2 * h + 1) / (2 * h + 1), mode="valid")
    return x - mean


def _spectrum(t: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One-sided amplitude spectrum of the linearly detrended, Hann-windowed signal (amplitude of a sinusoid)."""
    x = x - np.polyval(np.polyfit(t - t[0], x, 1), t - t[0])
    w = np.hanning(len(x))
    amp = 2.0 * np.abs(np.fft.rfft(x * w)) / w.sum()
    return np.fft.rfftfreq(len(x), d=float(t[1] - t[0])), amp


def _band_peak(f: np.ndarray, amp: np.ndarray, f0: float) -> float:
    band = (f >= (1 - BAND) * f0) & (f <= (1 + BAND) * f0)
    return float(amp[band].max()) if band.any() else 0.0


def _content(f: np.ndarray, amp: np.ndarray, f_bend: list[float], f_slosh: float) -> dict:
    """Dominant frequency (above 0.2 Hz) and the peaks near the first two bending frequencies and the slosh
    frequency, relative to the largest peak."""
    keep = f > 0.2
    top = float(amp[keep].max())
    b1, b2, s = (_band_peak(f, amp, f0) for f0 in (f_bend[0], f_bend[1], f_slosh))
    rel = (lambda x: x / top) if top > 0 else (lambda x: 0.0)
    return {"dominant_frequency_hz": float(f[keep][np.argmax(amp[keep])]), "peak_amplitude_n": top,
            "first_bending_band_peak_ratio": rel(b1), "second_bending_band_peak_ratio": rel(b2),
            "slosh_band_peak_ratio": rel(s),
            "first_bending_visible": bool(top > 0 and b1 >= VISIBLE * top),
            "slosh_visible": bool(top > 0 and s >= VISIBLE * top)}


def _bending_hz(vehicle, t: float, a_x: float, slosh: bool) -> list[float]:
    """First two bending frequencies [Hz] at time t (the two planes are equal for this axisymmetric beam)."""
    basis = rf.modes_at(vehicle, t, n_per_family={"bend_y": 2, "bend_z": 2}, slosh=slosh, axial_accel=a_x)
    return [float(x) for x in basis.frequencies_hz("bend_y")]


def run(vehicle, out, quick: bool = False) -> dict:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    dt = DT
    traj = rf.nominal_trajectory(vehicle)
    t_q = float(traj.time_of_max_q)
    f_slosh = {ts.name: float(ts.model.frequencies_hz[0]) for ts in rf.slosh_summary(vehicle, t_q).tanks
               if len(ts.model.frequencies_hz)}
    if not f_slosh:             # checked before the flights are flown
        raise rf.RocketflexError("study coupling: the vehicle has no sloshing tank (it compares slosh with bending)")
    a_x = float(np.interp(t_q, traj.times, traj.axial_accel))
    f_bend = {"rigid-elastic": _bending_hz(vehicle, t_q, a_x, False),
              "rigid-elastic-slosh": _bending_hz(vehicle, t_q, a_x, True)}
    m_el, r_el = nominal_flight(vehicle, "rigid-elastic", quick, dt=dt)
    m_sl, r_sl = nominal_flight(vehicle, "rigid-elastic-slosh", quick, dt=dt)

    # ---- Fig. 16: the first generalized coordinate with and without slosh
    first = {}
    for name in ("bend_y.1", "bend_z.1"):
        a, b = _stats(r_el.signal(f"eta.{name}")), _stats(r_sl.signal(f"eta.{name}"))
        first[name] = {"rigid-elastic": a, "rigid-elastic-slosh": b,
                       "relative_change": {k: (b[k] - a[k]) / a[k] if a[k] > 0 else None for k in a}}

    # ---- Figs. 17-18: slosh generalized forces and the elastic terms, per tank
    t = r_sl.times
    half = 3.0 if quick else SPECTRUM_HALF_WINDOW_FULL
    win = (t >= t_q - half - 1e-9) & (t <= t_q + half + 1e-9)
    tanks = {}
    for sname in m_sl.layout.slosh:
        tank = sname.rsplit(".", 1)[0]
        row = {}
        for d in "yz":
            q = r_sl.signal(f"Q.slosh.{sname}.{d}")
            e = r_sl.signal(f"slosh_elastic.{sname}.{d}")
            sq, se = _stats(q), _stats(e)
            sq["oscillation_rms"] = float(np.sqrt(np.mean(_oscillation(q, dt) ** 2)))
            se["peak_time_s"] = float(t[np.argmax(np.abs(e))])
            fq, aq = _spectrum(t[win], q[win])
            fe, ae = _spectrum(t[win], e[win])
            row[d] = {"Q_slosh_n": sq, "slosh_elastic_n": se,
                      "elastic_to_Q_rms_ratio": se["rms"] / sq["rms"] if sq["rms"] > 0 else None,
                      "elastic_to_Q_peak_ratio": se["peak"] / sq["peak"] if sq["peak"] > 0 else None,
                      "elastic_rms_to_Q_oscillation_ratio":
                          se["rms"] / sq["oscillation_rms"] if sq["oscillation_rms"] > 0 else None,
                      "Q_slosh_spectrum": _content(fq, aq, f_bend["rigid-elastic-slosh"], f_slosh[tank]),
                      "slosh_elastic_spectrum": _content(fe, ae, f_bend["rigid-elastic-slosh"], f_slosh[tank])}
        tanks[sname] = row
    summary = {
        "study": "coupling", "vehicle": vehicle.name, "quick": quick, "output_dt_s": dt,
        "status": {"rigid-elastic": r_el.status, "rigid-elastic-slosh": r_sl.status},
        "window_s": [float(t[0]), float(t[-1])], "time_of_max_q": t_q,
        "spectrum_window_s": [float(t[win][0]), float(t[win][-1])],
        "bending_hz_at_max_q": f_bend, "slosh_frequency_hz_at_max_q": f_slosh,
        "first_generalized_coordinate": first,
        "tanks": tanks,
        "first_bending_visible_in_slosh_elastic": sorted(f"{k}.{d}" for k, r in tanks.items() for d in "yz"
                                                         if r[d]["slosh_elastic_spectrum"]["first_bending_visible"]),
        "first_bending_visible_in_Q_slosh": sorted(f"{k}.{d}" for k, r in tanks.items() for d in "yz"
                                                   if r[d]["Q_slosh_spectrum"]["first_bending_visible"]),
    }
    _plots(out, r_el, r_sl, m_sl, t_q, win, f_bend["rigid-elastic-slosh"], f_slosh, quick, dt)
    (out / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False))
    return summary


def _plots(out: Path, r_el, r_sl, m_sl, t_q, win, f_bend, f_slosh, quick, dt) -> None:
    window = "max q \u00b1 3 s" if quick else "whole burn"
    marks = [(t_q, "max q")]
    panels = [(f"eta.{n} [mm]", {v: (r.times, 1e3 * r.signal(f"eta.{n}")) for v, r in
                                 (("rigid-elastic", r_el), ("rigid-elastic-slosh", r_sl))})
              for n in ("bend_y.1", "bend_z.1")]
    fig = time_histories(panels, title=f"first bending generalized coordinates with and without slosh ({window})",
                         marks=marks, legend_panel=0)
    fig.savefig(out / "coupling_first_bending_coordinate.png", dpi=110)

    t = r_sl.times
    shown = [s for s in m_sl.layout.slosh if s.startswith(("core_", "b1_"))] or list(m_sl.layout.slosh)
    panels = [(f"Q.slosh.*.{d} [kN]", {s: (t, 1e-3 * r_sl.signal(f"Q.slosh.{s}.{d}")) for s in shown}) for d in "yz"]
    fig = time_histories(panels, title=f"generalized forces on the slosh coordinates ({window}; b2-b4 as b1)",
                         marks=marks, legend_panel=0)
    fig.savefig(out / "coupling_slosh_generalized_forces.png", dpi=110)

    core = [s for s in m_sl.layout.slosh if s.startswith("core_")] or list(m_sl.layout.slosh)[:2]
    panels = []
    for s in core:
        for d in "yz":
            q_osc = _oscillation(r_sl.signal(f"Q.slosh.{s}.{d}"), dt)
            panels.append((f"{s}.{d} [kN]", {"Q.slosh, oscillating part": (t, 1e-3 * q_osc),
                                            "slosh_elastic (elastic term)":
                                                (t, 1e-3 * r_sl.signal(f"slosh_elastic.{s}.{d}"))}))
    fig = time_histories(panels, title=f"elastic terms of the slosh equations against the oscillating part of the "
                         f"slosh generalized forces\n(deviation from a {SLOW_WINDOW:g} s moving average; {window})",
                         marks=marks, legend_panel=0, panel_height=2.0)
    fig.savefig(out / "coupling_slosh_elastic_terms.png", dpi=110)

    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.0, 2.4 * len(core) + 1.0))
    axes = fig.subplots(len(core), 1, squeeze=False)[:, 0]
    for ax, s in zip(axes, core, strict=True):
        tank = s.rsplit(".", 1)[0]
        for sig, c, ls in (("Q.slosh", "C0", "-"), ("slosh_elastic", "C3", "--")):
            f, amp = _spectrum(t[win], r_sl.signal(f"{sig}.{s}.y")[win])
            ax.semilogy(f, np.maximum(amp, 1e-3), color=c, ls=ls, lw=1.3, label=f"{sig}.{s}.y")
        for k, fb in enumerate(f_bend[:2]):
            ax.axvline(fb, color="k", lw=0.9, ls=":" if k == 0 else "--",
                       label=f"{('first', 'second')[k]} bending {fb:.2f} Hz")
        ax.axvline(f_slosh[tank], color="tab:green", lw=0.9, ls="-.", label=f"{tank} slosh {f_slosh[tank]:.2f} Hz")
        ax.set_xlim(0.0, 30.0)
        ax.set_ylabel("amplitude [N]")
        ax.grid(True, which="both", lw=0.3, alpha=0.5)
        ax.legend(fontsize=7, loc="upper right")
    axes[-1].set_xlabel("frequency [Hz]")
    axes[0].set_title(f"amplitude spectra (detrended, Hann) over {t[win][0]:.1f}-{t[win][-1]:.1f} s, y direction",
                      fontsize=10)
    fig.tight_layout()
    fig.savefig(out / "coupling_spectra.png", dpi=110)
