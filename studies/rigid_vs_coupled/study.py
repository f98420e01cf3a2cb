"""Rigid against rigid-elastic-slosh on the same flight (attitude hold on, the vehicle's wind, shear and gust): angle
of attack and sideslip, total lateral forces and moments, body rates, aerodynamic and aerodynamic damping force
(seed paper Figs. 5-8), and the oscillations the coupled model adds to the body rates.

Both flights are :func:`rocketflex.studies.nominal_flight` (quick: max q +- 3 s from the nominal state there; full:
the whole burn), so they share the time grid. The added oscillation is measured by the amplitude spectrum of the
difference of the lateral body rates (coupled minus rigid; linear trend removed, Hann window, zero-padded), in the
whole quick window or, in full mode, in max q +- 10 s; each spectral peak is matched to the nearest lightly damped
eigenmode of the coupled model linearised (trimmed) at max q with the same attitude hold closed around it, and the
largest peak near the first bending mode and in the slosh modes' frequency range (+- 5 %) is reported whatever its
size.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

import rocketflex as rf
from rocketflex.analysis.simulate import ALPHA_GATE_AIRSPEED
from rocketflex.analysis.stability import closed_loop
from rocketflex.plots import time_histories
from rocketflex.studies import nominal_flight

RIGID, COUPLED = "rigid", "rigid-elastic-slosh"
SPECTRUM_HALF_WINDOW = 10.0      # s, full mode: spectrum of the rate difference in max q +- this
PEAK_BAND_HZ = (0.3, 9.0)        # above the closed-loop rigid attitude mode (~0.2 Hz), below Nyquist (10 Hz)
MIN_AIRSPEED = ALPHA_GATE_AIRSPEED  # m/s: alpha and beta are reported only above this airspeed (the one gate)
MODE_DAMPING_MAX = 0.2           # closed-loop modes the peaks are matched to: lightly damped ones only


def amplitude_spectrum(t: np.ndarray, x: np.ndarray, pad: int = 16384) -> tuple[np.ndarray, np.ndarray]:
    """One-sided amplitude spectrum of a uniformly sampled signal: linear trend removed, Hann window, zero-padded
    to ``pad`` points; scaled so that a sinusoid of amplitude A shows a peak of height A."""
    x = np.asarray(x, float) - np.polyval(np.polyfit(t, x, 1), t)
    w = np.hanning(len(x))
    dt = float(t[1] - t[0])
    return np.fft.rfftfreq(max(pad, len(x)), dt), np.abs(np.fft.rfft(x * w, max(pad, len(x)))) * 2.0 / w.sum()


def spectral_peaks(f: np.ndarray, amp: np.ndarray, band=PEAK_BAND_HZ, rel_floor: float = 0.05,
                   n_max: int = 6) -> list[tuple[float, float]]:
    """Local maxima of ``amp`` in ``band`` at least ``rel_floor`` of the largest there, largest first."""
    inside = (f >= band[0]) & (f <= band[1])
    i = np.flatnonzero(inside[1:-1] & (amp[1:-1] > amp[:-2]) & (amp[1:-1] >= amp[2:])) + 1
    if len(i) == 0:
        return []
    top = amp[i].max()
    i = sorted((k for k in i if amp[k] >= rel_floor * top), key=lambda k: -amp[k])[:n_max]
    return [(float(f[k]), float(amp[k])) for k in i]


def _closed_loop_modes(model) -> list[dict]:
    """Lightly damped oscillatory eigenmodes of the model linearised at max q, attitude hold closed."""
    t_q = float(model.trajectory.time_of_max_q)
    lm = rf.linearize(model, t_q, outputs=("att_err.", "omega_b."))
    cl = closed_loop(lm, model, rf.attitude_hold(model))
    modes = []
    for e in rf.eigenmodes(cl):
        if e.eigenvalue.imag > 0 and PEAK_BAND_HZ[0] <= e.frequency_hz <= PEAK_BAND_HZ[1] \
                and e.damping_ratio < MODE_DAMPING_MAX:
            modes.append({"label": e.label, "frequency_hz": e.frequency_hz, "damping_ratio": e.damping_ratio})
    return modes


def _family_peak(f, amp, family: list[dict], pad: float = 0.05) -> dict | None:
    """The largest spectral peak within ``pad`` of the frequency range of a family of modes, whatever its size
    relative to the other peaks, with the family's nearest mode."""
    if not family:
        return None
    fm = [m["frequency_hz"] for m in family]
    hits = spectral_peaks(f, amp, band=(min(fm) * (1 - pad), max(fm) * (1 + pad)), rel_floor=0.0, n_max=1)
    if not hits:
        return None
    fp, ap = hits[0]
    m = min(family, key=lambda md: abs(md["frequency_hz"] - fp))
    return {"frequency_hz": fp, "amplitude_deg_s": ap, "nearest_mode": m["label"],
            "mode_frequency_hz": m["frequency_hz"], "relative_offset": (fp - m["frequency_hz"]) / m["frequency_hz"]}


