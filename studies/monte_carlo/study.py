"""Monte Carlo dispersions at max q (rigid-elastic-slosh model, shipped attitude hold, pitch loop): histograms of
the loop margins and of the closed-loop elastic damping, the sample table (CSV) and summary statistics.

Knobs and their spreads: :class:`rocketflex.analysis.dispersion.Dispersion` defaults (modal stiffness 10 % 1-sigma,
slosh damping factor uniform 0.5-2, slosh frequency 5 %, CG 5 cm, C_N_alpha 10 %, thrust misalignment 0.25 deg per
axis). quick: 4 samples in this process (bend_y 2 and bend_z 1 elastic modes, no torsion, axial or booster
modes; the process path is tested on a small vehicle in ``tests/test_parallel.py``); full: 100 samples with the
default modes on 2 local worker processes, with a closed-loop flutter search from the nominal to 3 times the
flight speed.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

import rocketflex as rf
from rocketflex.analysis.dispersion import summarize

SEED = 2026
QUICK_MODES = {"bend_y": 2, "bend_z": 1, "torsion": 0, "axial": 0, "booster": 0}
#: requirement per metric (a sample meets it when the value is at least this)
THRESHOLDS = {"rigid_gm_db": 6.0, "rigid_pm_deg": 30.0, "aero_gm_db": 6.0, "bend1_gm_db": 6.0,
              "cl_elastic_zeta_min": 0.0}
METRICS = ("rigid_gm_db", "rigid_pm_deg", "aero_gm_db", "bend1_gm_db", "min_slosh_gm_db", "cl_elastic_zeta_min",
           "cl_bending_zeta_min", "cl_slosh_zeta_min", "cl_max_real", "trim_gimbal_pitch_deg", "trim_gimbal_yaw_deg",
           "flutter_speed_mps")
PANELS = (("rigid_gm_db", "rigid gain margin [dB]"), ("rigid_pm_deg", "rigid phase margin [deg]"),
          ("aero_gm_db", "aero (lower) gain margin [dB]"), ("bend1_gm_db", "bend_y.1 attenuation [dB]"),
          ("cl_bending_zeta_min", "closed-loop least bending damping ratio [%]"),
          ("trim_gimbal_pitch_deg", "trim pitch gimbal command [deg]"))


def _histograms(table, summary: dict, n: int, path: Path, title: str) -> None:
    fig = Figure(figsize=(12, 7), layout="constrained")
    axes = fig.subplots(2, 3)
    for ax, (col, label) in zip(axes.ravel(), PANELS, strict=True):
        v = np.asarray(table[col], dtype=float)
        v = v[np.isfinite(v)] * (100.0 if col.endswith("_zeta_min") else 1.0)
        ax.hist(v, bins=max(5, min(30, len(v) // 4)), color="tab:blue", alpha=0.8)
        thr = THRESHOLDS.get(col)
        if thr is not None and v.size:
            span = max(np.ptp(v), 1e-9)
            if v.min() - span <= thr <= v.max() + span:        # draw it only where it does not squash the bars
                ax.axvline(thr, color="tab:red", ls="--", label=f"requirement {thr:g}")
                ax.legend(loc="upper left", fontsize=8)
        ax.yaxis.get_major_locator().set_params(integer=True)
        ax.set_xlabel(label)
        ax.set_ylabel("samples")
        if v.size:
            head = f"mean {v.mean():.3g}, 1st-99th pct {np.percentile(v, 1):.3g} to {np.percentile(v, 99):.3g}"
            if thr is not None:
                head += f"\nrequirement >= {thr:g}: {100 * summary[col]['fraction_meeting']:.0f} % of samples meet it"
            ax.set_title(head, fontsize=9)
    fig.suptitle(title)
    fig.savefig(path, dpi=110)


def _flutter_figure(table, n_speeds: int, factor: float, path: Path) -> None:
    fig = Figure(figsize=(10, 4), layout="constrained")
    a1, a2 = fig.subplots(1, 2)
    s = np.asarray(table["stiffness_scale"], dtype=float)
    for col, label, mk in (("cl_bending_zeta_min", "least damped bending mode", "o"),
                           ("cl_elastic_zeta_min", "least damped elastic mode (any family)", "x")):
        a1.scatter(s, np.asarray(table[col], dtype=float) * 100, s=14, marker=mk, label=label)
    a1.set_xlabel("stiffness scale [-]")
    a1.set_ylabel("closed-loop damping ratio [%]")
    a1.set_title("elastic damping at max q (flutter metric)")
    a1.legend(fontsize=8)
    a1.grid(True)
    v = np.asarray(table["flutter_speed_mps"], dtype=float)
    fin = v[np.isfinite(v)]
    if fin.size:
        a2.hist(fin, bins=max(5, min(30, fin.size // 4)))
        a2.set_xlabel("closed-loop flutter speed [m/s]")
        a2.set_ylabel("samples")
    else:
        a2.text(0.5, 0.5, f"no elastic flutter in any sample\nup to {factor:g} x the flight speed"
                f"\n({n_speeds} speeds per sample)" if n_speeds > 1 else "flutter search off (quick mode)",
                ha="center", va="center", transform=a2.transAxes)
        a2.set_xticks([])
        a2.set_yticks([])
    a2.set_title(f"flutter speed: {fin.size} of {v.size} samples have one" if n_speeds > 1 else "flutter speed")
    fig.savefig(path, dpi=110)


def figures(table, stats: dict, name: str, n_speeds: int, factor: float, out: Path) -> None:
    """margins_histograms.png and flutter_metric.png from the sample table (also usable on a saved CSV)."""
    _histograms(table, stats, len(table), out / "margins_histograms.png",
                f"{name}: {len(table)} dispersed samples at max q, pitch loop of the shipped attitude hold")
    _flutter_figure(table, n_speeds, factor, out / "flutter_metric.png")


def run(vehicle, out, quick: bool = False) -> dict:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    n, workers = (4, 1) if quick else (100, 2)
    n_speeds, factor = (0, 3.0) if quick else (8, 3.0)
    dispersion = rf.Dispersion()
    with rf.executor(workers) as ex:
        mc = rf.monte_carlo(vehicle, n, seed=SEED, dispersion=dispersion, executor=ex,
                         n_modes=QUICK_MODES if quick else None, flutter_speeds=n_speeds, flutter_max_factor=factor)
    table = mc.table
    mc.to_csv(out / "samples.csv")
    errors = [str(e) for e in table["error"].dropna()] if "error" in table else []
    ok = table[table["error"].isna()] if "error" in table else table
    stats = summarize(ok, METRICS, thresholds=THRESHOLDS)
    t_q = float(ok["time_s"].iloc[0]) if "time_s" in ok and len(ok) else None
    figures(ok, stats, vehicle.name, n_speeds, factor, out)
    summary = {
        "vehicle": vehicle.name, "quick": bool(quick), "samples": n, "workers": workers, "seed": SEED,
        "time_s": t_q, "failed_samples": len(errors), "errors": errors[:5],
        "n_modes": QUICK_MODES if quick else "default",
        "flutter_search": {"speeds": n_speeds, "max_factor": factor},
        "dispersion": {k: {"kind": s.kind, "a": s.a, "b": s.b} for k, s in vars(dispersion).items()},
        "all_closed_loop_stable": bool(np.all(np.asarray(ok["cl_max_real"]) < 1e-9)),
        "metrics": stats,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False))
    return summary
