"""Optimal gimbal programs for a pitch manoeuvre: peak slosh and bending moment against manoeuvre time.

The optimal-control problem of :mod:`rocketflex.design.optimal` (direct Radau collocation of the coupled DAE,
IPOPT): turn the pitch attitude by ``DTHETA`` relative to the free drift in T seconds, pitch rate back to its
initial value, minimising the time average of the squared slosh and bending-moment increments plus a small
command-rate penalty, within the gimbal angle and rate limits. The durations are swept from long to short, each
solve warm-started from the previous one; every solution is replayed through ``simulate`` and compared at the
nodes.

quick: a planar reduced model, the built-in ``rigid-with-engine`` made flexible (EI 1e8 N m^2, first pitch bending
mode 1.5 Hz) with a 60 %-full sloshing tank and a 10 Hz actuator (the vehicle argument is not used). full: the
given vehicle (default: the built-in one) at max q from the trimmed state, rigid-elastic-slosh with the first
pitch-plane bending mode and one slosh mode per tank (no reduction: 71 states, 35 accelerations), T = 6, 4, 3 s
on N = 32 intervals of Radau degree 3 with a limited-memory Hessian (0.5-1.5 min per solve, 2.5-3 min in all).
"""

from __future__ import annotations

import dataclasses as dc
import json
import time
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

import rocketflex as rf

DTHETA_DEG = 3.0
PLANAR = {"bend_y": 1, "bend_z": 0, "torsion": 0, "axial": 0, "booster": 0}
FULL_DURATIONS = (6.0, 4.0, 3.0)
# N = 32: h = 0.19 s at T = 6 s (at N = 16 the open-loop replay drifted by up to 52 % of an excursion: the
# vehicle is aerodynamically unstable at max q, 0.65 1/s, and the 2.8 Hz bending rate was not resolved)
FULL_INTERVALS, FULL_DEGREE = 32, 3
# the exact Hessian of the 71-state model costs a minute of SX construction and tens of seconds per KKT
# factorisation; with L-BFGS and a larger MUMPS pivot tolerance (default 1e-6: Error_In_Step_Computation at
# N = 16) each solve takes 10-40 iterations (docs/optimal-control.md, "Cost")
FULL_IPOPT = {"hessian_approximation": "limited-memory", "mumps_pivtol": 1e-4}


def reduced_vehicle():
    """rigid-with-engine made flexible, with slosh and a 10 Hz actuator (the test vehicle of tests/test_optimal)."""
    v = rf.load_vehicle("rigid-with-engine")
    seg = dc.replace(v.segments[0], ei_y=1e8, ei_z=1e8)
    tank = dc.replace(v.tanks[0], fill=0.6, damping_ratio=0.02)
    eng = dc.replace(v.engines[0], actuator=dc.replace(v.engines[0].actuator, frequency_hz=10.0))
    return dc.replace(v, segments=(seg,), tanks=(tank,), engines=(eng,))


