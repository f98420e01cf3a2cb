"""Every study runs in quick mode, writes its PNGs and summary.json, and finds what its README says.

The numeric thresholds are physics bands on study results (flights at simulate's tolerances, linear models,
root finders). Those within 10x of their measured values (docs/testing.md): the variants' alpha spread 0.95 %
(< 3 %: 3.2x), reduced-vs-full frequencies 1.87 % (< 3 %: 1.6x; a model-form difference: flutter4 frees one
tank's slosh, the full model all ten, so the sign is asserted too), their decay rates 1.8 % (rel 5 %: 2.8x).
"""

import json

import pytest

from rocketflex.studies import STUDIES, add_study_command, run_study

# `vehicle` (the default vehicle) and the other shared fixtures: tests/conftest.py; the studies' default-option model
# builds are the worker's shared models (shared_models)
pytestmark = pytest.mark.usefixtures("shared_models")


def _run(name, vehicle, tmp_path, pngs):
    summary = run_study(name, vehicle, tmp_path, quick=True)
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk == json.loads(json.dumps(summary))
    assert on_disk["metadata"]["format"] == "study_summary" and on_disk["metadata"]["vehicle"]["name"] == vehicle.name
    for png in pngs:
        assert (tmp_path / png).stat().st_size > 10_000
    return on_disk


def test_registry_and_cli(capsys):
    import argparse

    p = argparse.ArgumentParser()
    add_study_command(p.add_subparsers(dest="command"))
    args = p.parse_args(["study", "--list"])
    assert args.func(args) == 0
    listed = capsys.readouterr().out
    assert all(name in listed for name in STUDIES)
    args = p.parse_args(["study", "variants", "--quick", "--out", "x"])
    assert (args.name, args.vehicle, args.quick, args.out) == ("variants", "default", True, "x")


def test_unknown_study_is_a_one_line_error():
    from rocketflex.errors import RocketflexError

    with pytest.raises(RocketflexError, match="one of .*variants"):
        run_study("nope")


def test_variants(vehicle, tmp_path):
    s = _run("variants", vehicle, tmp_path, ["variants_alpha_bending.png"])
    rows = {r["variant"]: r for r in s["variants"]}
    assert set(rows) == {"rigid", "rigid-elastic", "rigid-slosh", "rigid-elastic-slosh"}
    assert all(r["status"] == "ok" for r in rows.values())
    # the rigid-body angle of attack agrees within 3 % across the variants (quick window around max q)
    assert s["max_alpha_relative_spread"] < 0.03
    assert 3.0 < rows["rigid"]["max_alpha_deg"] < 10.0
    # only the elastic variants bend, only the slosh variants slosh
    assert s["elastic_variants_bend"] == ["rigid-elastic", "rigid-elastic-slosh"]
    assert s["slosh_variants_slosh"] == ["rigid-slosh", "rigid-elastic-slosh"]
    for v in ("rigid-elastic", "rigid-elastic-slosh"):
        assert 0.005 < rows[v]["max_bending_deflection_m"] < 0.5
        assert 2.0 < rows[v]["first_bending_hz"] < 4.0
    # taking the slosh masses out of the beam raises the first bending frequency
    assert rows["rigid-elastic-slosh"]["first_bending_hz"] > rows["rigid-elastic"]["first_bending_hz"]
    assert 0.3 < rows["rigid-slosh"]["first_slosh_hz"] < 2.0


def test_flutter_with_slosh(vehicle, tmp_path):
    s = _run("flutter_with_slosh", vehicle, tmp_path, ["vgvf_synthetic.png", "vgvf_vehicle.png",
                                                          "reduced_vs_full.png", "flutter_response.png"])
    # reduced (flutter4) against the full linearised model at max q: every kept mode found in the full model,
    # frequencies within 3 % and lower (flutter4 frees one tank's slosh, the full model all ten: a lighter beam)
    rows = {r["mode"]: r for r in s["reduced_vs_full"]["roots"]}
    assert {"bend_y.1", "bend_z.1", "torsion.1", "slosh.core_lox.1.y"} <= set(rows)
    for r in rows.values():
        assert r["full_frequency_hz"] is not None
        assert abs(r["relative_frequency_difference"]) < 0.03
    assert rows["bend_y.1"]["relative_frequency_difference"] < 0
    osc = s["reduced_vs_full"]["response"]["bend_y.1_oscillation"]
    assert osc["reduced_frequency_hz"] == pytest.approx(rows["bend_y.1"]["reduced_frequency_hz"], rel=2e-3)
    assert osc["reduced_decay_rate_1ps"] == pytest.approx(osc["full_decay_rate_1ps"], rel=0.05)
    # between the two flutter speeds: with slosh the y bending grows, frozen it decays; torsion is unaffected
    fr = s["flutter_response"]
    assert fr["with_slosh"]["growth_second_half_over_first"]["eta.bend_y.1"] > 10
    assert fr["frozen_liquid"]["growth_second_half_over_first"]["eta.bend_y.1"] < 1
    tors = [fr[k]["growth_second_half_over_first"]["eta.torsion.1"] for k in ("with_slosh", "frozen_liquid")]
    assert tors[0] == pytest.approx(tors[1], rel=1e-9)
    syn = s["synthetic"]
    assert syn["frozen_liquid"]["kind"] == syn["with_slosh"]["kind"] == "flutter"
    assert syn["frozen_liquid"]["flutter_speed_mps"] == pytest.approx(2231.9, rel=5e-3)
    # flutter4: slosh (mid-body tank, 0.5 Hz) lowers the synthetic flutter speed by about 2.5 % and raises the
    # flutter frequency (the seed says the frequency falls)
    assert -0.04 < syn["slosh_effect"]["relative_flutter_speed_change"] < -0.01
    assert syn["slosh_effect"]["delta_frequency_hz"] > 0.05
    veh = s["vehicle_case"]
    # the vehicle does not flutter up to 3 x the max-q speed; its bending damping grows with speed
    assert veh["frozen_liquid"]["kind"] == veh["with_slosh"]["kind"] == "none"
    bend = [t for t in veh["frozen_liquid"]["damping_trends"] if t["label"].startswith("eta.bend")]
    assert bend and all(t["damping_ratio_vmax"] > t["damping_ratio_0"] for t in bend)


