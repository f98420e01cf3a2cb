"""Studies rigid_vs_coupled and sloshing in quick mode: they run, write their PNGs and summary.json, and find what
their READMEs say. Both use the memoised quick flights of :func:`rocketflex.studies.nominal_flight` (rigid and
rigid-elastic-slosh), shared here through one module-scoped vehicle.

Thresholds within 10x of their measured values (docs/testing.md): the spectral peak of a synthetic sinusoid
5.0e-4 (rel 5e-3: 10x; the zero-padded Hann peak of a 6 s window); coupled vs rigid alpha 0.8 % and lateral
force 1.4 % (3 % and 5 %: 3.7x, 3.6x); slosh y/z ratio vs the aero y/z ratio 4.1 % (rel 15 %: 3.6x); the slosh
response frequency 0.20 % (core LOX, < 1 %: 5x) and 2.16 % (core fuel, < 3 %: 1.4x, explained: its linearised
closed-loop mode is 2.4 % above the analog, the quick window resolves +-0.5 %).
"""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from rocketflex.vehicle.io import load_vehicle

ROOT = Path(__file__).resolve().parent.parent


def _study(name):
    spec = importlib.util.spec_from_file_location(f"test_study_{name}", ROOT / "studies" / name / "study.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle("default")


def _run(name, vehicle, out, pngs):
    summary = _study(name).run(vehicle, out, quick=True)
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk == json.loads(json.dumps(summary))
    for png in pngs:
        assert (out / png).stat().st_size > 10_000, png
    return on_disk


@pytest.fixture(scope="module")
def rigid_vs_coupled(vehicle, tmp_path_factory):
    return _run("rigid_vs_coupled", vehicle, tmp_path_factory.mktemp("rigid_vs_coupled"),
                ["rigid_vs_coupled_alpha_beta.png", "rigid_vs_coupled_forces_moments.png",
                 "rigid_vs_coupled_body_rates.png", "rigid_vs_coupled_aero_damping.png",
                 "rigid_vs_coupled_rate_spectrum.png"])


@pytest.fixture(scope="module")
def sloshing(vehicle, tmp_path_factory):
    return _run("sloshing", vehicle, tmp_path_factory.mktemp("sloshing"),
                ["sloshing_displacement.png", "sloshing_force_moment.png", "sloshing_vs_aero.png",
                 "sloshing_frequency.png"])


@pytest.mark.parametrize("f0, phase", [(0.78, 0.0), (0.78, 1.3), (1.02, 2.5), (2.78, 0.7)])
def test_spectral_peak_recovers_a_sinusoid_on_a_ramp(f0, phase):
    # the quick window: 6 s at 20 Hz, a sinusoid riding on a linear drift (the quasi-static part of a response);
    # trend removal, Hann window and zero-padding give the sinusoid's frequency and amplitude back
    t = 60.5 + np.arange(121) * 0.05
    y = 0.03 * np.sin(2 * np.pi * f0 * (t - t[0]) + phase) + 0.01 * (t - t[0]) - 0.02
    for mod in (_study("sloshing"), _study("rigid_vs_coupled")):
        f, a = mod.amplitude_spectrum(t, y)
        k = np.argmax(np.where(f > 0.5 * f0, a, 0.0))
        assert f[k] == pytest.approx(f0, rel=5e-3)
        assert a[k] == pytest.approx(0.03, rel=0.03)
    f_dom, a_dom = _study("sloshing").dominant_frequency(t, y, 0.5 * y, (0.5 * f0, 2 * f0))
    assert f_dom == pytest.approx(f0, rel=5e-3)
    assert a_dom == pytest.approx(0.03 * np.hypot(1, 0.5), rel=0.03)


def test_rigid_vs_coupled(rigid_vs_coupled):
    s = rigid_vs_coupled
    r, c = s["peaks"]["rigid"], s["peaks"]["rigid-elastic-slosh"]
    assert r["status"] == c["status"] == "ok"
    rel = s["relative_difference_coupled_vs_rigid"]
    # under the attitude hold the elastic and slosh motion is a small perturbation of the rigid flight: the peak
    # angle of attack and sideslip agree within 3 % (0.8 % measured), the lateral aero force within 5 %
    assert 3.0 < r["max_abs_alpha_deg"] < 10.0
    assert abs(rel["max_abs_alpha"]) < 0.03 and abs(rel["max_abs_beta"]) < 0.03
    assert abs(rel["max_lateral_aero_force"]) < 0.05
    # ... but not nothing: the body-rate difference is 1-10 % of the rigid body rates (RMS)
    for a in "yz":
        assert 0.01 < s["body_rate_difference"][a]["relative_to_rigid_rms"] < 0.1
    # aerodynamic damping is a fraction of a percent of the aero force (damping angle omega l / V ~ 5e-4 rad
    # against alpha ~ 0.1 rad); the elastic velocities add to it (+44 % measured)
    assert r["aero_damping_to_aero_peak_ratio"] < 0.01 and c["aero_damping_to_aero_peak_ratio"] < 0.01
    assert rel["max_lateral_aero_damping_force"] > 0.2
    # the added aero damping force oscillates at a bending frequency (elastic velocities ~ omega eta)
    damp = s["aero_damping_difference_dominant"]
    assert damp["nearest_mode"].startswith("bend")
    assert damp["frequency_hz"] == pytest.approx(damp["mode_frequency_hz"], rel=0.01)
    # what the coupled model adds to the body rates: spectral peaks at the closed-loop eigenfrequencies of the
    # linearised coupled model (an independent computation): the first bending mode within 1 %, and the largest
    # peak a slosh mode (coupled booster slosh, ~1.02 Hz) within 2 %
    spec = s["rate_difference_spectrum"]
    bend, slosh = spec["largest_bending_peak"], spec["largest_slosh_peak"]
    assert bend is not None and slosh is not None
    assert abs(bend["relative_offset"]) < 0.01 and 2.0 < bend["frequency_hz"] < 4.0
    assert abs(slosh["relative_offset"]) < 0.02 and 0.5 < slosh["frequency_hz"] < 1.5
    assert spec["peaks"][0]["nearest_mode"].startswith("slosh")
    assert slosh["amplitude_deg_s"] > 2 * bend["amplitude_deg_s"]


def test_sloshing(sloshing):
    s = sloshing
    assert s["status"] == "ok"
    # the two largest slosh masses at max q are in the core tanks (7.3 t LOX, 5.2 t fuel; 2.2 t per booster LOX)
    assert s["tanks"] == ["core_lox", "core_fuel"]
    for name, tk in s["per_tank"].items():
        # a few centimetres of slosh, mostly in the pitch plane, in the proportion of the lateral aero loads
        # (alpha ~ 2.8 x beta): the y/z ratio of the slosh peaks matches that of the aero force within 15 %
        assert 1.0 < tk["peak_displacement_cm"]["lateral"] < 20.0
        aero_ratio = s["peak_aero_force_kn"]["y"] / s["peak_aero_force_kn"]["z"]
        assert s["slosh_y_to_z_peak_displacement_ratio"][name] == pytest.approx(aero_ratio, rel=0.15)
        # the response oscillates at the analog's frequency: within 1 % for the core LOX (nearly uncoupled:
        # the linearised closed-loop mode is 0.14 % above the analog), within 3 % for the core fuel (whose
        # closed-loop mode is 2.4 % above its analog)
        tol = 0.01 if name == "core_lox" else 0.03
        assert abs(tk["relative_frequency_offset"]) < tol, name
    # the slosh inertial force is a few percent of the aerodynamic force around max q (about 25 t of slosh mass
    # accelerated at a fraction of a m/s^2 against 250 kN of aero force) and never exceeds it there
    for a in ("y", "z", "lateral"):
        assert 0.01 < s["slosh_to_aero_peak_ratio"][a] < 0.1
        assert s["slosh_to_aero_rms_ratio"][a] < s["slosh_to_aero_peak_ratio"][a]
    assert s["slosh_force_exceeds_aero_force"]["time_fraction"] == 0.0
    # the slosh pitching moment dominates its roll moment by orders of magnitude
    assert s["peak_slosh_moment_knm"]["z"] > 100 * s["peak_slosh_moment_knm"]["x"]


def test_sloshing_needs_two_tanks_one_line_error(tmp_path):
    from rocketflex.errors import RocketflexError

    # the validation vehicle has one tank: a one-line error before any flight is flown
    with pytest.raises(RocketflexError, match="1 sloshing tank.*two needed"):
        _study("sloshing").run(load_vehicle("rigid-with-tank"), tmp_path, quick=True)