def _peak(x: np.ndarray) -> float:
    return float(np.nanmax(np.abs(x)))


def _variant_peaks(res) -> dict:
    fast = res.signal("airspeed") > MIN_AIRSPEED
    lat = lambda src: np.hypot(res.signal(f"force.{src}.y"), res.signal(f"force.{src}.z"))  # noqa: E731
    aero, damp = lat("aero"), lat("aero_damping")
    out = {
        "status": res.status,
        "max_abs_alpha_deg": _peak(np.degrees(res.signal("alpha")[fast])),
        "max_abs_beta_deg": _peak(np.degrees(res.signal("beta")[fast])),
        "max_alpha_total_deg": _peak(np.degrees(res.signal("alpha_total")[fast])),
        "max_abs_omega_deg_s": {a: _peak(np.degrees(res.signal(f"omega_b.{a}"))) for a in "xyz"},
        "max_abs_force_total_kn": {a: _peak(res.signal(f"force.total.{a}")) / 1e3 for a in "yz"},
        "max_abs_moment_total_knm": {a: _peak(res.signal(f"moment.total.{a}")) / 1e3 for a in "xyz"},
        "max_lateral_aero_force_kn": float(aero.max()) / 1e3,
        "max_lateral_aero_damping_force_kn": float(damp.max()) / 1e3,
        "max_abs_aero_damping_force_kn": {a: _peak(res.signal(f"force.aero_damping.{a}")) / 1e3 for a in "yz"},
    }
    out["aero_damping_to_aero_peak_ratio"] = out["max_lateral_aero_damping_force_kn"] / out[
        "max_lateral_aero_force_kn"]
    return out


def _relative(c: float, r: float) -> float | None:
    return (c - r) / r if r != 0 else None


