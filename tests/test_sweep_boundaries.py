"""Parameter sweeps and their stability boundaries on the vehicles where they went wrong (issue 11).

* A vehicle without tanks: every sweep but ``fill`` works (the nominal fill was looked up for every parameter);
  library errors name the library's arguments, the command line its flags.
* Vacuum: no force depends on the body velocity, so the roots do not depend on the speed and a speed sweep has no
  boundary (the nearly defective zero roots of the free rigid body, ``|Re lambda| ~ 1e-12``, made dozens); a mode
  unstable over the whole range is one flagged entry, not a boundary at the first point.
* Beal's follower-thrust flutter of a free-free beam (coalescence of bending modes 1 and 2) swept in
  ``stiffness_scale``: one ``flutter`` boundary per plane, labelled ``bend_*`` (the body velocity ``v_b``, which
  in vacuum drives nothing, made these modes ``rigid.*`` and the boundary ``rigid-instability``), at the critical
  stiffness of Beal's problem.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

import rocketflex as rf
from rocketflex.cli import main
from rocketflex.eom.model import build_model
from rocketflex.errors import ArgumentError
from rocketflex.vehicle.io import load_vehicle

from problems import beal_vehicle, conservative, shared_model

# the name tests/test_one_flutter_routine.py imports (it can import problems.beal_vehicle instead)
follower_beam = beal_vehicle
BEND_Y_ONLY = {"bend_y": 4, "bend_z": 0, "torsion": 0, "axial": 0}
# P_cr L^2 / EI of the free-free uniform beam under end follower thrust with 4 bending modes, from the bisection of
# tests/test_eom.py (test_beal_convergence: 4, 6, 8, 10 modes give 109.954, 109.770, 109.710, 109.690; Beal 1965:
# 109.9). Quoted to 3 decimals: +-5e-4, i.e. 4.5e-6 relative, plus the bisection's 10/2^16 = 1.5e-4 (1.4e-6).
BEAL_4_MODES = 109.954
BEAL_RTOL = 1e-5


def cli(capsys, argv) -> tuple[int, str, str]:
    capsys.readouterr()
    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


def elastic_roots(A: np.ndarray) -> np.ndarray:
    """Roots of |lambda| > 1 1/s: the free rigid body's roots are 0 in vacuum (Jordan blocks, ~1e-8 computed)."""
    lam = np.linalg.eigvals(A)
    return lam[np.abs(lam) > 1.0]


def growing(lam: np.ndarray) -> np.ndarray:
    """The roots of damping ratio below -1e-9 (the sweeps' tolerance; undamped roots have Re ~ 1e-16 |lambda|)."""
    return lam[lam.real > 1e-9 * np.abs(lam)]


# ------------------------------------------------------------------------------------------ 1. no tanks
def test_sweeps_of_a_vehicle_without_tanks():
    """uniform-beam has no tanks: speed, dynamic_pressure and stiffness_scale sweeps work (they all failed with
    "--param = 'fill': expected a vehicle with tanks"). Physics: bend_y.1 is the closed-form free-free mode,
    omega_1 = 4.7300^2 sqrt(EI / (m L^4)) (within 1e-4: the 100-element FE model is 1.25e-5 low, measured), at every
    speed and q (vacuum), and a stiffness scale s multiplies every elastic frequency by sqrt(s) (no thrust, no
    gravity, no damping here: the modal mass is unchanged), to round-off. A fill sweep is refused in library
    terms."""
    v = conservative(load_vehicle("uniform-beam"))
    assert v.tanks == ()
    model = build_model(v, "rigid-elastic", n_modes={"bend_y": 2, "bend_z": 0, "torsion": 0, "axial": 0})
    seg = v.segments[0]
    w1 = 4.730040744862704**2 * np.sqrt(seg.ei_y / (seg.mass_per_length * v.length**4))
    for param, values in (("speed", [1.0, 100.0, 200.0]), ("dynamic_pressure", [0.0, 1e3, 2e3]),
                          ("stiffness_scale", [0.25, 0.5, 1.0])):
        sw = rf.sweep(model, param, values, time=0.0)
        fs = sw.flutter
        (j,) = [j for j in fs.distinct_modes if fs.labels[j] == "bend_y.1"]
        w = 2 * np.pi * fs.frequencies_hz[:, j]
        expected = w1 * np.sqrt(values if param == "stiffness_scale" else np.ones(3))
        print(f"\n{param}: bend_y.1 / closed form = {w / expected}")
        np.testing.assert_allclose(w, expected, rtol=1e-4)
        if param == "stiffness_scale":
            np.testing.assert_allclose(w / w[-1], np.sqrt(values), rtol=1e-9)
        assert sw.boundaries() == []
    with pytest.raises(ArgumentError) as err:
        rf.sweep(model, "fill", [0.5, 1.0], time=0.0)
    assert err.value.argument == "parameter" and "--" not in str(err.value)
    with pytest.raises(ArgumentError) as err:
        rf.sweep(model, "altitude", [0.5, 1.0], time=0.0)
    assert err.value.argument == "parameter" and "--" not in str(err.value)


