"""Benchmark: IDAS Newton iterations per step, the simulation's semi-explicit index-1 form against an explicit ODE.

``simulate`` hands IDAS the accelerations a as algebraic variables (x' = f(x, a), 0 = M(x) a - F(x)): CasADi's
integrators take semi-explicit DAEs only, and an explicit x' = f(x, M^-1 F) would need the mass matrix and its
factorisation inside every evaluation. This script measures what that form costs in Newton iterations, the unit
of the residual evaluations that dominate a flight's cost (docs/performance.md, "Residualised modes"):

1. a linear test problem: n decoupled oscillators (omega 5-90 rad/s, zeta 0.5 %), as the DAE the simulation
   builds and as the equivalent ODE, at a fixed step (max_step_size 1 ms, below every band) and with the error
   test choosing the step; Newton iterations, residual evaluations and linear-solver setups per step;
2. (``--model``) the default vehicle's full model under the shipped attitude hold, 20 s from lift-off at rtol
   1e-6 with the automatic step cap, on the backend given (compiled by default: the cache must hold it, or the
   first run compiles for minutes).

Usage: python bench/idas_newton.py [--model] [--backend compiled|vm]
"""

from __future__ import annotations

import argparse

import casadi as ca
import numpy as np

STATS = ("nsteps", "nfevals", "nniters", "nlinsetups", "netfails")


def per_step(stats: dict) -> str:
    n = stats["nsteps"]
    return (f"{n:6d} steps, {stats['nniters'] / n:4.2f} Newton iterations and {stats['nfevals'] / n:4.2f} residual "
            f"evaluations a step, {stats['nlinsetups']:3d} Jacobian setups, {stats['netfails']:3d} error-test failures")


def oscillators(n: int = 10, zeta: float = 0.005) -> None:
    omega = np.linspace(5.0, 90.0, n)
    q, v, a = (ca.MX.sym(k, n) for k in "qva")
    force = -(2 * zeta * omega * v + omega**2 * q)
    grid = list(np.linspace(0.1, 20.0, 200))
    x0 = np.concatenate([np.full(n, 1e-3), np.zeros(n)])
    forms = {"DAE (a algebraic, as simulate)": ({"x": ca.vertcat(q, v), "z": a, "ode": ca.vertcat(v, a),
                                                 "alg": a - force}, {"calc_ic": True, "suppress_algebraic": True}),
             "ODE (a = M^-1 F explicit)": ({"x": ca.vertcat(q, v), "ode": ca.vertcat(v, force)}, {})}
    print(f"{n} oscillators, omega 5-90 rad/s, zeta {zeta:g}, 20 s, rtol = atol = 1e-6")
    for step, cap in (("fixed step 1 ms", {"max_step_size": 1e-3}), ("error-test step", {})):
        for name, (dae, extra) in forms.items():
            opts = {"abstol": 1e-6, "reltol": 1e-6, "max_num_steps": 100000} | extra | cap
            integ = ca.integrator("osc", "idas", dae, 0.0, grid, opts)
            integ(x0=x0, **({"z0": -(omega**2) * x0[:n]} if "z" in dae else {}))
            print(f"  {step:16s} {name:32s} {per_step(integ.stats())}")


def model(backend: str) -> None:
    import rocketflex as rf
    from rocketflex.analysis.simulate import _consistent_accelerations, _dae, _Evaluators, _integrator_options, step_cap

    m = rf.build_model(rf.load_vehicle(), "rigid-elastic-slosh")
    law = rf.attitude_hold(m).law
    fns = _Evaluators.of(m, backend)
    dae, u_fun, alg_fun, _ = _dae(m, fns, None, law)
    x0 = np.concatenate([m.initial_state(0.0), np.zeros(law.size1_in(1))])
    a0 = _consistent_accelerations(m, alg_fun, u_fun, 0.0, x0, np.zeros(m.n_u))
    grid = list(0.1 * np.arange(1, 201))
    opts = _integrator_options(fns.backend, 1e-6, 1e-6, step_cap(m, (0.0, 20.0)))
    integ = ca.integrator("sim", "idas", dae, 0.0, grid, opts)
    integ(x0=x0, z0=a0, p=0.0, u=np.zeros((m.n_u, len(grid))))
    print(f"default vehicle, full model, attitude hold, 20 s, rtol 1e-6, {fns.backend}: {per_step(integ.stats())}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", action="store_true", help="also the default vehicle's full model (20 s)")
    ap.add_argument("--backend", default="compiled", help="--model: the backend (default compiled)")
    args = ap.parse_args()
    oscillators()
    if args.model:
        model(args.backend)


if __name__ == "__main__":
    main()