def run(vehicle, out, quick: bool = False) -> dict:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _, res_r = nominal_flight(vehicle, RIGID, quick)
    model_c, res_c = nominal_flight(vehicle, COUPLED, quick)
    t = res_c.times
    if len(t) != len(res_r.times) or not np.allclose(t, res_r.times):
        raise rf.RocketflexError("rigid_vs_coupled: the rigid and the coupled flight do not share their time grid")
    t_q = float(model_c.trajectory.time_of_max_q)
    peaks = {RIGID: _variant_peaks(res_r), COUPLED: _variant_peaks(res_c)}
    r, c = peaks[RIGID], peaks[COUPLED]
    rel = {
        "max_abs_alpha": _relative(c["max_abs_alpha_deg"], r["max_abs_alpha_deg"]),
        "max_abs_beta": _relative(c["max_abs_beta_deg"], r["max_abs_beta_deg"]),
        "max_alpha_total": _relative(c["max_alpha_total_deg"], r["max_alpha_total_deg"]),
        **{f"max_abs_omega_{a}": _relative(c["max_abs_omega_deg_s"][a], r["max_abs_omega_deg_s"][a]) for a in "xyz"},
        **{f"max_abs_force_total_{a}": _relative(c["max_abs_force_total_kn"][a], r["max_abs_force_total_kn"][a])
           for a in "yz"},
        **{f"max_abs_moment_total_{a}": _relative(c["max_abs_moment_total_knm"][a], r["max_abs_moment_total_knm"][a])
           for a in "yz"},
        "max_lateral_aero_force": _relative(c["max_lateral_aero_force_kn"], r["max_lateral_aero_force_kn"]),
        "max_lateral_aero_damping_force": _relative(c["max_lateral_aero_damping_force_kn"],
                                                    r["max_lateral_aero_damping_force_kn"]),
    }
    # what the coupled model adds: the body-rate difference, its RMS and its spectrum
    d_rate = {a: np.degrees(res_c.signal(f"omega_b.{a}") - res_r.signal(f"omega_b.{a}")) for a in "xyz"}
    rms = lambda x: float(np.sqrt(np.mean(np.square(x))))  # noqa: E731
    diff_rms = {a: {"rms_deg_s": rms(d_rate[a]),
                    "relative_to_rigid_rms": rms(d_rate[a]) / max(rms(np.degrees(res_r.signal(f"omega_b.{a}"))),
                                                                  1e-300)} for a in "xyz"}
    win = (t >= t_q - SPECTRUM_HALF_WINDOW) & (t <= t_q + SPECTRUM_HALF_WINDOW) if not quick else np.ones_like(t, bool)
    tw = t[win]
    f, amp_y = amplitude_spectrum(tw, d_rate["y"][win])
    _, amp_z = amplitude_spectrum(tw, d_rate["z"][win])
    amp = np.hypot(amp_y, amp_z)               # lateral: both planes together
    modes = _closed_loop_modes(model_c)
    found = []
    for fp, ap in spectral_peaks(f, amp):
        m = min(modes, key=lambda md: abs(md["frequency_hz"] - fp)) if modes else None
        found.append({"frequency_hz": fp, "amplitude_deg_s": ap,
                      "nearest_mode": m["label"] if m else None,
                      "mode_frequency_hz": m["frequency_hz"] if m else None,
                      "relative_offset": (fp - m["frequency_hz"]) / m["frequency_hz"] if m else None})
    # the aerodynamic damping force the coupled model adds (elastic velocities): its dominant frequency
    d_damp = [res_c.signal(f"force.aero_damping.{a}") - res_r.signal(f"force.aero_damping.{a}") for a in "yz"]
    amp_d = np.hypot(amplitude_spectrum(tw, d_damp[0][win])[1], amplitude_spectrum(tw, d_damp[1][win])[1])
    damping_peak = None
    for fd, ad in spectral_peaks(f, amp_d, n_max=1):
        md = min(modes, key=lambda m: abs(m["frequency_hz"] - fd)) if modes else None
        damping_peak = {"frequency_hz": fd, "amplitude_kn": ad / 1e3, "nearest_mode": md["label"] if md else None,
                        "mode_frequency_hz": md["frequency_hz"] if md else None}
    by_family = {"bend": _family_peak(f, amp, [m for m in modes if m["label"].startswith("bend") and
                                               m["label"].endswith(".1")]),
                 "slosh": _family_peak(f, amp, [m for m in modes if m["label"].startswith("slosh")])}
    summary = {
        "study": "rigid_vs_coupled", "vehicle": vehicle.name, "quick": quick, "variants": [RIGID, COUPLED],
        "window_s": [float(t[0]), float(t[-1])], "time_of_max_q": t_q, "dt": float(t[1] - t[0]),
        "peaks": peaks, "relative_difference_coupled_vs_rigid": rel,
        "body_rate_difference": diff_rms,
        "rate_difference_spectrum": {
            "window_s": [float(tw[0]), float(tw[-1])], "frequency_resolution_hz": 1.0 / float(tw[-1] - tw[0]),
            "peaks": found, "largest_bending_peak": by_family["bend"], "largest_slosh_peak": by_family["slosh"]},
        "aero_damping_difference_dominant": damping_peak,
        "closed_loop_modes_at_max_q": modes,
    }
    _plots(out, quick, t_q, res_r, res_c, d_rate, f, amp_y, amp_z, modes, (float(tw[0]), float(tw[-1])))
    (out / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False))
    return summary


