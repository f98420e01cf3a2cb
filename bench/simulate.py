"""Benchmark: IDAS simulation of the full default model, against real time and against SciPy's BDF.

Prints (all measured in this process):
1. wall time / simulated time of the rigid-elastic-slosh default vehicle under the attitude hold, rtol 1e-8
   (default 100 s of flight from lift-off; ``--t-final`` to change);
2. the ratio of SciPy ``solve_ivp(method="BDF")`` driving the same CasADi equations (accelerations from a
   numeric solve of M a = f at each right-hand-side call) to IDAS, over a short window at the same tolerance;
3. the cost of one residual and one residual Jacobian evaluation against modes per family (2, 4, 8, 16) and
   against beam elements (50 to 400): the cost must not grow with the nodes (inertia invariants).

Usage: python bench/simulate.py [--t-final 100] [--window 2]
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

from rocketflex.analysis.simulate import simulate
from rocketflex.design.hold import attitude_hold
from rocketflex.eom.model import build_model
from rocketflex.vehicle.io import load_vehicle


def per_call(fn, args, repeat: int = 50) -> float:
    fn(*args)
    t0 = time.perf_counter()
    for _ in range(repeat):
        fn(*args)
    return (time.perf_counter() - t0) / repeat


def residual_costs(model) -> tuple[float, float]:
    p = model.parameters_at(0.0)
    x = model.initial_state(0.0)
    a = model.accelerations(0.0, x)
    u = np.zeros(model.n_u)
    f = model.residual_p
    t, xs, as_, us, ps = (ca.SX.sym(n, k) for n, k in (("t", 1), ("x", model.n_x), ("a", model.n_a),
                                                         ("u", model.n_u), ("p", model.packer.size)))
    r = f(t, xs, as_, us, ps)
    jac = ca.Function("residual_jacobian", [t, xs, as_, us, ps], [ca.jacobian(r, ca.vertcat(xs, as_))])
    return per_call(f, (0.0, x, a, u, p)), per_call(jac, (0.0, x, a, u, p), 10)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-final", type=float, default=100.0)
    ap.add_argument("--window", type=float, default=2.0)
    ap.add_argument("--only-scaling", action="store_true", help="skip parts 1 and 2")
    args = ap.parse_args()
    vehicle = load_vehicle()
    t0 = time.perf_counter()
    model = build_model(vehicle, "rigid-elastic-slosh")
    print(f"build_model (16+ modal slices, {model.n_x} states, {model.n_a} accelerations): "
          f"{time.perf_counter() - t0:.2f} s")
    hold = attitude_hold(model)
    if not args.only_scaling:
        flight_and_scipy(model, hold, args)
    scaling(vehicle)


def flight_and_scipy(model, hold, args) -> None:
    # 1. IDAS against real time
    t0 = time.perf_counter()
    res = simulate(model, args.t_final, feedback=hold, dt=0.1, rtol=1e-8, atol=1e-8)
    wall = time.perf_counter() - t0
    print(f"IDAS, rtol 1e-8, {res.t_end:.1f} s of flight ({res.status}): wall {wall:.1f} s, "
          f"wall/simulated = {wall / max(res.t_end, 1e-9):.3f} (target <= 0.01)")

    # 2. SciPy BDF on the same equations, open loop over a short window
    nx = model.n_x
    u0 = np.zeros(model.n_u)
    xdot = model.xdot_p

    def rhs(t, x):
        p = model.parameters_at(t)
        a = model.accelerations(t, x, u0)
        return np.array(xdot(t, x, a, u0, p)).ravel()

    x0 = model.initial_state(0.0)
    t0 = time.perf_counter()
    solve_ivp(rhs, (0.0, args.window), x0, method="BDF", rtol=1e-8, atol=1e-8)
    scipy_wall = time.perf_counter() - t0
    t0 = time.perf_counter()
    simulate(model, args.window, dt=0.1, rtol=1e-8, atol=1e-8)
    idas_wall = time.perf_counter() - t0
    print(f"open loop, {args.window:g} s window, rtol 1e-8: SciPy BDF {scipy_wall:.2f} s, IDAS {idas_wall:.2f} s, "
          f"ratio SciPy/IDAS = {scipy_wall / idas_wall:.2f} ({nx} states)")



def scaling(vehicle) -> None:
    # 3. scaling with modes and with beam elements (two slices each, cost per evaluation)
    print("\nresidual and Jacobian cost against modes per family (bend_y, bend_z, torsion, axial, booster):")
    base = None
    for k in (2, 4, 8, 16):
        counts = {"bend_y": k, "bend_z": k, "torsion": max(1, k // 2), "axial": max(1, k // 2), "booster": 2}
        m = build_model(vehicle, "rigid-elastic-slosh", n_modes=counts, times=[0.0, 60.0])
        r, j = residual_costs(m)
        base = base or r
        print(f"  {k:2d} bending modes/plane ({m.layout.n_modes:3d} modes): residual {r * 1e3:7.3f} ms "
              f"(x{r / base:5.2f}), Jacobian {j * 1e3:8.2f} ms")
    print("\nresidual cost against beam elements (4 bending modes/plane):")
    base = None
    for n_el in (50, 100, 200, 400):
        v = dataclasses.replace(vehicle, beam_elements=n_el)
        m = build_model(v, "rigid-elastic-slosh", times=[0.0, 60.0])
        r, j = residual_costs(m)
        base = base or r
        print(f"  {n_el:4d} elements: residual {r * 1e3:7.3f} ms (x{r / base:5.2f}), Jacobian {j * 1e3:8.2f} ms")


if __name__ == "__main__":
    main()