def test_cli_sweeps_and_flutter_without_tanks(capsys, shared_models):
    """The commands on uniform-beam: sweeps of speed, dynamic_pressure and stiffness_scale and `flutter` succeed
    (vacuum: no boundary); the flags are named in the command's errors (--param for a fill sweep without tanks,
    --range for a fill the tank never has)."""
    for param, lo, hi in (("speed", "10", "300"), ("dynamic_pressure", "0", "5000"), ("stiffness_scale", "0.5", "1")):
        code, out, err = cli(capsys, ["sweep", "uniform-beam", "--param", param, "--range", lo, hi, "--points", "4",
                                      "--json"])
        assert code == 0, err
        got = json.loads(out)
        assert got["parameter"] == param and got["boundaries"] == []
        assert any(m["label"] == "bend_y.1" for m in got["modes"])
    code, out, err = cli(capsys, ["flutter", "uniform-beam", "--json"])
    assert code == 0 and json.loads(out)["boundaries"] == [], err
    code, _, err = cli(capsys, ["sweep", "uniform-beam", "--param", "fill", "--range", "0.5", "1"])
    assert code == 2 and "--param = 'fill': expected a vehicle with tanks" in err and "Traceback" not in err
    code, _, err = cli(capsys, ["sweep", "rigid-with-tank", "--param", "fill", "--range", "0.1", "0.7"])
    assert code == 2 and err.count("\n") == 1
    assert "--range = (0.1, 0.7): expected fill fractions reached in flight" in err


# ------------------------------------------------------------------------------------------ 2. vacuum
@pytest.mark.parametrize("vehicle, time", [("rigid-with-tank", 0.0), ("rigid-with-tank", 1.0), ("beam-with-tank", 0.0),
                                           ("uniform-beam", 0.0)])
def test_vacuum_has_no_flutter_boundary(capsys, vehicle, time, shared_models):
    """Without air no force depends on the body velocity, so the roots do not depend on the speed: the same at 1
    and 150 m/s (to 1e-9 of the spectral radius; the free rigid body's zero roots to their resolution).
    `rocketflex flutter` reports no boundary (it reported 15 to 19, mostly `rigid-instability` at q = 0 Pa, 0 Hz:
    the nearly defective zero roots of the free rigid body changing sign by round-off; uniform-beam failed for want
    of tanks) and no mode unstable throughout (the rigid roots are neutral, slosh and bending stable)."""
    code, out, err = cli(capsys, ["flutter", vehicle, "--time", str(time), "--json"])
    assert code == 0, err
    doc = json.loads(out)
    assert doc.pop("requirements")["passed"] is True           # no boundary: the flutter requirement holds
    assert doc == {"time": time, "boundaries": []}
    code, out, _ = cli(capsys, ["flutter", vehicle, "--time", str(time)])
    assert "no flutter or divergence boundary up to the maximum speed" in out
    model = shared_model(load_vehicle(vehicle), "rigid-elastic-slosh")      # the command's (shared_models)
    sw = rf.sweep(model, "speed", [1.0, 150.0], time=time)
    fs = sw.flutter
    lam, res = fs.eigenvalues, fs.resolution
    i, j = linear_sum_assignment(np.abs(lam[0][:, None] - lam[1][None, :]))     # match the roots of the two speeds
    assert np.all(np.abs(lam[0][i] - lam[1][j]) <= 1e-9 * np.abs(lam).max() + np.maximum(res[0][i], res[1][j]))
    assert not fs.unstable().any()


def test_vacuum_flutter_over_the_whole_range_is_one_flagged_entry():
    """Beal's beam at 1.2 times its critical thrust flutters at every speed (nothing depends on the speed in
    vacuum): one entry, not a boundary, for the one unstable mode (a conjugate pair): kind flutter, a bend_y label,
    flagged unstable_from_start and unstable_throughout, at the frequency of the one unstable root pair of the
    state matrix (the same at every speed, to 1e-9)."""
    model = build_model(beal_vehicle(1.2 * BEAL_4_MODES), "rigid-elastic", n_modes=BEND_Y_ONLY)
    speeds = np.linspace(1.0, 300.0, 8)
    sw = rf.sweep(model, "speed", speeds, time=0.0)
    entries = sw.boundaries()
    print("\nboundaries():", *entries, sep="\n  ")
    assert len(entries) == 1
    (e,) = entries
    assert e["kind"] == "flutter" and e["label"].startswith("bend_y.")
    assert e["unstable_from_start"] and e["unstable_throughout"] and e["speed"] == speeds[0]
    for x in (speeds[0], speeds[-1]):
        up = growing(elastic_roots(sw.flutter.model.A(x)))
        assert len(up) == 2 and up[0] == pytest.approx(np.conj(up[1]), rel=1e-12)
        assert e["frequency_hz"] == pytest.approx(abs(up[0].imag) / (2 * np.pi), rel=1e-9)


