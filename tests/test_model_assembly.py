"""Snapshot of the coupled model's Functions, to prove a restructuring of rocketflex.eom changes nothing.

Run as a script before and after a change of the model builder:

    python tests/test_model_assembly.py save /tmp/eom_snapshot.npz      # before
    python tests/test_model_assembly.py compare /tmp/eom_snapshot.npz   # after: worst relative differences

It evaluates, at a few random states (attitude, elastic, slosh and gimbal coordinates, all speeds, commands and
gusts), the residual (with p(t) inside and with p as an input), its Jacobians with respect to x, a, u and p,
the kinematics, every output and its Jacobians, the energy and momenta, the mass matrix and p(t), for the
default vehicle (all four variants, one mode per family, two modal slices) and for ``beam-with-tank`` with the
reference particle-sum model (with gravity switched on, so that gravity on the particles is exercised), plus
the pendulum analog and a fixed slosh stiffness. ``compare`` prints the largest difference of every quantity
relative to its largest magnitude and the residual's instruction counts before and after.
"""

from __future__ import annotations

import dataclasses
import sys

import casadi as ca
import numpy as np

from rocketflex.eom.model import build_model
from rocketflex.vehicle.io import load_vehicle

SMALL = {"bend_y": 1, "bend_z": 1, "torsion": 1, "axial": 1, "booster": 1}
BEAM = {"bend_y": 2, "bend_z": 2, "torsion": 1, "axial": 1}


def _flexible_pendulum():
    """rigid-with-tank made flexible (as tests/test_eom.py): pendulum slosh on an elastic body."""
    v = load_vehicle("rigid-with-tank")
    seg = dataclasses.replace(v.segments[0], ei_y=5e9, ei_z=5e9, gj=2e9, ea=1e10)
    return dataclasses.replace(v, segments=(seg,))


def _beam_with_gravity():
    v = load_vehicle("beam-with-tank")
    return dataclasses.replace(v, flight=dataclasses.replace(v.flight, gravity=True))


def cases():
    """(label, model builder) of every snapshot case."""
    out = []
    for variant in ("rigid", "rigid-elastic", "rigid-slosh", "rigid-elastic-slosh"):
        out.append((f"default/{variant}",
                    lambda variant=variant: build_model(load_vehicle("default"), variant, n_modes=SMALL,
                                                        times=[30.0, 60.0])))
    out.append(("beam-with-tank/reference",
                lambda: build_model(_beam_with_gravity(), "rigid-elastic-slosh", n_modes=BEAM, times=[0.0],
                                    reference=True)))
    out.append(("beam-with-tank/production",
                lambda: build_model(_beam_with_gravity(), "rigid-elastic-slosh", n_modes=BEAM, times=[0.0])))
    out.append(("beam-with-tank/fixed-slosh-accel",
                lambda: build_model(load_vehicle("beam-with-tank"), "rigid-elastic-slosh", n_modes=BEAM, times=[0.0],
                                    slosh_axial_accel=1000.0)))
    out.append(("pendulum/elastic-slosh",
                lambda: build_model(_flexible_pendulum(), "rigid-elastic-slosh", n_modes=BEAM, times=[0.0, 5.0])))
    return out


def _fn(model, name: str) -> ca.Function:
    """A Function of the model by name (attribute of the frozen model, or the former ``functions`` dict)."""
    f = getattr(model, name, None)
    return f if isinstance(f, ca.Function) else model.functions[name]


def random_point(model, rng, t: float):
    L = model.layout
    x = model.initial_state(t)
    nc = len(L.coords)
    q = rng.normal(size=4)
    x[3:7] = q / np.linalg.norm(q) * (1 + 0.01 * rng.normal())       # slightly non-unit: the norm terms count
    x[L.sl_eta] = 0.05 * rng.uniform(-1, 1, L.n_modes)
    x[L.sl_slosh] = 0.05 * rng.uniform(-1, 1, L.n_slosh)
    x[L.sl_delta] = 0.01 * rng.uniform(-1, 1, L.n_gimbal)
    x[nc:nc + 3] += 30.0 * rng.normal(size=3)
    x[nc + 3:] = rng.uniform(-0.5, 0.5, model.n_x - nc - 3)
    a = 5.0 * rng.normal(size=model.n_a)
    u = np.concatenate([0.02 * rng.normal(size=3), 3.0 * rng.normal(size=3)])
    return x, a, u


