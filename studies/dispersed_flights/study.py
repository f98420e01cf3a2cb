"""Dispersed nonlinear flights through max q (rigid-elastic-slosh model, shipped attitude hold): histograms of the
per-flight maxima, envelopes against time and along the body, the probability of exceeding each limit.

Every knob of :class:`rocketflex.FlightDispersion` at its default (structural knobs of docs/monte-carlo.md, the
actuator bandwidth 5 % 1-sigma, the NASA discrete gust of 9 m/s with a half-wavelength of 30 to 150 m and a
shear build-up of 4 m/s 1-sigma over 1 km, both in a uniform direction and placed uniformly in the window's
altitudes: docs/dispersed-flights.md). Full: :data:`FULL_SAMPLES` flights counted over max q - :data:`BEFORE` s to
max q + :data:`AFTER` s with the default modes, each started WARM from the nominal flight's state :data:`SETTLE` s
before the window (the settling seconds are flown, not counted; the whole burn is `rocketflex dispersion`'s:
README.md), on 2 local worker processes, rows saved in ``out/rows`` (an interrupted run resumes).
Quick: 3 flights of max q +- 1.5 s with one bending mode per plane, started cold, in this process (what the tests
run).

Limits: the gimbal angle and rate limits of the vehicle's first gimballed actuator, and the vehicle's
``requirements.max_bending_moment_nm`` and ``max_slosh_displacement_m`` where set.
"""

from __future__ import annotations

import json
from pathlib import Path

import rocketflex as rf
from rocketflex.analysis.flights import QUICK_HALF_WINDOW, QUICK_MODES, histograms, write_envelopes

SEED = 2026
FULL_SAMPLES = 200
#: the full run's counted window [s] around max q: from BEFORE s before it (the nominal max q alpha of the default
#: vehicle is 6.5 s before max q, docs/dispersed-flights.md) to AFTER s after it
BEFORE, AFTER = 15.0, 5.0
#: seconds flown before the window and not counted: five time constants 1/(zeta omega_c) = 0.95 s of the hold's
#: rigid loop (omega_c = 1.5 rad/s, zeta = 0.7), for the transient of a dispersed sample toward its own trim
SETTLE = 5.0
QUICK_SAMPLES = 3


def limits_of(vehicle) -> dict:
    """The per-flight limits (module docstring)."""
    act = next(e.actuator for e in vehicle.engines if e.gimballed)
    out = {"max_gimbal_deg": float(act.angle_limit_deg), "max_gimbal_rate_deg_s": float(act.rate_limit_deg_s)}
    req = vehicle.requirements
    if req is not None and req.max_bending_moment_nm:
        out["max_bending_moment_nm"] = float(req.max_bending_moment_nm)
    if req is not None and req.max_slosh_displacement_m:
        out["max_slosh_m"] = float(req.max_slosh_displacement_m)
    return out


def window(vehicle, before: float, after: float) -> tuple[float, float]:
    """Max q - ``before`` s to max q + ``after`` s of the vehicle's reference ascent, clipped to the burn."""
    traj = rf.build_model(vehicle, "rigid").trajectory
    t_end, t_q = float(traj.times[-1]), float(traj.time_of_max_q)
    t0 = max(0.0, min(t_q - before, t_end - before - after))
    return t0, min(t_end, t0 + before + after)


def run(vehicle, out, quick: bool = False, workers: int = 2) -> dict:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    n = QUICK_SAMPLES if quick else FULL_SAMPLES
    t0, t1 = window(vehicle, QUICK_HALF_WINDOW, QUICK_HALF_WINDOW) if quick else window(vehicle, BEFORE, AFTER)
    kw = {"n_modes": QUICK_MODES} if quick else {"settle": min(SETTLE, t0)}
    with rf.executor(1 if quick else workers) as ex:
        res = rf.dispersed_flights(vehicle, n, seed=SEED, executor=ex, out=out, t0=t0, t_final=t1,
                                   warm=not quick, **kw)
    limits = limits_of(vehicle)
    env = res.envelope(limits)
    res.to_csv(out / "flights.csv")
    histograms(res.table, env, out / "histograms.png")
    envs = write_envelopes(res, out)
    st = envs["station"]
    k = max(range(len(st["station_m"])), key=lambda j: st["max_moment_nm"]["max"][j] or 0.0) \
        if st["station_m"] else None
    summary = {
        "vehicle": vehicle.name, "quick": bool(quick), "samples": n, "seed": SEED, "resumed": res.resumed,
        "window_s": [t0, t1], "warm_start": not quick, "settle_s": kw.get("settle", 0.0),
        "n_modes": QUICK_MODES if quick else "default",
        "workers": 1 if quick else workers, "limits": limits, "envelope": env,
        "station_of_max_moment_m": None if k is None else st["station_m"][k],
        "max_moment_along_body_nm": None if k is None else {s: st["max_moment_nm"][s][k]
                                                             for s in ("median", "p9973", "max")},
        "max_moment_sample": None if k is None else st["max_moment_nm"]["max_sample"][k],
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False))
    return summary