def test_flutter_boundary(vehicle, tmp_path):
    s = _run("flutter_boundary", vehicle, tmp_path, ["vgvf_max_q.png", "elastic_stability_time_fill.png"])
    # no elastic flutter or divergence of the full (rigid-elastic, open-loop) model at max q up to 3 x the speed,
    # nor along the burn or the fill; the least damped elastic mode keeps about its structural 0.5 %
    assert not s["elastic_boundary_found"]
    assert s["speed_sweep"]["elastic_flutter_speed_mps"] is None
    for key in ("speed_sweep", "time_sweep", "fill_sweep"):
        assert 0.004 < s[key]["overall_min_elastic_damping"] <= s[key]["overall_min_bending_damping"] < 0.01
    # the open-loop vehicle is statically unstable in pitch (a rigid-body root, reported apart)
    assert "rigid.pitch" in s["speed_sweep"]["unstable_rigid_modes"]
    # aerodynamic damping: the least bending damping grows with speed
    zb = s["speed_sweep"]["min_bending_damping"]
    assert zb[-1] > zb[0]


def test_gust_response(vehicle, tmp_path):
    """Through the 9 m/s gust near max q under the attitude hold: the run completes, the gust raises the angle of
    attack, and the bending oscillation decays after the gust (the slosh decay is slower and is only reported)."""
    s = _run("gust_response", vehicle, tmp_path, ["gust_response.png"])
    assert s["status"] == "ok"
    assert s["gust_out_s"] > s["gust_in_s"] > s["t_start_s"]
    assert 0 < s["bending_decay_ratio"] < 1.0
    assert s["max_nose_bending_deflection_m"] > 0 and s["max_alpha_deg"] > 0
    print("\ngust_response:", json.dumps(s, indent=1))


def test_optimal_manoeuvre(vehicle, tmp_path):
    s = _run("optimal_manoeuvre", vehicle, tmp_path, ["histories.png", "trade.png"])
    assert s["all_converged"]
    # a shorter manoeuvre costs more slosh and bending: halving the time (4 s -> 2 s) more than doubles both peaks
    assert s["peak_slosh_ratio_shortest_to_longest"] > 2
    assert s["peak_moment_ratio_shortest_to_longest"] > 2
    # every optimal command replayed through simulate follows the optimiser's trajectory at the nodes
    assert all(c["replay_status"] == "ok" and c["replay_error_max_rel"] < 0.02 for c in s["cases"])


def test_control_design(vehicle, tmp_path):
    s = _run("control_design", vehicle, tmp_path, ["margins_vs_time.png", "nichols_max_q.png", "bode_max_q.png",
                                                   "lqr_vs_classical.png", "nonlinear_gust.png"])
    assert (tmp_path / "margins_vs_time.csv").is_file()
    # the classical design keeps rigid margins of 30 deg and 6 dB (aero 6 dB) and gain-stabilises every flex mode
    for r in s["margins_vs_time"]:
        assert r["phase_margin_deg"] > 30 and r["gain_margin_db"] > 6 and r["aero_gain_margin_db"] > 6
    assert s["min_flex_gain_margin_db"] > 3.0
    assert all(v < 0 for t, v in s["closed_loop_max_real_part"]["classical"].items() if float(t) > 20)
    # slosh phase stabilisation: a 30 deg lead more than doubles the core fuel slosh damping
    sc = s["slosh_phase_scan"]
    assert sc["core_fuel_damping"][sc["lead_deg"].index(30.0)] > 2 * sc["core_fuel_damping"][sc["lead_deg"].index(0.0)]
    # the rigid-state LQR is stable on the full model; weighting the slosh states destabilises the actuator modes
    lq = s["lqr_vs_classical"]
    assert lq["LQR (pitch plane)"]["max_real_part"] < 0 < lq["lqr_with_slosh_states"]["full_model_max_real_part"]
    # the nonlinear flights through the gust complete and their bending oscillation decays
    for r in s["nonlinear_gust"]["runs"].values():
        assert r["status"] == "ok" and 0 < r["bending_decay_ratio"] < 1


def test_a_rerun_keeps_the_resume_store_of_the_rows(tmp_path, monkeypatch, vehicle):
    """rows/ (the per-flight store a dispersed-flights study resumes from) is not one of the study's outputs: a
    second run into the same folder finds the first run's rows (they are not removed as an older run's files),
    and the manifest lists the outputs only."""
    import types

    import rocketflex.studies as st

    def run(vehicle, out, quick):
        rows = out / "rows"
        rows.mkdir(exist_ok=True)
        found = sorted(p.name for p in rows.iterdir())
        if not found:
            (rows / "sample_000000.json").write_text("{}")
        summary = {"found": found}
        (out / "summary.json").write_text(json.dumps(summary))
        return summary

    monkeypatch.setattr(st, "_load", lambda name: types.SimpleNamespace(run=run))
    assert run_study("dispersed_flights", vehicle, tmp_path, quick=True)["found"] == []
    assert run_study("dispersed_flights", vehicle, tmp_path, quick=True)["found"] == ["sample_000000.json"]
    assert "rows/" not in (tmp_path / ".rocketflex-files").read_text()
