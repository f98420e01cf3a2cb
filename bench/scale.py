"""Benchmark: how the model build's cost and memory grow with the model's size (not a test; docs/performance.md,
"Scale").

Each point builds ``build_model(vehicle, "rigid-elastic-slosh", n_modes=...)`` of the default vehicle in a fresh
process (VM backend, one BLAS thread) and reports the build's wall time and the process's peak resident memory
(``ru_maxrss``), for one knob changed at a time from the default: elastic modes per family (every family the same
count), core beam elements, aerodynamic strips and slosh modes per tank (the tanks' share of the state).

Run: ``python bench/scale.py [--quick]`` (``--quick``: two points per knob).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

CHILD = r"""
import dataclasses, json, resource, sys, time
from rocketflex.vehicle.io import load_vehicle
from rocketflex.eom.model import build_model
knob, value = sys.argv[1], int(sys.argv[2])
v = load_vehicle("default")
modes = None
if knob == "modes":
    modes = {f: value for f in ("bend_y", "bend_z", "torsion", "axial", "booster")}
elif knob == "elements":
    v = dataclasses.replace(v, beam_elements=value)
elif knob == "strips":
    v = dataclasses.replace(v, aero=dataclasses.replace(v.aero, strips=value))
elif knob == "slosh_modes":
    v = dataclasses.replace(v, tanks=tuple(dataclasses.replace(t, slosh_modes=value) for t in v.tanks))
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
t0 = time.perf_counter()
m = build_model(v, "rigid-elastic-slosh", n_modes=modes)
wall = time.perf_counter() - t0
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
from rocketflex.casadi_tools import frozen_jacobian
f = m.residual_p.expand() if not m.residual_p.is_a("SXFunction") else m.residual_p
t1 = time.perf_counter()
jac = frozen_jacobian(f, ("p",))
jac_s = time.perf_counter() - t1
peak_jac = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"knob": knob, "value": value, "states": int(m.n_x), "accelerations": int(m.n_a),
                  "build_s": wall, "peak_mb": peak / 1024, "before_build_mb": base / 1024,
                  "residual_instructions": int(f.n_instructions()), "jacobian_instructions": int(jac.n_instructions()),
                  "jacobian_s": jac_s, "peak_with_jacobian_mb": peak_jac / 1024}))
"""

POINTS = {"modes": (1, 2, 4, 6, 8), "elements": (60, 120, 240, 480), "strips": (10, 40, 160), "slosh_modes": (1, 2, 3)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    env = dict(os.environ, ROCKETFLEX_BACKEND="vm", OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    for knob, values in POINTS.items():
        for value in values[:2] if args.quick else values:
            out = subprocess.run([sys.executable, "-c", CHILD, knob, str(value)], env=env, capture_output=True,
                                 text=True, check=False)
            line = out.stdout.strip().splitlines()[-1] if out.returncode == 0 else json.dumps(
                {"knob": knob, "value": value, "error": out.stderr.strip().splitlines()[-1:]})
            print(line, flush=True)


if __name__ == "__main__":
    main()
