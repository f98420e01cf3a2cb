"""Benchmark: Monte Carlo throughput (margins + closed-loop flutter search per sample) on 1 and 2 local workers,
and the per-sample cost against one linearisation.

Prints:
1. samples per second in this process, on 1 and on 2 spawned worker processes (single-threaded BLAS), each after a
   warm-up that builds every worker's models, and the 2-to-1 process ratio (ideal 2 on two idle cores);
2. in this process, the mean cost of one sample split into trim, linearisation (exact Jacobian blocks at the
   dispersed data and numeric elimination), loop margins, closed-loop eigenvalues and the flutter search, against
   one plain linearisation (``rocketflex.analysis.linearize.linearize`` at the nominal trimmed point, its
   Jacobian Function already built).

Usage: python bench/monte_carlo.py [--samples 6] [--flutter-speeds 8] [--vehicle default]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import rocketflex as rf
from rocketflex.analysis.dispersion import (
    LIN_OUTPUTS,
    Setup,
    _flutter_speed,
    dispersed_linear_model,
    draw_samples,
    evaluate_sample,
    prepared,
)
from rocketflex.analysis.parallel import map_ordered


def _throughput(setup: Setup, samples, workers: int, processes: bool) -> float:
    jobs = [(setup, i, s) for i, s in enumerate(samples)]
    with rf.executor(workers, processes=processes) as ex:
        map_ordered(evaluate_sample, jobs[:workers], ex)          # warm-up: every worker builds its models
        t0 = time.perf_counter()
        map_ordered(evaluate_sample, jobs, ex)
        return len(jobs) / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=6)
    ap.add_argument("--flutter-speeds", type=int, default=8)
    ap.add_argument("--vehicle", default="default")
    args = ap.parse_args()
    vehicle = rf.load_vehicle(args.vehicle)
    setup = Setup(vehicle, flutter_speeds=args.flutter_speeds)
    samples = draw_samples(rf.Dispersion(), args.samples, 1)

    configs = {"in this process (BLAS threads as loaded)": (1, False), "1 worker process": (1, True),
               "2 worker processes": (2, True)}
    rate = {k: _throughput(setup, samples, w, pr_) for k, (w, pr_) in configs.items()}
    print(f"{vehicle.name}: {args.samples} samples (margins + flutter search on {args.flutter_speeds} speeds each)")
    for k, r in rate.items():
        print(f"  {k:<42}: {r:.3f} samples/s ({1 / r:.2f} s per sample)")
    print(f"  throughput ratio 2 worker processes / 1 worker process = "
          f"{rate['2 worker processes'] / rate['1 worker process']:.2f} (ideal 2 on two idle cores)")

    from rocketflex.analysis.stability import closed_loop

    pr = prepared(setup)
    op = rf.operating_point(pr.model, pr.time)
    rf.linearize(pr.model, op, outputs=LIN_OUTPUTS)
    t0 = time.perf_counter()
    reps = 5
    for _ in range(reps):
        rf.linearize(pr.model, op, outputs=LIN_OUTPUTS)
    t_lin = (time.perf_counter() - t0) / reps
    parts = {"trim + linearisation": [], "loop margins": [], "closed-loop eigenvalues": [], "flutter search": []}
    for s in samples:
        t0 = time.perf_counter()
        lm, _ = dispersed_linear_model(setup, s)
        t1 = time.perf_counter()
        modes = rf.eigenmodes(lm)
        rf.loop_margins(lm, pr.gains, modes=modes)
        t2 = time.perf_counter()
        rf.eigenmodes(closed_loop(lm, pr.model, pr.gains))
        t3 = time.perf_counter()
        if args.flutter_speeds > 1:
            _flutter_speed(setup, pr, lm)
        t4 = time.perf_counter()
        for key, dt in zip(parts, (t1 - t0, t2 - t1, t3 - t2, t4 - t3), strict=True):
            parts[key].append(dt)
    total = sum(np.mean(v) for v in parts.values())
    print(f"  one linearisation (nominal trimmed point, {lm.A.shape[0]} states): {1e3 * t_lin:.1f} ms")
    print(f"  one sample: {total:.2f} s = {total / t_lin:.0f} linearisations")
    for key, v in parts.items():
        print(f"    {key:<26} {np.mean(v):7.3f} s  ({np.mean(v) / t_lin:6.0f} linearisations)")


if __name__ == "__main__":
    main()