def jacobian_function(model) -> ca.Function:
    t, x = ca.SX.sym("t"), ca.SX.sym("x", model.n_x)
    a, u = ca.SX.sym("a", model.n_a), ca.SX.sym("u", model.n_u)
    p = ca.SX.sym("p", model.packer.size)
    r = _fn(model, "residual_p")(t, x, a, u, p)
    y = _fn(model, "outputs_p")(t, x, a, u, p)
    e = ca.vertcat(*_fn(model, "energy_p")(t, x, u, p))
    outs = {"R": r, "y": y, "E": e, "xdot": _fn(model, "xdot_p")(t, x, a, u, p)}
    res = {}
    for name, expr in outs.items():
        res[name] = expr
        for sym_name, sym in (("x", x), ("a", a), ("u", u), ("p", p), ("t", t)):
            if name == "E" and sym_name == "a":
                continue
            res[f"d{name}/d{sym_name}"] = ca.jacobian(expr, sym)
    return ca.Function("snapshot", [t, x, a, u, p], list(res.values()), ["t", "x", "a", "u", "p"], list(res))


def snapshot(model, seed: int, times) -> dict[str, np.ndarray]:
    """Every quantity of the module docstring at three random points per time."""
    rng = np.random.default_rng(seed)
    jf = jacobian_function(model)
    out: dict[str, list] = {}

    def put(key, value):
        out.setdefault(key, []).append(np.array(value, dtype=float))

    for t in times:
        for _ in range(3):
            x, a, u = random_point(model, rng, t)
            p = model.parameters_at(t)
            put("in.t", [t])
            put("in.x", x)
            put("in.a", a)
            put("in.u", u)
            put("p", p)
            put("params", np.array(_fn(model, "params")(t)).ravel())
            for k, v in zip(jf.name_out(), jf(t, x, a, u, p), strict=True):
                put(k, np.array(v))
            put("residual", np.array(model.residual(t, x, a, u)))
            put("outputs", np.array(model.outputs(t, x, a, u)))
            put("xdot", np.array(model.xdot(t, x, a, u)))
            put("energy", np.concatenate([np.array(v).ravel() for v in model.energy(t, x, u)]))
            M, f = model.mass_matrix(t, x, u, p)
            put("M", np.array(M))
            put("f", np.array(f))
            put("accelerations", model.accelerations(t, x, u))
    return {k: np.array(v) for k, v in out.items()}


def counts(model) -> dict[str, int]:
    return {name: int(_fn(model, name).n_instructions()) for name in ("residual_p", "outputs_p", "xdot_p", "energy_p")}


def collect() -> dict[str, np.ndarray]:
    data: dict[str, np.ndarray] = {}
    for k, (label, build) in enumerate(cases()):
        model = build()
        times = sorted({float(model.times[0]), float(np.mean(model.times))})
        for key, value in snapshot(model, 100 + k, times).items():
            data[f"{label}|{key}"] = value
        for key, value in counts(model).items():
            data[f"{label}|n_instructions.{key}"] = np.array([value])
        data[f"{label}|output_names"] = np.array(model.output_names)
        data[f"{label}|output_units"] = np.array(model.output_units)
        data[f"{label}|states"] = np.array(model.layout.states.names)
        print(label, counts(model), flush=True)
    return data


def compare(path: str, tol: float = 1e-12) -> float:
    old = dict(np.load(path))
    new = collect()
    worst = 0.0
    assert set(old) == set(new), sorted(set(old) ^ set(new))
    for key in sorted(old):
        o, n = old[key], new[key]
        if "n_instructions" in key:
            print(f"{key}: {int(o[0])} -> {int(n[0])}")
            continue
        if o.dtype.kind in "US":
            assert np.array_equal(o, n), key
            continue
        assert o.shape == n.shape, (key, o.shape, n.shape)
        scale = np.max(np.abs(o)) if o.size else 0.0
        diff = np.max(np.abs(n - o)) if o.size else 0.0
        rel = diff / scale if scale > 0 else (0.0 if diff == 0 else np.inf)
        worst = max(worst, rel)
        if rel > tol:
            print(f"DIFFERENT {key}: {rel:.3e}")
    print(f"worst relative difference {worst:.3e} over {len(old)} arrays")
    return worst


if __name__ == "__main__":
    mode, target = sys.argv[1], sys.argv[2]
    if mode == "save":
        np.savez_compressed(target, **collect())
    else:
        sys.exit(0 if compare(target) <= 1e-12 else 1)