def _plots(out, quick, t_q, res_r, res_c, d_rate, f, amp_y, amp_z, modes, spec_window) -> None:
    mode = "quick: max q +- 3 s" if quick else "whole burn"
    marks = [(t_q, "max q")]
    pair = {RIGID: res_r, COUPLED: res_c}

    def cases(name, scale=1.0, fn=None):
        out_ = {}
        for k, res in pair.items():
            y = res.signal(name) * scale
            if fn is not None:
                y = fn(res, y)
            out_[k] = (res.times, y)
        return out_

    def fast_only(res, y):
        return np.where(res.signal("airspeed") > MIN_AIRSPEED, y, np.nan)

    deg = 180.0 / np.pi
    fig = time_histories([("angle of attack alpha [deg]", cases("alpha", deg, fast_only)),
                          ("sideslip beta [deg]", cases("beta", deg, fast_only))],
                         title=f"angle of attack and sideslip, rigid vs coupled ({mode}, attitude hold on)",
                         marks=marks, legend_panel=0)
    fig.savefig(out / "rigid_vs_coupled_alpha_beta.png", dpi=110)
    fig = time_histories([("total force y [kN]", cases("force.total.y", 1e-3)),
                          ("total force z [kN]", cases("force.total.z", 1e-3)),
                          ("total moment y (yaw) [kN m]", cases("moment.total.y", 1e-3)),
                          ("total moment z (pitch) [kN m]", cases("moment.total.z", 1e-3))],
                         title=f"total force and moment about the CG, body axes ({mode})", marks=marks, legend_panel=0)
    fig.savefig(out / "rigid_vs_coupled_forces_moments.png", dpi=110)
    rate_panels = [(f"omega_b.{a} [deg/s]", cases(f"omega_b.{a}", deg)) for a in "xyz"]
    rate_panels.append(("coupled - rigid [deg/s]",
                        {"omega_b.y difference": (res_c.times, d_rate["y"]),
                         "omega_b.z difference": (res_c.times, d_rate["z"])}))
    fig = time_histories(rate_panels, title=f"body rates ({mode})", marks=marks)
    fig.savefig(out / "rigid_vs_coupled_body_rates.png", dpi=110)
    fig = time_histories([("aero force y [kN]", cases("force.aero.y", 1e-3)),
                          ("aero force z [kN]", cases("force.aero.z", 1e-3)),
                          ("aero damping force y [kN]", cases("force.aero_damping.y", 1e-3)),
                          ("aero damping force z [kN]", cases("force.aero_damping.z", 1e-3))],
                         title=f"aerodynamic force and its damping part (rates, elastic velocities) ({mode})",
                         marks=marks, legend_panel=0)
    fig.savefig(out / "rigid_vs_coupled_aero_damping.png", dpi=110)
    if not quick:        # the whole burn hides the oscillations: the body rates again, zoomed on max q
        lo, hi = t_q - 5.0, t_q + 5.0
        zoom = []
        for label, cs in rate_panels[1:]:
            zoom.append((label, {k: (tt[(tt >= lo) & (tt <= hi)], yy[(tt >= lo) & (tt <= hi)])
                                 for k, (tt, yy) in cs.items()}))
        fig = time_histories(zoom, title="body rates, whole-burn flight, max q +- 5 s", marks=marks)
        fig.savefig(out / "rigid_vs_coupled_body_rates_maxq.png", dpi=110)
    fig = Figure(figsize=(8.0, 4.6))
    ax = fig.subplots()
    band = (f > 0.05) & (f <= 10.0)
    ax.semilogy(f[band], amp_z[band], color="C3", lw=1.3, label="omega_b.z difference (pitch)")
    ax.semilogy(f[band], amp_y[band], color="C0", lw=1.0, ls="--", label="omega_b.y difference (yaw)")
    top = max(amp_y[band].max(), amp_z[band].max())
    ax.set_ylim(top * 1e-4, top * 3.0)
    seen = set()
    for md in modes:
        fam = "bending" if md["label"].startswith("bend") else "slosh" if md["label"].startswith("slosh") else "other"
        color = {"bending": "C2", "slosh": "C1", "other": "0.6"}[fam]
        ax.axvline(md["frequency_hz"], color=color, lw=0.7, ls=":",
                   label=None if fam in seen else f"closed-loop {fam} modes at max q")
        seen.add(fam)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("amplitude [deg/s]")
    ax.set_title(f"spectrum of the body-rate difference, coupled - rigid, t = {spec_window[0]:.1f} to "
                 f"{spec_window[1]:.1f} s", fontsize=10)
    ax.grid(True, which="both", lw=0.3, alpha=0.5)
    ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    fig.savefig(out / "rigid_vs_coupled_rate_spectrum.png", dpi=110)