# ------------------------------------------------------------------------------------------ 3. label and kind
def test_follower_thrust_flutter_is_one_bending_flutter_boundary():
    """Beal's beam at 100 EI/L^2 (4 bending modes in one plane, vacuum) swept in stiffness_scale from 0.5 to 1.5:
    the modes coalesce into flutter below s_c = 100 / 109.954 (the critical thrust scales with EI). The sweep
    reports exactly one boundary: kind flutter, labelled bend_y.*, unstable below, at s_c within 1e-5 (the
    precision of the quoted critical thrust), at the frequency of the complex pair that is unstable just below it
    (a conjugate pair: one boundary); just above it no root is unstable. At the nominal scale 1 the mode list has
    bend_y.1 and bend_y.2 and no rigid label on any oscillating root. (The boundary was `rigid-instability`,
    labelled `rigid.pitch`, and the two bending modes rigid.pitch: the body velocity, large in these modes under a
    thrust of 830 g but driving nothing in vacuum, dominated the label.)"""
    model = build_model(beal_vehicle(100.0), "rigid-elastic", n_modes=BEND_Y_ONLY)
    sw = rf.sweep(model, "stiffness_scale", np.linspace(0.5, 1.5, 11), time=0.0)
    fs = sw.flutter
    entries = sw.boundaries()
    print("\nboundaries():", *entries, sep="\n  ")
    bounds = [b for b in entries if not b["unstable_from_start"]]
    assert len(bounds) == 1
    (b,) = bounds
    s_c = 100.0 / BEAL_4_MODES
    print(f"boundary {b['stiffness_scale']:.9f}, Beal {s_c:.9f} ({b['stiffness_scale'] / s_c - 1:+.2e}), "
          f"{b['frequency_hz']:.4f} Hz")
    assert b["kind"] == "flutter" and b["label"].startswith("bend_y.") and b["unstable_side"] == "below"
    assert b["stiffness_scale"] == pytest.approx(s_c, rel=BEAL_RTOL)
    up = growing(elastic_roots(fs.model.A(b["stiffness_scale"] * (1 - 1e-3))))
    assert len(up) == 2 and up[0] == pytest.approx(np.conj(up[1]), rel=1e-12)
    # 1e-3 below the boundary the frequency differs by about 0.5e-3 (the frequencies scale as sqrt(s))
    assert abs(up[0].imag) / (2 * np.pi) == pytest.approx(b["frequency_hz"], rel=2e-3)
    assert growing(elastic_roots(fs.model.A(b["stiffness_scale"] * (1 + 1e-3)))).size == 0
    k = int(np.argmin(np.abs(sw.values - 1.0)))
    oscillating = [j for j in range(len(fs.labels)) if abs(fs.eigenvalues[k, j]) > 1.0]
    assert {"bend_y.1", "bend_y.2"} <= {fs.labels[j] for j in oscillating}
    assert not any(fs.labels[j].startswith("rigid.") for j in oscillating)


def test_follower_thrust_flutter_once_per_plane():
    """The same beam with its full mode set (both bending planes, torsion, axial): the y and z planes flutter at the
    same stiffness scale, one flutter boundary each (bend_y.* and bend_z.*), and nothing else is reported there."""
    model = build_model(beal_vehicle(100.0), "rigid-elastic")
    sw = rf.sweep(model, "stiffness_scale", np.linspace(0.5, 1.5, 11), time=0.0)
    bounds = [b for b in sw.boundaries() if not b["unstable_from_start"]]
    print("\nboundaries:", *bounds, sep="\n  ")
    assert sorted(b["label"].split(".")[0] for b in bounds) == ["bend_y", "bend_z"]
    assert all(b["kind"] == "flutter" and b["unstable_side"] == "below" for b in bounds)
    assert bounds[0]["stiffness_scale"] == pytest.approx(bounds[1]["stiffness_scale"], rel=1e-9)
    assert bounds[0]["frequency_hz"] == pytest.approx(bounds[1]["frequency_hz"], rel=1e-6)
