"""Benchmark: speed sweeps and exact linearisation of the full default model (rigid-elastic-slosh), issue 14.

Prints, measured in this one process with BLAS pinned to one thread for numerator and denominator alike
(rocketflex.runtime.limit_blas_threads), every time the minimum of ``--repeat`` interleaved runs:

1. the build of the lean linearisation's Functions (compiled libraries loaded from the cache, or the VM's);
2. for ``--points`` speed points (default 400 and 2000, 10 m/s to 3x the max-q airspeed): the lean linearisation of
   the sweep (rocketflex.analysis.stability's sweep points: the mass matrix factorised once, the reference
   accelerations from the residual, one mapped Jacobian evaluation per chunk, NumPy conversion and elimination)
   plus ``numpy.linalg.eig`` of the N state matrices, divided by the bare ``numpy.linalg.eig`` of the same
   matrices (target <= 1.5), with the split of the linearisation's time; the previous path (block Jacobians,
   per-point accelerations) once at the first size; the largest row-relative difference of the state matrices
   from the previous path;
3. exact linearisation (``linearize`` at max q, the sweep's outputs or ``--outputs default``) against central
   finite differences of the reduced dynamics on the same backend's Functions (target >= 500x faster), with the
   error of each in A against a tight reference: the exact linearisation in CasADi's VM (exact to round-off,
   independent of the compiled code); the Richardson extrapolation of two central differences shows that
   reference right to its own truncation error.

The first run of the compiled backend compiles the Functions once (minutes; cached, ``ROCKETFLEX_CACHE``).

Usage: python bench/sweep.py [--points 400 2000] [--repeat 3] [--backend compiled|vm] [--outputs sweep|default]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import rocketflex as rf
from rocketflex import runtime
from rocketflex.analysis import stability as st
from rocketflex.analysis.linearize import (
    DEFAULT_OUTPUTS,
    accelerations,
    assemble,
    lean_evaluators,
    linear_function,
    select_outputs,
)
from rocketflex.casadi_tools import quat_multiply


def best_of(fn, repeat: int) -> tuple[float, object]:
    """(smallest wall time of ``repeat`` calls, the last result)."""
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def row_error(got: np.ndarray, want: np.ndarray) -> float:
    """Largest |got - want| relative to the largest |want| of its row."""
    scale = np.max(np.abs(want), axis=-1, keepdims=True)
    return float(np.max(np.abs(got - want) / np.where(scale > 0, scale, 1.0)))


def previous_sweep(model, pts, values) -> list[np.ndarray]:
    """The sweep's state matrices by the previous path: per-point accelerations (mass matrix and solve), the
    eleven block Jacobians of ``linear_function`` for all points in one map call, ``assemble``."""
    fn = linear_function(model, select_outputs(model, pts.OUTPUTS))
    rows = []
    for v in values:
        t, x, u, p, _ = pts.point(float(v))
        rows.append((t, x, accelerations(model, t, x, u, pts.op.p), u, p))
    cols = [np.stack([np.atleast_1d(np.asarray(r[i], dtype=float)) for r in rows], axis=1) for i in range(5)]
    out = fn.map(len(values))(*cols)
    A = []
    for k in range(len(values)):
        blocks = [np.array(b)[:, k * fn.size2_out(i):(k + 1) * fn.size2_out(i)] for i, b in enumerate(out)]
        A.append(assemble(blocks)[0])
    return A


def sweep_bench(model, op, n: int, repeat: int, with_previous: bool) -> None:
    speeds = np.linspace(10.0, 3.0 * op.conditions["airspeed"], n)
    pts = st._SweepPoints(model, "speed", op, op.time, None)
    assert pts.mass is not None, "the speed sweep should factorise the mass matrix once"

    def linearise():
        return np.stack(pts.linearise(speeds))

    def split():                                  # the lean linearisation's parts, for the printout
        t0 = time.perf_counter()
        pp = [pts.point(float(v)) for v in speeds]
        t1 = time.perf_counter()
        X = np.stack([q[1] for q in pp], axis=1)
        st.linearize_points(pts.ev, op.time, X, op.u, op.p, mass=pts.mass)
        return t1 - t0, time.perf_counter() - t1

    t_lin, t_eig, t_bare = np.inf, np.inf, np.inf
    A = linearise()
    for _ in range(repeat):                       # interleaved: linearise, eig, bare eig
        t0 = time.perf_counter()
        A = linearise()
        t1 = time.perf_counter()
        np.linalg.eig(A)
        t2 = time.perf_counter()
        np.linalg.eig(A.copy())
        t3 = time.perf_counter()
        t_lin, t_eig, t_bare = min(t_lin, t1 - t0), min(t_eig, t2 - t1), min(t_bare, t3 - t2)
    t_pts, t_eval = min((split() for _ in range(repeat)), key=sum)
    print(f"{n} speed points, {A.shape[1]} states ({pts.ev.backend} backend, mass matrix factorised once)")
    print(f"  lean linearisation {t_lin:.3f} s ({1e3 * t_lin / n:.2f} ms/point: points {t_pts:.3f} s, "
          f"Functions + conversion + elimination {t_eval:.3f} s), eig {t_eig:.3f} s, bare eig {t_bare:.3f} s "
          f"({1e3 * t_bare / n:.2f} ms/point)")
    print(f"  (linearise + eig) / bare eig = {(t_lin + t_eig) / t_bare:.2f}   (target <= 1.5)")
    if with_previous:
        linear_function(model, select_outputs(model, pts.OUTPUTS))          # built outside the clock
        t0 = time.perf_counter()
        old = previous_sweep(model, pts, speeds)
        t_old = time.perf_counter() - t0
        err = max(row_error(A[k], old[k]) for k in range(n))
        print(f"  previous path (block Jacobians in the VM, per-point accelerations; one run, built) {t_old:.2f} s: "
              f"(linearise + eig) / bare eig = {(t_old + t_eig) / t_bare:.2f}; largest row-relative difference of "
              f"A from it {err:.1e}")


def reduced_rates(model, op, mass, h_z: np.ndarray) -> np.ndarray:
    """(phi_dot, coordinate rates, accelerations) of the perturbation state h_z (the exact one's parametrisation),
    accelerations by M a = f with ``mass`` = (t, x, u, p) -> (M, f)."""
    L = model.layout
    nc = len(L.coords)
    nq = 3 + nc - 7
    phi = h_z[0:3]
    dq = np.concatenate([[np.sqrt(1 - phi @ phi / 4)], phi / 2])
    q = np.array(quat_multiply(op.x[3:7], dq)).ravel()
    x = np.concatenate([op.x[0:3], q, op.x[7:nc] + h_z[3:nq], op.x[nc:] + h_z[nq:]])
    M, f = mass(op.time, x, op.u, op.p)
    a = np.linalg.solve(M.full(), f.full().ravel())
    xd = np.array(model.xdot_p(op.time, x, a, op.u, op.p)).ravel()
    qref_conj = np.concatenate([[op.x[3]], -op.x[4:7]])
    phidot = 2 * np.array(quat_multiply(qref_conj, xd[3:7])).ravel()[1:4]
    return np.concatenate([phidot, xd[7:nc], a])


def finite_difference_A(model, op, mass, h: float) -> np.ndarray:
    """A by central differences of the reduced dynamics, step h in every perturbation coordinate."""
    nz = 3 + len(model.layout.coords) - 7 + model.n_a
    A = np.zeros((nz, nz))
    for i in range(nz):
        e = np.zeros(nz)
        e[i] = h
        A[:, i] = (reduced_rates(model, op, mass, e) - reduced_rates(model, op, mass, -e)) / (2 * h)
    return A


def exact_vs_fd(model, op, backend: str, repeat: int, outputs) -> None:
    ev = lean_evaluators(model, select_outputs(model, outputs), backend)
    rf.linearize(model, op, outputs=outputs, backend=backend)
    t_exact, lm = best_of(lambda: rf.linearize(model, op, outputs=outputs, backend=backend), max(repeat, 5))
    ref = rf.linearize(model, op, outputs=outputs, backend="vm").A
    h = 1e-6
    t_fd, A_fd = best_of(lambda: finite_difference_A(model, op, ev.mass, h), repeat)
    A_fd2 = finite_difference_A(model, op, ev.mass, h / 2)
    A_rich = (4 * A_fd2 - A_fd) / 3
    scale = np.max(np.abs(ref))
    print(f"exact linearisation at max q ({ev.backend}, {len(lm.outputs)} outputs, Functions built): "
          f"{1e3 * t_exact:.2f} ms; central finite differences (h = {h:g}, {2 * ref.shape[1]} evaluations of the "
          f"same backend's mass matrix): {1e3 * t_fd:.1f} ms; FD / exact = {t_fd / t_exact:.0f}x   (target >= 500x)")
    print(f"  error of A against the VM's exact A (max |dA| / max |A|; row-relative): exact {ev.backend} "
          f"{np.max(np.abs(lm.A - ref)) / scale:.1e}, {row_error(lm.A, ref):.1e}; central FD "
          f"{np.max(np.abs(A_fd - ref)) / scale:.1e}, {row_error(A_fd, ref):.1e}; Richardson (h, h/2) "
          f"{np.max(np.abs(A_rich - ref)) / scale:.1e}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, nargs="+", default=[400, 2000])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-previous", action="store_true", help="skip the previous path (slow in the VM)")
    ap.add_argument("--no-fd", action="store_true", help="skip exact against finite differences")
    ap.add_argument("--outputs", choices=("sweep", "default"), default="sweep",
                    help="outputs of the exact linearisation: the sweep's (alpha, beta, att_err., omega_b.) or "
                         "linearize's default list (another Function to compile)")
    ap.add_argument("--backend", default=None, help="compiled or vm (default: $ROCKETFLEX_BACKEND, else compiled)")
    args = ap.parse_args()
    if args.backend:
        import os

        os.environ["ROCKETFLEX_BACKEND"] = args.backend
    with runtime.limit_blas_threads(1):
        print(f"BLAS threads: {runtime.current_blas_threads()}")
        model = rf.build_model(rf.load_vehicle(), "rigid-elastic-slosh")
        op = rf.operating_point(model)
        t0 = time.perf_counter()
        outputs = st._SweepPoints.OUTPUTS if args.outputs == "sweep" else DEFAULT_OUTPUTS
        ev = lean_evaluators(model, select_outputs(model, st._SweepPoints.OUTPUTS))
        lean_evaluators(model, select_outputs(model, outputs))
        print(f"build of the lean linearisation's Functions ({ev.backend}; sweep and {args.outputs} outputs): "
              f"{time.perf_counter() - t0:.1f} s; lean Jacobian {ev.jacobian.name()}, mass matrix "
              f"{model.mass_matrix.n_instructions():,} instructions (VM)")
        for k, n in enumerate(args.points):
            sweep_bench(model, op, n, args.repeat, with_previous=k == 0 and not args.no_previous)
        if not args.no_fd:
            exact_vs_fd(model, op, ev.backend, args.repeat, outputs)


if __name__ == "__main__":
    main()
