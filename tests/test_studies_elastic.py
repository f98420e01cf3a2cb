"""The aeroelasticity and coupling studies in quick mode (both flights shared through ``nominal_flight``'s memo),
and the mode-shape plot they use.

Thresholds within 10x of their measured values (docs/testing.md): the slosh effect on the first bending
coordinate 0.85 % (< 3 %: 3.5x), the elastic-to-aero ratios 3.7e-2 (< 0.1) and 0.30 (< 0.6), both 2x: physics
bands on study results, not tolerances on a computed identity.
"""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from rocketflex.structure.basis import ModalBasis, Mode
from rocketflex.vehicle.io import load_vehicle

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle("default")


def _study(name):
    spec = importlib.util.spec_from_file_location(f"study_{name}", REPO / "studies" / name / "study.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _run(name, vehicle, out, pngs):
    summary = _study(name).run(vehicle, out, quick=True)
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk == json.loads(json.dumps(summary))
    for png in pngs:
        assert (out / png).stat().st_size > 10_000
    return on_disk


# ------------------------------------------------------------------------------------------------ plots.mode_shapes
def _beam_basis(length=40.0, n_nodes=21):
    """Two hand-made modes on a straight core: u_y = cos(pi s / L) (slope th_z = -du_y/ds) at 2.5 Hz, and a booster
    mode whose booster CG moves 2 m along y while the core moves at most 0.5 m (u_y = 0.5 sin(pi s / L))."""
    s = np.linspace(0.0, length, n_nodes)
    k = np.pi / length
    bend = np.zeros((n_nodes, 6))
    bend[:, 1], bend[:, 5] = np.cos(k * s), k * np.sin(k * s)
    boost = np.zeros((n_nodes, 6))
    boost[:, 1], boost[:, 5] = 0.5 * np.sin(k * s), -0.5 * k * np.cos(k * s)
    bshapes = np.zeros((2, 1, 6))
    bshapes[1, 0, 1] = 2.0
    modes = (Mode("bend_y", 1, 2 * np.pi * 2.5, 0.005, 1.0), Mode("booster", 1, 2 * np.pi * 7.25, 0.005, 1.0))
    return ModalBasis(modes, s, np.stack([bend, boost]), bshapes, s_ref=20.0, booster_names=("b1",),
                      booster_stations=np.array([30.0]))


def test_mode_shapes_draws_normalised_hermite_shapes_and_booster_cgs():
    from rocketflex.plots import mode_shapes

    basis = _beam_basis()
    fig = mode_shapes(basis, families=("bend_y", "booster"), n=4)
    ax_b, ax_boost = fig.axes[:2]
    (line,) = [ln for ln in ax_b.get_lines() if ln.get_label().startswith("bend_y")]
    s, y = line.get_data()
    # the cubic Hermite interpolant of cos with exact nodal slopes: error O(h^4), ~1e-5 on 20 elements
    assert np.max(np.abs(y - np.cos(np.pi * s / 40.0))) < 1e-4
    assert line.get_label() == "bend_y.1: 2.50 Hz"
    # the booster mode is scaled by its booster-CG motion (2 m): the core curve peaks at 0.25, the marker at 1
    (curve,) = [ln for ln in ax_boost.get_lines() if ln.get_label().startswith("booster.1")]
    assert curve.get_label() == "booster.1 (u_y): 7.25 Hz"
    assert np.max(np.abs(curve.get_data()[1])) == pytest.approx(0.25, rel=1e-3)
    markers = [ln for ln in ax_boost.get_lines() if ln.get_marker() == "o"]
    assert len(markers) == 1 and markers[0].get_data()[0][0] == 30.0 and markers[0].get_data()[1][0] == 1.0
    with pytest.raises(ValueError, match="no torsion modes"):
        mode_shapes(basis, families=("torsion",))


# ------------------------------------------------------------------------------------------------ the two studies
def test_aeroelasticity(vehicle, tmp_path):
    s = _run("aeroelasticity", vehicle, tmp_path, ["aeroelasticity_mode_shapes.png",
                                                   "aeroelasticity_generalized_coordinates.png",
                                                   "aeroelasticity_elastic_aero_force.png",
                                                   "aeroelasticity_elastic_aero_moment.png"])
    assert s["status"] == "ok"
    f = s["modal_frequencies_hz_at_max_q"]
    assert set(f) == {"bend_y", "bend_z", "torsion", "axial", "booster"} and all(len(v) == 4 for v in f.values())
    # axisymmetric core: the two bending planes have the same frequencies; the first bending is the lowest mode
    assert f["bend_y"] == pytest.approx(f["bend_z"], rel=1e-8)
    assert 2.0 < f["bend_y"][0] < min(f["torsion"][0], f["axial"][0], f["booster"][0])
    g = s["generalized_coordinates"]
    assert all(m["resolved"] for c in g.values() for m in c["modes"].values())
    # the first mode dominates bending in both planes and the axial family (the seed: first in Y and Z, fourth in X)
    assert s["dominant_mode"]["bend_y"] == s["dominant_mode"]["bend_z"] == s["dominant_mode"]["axial"] == 1
    assert g["bend_y"]["dominance_ratio"] > 1.5 and g["bend_z"]["dominance_ratio"] > 1.5
    # the pitch plane (gravity turn, wind) bends about three times more than the yaw plane
    assert g["bend_y"]["modes"]["1"]["rms"] > 2.0 * g["bend_z"]["modes"]["1"]["rms"]
    # nothing drives roll in this symmetric vehicle: torsion stays at the integrator's tolerance (atol 1e-6), against
    # bending slopes of the order of 1e-3 rad
    assert max(m["peak"] for m in g["torsion"]["modes"].values()) < 1e-5
    loads = s["elastic_aero_loads"]
    for kind, limit in (("force", 0.03), ("moment", 0.1)):
        lat = loads[kind]["lateral"]
        # elastic deformation adds a small part of the lateral aerodynamic load; its elastic-velocity part is less
        assert 0.001 < lat["elastic_to_aero_peak_ratio"] < limit
        assert 0.05 < lat["damping_to_elastic_peak_ratio"] < 0.6


def test_coupling(vehicle, tmp_path):
    s = _run("coupling", vehicle, tmp_path, ["coupling_first_bending_coordinate.png",
                                             "coupling_slosh_generalized_forces.png",
                                             "coupling_slosh_elastic_terms.png", "coupling_spectra.png"])
    assert s["status"] == {"rigid-elastic": "ok", "rigid-elastic-slosh": "ok"}
    # taking the slosh masses out of the beam raises the first bending frequency
    fb = s["bending_hz_at_max_q"]
    assert fb["rigid-elastic-slosh"][0] > fb["rigid-elastic"][0]
    # slosh changes the first bending coordinate by about a percent only (the seed: slosh enhances the vibration)
    for name in ("bend_y.1", "bend_z.1"):
        change = s["first_generalized_coordinate"][name]["relative_change"]
        assert abs(change["rms"]) < 0.03 and abs(change["peak"]) < 0.03
    for tank in ("core_lox.1", "core_fuel.1"):
        for d in "yz":
            row = s["tanks"][tank][d]
            # the elastic terms oscillate about zero (elastic accelerations and velocities), rms = standard deviation
            e = row["slosh_elastic_n"]
            assert e["std"] == pytest.approx(e["rms"], rel=0.02)
            # quick window, started from the undeformed nominal state: the structure rings, the elastic terms peak in
            # the first half second and are as large as the oscillating part of the slosh generalized force (in the
            # full flight, after the lift-off transient, they are 5-20 % of it: see the README)
            assert e["peak_time_s"] < s["window_s"][0] + 0.5
            assert 0.5 < row["elastic_rms_to_Q_oscillation_ratio"] < 3.0
            # the generalized force oscillates at the tank's slosh frequency; the elastic terms at bending frequencies
            q_spec, e_spec = row["Q_slosh_spectrum"], row["slosh_elastic_spectrum"]
            f_slosh = s["slosh_frequency_hz_at_max_q"][tank.rsplit(".", 1)[0]]
            assert abs(q_spec["dominant_frequency_hz"] - f_slosh) < 0.15 * f_slosh + 1.0 / 6.0
            assert e_spec["dominant_frequency_hz"] > 2.0 * f_slosh
            assert e_spec["first_bending_visible"] and not q_spec["first_bending_visible"]
        # the pitch-plane generalized force carries the lateral component of gravity: far above the elastic terms
        assert s["tanks"][tank]["y"]["elastic_to_Q_rms_ratio"] < 0.3


def test_coupling_needs_a_sloshing_tank(tmp_path):
    from rocketflex.errors import RocketflexError

    with pytest.raises(RocketflexError, match="no sloshing tank"):
        _study("coupling").run(load_vehicle("uniform-beam"), tmp_path, quick=True)
