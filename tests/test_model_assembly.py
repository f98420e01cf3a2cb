"""The structure of the coupled model (rocketflex.eom): frozen and picklable, assembled from short contributions,
the pitch program an argument of the plant, signal slices from the layout; and a snapshot tool.

Snapshot: run this file as a script before and after a change of the model builder:

    python tests/test_model_assembly.py save /tmp/eom_snapshot.npz      # before
    python tests/test_model_assembly.py compare /tmp/eom_snapshot.npz   # after: worst relative differences

It evaluates, at a few random states (attitude, elastic, slosh and gimbal coordinates, all speeds, commands and
gusts), the residual (with p(t) inside and with p as an input), its Jacobians with respect to x, a, u and p,
the kinematics, every output and its Jacobians, the energy and momenta, the mass matrix and p(t), for the
default vehicle (all four variants, one mode per family, two modal slices) and for ``beam-with-tank`` with the
reference particle-sum model (with gravity switched on, so that gravity on the particles is exercised), plus
the pendulum analog and a fixed slosh stiffness. ``compare`` prints the largest difference of every quantity
relative to its largest magnitude and the residual's instruction counts before and after. Measured when the
equations were split into contributions (rocketflex/eom/contributions): worst difference 2.2e-16 over 336
arrays, residual instruction counts equal or lower (default rigid-elastic-slosh 16309 -> 16300).
"""

from __future__ import annotations

import ast
import dataclasses
import gc
import pickle
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from rocketflex.eom.layout import Layout
from rocketflex.eom.model import build_model, coupled_model
from rocketflex.vehicle.io import load_vehicle

EOM = Path(__file__).resolve().parents[1] / "rocketflex" / "eom"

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
    """A Function of the model by name (attribute of the frozen model, or the former ``functions`` dict: the
    snapshot of a model from before the frozen model was saved with it)."""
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


# ------------------------------------------------------------------------------------------------ tests
def test_no_function_in_eom_is_longer_than_80_lines():
    """Each contribution to the equations is a short function (the acceptance bound of the split: 80 lines)."""
    long = []
    for f in sorted(EOM.rglob("*.py")):
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) and node.end_lineno - node.lineno >= 80:
                long.append(f"{f.relative_to(EOM)}:{node.name} ({node.end_lineno - node.lineno + 1} lines)")
    assert not long, long


def test_the_plant_does_not_import_the_guidance():
    """Importing every module of the equations of motion leaves rocketflex.guidance.trajectory unimported: the nominal
    trajectory is an argument (coupled_model), defaulted in build_model only."""
    root = EOM.parents[1]
    modules = sorted(".".join(f.relative_to(root).with_suffix("").parts).removesuffix(".__init__")
                     for f in EOM.rglob("*.py"))
    code = "import importlib, sys\n" + "".join(f"importlib.import_module({m!r})\n" for m in modules) \
        + "print('rocketflex.guidance.trajectory' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False", (modules, out.stdout, out.stderr)


def test_the_pitch_program_is_an_argument():
    """A model built along another pitch program has that program's theta_ref and attitude error, and the same
    residual (the pitch program is guidance: it does not enter the dynamics)."""
    from rocketflex.guidance.trajectory import nominal_trajectory

    v = load_vehicle("rigid-with-engine")
    nominal = nominal_trajectory(v)
    other = dataclasses.replace(nominal, pitch=nominal.pitch + 0.1 + 0.01 * nominal.times)
    m0 = build_model(v, "rigid", times=[0.0])
    m1 = coupled_model(v, "rigid", other, times=[0.0])
    assert m1.trajectory is other
    t = 0.5 * float(nominal.times[-1])
    x, a, u = random_point(m0, np.random.default_rng(3), t)
    y0, y1 = (np.array(m.outputs(t, x, a, u)).ravel() for m in (m0, m1))
    i = m0.output_names.index("theta_ref")
    assert y1[i] == pytest.approx(np.interp(t, other.times, other.pitch), abs=1e-12)
    assert y1[i] - y0[i] == pytest.approx(0.1 + 0.01 * t, abs=1e-12)
    j = m0.output_names.index("att_err.z")
    assert abs(y1[j] - y0[j]) > 0.05
    np.testing.assert_array_equal(np.array(m0.residual(t, x, a, u)), np.array(m1.residual(t, x, a, u)))


def test_the_model_is_frozen_and_pickles():
    """Models are immutable and go to worker processes whole: the unpickled model evaluates the same residual,
    mass matrix and output subsets."""
    m = build_model(load_vehicle("rigid-with-tank"), "rigid-slosh", times=[0.0])
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.residual = None
    back = pickle.loads(pickle.dumps(m))
    t = 1.0
    x, a, u = random_point(m, np.random.default_rng(5), t)
    p = m.parameters_at(t)
    for f, g in ((m.residual, back.residual), (m.outputs, back.outputs)):
        np.testing.assert_array_equal(np.array(f(t, x, a, u)), np.array(g(t, x, a, u)))
    np.testing.assert_array_equal(m.accelerations(t, x, u), back.accelerations(t, x, u))
    idx = [m.output_names.index("alpha"), m.output_names.index("slosh.tank.1.y")]
    y = np.array(m.outputs_p(t, x, a, u, p)).ravel()
    np.testing.assert_array_equal(np.array(back.output_subset(idx)(t, x, a, u, p)).ravel(), y[idx])


def test_linearisation_cache_lives_with_the_model():
    """The linearisation Functions are cached per model in the analysis, and dropped with the model."""
    from rocketflex.analysis.linearize import _LINEAR_CACHE, linear_function

    m = build_model(load_vehicle("rigid-with-tank"), "rigid-slosh", times=[0.0])
    f = linear_function(m, [0])
    assert linear_function(m, [0]) is f and m in _LINEAR_CACHE
    n = len(_LINEAR_CACHE)
    del m
    gc.collect()
    assert len(_LINEAR_CACHE) == n - 1


@pytest.mark.parametrize("layout", [Layout(("bend_y.1", "bend_z.1", "torsion.1"), ("lox.1", "fuel.1"), ("e1", "e2")),
                                    Layout((), (), ())], ids=["full", "empty"])
def test_layout_slices_tile_their_vectors(layout):
    """Layout.sl gives each group the names that carry its prefix, and the groups tile their vector in order
    (also empty groups, at their place)."""
    groups = [(layout.coords, ("r_L", "q", "eta", "slosh", "delta")),
              (layout.speeds, ("v_b", "omega_b", "eta_dot", "slosh_dot", "delta_dot")),
              (layout.inputs, ("delta_cmd", "wind_gust"))]
    for signals, names in groups:
        stop = 0
        for g in names:
            s = layout.sl(g)
            assert s.start == stop
            assert all(n.startswith(g + ".") for n in signals.names[s])
            stop = s.stop
        assert stop == len(signals)
    assert (layout.sl("eta"), layout.sl("slosh"), layout.sl("delta")) == (layout.sl_eta, layout.sl_slosh,
                                                                          layout.sl_delta)
    with pytest.raises(KeyError):
        layout.sl("omega")


if __name__ == "__main__":
    mode, target = sys.argv[1], sys.argv[2]
    if mode == "save":
        np.savez_compressed(target, **collect())
    else:
        sys.exit(0 if compare(target) <= 1e-12 else 1)
