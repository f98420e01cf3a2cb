"""Classical attitude-control design over the burn, its margins against time of flight, an LQR comparison at max q
and the closed-loop nonlinear check through the vehicle's wind shear and 1-cosine gust.

Design: :func:`rocketflex.design.classical.reference_design` (gain-scheduled PD on the attitude and a 0.5/0.5
blend of the two rate gyros, gyro bandwidth, 0.1 s roll-off, a 30 deg lead at 0.8 Hz for the slosh band, a
20 dB notch scheduled on the first pitch bending frequency, a 10 Hz low-pass, 20 ms computation delay and a
100 Hz zero-order hold). Margins are those of :func:`rocketflex.design.margins.loop_margins` (exact delay and
ZOH); closed-loop poles and the nonlinear loop use a second-order Pade approximation of the delay plus half a
sample. LQR: pitch-plane state feedback (``rocketflex.design.lqr``) with yaw and roll closed by the classical
design, compared through the linear response to a 1 m/s gust step. Nonlinear check: the rigid-elastic-slosh
model from the trimmed state a few seconds before the gust, flown by the classical design and by the shipped
rigid attitude hold; oscillation amplitudes (deviation from a 1 s moving average) in the 2 s after the gust and
in the last 2 s give the decay ratios, compared with exp(-sigma dt) of the closed-loop linear poles at the gust.
"""

from __future__ import annotations

import csv
import json
import time
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

import rocketflex as rf
from rocketflex.analysis.stability import closed_loop
from rocketflex.design.classical import REFERENCE
from rocketflex.design.lqr import apply_gain
from rocketflex.design.margins import bode, margins_of_loop, nichols

DT = 0.02
SLOSH = "slosh.core_lox.1"


