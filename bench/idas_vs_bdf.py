"""Benchmark: IDAS (rocketflex.analysis.simulate) against SciPy's BDF on the same equations, issue 14.

The full default model (rigid-elastic-slosh), open loop (inputs zero), from the nominal state at ``--t0`` over
``--t-final`` s. Both integrate the same equations: IDAS the DAE R(t, x, a, u, p(t)) = 0 with the accelerations
as algebraic variables (its own settings: expand or compiled, one call, the step cap), SciPy ``solve_ivp(method=
"BDF")`` the ODE x' = xdot(t, x, M^-1 f, u, p(t)) with M, f from ``model.mass_matrix`` on the same backend and its
own finite-difference Jacobian (what a SciPy user gets). Equal tolerances (rtol = atol = ``--rtol``); integration
only: IDAS's build (``info["build_seconds"]``) is subtracted, SciPy's Functions are built before the clock starts.
Every time is the minimum of ``--repeat`` interleaved runs, BLAS in one thread (rocketflex.runtime). Accuracy:
each run's largest difference on the output grid from an IDAS rtol 1e-11 reference in body rates, quaternion and
modal coordinates eta, relative to the largest value of each group in the reference.

Usage: python bench/idas_vs_bdf.py [--t-final 1] [--t0 60] [--rtol 1e-6] [--repeat 3]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import scipy.integrate

import rocketflex as rf
from rocketflex import runtime
from rocketflex.casadi_tools import on_backend

GROUPS = {"rates": "omega_b.", "quaternion": "q.", "eta": "eta."}


def scipy_bdf(model, x0, t0: float, t1: float, grid: np.ndarray, rtol: float, mass):
    """SciPy BDF of x' = xdot(t, x, M^-1 f, 0, p(t)); (seconds, states on the grid (n, n_x), RHS calls)."""
    u = np.zeros(model.n_u)
    xdot = model.xdot_p
    calls = [0]

    def rhs(t, x):
        calls[0] += 1
        p = model.parameters_at(t)
        M, f = mass(t, x, u, p)
        a = np.linalg.solve(M.full(), f.full().ravel())
        return xdot(t, x, a, u, p).full().ravel()

    t_start = time.perf_counter()
    sol = scipy.integrate.solve_ivp(rhs, (t0, t1), x0, method="BDF", t_eval=grid, rtol=rtol, atol=rtol)
    seconds = time.perf_counter() - t_start
    if sol.status != 0:
        raise RuntimeError(f"SciPy BDF failed: {sol.message}")
    return seconds, sol.y.T, calls[0], sol


def differences(states, ref, names) -> dict[str, float]:
    out = {}
    for group, prefix in GROUPS.items():
        cols = [i for i, n in enumerate(names) if n.startswith(prefix)]
        scale = np.max(np.abs(ref[:, cols])) or 1.0
        out[group] = float(np.max(np.abs(states[:, cols] - ref[:, cols])) / scale)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-final", type=float, default=1.0, help="simulated time [s]")
    ap.add_argument("--t0", type=float, default=60.0, help="start time of flight [s] (default near max q)")
    ap.add_argument("--rtol", type=float, default=1e-6)
    ap.add_argument("--dt", type=float, default=0.01, help="output grid [s]")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--backend", default=None, help="compiled or vm (default: $ROCKETFLEX_BACKEND, else compiled)")
    args = ap.parse_args()
    with runtime.limit_blas_threads(1):
        model = rf.build_model(rf.load_vehicle(), "rigid-elastic-slosh")
        t0, t1 = args.t0, args.t0 + args.t_final
        x0 = model.initial_state(t0)
        names = model.layout.states.names
        kw = {"t0": t0, "dt": args.dt, "x0": x0, "backend": args.backend}
        ref = rf.simulate(model, t1, rtol=1e-11, atol=1e-11, **kw)
        grid = ref.times
        mass, backend = on_backend(model.mass_matrix, args.backend)
        mass(t0, x0, np.zeros(model.n_u), model.parameters_at(t0))
        best = {"idas": np.inf, "bdf": np.inf}
        for _ in range(args.repeat):                # interleaved
            t_start = time.perf_counter()
            run = rf.simulate(model, t1, rtol=args.rtol, atol=args.rtol, **kw)
            best["idas"] = min(best["idas"], time.perf_counter() - t_start - run.info["build_seconds"])
            seconds, y, calls, sol = scipy_bdf(model, x0, t0, t1, grid, args.rtol, mass)
            best["bdf"] = min(best["bdf"], seconds)
        ref_x = ref.states[:, :model.n_x]
        d_idas = differences(run.states[:, :model.n_x], ref_x, names)
        d_bdf = differences(y, ref_x, names)
    print(f"full model, open loop, {args.t_final:g} s from t = {t0:g} s, rtol = atol = {args.rtol:g}; IDAS backend "
          f"{run.info['backend']}, SciPy's mass matrix on {backend}; BLAS {runtime.current_blas_threads()}")
    print(f"reference: IDAS rtol 1e-11, {ref.info['integrator_steps']} steps")
    print(f"  IDAS      {best['idas']:.3f} s ({best['idas'] / args.t_final:.3f} wall/simulated), "
          f"{run.info['integrator_steps']} steps; difference from the reference: "
          + ", ".join(f"{k} {v:.1e}" for k, v in d_idas.items()))
    print(f"  SciPy BDF {best['bdf']:.3f} s ({best['bdf'] / args.t_final:.3f} wall/simulated), {sol.t.size} "
          f"output points, {calls} RHS calls ({sol.njev} Jacobians, {sol.nlu} LU); difference from the "
          "reference: " + ", ".join(f"{k} {v:.1e}" for k, v in d_bdf.items()))
    print(f"  SciPy BDF / IDAS = {best['bdf'] / best['idas']:.1f}x   (target >= 10x)")


if __name__ == "__main__":
    main()