def run(vehicle, out, quick: bool = False) -> dict:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if quick:
        model = rf.build_model(reduced_vehicle(), "rigid-elastic-slosh", n_modes=PLANAR, times=[0.0, 10.0])
        t0, x0, durations, n_int = 0.0, model.initial_state(0.0), (4.0, 3.0, 2.0), 12
        solver = {}
        label = "reduced planar model (rigid-with-engine, flexible, sloshing tank), vacuum"
    else:
        model = rf.build_model(vehicle, "rigid-elastic-slosh", n_modes=PLANAR)
        t0, x0, durations, n_int = float(model.trajectory.time_of_max_q), None, FULL_DURATIONS, FULL_INTERVALS
        solver = {"degree": FULL_DEGREE, "ipopt_options": FULL_IPOPT}
        label = f"{vehicle.name} at max q (t = {t0:.1f} s), trimmed start"
    start = time.perf_counter()
    sols = rf.duration_sweep(model, np.radians(DTHETA_DEG), durations, t0=t0, x0=x0, n_intervals=n_int, **solver)
    cases = []
    for sol in sols:
        rep = sol.replay(model)
        spans = np.ptp(sol.states, axis=0)
        keep = spans > 1e-7
        err = np.abs(rep.states - sol.states)[:, keep].max(axis=0) / spans[keep] if rep.ok else np.array([np.inf])
        names = np.array(sol.state_names)[keep]
        gim = [i for i, n in enumerate(names) if n.startswith("delta_dot.")]
        other = [i for i in range(len(names)) if i not in gim]
        alpha = np.degrees(rep.signal("alpha") - rep.signal("alpha")[0]) if rep.ok else np.array([np.nan])
        cases.append({**sol.summary(), "replay_status": rep.status,
                      "alpha_increment_end_deg": float(alpha[-1]),
                      "alpha_increment_max_deg": float(np.max(np.abs(alpha))),
                      "replay_error_max_rel": float(err[other].max()) if rep.ok else None,
                      "replay_error_gimbal_rate_rel": float(err[gim].max()) if rep.ok and gim else None})
    summary = {"model": label, "variant": model.variant, "delta_theta_deg": DTHETA_DEG, "durations_s": list(durations),
               "n_intervals": n_int, "degree": solver.get("degree", 5),
               "ipopt_options": solver.get("ipopt_options", {}), "wall_time_s": time.perf_counter() - start,
               "cases": cases,
               "all_converged": all(c["success"] for c in cases)}
    ok = [c for c in cases if c["success"]]
    if len(ok) >= 2:
        summary["peak_slosh_ratio_shortest_to_longest"] = (ok[-1]["max_slosh_increment_m"]
                                                           / ok[0]["max_slosh_increment_m"])
        summary["peak_moment_ratio_shortest_to_longest"] = (ok[-1]["max_bending_moment_increment_nm"]
                                                            / ok[0]["max_bending_moment_increment_nm"])
    _figures(out, sols, label)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def _figures(out: Path, sols, label: str) -> None:
    fig = Figure(figsize=(8, 9))
    axes = fig.subplots(4, 1, sharex=True)
    for sol in sols:
        if not sol.success:
            continue
        t = sol.times - sol.t0
        tag = f"T = {sol.duration:g} s"
        tp = sol.point_times - sol.t0
        drift_p = sol.states[0, sol.state_names.index("omega_b.z")] * tp
        axes[0].plot(t, np.degrees(sol.command - sol.inputs0[0]), lw=1.2, label=tag)
        q = sol.point_states[:, 3:7]
        q0 = q[0]
        rel3 = q0[0] * q[:, 3] - q0[3] * q[:, 0] + q0[2] * q[:, 1] - q0[1] * q[:, 2]       # conj(q0) x q, z part
        rel0 = q0[0] * q[:, 0] + q0[1] * q[:, 1] + q0[2] * q[:, 2] + q0[3] * q[:, 3]
        axes[1].plot(tp, np.degrees(2 * np.arctan2(rel3, rel0) - drift_p), lw=1.2, label=tag)
        isl = [sol.state_names.index(n) for n in sol.slosh_names]
        ds = sol.point_states[:, isl] - sol.point_states[0, isl]
        axes[2].plot(tp, 1000 * ds[:, np.argmax(np.max(np.abs(ds), axis=0))], lw=1.2, label=tag)
        dm = sol.moment - sol.moment[0]
        axes[3].plot(t, dm[:, np.argmax(np.max(np.abs(dm), axis=0))] / 1000, lw=1.2, label=tag)
    for ax, ylab in zip(axes, ("command incr. [deg]", "attitude change [deg]",
                               "slosh incr. [mm]", "bending moment\nincr. [kN m]"),
                        strict=True):
        ax.set_ylabel(ylab)
        ax.grid(True, lw=0.4, alpha=0.6)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[3].set_xlabel("time from the start of the manoeuvre [s]")
    axes[0].set_title(f"optimal {DTHETA_DEG:g} deg pitch manoeuvre: {label}\n(increments from the start; attitude "
                      "without the free drift; worst tank and station)", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "histories.png", dpi=110)

    ok = [s for s in sols if s.success]
    fig = Figure(figsize=(7, 4.2))
    ax = fig.subplots()
    T = [s.duration for s in ok]
    ax.plot(T, [1000 * s.peaks["max_slosh_increment_m"] for s in ok], "o-", color="tab:blue", label="peak slosh")
    ax.set_xlabel("manoeuvre time T [s]")
    ax.set_ylabel("peak slosh increment [mm]", color="tab:blue")
    ax2 = ax.twinx()
    ax2.plot(T, [s.peaks["max_bending_moment_increment_nm"] / 1000 for s in ok], "s--", color="tab:red",
             label="peak bending moment")
    ax2.set_ylabel("peak bending-moment increment [kN m]", color="tab:red")
    ax.set_ylim(0.0, 1.15 * ax.get_ylim()[1])   # from zero: the dependence on T at its true size
    ax2.set_ylim(0.0, 1.15 * ax2.get_ylim()[1])
    ax.grid(True, lw=0.4, alpha=0.6)
    ax.set_title(f"trade: {DTHETA_DEG:g} deg manoeuvre, peak loads against time", fontsize=9)
    fig.legend(loc="lower center", bbox_to_anchor=(0.5, 0.16), fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "trade.png", dpi=110)