def _oscillation(x: np.ndarray, dt: float) -> np.ndarray:
    n = max(1, int(round(1.0 / dt)))
    mean = np.convolve(np.pad(x, (n // 2, n - 1 - n // 2), mode="edge"), np.ones(n) / n, mode="valid")
    return x - mean


def _bending(res) -> np.ndarray:
    cy = [i for i, n in enumerate(res.output_names) if n.startswith("disp.y.")]
    cz = [i for i, n in enumerate(res.output_names) if n.startswith("disp.z.")]
    return np.hypot(res.outputs[:, cy], res.outputs[:, cz])[:, 0]


def _fmt(v):
    return "" if v is None else f"{v:.4g}"


def _margins_table(design, lms, out: Path) -> list[dict]:
    rows, ms = [], []
    for lm in lms:
        m = design.margins(lm)
        ms.append(m)
        r = m.rigid
        rows.append({"time_s": lm.time, "item": "rigid", "frequency_hz": None, "gain_margin_db": r["gain_margin_db"],
                     "phase_margin_deg": r["phase_margin_deg"], "aero_gain_margin_db": r["aero_gain_margin_db"],
                     "stabilisation": ""})
        for mode, f in zip(m.modes, m.mode_freqs, strict=True):
            rows.append({"time_s": lm.time, "item": mode["label"], "frequency_hz": f,
                         "gain_margin_db": mode["gain_margin_db"], "phase_margin_deg": mode["phase_margin_deg"],
                         "aero_gain_margin_db": None, "stabilisation": mode["stabilisation"]})
    with open(out / "margins_vs_time.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        keys = list(rows[0])
        w.writerow(keys)
        for row in rows:
            w.writerow([row[k] if isinstance(row[k], str) else _fmt(row[k]) for k in keys])
    return rows, ms


def _margins_figure(rows, out: Path):
    fig = Figure(figsize=(9, 9.5))
    a1, a2, a3 = fig.subplots(3, 1, sharex=True)
    rig = [r for r in rows if r["item"] == "rigid"]
    t = [r["time_s"] for r in rig]
    for key, lab, st in (("gain_margin_db", "rigid gain margin [dB]", "o-"),
                         ("aero_gain_margin_db", "aero (low-frequency) gain margin [dB]", "s-")):
        a1.plot(t, [np.nan if r[key] is None else r[key] for r in rig], st, label=lab)
    a1b = a1.twinx()
    a1b.plot(t, [np.nan if r["phase_margin_deg"] is None else r["phase_margin_deg"] for r in rig], "^--", color="k",
             label="rigid phase margin [deg] (right axis)")
    a1.set_ylabel("gain margin [dB]")
    a1b.set_ylabel("phase margin [deg]")
    h1, l1 = a1.get_legend_handles_labels()
    h2, l2 = a1b.get_legend_handles_labels()
    a1.legend(h1 + h2, l1 + l2, fontsize=8, loc="upper center")
    a1.set_title("classical design: margins against time of flight (pitch loop at the actuator)")
    for ax, pref, title in ((a2, "bend_y.", "pitch bending"), (a3, "slosh.", "slosh (pitch plane)")):
        labels = []
        for r in rows:
            if r["item"].startswith(pref) and r["item"] not in labels:
                labels.append(r["item"])
        if pref == "bend_y.":
            labels = labels[:3]
        else:
            labels = [lab for lab in labels if lab.startswith(("slosh.core", "slosh.b1_"))][:4]
        for k, lab in enumerate(labels):
            pts = {}
            for r in rows:                     # duplicate labels at one time (clustered tanks): the worst one
                if r["item"] == lab:
                    pts[r["time_s"]] = min(pts.get(r["time_s"], np.inf), r["gain_margin_db"])
            tt = sorted(pts)
            line, = ax.plot(tt, [pts[x] for x in tt], "-", color=f"C{k}", label=lab)
            for kind, mfc in (("phase", "none"), ("gain", line.get_color())):
                pk = [(r["time_s"], r["gain_margin_db"]) for r in rows
                      if r["item"] == lab and r["stabilisation"] == kind]
                if pk:
                    ax.plot(*zip(*pk, strict=True), "o", mfc=mfc, color=line.get_color())
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_ylabel(f"{title}\n-peak |L| [dB]")
        ax.legend(fontsize=8, loc="best", title="filled: gain-stabilised, open: phase-stabilised", title_fontsize=7)
    a3.set_xlabel("time of flight [s]")
    for ax in (a1, a2, a3):
        ax.grid(True, lw=0.4, alpha=0.6)
    fig.tight_layout()
    fig.savefig(out / "margins_vs_time.png", dpi=110)


def _mode(ms, label, near_hz=None):
    """The mode ``label`` (upper half plane); with ``near_hz`` the one closest to that frequency (a label can
    mark two closed-loop roots, e.g. a heavily damped slosh-control root besides the slosh mode)."""
    c = [m for m in ms if m.label == label and m.eigenvalue.imag > 0]
    if near_hz is not None:
        c.sort(key=lambda m: abs(m.frequency_hz - near_hz))
    return c[0] if c else None


def _lqr_comparison(design, lm, m_q, out: Path) -> dict:
    """Pitch-plane LQR (yaw and roll by the classical design) against the classical design: 1 m/s gust step."""
    # rigid pitch-plane states (attitude, rate, lateral velocity ~ angle of attack): what an INS and air data give;
    # bending, slosh and actuator left out of the design model (the full model checks the result)
    st = ("phi.z", "omega_b.z", "v_b.y")
    yr = design.closed_loop(lm, channels=("yaw", "roll"))
    weights = {"phi.z": 10.0, "omega_b.z": 1.0, "alpha": 20.0}
    K, _ = rf.lqr_design(lm, rf.state_weights(lm, weights, st), 1.0, states=st)
    # the same with the core LOX slosh states weighted (slosh-aware LQR): stability on the full model only
    st_s = st + (f"{SLOSH}.y", f"slosh_dot.{SLOSH[6:]}.y")
    w_s = {**weights, f"slosh_dot.{SLOSH[6:]}.y": 10.0}
    K_s, _ = rf.lqr_design(lm, rf.state_weights(lm, w_s, st_s), 1.0, states=st_s)
    ev_s = np.linalg.eigvals(apply_gain(yr, K_s, st_s))
    A_lqr = apply_gain(yr, K, st)
    iu = yr.inputs.index("delta_cmd.pitch")
    iw = [i for i in range(len(yr.inputs)) if i != iu]
    cl = design.closed_loop(lm)
    Kf = np.zeros((1, yr.A.shape[0]))
    Kf[0, [yr.states.index(s) for s in st]] = K
    systems = {"classical": (cl.A, cl.B, cl.C, cl.D, cl.states),
               "LQR (pitch plane)": (A_lqr, yr.B[:, iw], yr.C - yr.D[:, [iu]] @ Kf, yr.D[:, iw], yr.states)}
    # the gust input that moves alpha most (the pitch-plane component)
    ia = cl.outputs.index("alpha")
    g = [abs(np.linalg.solve(cl.A, cl.B[:, j])[None] @ cl.C[ia]) for j in range(cl.B.shape[1])]
    j = int(np.argmax(g))
    gust = cl.inputs[j]
    t = np.linspace(0.0, 12.0, 1201)
    ol = rf.eigenmodes(lm)
    f_ol = (_mode(ol, f"{SLOSH}.y").frequency_hz, _mode(ol, "bend_y.1").frequency_hz)
    loads = [i for i, n in enumerate(cl.outputs) if n.startswith("load.Mz.")]
    ie = cl.outputs.index("att_err.z")
    res, summ = {}, {}
    for name, (A, B, C, D, states) in systems.items():
        import scipy.signal

        sysd = scipy.signal.StateSpace(A, B[:, [j]], C, D[:, [j]])
        _, y, x = scipy.signal.lsim(sysd, np.ones_like(t), t)
        res[name] = (y, x, states)
        ev = np.linalg.eigvals(A)
        ms = rf.eigenmodes(type(lm)(A, B, C, D, tuple(states), tuple(cl.inputs), cl.outputs, lm.time, lm.op))
        lox, b1 = _mode(ms, f"{SLOSH}.y", f_ol[0]), _mode(ms, "bend_y.1", f_ol[1])
        summ[name] = {"max_real_part": float(ev.real.max()),
                      "peak_alpha_deg_per_mps": float(np.degrees(np.max(np.abs(y[:, ia])))),
                      "peak_bending_moment_nm_per_mps": float(np.max(np.abs(y[:, loads]))),
                      "peak_att_err_deg_per_mps": float(np.degrees(np.max(np.abs(y[:, ie])))),
                      "core_lox_slosh_damping": None if lox is None else lox.damping_ratio,
                      "bend_y1_damping": None if b1 is None else b1.damping_ratio}
    # LQR loop margins at the plant input (pitch command), yaw/roll closed: L = K (sI - A)^-1 B
    import control

    L = control.ss(yr.A, yr.B[:, [iu]], Kf, np.zeros((1, 1)))
    lm_r = margins_of_loop(L, w_min=1e-2, w_max=300.0)
    summ["LQR (pitch plane)"]["loop_margins_at_actuator"] = lm_r
    summ["classical"]["loop_margins_at_actuator"] = m_q.rigid
    summ["gust_input"] = gust
    summ["lqr_states"] = list(st)
    summ["lqr_weights"] = weights
    summ["lqr_with_slosh_states"] = {"states": list(st_s), "weights": w_s, "gain": K_s.ravel().tolist(),
                                     "full_model_max_real_part": float(ev_s.real.max())}
    fig = Figure(figsize=(8, 8))
    axes = fig.subplots(3, 1, sharex=True)
    for k, (name, (y, _, _)) in enumerate(res.items()):
        st_ = "-" if k == 0 else "--"
        axes[0].plot(t, np.degrees(y[:, ia]), st_, label=name)
        axes[1].plot(t, np.degrees(y[:, cl.outputs.index("att_err.z")]), st_, label=name)
        axes[2].plot(t, 1e-3 * np.max(np.abs(y[:, loads]), axis=1), st_, label=name)
    axes[0].set_ylabel("alpha [deg]")
    axes[1].set_ylabel("pitch attitude error [deg]")
    axes[2].set_ylabel("max |bending moment| [kN m]")
    axes[2].set_xlabel("time after the step [s]")
    axes[0].set_title(f"linear closed loop at t = {lm.time:g} s: response to a 1 m/s step of {gust}")
    for ax in axes:
        ax.grid(True, lw=0.4, alpha=0.6)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "lqr_vs_classical.png", dpi=110)
    return summ


def _nonlinear(vehicle, model, design, quick: bool, out: Path) -> dict:
    gust = vehicle.flight.wind.gust
    traj = model.trajectory
    t_in = float(np.interp(gust.altitude, traj.altitude, traj.times))
    t_out = float(np.interp(gust.altitude + 2 * gust.thickness, traj.altitude, traj.times))
    t0, t1 = t_in - (2.0 if quick else 8.0), t_out + (4.0 if quick else 15.0)
    op = rf.operating_point(model, t0)
    runs = {}
    hold = rf.attitude_hold(model)
    for name, law, xc0 in (("rigid attitude hold", hold, op.u[:3]),
                           ("classical design", design, design.steady_state(t0, op.u[:3]))):
        res = rf.simulate(model, t1, t0=t0, x0=np.concatenate([op.x, xc0]), dt=DT, feedback=law)
        runs[name] = res
    lm_g = rf.linearize(model, 0.5 * (t_in + t_out))
    f_ol = {m.label: m.frequency_hz for m in reversed(rf.eigenmodes(lm_g)) if m.eigenvalue.imag > 0}
    after_c, end_c = t_out + 1.0, t1 - 1.0
    summ = {"t_start_s": t0, "t_end_s": t1, "gust_in_s": t_in, "gust_out_s": t_out, "runs": {}}
    panels = {}
    for name, res in runs.items():
        t = res.times
        bend = _bending(res)
        slosh = np.hypot(res.signal(f"{SLOSH}.y"), res.signal(f"{SLOSH}.z"))
        alpha = np.degrees(res.signal("alpha_total"))
        ob, os_ = _oscillation(bend, DT), _oscillation(slosh, DT)
        after = (t >= t_out) & (t <= t_out + 2.0)
        end = t >= t[-1] - 2.0
        cl = design.closed_loop(lm_g) if name == "classical design" else None
        if cl is None:
            cl = closed_loop(lm_g, model, hold)
        ms = rf.eigenmodes(cl)
        pred, lin = {}, {}
        for key, label in (("bending", "bend_y.1"), ("slosh", f"{SLOSH}.y")):
            m = _mode(ms, label, f_ol[label])
            lin[key] = None if m is None else m.damping_ratio
            pred[key] = None if m is None else float(np.exp(m.eigenvalue.real * (end_c - after_c)))
        r = {"status": res.status, "max_alpha_deg": float(alpha.max()),
             "max_nose_bending_deflection_m": float(bend.max()),
             "bending_oscillation_after_gust_m": float(np.abs(ob[after]).max()),
             "bending_oscillation_at_end_m": float(np.abs(ob[end]).max()),
             "slosh_core_lox_oscillation_after_gust_m": float(np.abs(os_[after]).max()),
             "slosh_core_lox_oscillation_at_end_m": float(np.abs(os_[end]).max()),
             "linear_bend_y1_damping": lin["bending"], "linear_core_lox_slosh_damping": lin["slosh"],
             "predicted_bending_decay_ratio": pred["bending"], "predicted_slosh_decay_ratio": pred["slosh"]}
        r["bending_decay_ratio"] = r["bending_oscillation_at_end_m"] / max(
            r["bending_oscillation_after_gust_m"], 1e-300)
        r["slosh_decay_ratio"] = r["slosh_core_lox_oscillation_at_end_m"] / max(
            r["slosh_core_lox_oscillation_after_gust_m"], 1e-300)
        summ["runs"][name] = r
        panels[name] = (t, alpha, 100 * bend, 100 * slosh)
    fig = Figure(figsize=(8, 8))
    axes = fig.subplots(3, 1, sharex=True)
    for k, (name, (t, alpha, bend, slosh)) in enumerate(panels.items()):
        st = "-" if k == 0 else "--"
        for ax, yv in zip(axes, (alpha, bend, slosh), strict=True):
            ax.plot(t, yv, st, lw=1.1, label=name)
    for ax, lab in zip(axes, ("total angle of attack [deg]", "nose bending deflection [cm]",
                              "core LOX slosh displacement [cm]"), strict=True):
        ax.axvspan(t_in, t_out, color="tab:orange", alpha=0.2)
        ax.set_ylabel(lab)
        ax.grid(True, lw=0.4, alpha=0.6)
    axes[0].legend(fontsize=8, loc="upper right", title="orange: 1-cosine gust", title_fontsize=7)
    axes[2].set_xlabel("time of flight [s]")
    axes[0].set_title(f"nonlinear rigid-elastic-slosh flight through the {gust.speed:g} m/s gust")
    fig.tight_layout()
    fig.savefig(out / "nonlinear_gust.png", dpi=110)
    return summ


def _slosh_scan(model, lms, lm) -> dict:
    """Closed-loop damping of the core LOX and fuel slosh at max q against the lead's phase (everything else as
    the reference design): how much damping the attitude loop can add by phase placement."""
    out = {"lead_deg": [], "core_lox_damping": [], "core_fuel_damping": []}
    ol = rf.eigenmodes(lm)
    f_ol = {lab: _mode(ol, lab).frequency_hz for lab in (f"{SLOSH}.y", "slosh.core_fuel.1.y")}
    for ph in (-20.0, 0.0, 15.0, 30.0, 45.0):
        d = rf.reference_design(model, lms, lead_deg=ph)
        ms = rf.eigenmodes(d.closed_loop(lm))
        out["lead_deg"].append(ph)
        for key, lab in (("core_lox_damping", f"{SLOSH}.y"), ("core_fuel_damping", "slosh.core_fuel.1.y")):
            m = _mode(ms, lab, f_ol[lab])
            out[key].append(None if m is None else m.damping_ratio)
    return out


def run(vehicle, out, quick: bool = False) -> dict:
    clock = {"start": time.perf_counter()}
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if vehicle.flight.wind.gust is None:
        raise ValueError("control_design: the vehicle has no flight.wind.gust")
    model = rf.build_model(vehicle, "rigid-elastic-slosh")
    traj = model.trajectory
    t_q = float(traj.time_of_max_q)
    t_end = float(traj.times[-1])
    times = sorted({*np.round(np.linspace(10.0, t_end - 10.0, 2 if quick else 9), 1).tolist(), round(t_q, 3)})
    lms = [rf.linearize(model, float(t)) for t in times]
    design = rf.reference_design(model, lms)
    hold = rf.attitude_hold(model)
    clock["linearise"] = time.perf_counter()
    rows, m_all = _margins_table(design, lms, out)
    _margins_figure(rows, out)
    lm_q = lms[times.index(round(t_q, 3))]
    m_q = m_all[times.index(round(t_q, 3))]
    fig = nichols(m_q)
    fig.savefig(out / "nichols_max_q.png", dpi=110)
    fig = bode(m_q)
    fig.tight_layout()
    fig.savefig(out / "bode_max_q.png", dpi=110)
    notch = [f for f in design.filters if f.kind == "notch"]
    summary = {"design": {**REFERENCE, "notch_schedule_hz": [] if not notch else list(np.atleast_1d(notch[0].f_hz)),
                          "pade_order": design.pade_order, "times_s": times},
               "margins_at_max_q": m_q.to_dict(),
               "margins_vs_time": [{"time_s": r["time_s"], "gain_margin_db": r["gain_margin_db"],
                                    "phase_margin_deg": r["phase_margin_deg"],
                                    "aero_gain_margin_db": r["aero_gain_margin_db"]}
                                   for r in rows if r["item"] == "rigid"],
               "min_flex_gain_margin_db": min(r["gain_margin_db"] for r in rows if r["item"].startswith("bend_")),
               "closed_loop_max_real_part": {
                   "classical": {f"{lm.time:g}": float(np.linalg.eigvals(design.closed_loop(lm).A).real.max())
                                 for lm in lms},
                   "rigid attitude hold": {f"{lm.time:g}": float(np.linalg.eigvals(
                       closed_loop(lm, model, hold).A).real.max()) for lm in lms}}}
    summary["slosh_phase_scan"] = _slosh_scan(model, lms, lm_q)
    P = model.packer.unpack(model.parameters_at(t_q))
    summary["slosh_mass_offset_from_cg_m"] = {name: float(np.asarray(P[f"slosh.{name}.c"]).ravel()[0])
                                              for name in ("core_lox.1", "core_fuel.1", "b1_lox.1", "b1_fuel.1")}
    clock["margins"] = time.perf_counter()
    summary["lqr_vs_classical"] = _lqr_comparison(design, lm_q, m_q, out)
    clock["lqr"] = time.perf_counter()
    summary["nonlinear_gust"] = _nonlinear(vehicle, model, design, quick, out)
    clock["nonlinear"] = time.perf_counter()
    keys = list(clock)
    summary["wall_time_s"] = {k: clock[k] - clock[p] for p, k in zip(keys[:-1], keys[1:], strict=True)}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary
