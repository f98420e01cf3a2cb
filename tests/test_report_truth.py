"""What the CLI and the exports say about their numbers is so (issue 11): the mass model of every modal table, the
units of the generalized masses, the one definition of max q and which trajectory a printed number comes from, and
the angle-of-attack gate in the simulation summary and exports. The report's own checks are in test_report.py
(they reuse its one quick report)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from rocketflex.analysis.simulate import ALPHA_GATE_AIRSPEED, GATED_ANGLES, simulate
from rocketflex.cli import main
from rocketflex.design.hold import attitude_hold
from rocketflex.structure.build import modes_at, modes_summary

# `vehicle` (the default vehicle) and `default_rigid` (its rigid model, shared read-only): tests/conftest.py


# ------------------------------------------------------------------------------------------------ items 5, 10
def test_modes_json_names_its_mass_model(capsys, vehicle):
    """`modes --json` says which mass model it uses (the rigid-elastic-slosh basis: slosh masses out of the beam),
    its frequencies are that basis's, and the other mass model (rigid-elastic: liquid frozen) is a different basis
    whose first bending is lower (the frozen slosh masses add lateral mass at unchanged stiffness)."""
    t = 63.5
    assert main(["modes", "--time", str(t), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["mass_model"] == "slosh-masses-removed"
    f_removed = data["families"]["bend_y"][0]["frequency_hz"]
    ref = {s: [m for m in modes_at(vehicle, t, slosh=s).modes if m.family == "bend_y"][0].omega / (2 * np.pi)
           for s in (True, False)}
    assert f_removed == pytest.approx(ref[True], rel=1e-12)
    frozen = modes_summary(vehicle, t, slosh=False).to_dict()
    assert frozen["mass_model"] == "liquid-frozen"
    assert frozen["families"]["bend_y"][0]["frequency_hz"] == pytest.approx(ref[False], rel=1e-12)
    # the numbers: 2.796 Hz with the slosh masses out, 2.678 Hz frozen (more mass: lower frequency)
    assert ref[True] == pytest.approx(2.796, abs=1e-3) and ref[False] == pytest.approx(2.678, abs=1e-3)


def test_generalized_mass_units_follow_the_normalisation(capsys, vehicle):
    """Torsion shapes are scaled to a peak twist of 1 rad, so their generalized mass is in kg m^2; the other
    families to a peak translation of 1 m (kg). The JSON and the text table print the unit of each family."""
    t = 30.0
    basis = modes_at(vehicle, t)
    for m, shape in zip(basis.modes, basis.shapes, strict=True):
        if m.family == "torsion":
            assert np.max(np.abs(shape[:, 3])) == pytest.approx(1.0, rel=1e-12)
        elif m.family != "booster":             # booster modes may be normalised on the booster CGs instead
            assert np.max(np.linalg.norm(shape[:, :3], axis=1)) == pytest.approx(1.0, rel=1e-12)
    assert main(["modes", "--time", str(t), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    for fam, modes in data["families"].items():
        for m in modes:
            assert m["generalized_mass_unit"] == ("kg m^2" if fam == "torsion" else "kg")
    assert main(["modes", "--time", str(t)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert "slosh masses out of the beam" in lines[0]
    rows = {ln.split()[0]: ln for ln in lines[1:]}
    assert rows["torsion.1"].endswith(" kg m^2") and rows["bend_y.1"].endswith(" kg")


# ------------------------------------------------------------------------------------------------ item 7
def test_max_q_is_defined_once_and_the_windy_operating_point_says_so(capsys, default_rigid, vehicle, shared_models):
    """`NominalTrajectory.max_q` is the no-wind ascent's sample of largest q. `linearize` (default time: that one)
    prints the operating point's conditions, which include the vehicle's wind: its airspeed is |v_nominal - w(h)|
    (the body velocity is the nominal one), so its q is the nominal q times (V_air / V_nominal)^2, and it names
    both sources."""
    from rocketflex.aero.wind import wind_model
    from rocketflex.analysis.linearize import operating_point

    traj = default_rigid.trajectory
    mq = traj.max_q
    i = int(np.argmax(traj.dynamic_pressure))
    assert (mq.time, mq.dynamic_pressure, mq.mach) == (traj.times[i], traj.dynamic_pressure[i], traj.mach[i])
    assert traj.time_of_max_q == mq.time and mq.source == "nominal ascent, no wind"
    op = operating_point(default_rigid)
    assert op.time == mq.time
    v_l = np.array([traj.velocity[i, 0], traj.velocity[i, 1], 0.0])
    v_air = np.linalg.norm(v_l - np.asarray(wind_model(vehicle).velocity(mq.altitude)).ravel())
    # the CG's rotation term (pitch rate x CG offset, ~3 mm/s) is the only other part of the airspeed
    assert op.conditions["airspeed"] == pytest.approx(v_air, rel=1e-6)
    # the model's CasADi atmosphere matches us76() to 4.4e-5 in density at 11 km (measured): 1e-4
    assert op.conditions["dynamic_pressure"] / mq.dynamic_pressure == pytest.approx((v_air / mq.speed) ** 2, rel=1e-4)
    assert op.conditions["dynamic_pressure"] > 1.05 * mq.dynamic_pressure      # 44.9 against 41.9 kPa
    assert main(["linearize", "--variant", "rigid"]) == 0
    head = capsys.readouterr().out.splitlines()[0]
    assert "with the vehicle's wind profile" in head
    assert f"q {op.conditions['dynamic_pressure']:.0f} Pa" in head
    assert f"Nominal ascent (no wind): max q {mq.dynamic_pressure:.0f} Pa at t = {mq.time:.2f} s" in head


# ------------------------------------------------------------------------------------------------ item 9
def test_exports_and_summary_apply_the_alpha_gate(tmp_path, default_rigid):
    """From lift-off through the gate: the in-memory alpha_total is the model's (90 deg on the pad, from the ground
    wind), the CSV and NPZ have NaN exactly where the airspeed is not above the gate, and the summary's max alpha
    is the largest exported value, at a time and airspeed it reports."""
    res = simulate(default_rigid, 14.0, dt=0.25, feedback=attitude_hold(default_rigid))
    assert res.ok
    assert res.signal("alpha_total")[0] == pytest.approx(np.pi / 2, abs=1e-6)
    res.write(tmp_path)
    csv = pd.read_csv(tmp_path / "history.csv")
    above = csv["airspeed"].to_numpy() > ALPHA_GATE_AIRSPEED
    assert above.any() and not above.all()                   # the run crosses the gate (at ~11.9 s)
    for name in GATED_ANGLES:
        col = csv[name].to_numpy()
        assert np.all(np.isnan(col[~above])) and np.all(np.isfinite(col[above]))
    assert "NaN" in (tmp_path / "history.csv").read_text().splitlines()[1]
    npz = np.load(tmp_path / "history.npz")
    j = list(npz["output_names"]).index("alpha_total")
    np.testing.assert_array_equal(np.isnan(npz["outputs"][:, j]), ~above)
    assert float(npz["alpha_gate_airspeed_mps"]) == ALPHA_GATE_AIRSPEED
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["alpha_gate_airspeed_mps"] == ALPHA_GATE_AIRSPEED
    assert summary["max_abs_alpha_deg"] == pytest.approx(np.degrees(np.nanmax(np.abs(csv["alpha_total"]))),
                                                         rel=1e-12)
    k = int(np.nanargmax(np.abs(csv["alpha_total"].to_numpy())))
    assert summary["time_of_max_alpha_s"] == csv["time"][k]
    assert summary["airspeed_at_max_alpha_mps"] == pytest.approx(csv["airspeed"][k], rel=1e-12)
    assert summary["airspeed_at_max_alpha_mps"] > ALPHA_GATE_AIRSPEED
    q_alpha = csv["dynamic_pressure"].to_numpy() * np.abs(csv["alpha_total"].to_numpy())
    assert summary["max_q_alpha_pa_rad"] == pytest.approx(np.nanmax(q_alpha), rel=1e-12)


def test_no_sample_above_the_gate_gives_no_alpha(capsys, tmp_path, shared_models):
    """A 2 s flight never reaches the gate: max alpha is null (not 0), and the JSON stays strict."""
    assert main(["simulate", "--variant", "rigid", "--t-final", "2", "--json", "--out", str(tmp_path)]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("max_abs_alpha_deg", "max_q_alpha_pa_rad", "time_of_max_alpha_s", "airspeed_at_max_alpha_mps"):
        assert out[key] is None
    assert json.loads((tmp_path / "summary.json").read_text())["max_abs_alpha_deg"] is None
    assert np.all(np.isnan(pd.read_csv(tmp_path / "history.csv")["alpha_total"]))
