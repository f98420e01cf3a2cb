"""The vehicle's ``[requirements]`` (docs/requirements.md): read from the file with documented defaults, and each
check of ``margins`` and ``flutter`` flips to fail when its requirement is tightened past the computed value."""

from __future__ import annotations

import dataclasses as dc
import json

import pytest

from rocketflex.cli import main
from rocketflex.design.requirements import check_flight, check_flutter, check_margins
from rocketflex.errors import VehicleError
from rocketflex.vehicle.io import load_vehicle, save_vehicle
from rocketflex.vehicle.schema import Requirements

#: a margins result in the ``margins --json`` layout: one gain- and one phase-stabilised mode, one absent margin
MARGINS = {"time": 60.0,
           "rigid": {"gain_margin_db": 8.0, "phase_margin_deg": 40.0, "aero_gain_margin_db": 7.0},
           "modes": [{"label": "bend_y.1", "gain_margin_db": None, "phase_margin_deg": 45.0, "stabilisation": "phase"},
                     {"label": "bend_y.2", "gain_margin_db": 12.0, "phase_margin_deg": None,
                      "stabilisation": "gain"}]}


def test_defaults_are_the_documented_ones():
    r = load_vehicle("default").requirements
    assert (r.rigid_gain_margin_db, r.rigid_phase_margin_deg, r.aero_gain_margin_db, r.flex_gain_attenuation_db,
            r.flex_phase_margin_deg, r.flutter_q_factor) == (6.0, 30.0, 6.0, 6.0, 30.0, 1.5)
    assert r.max_slosh_displacement_m is None and r.max_bending_moment_nm is None


def test_requirements_table_is_read_and_checked(tmp_path):
    v = dc.replace(load_vehicle("rigid-with-engine"), requirements=Requirements(rigid_phase_margin_deg=35.0))
    path = tmp_path / "v.toml"
    save_vehicle(v, path)
    assert "[requirements]" in path.read_text()
    assert load_vehicle(path).requirements.rigid_phase_margin_deg == 35.0
    text = path.read_text().replace("rigid_phase_margin_deg = 35.0", "rigid_phase_margin_deg = -1.0")
    (tmp_path / "bad.toml").write_text(text)
    with pytest.raises(VehicleError, match="requirements.rigid_phase_margin_deg"):
        load_vehicle(tmp_path / "bad.toml")


@pytest.mark.parametrize(("field", "value"), [("rigid_gain_margin_db", 8.0), ("rigid_phase_margin_deg", 40.0),
                                              ("aero_gain_margin_db", 7.0), ("flex_phase_margin_deg", 45.0),
                                              ("flex_gain_attenuation_db", 12.0)])
def test_each_margin_check_flips_when_tightened(field, value):
    """At a requirement equal to the computed margin the check passes; 0.01 above, it fails, and only it."""
    at = check_margins(MARGINS, Requirements(**{field: value}))
    assert at["passed"]
    above = check_margins(MARGINS, Requirements(**{field: value + 0.01}))
    failed = [c["requirement"] for c in above["checks"] if not c["passed"]]
    assert not above["passed"] and failed == [field]


def test_flutter_check_flips_at_the_factor_on_max_q():
    """An elastic boundary at 45 kPa against a 30 kPa max q: passes a factor 1.5, fails 1.51; rigid and slosh
    boundaries are not elastic and do not count; an elastic root unstable from the start fails."""
    bounds = [{"label": "rigid.pitch", "kind": "rigid-instability", "dynamic_pressure_pa": 100.0,
               "unstable_from_start": False},
              {"label": "bend_y.1", "kind": "flutter", "dynamic_pressure_pa": 45e3, "unstable_from_start": False}]
    assert check_flutter(bounds, 30e3, Requirements(flutter_q_factor=1.5))["passed"]
    assert not check_flutter(bounds, 30e3, Requirements(flutter_q_factor=1.51))["passed"]
    assert check_flutter(bounds[:1], 30e3, Requirements())["passed"]
    start = [dict(bounds[1], unstable_from_start=True)]
    assert not check_flutter(start, 30e3, Requirements(flutter_q_factor=0.01))["passed"]


def test_flight_limits_flip_and_default_to_unchecked():
    values = {"max_slosh_displacement_m": 0.05, "max_bending_moment_nm": 1e6}
    assert check_flight(values, Requirements()) == {"passed": True, "checks": []}
    assert check_flight(values, Requirements(max_slosh_displacement_m=0.05, max_bending_moment_nm=1e6))["passed"]
    assert not check_flight(values, Requirements(max_slosh_displacement_m=0.049))["passed"]
    assert not check_flight(values, Requirements(max_bending_moment_nm=0.99e6))["passed"]


def test_margins_command_reports_pass_and_fail(tmp_path, capsys):
    """``margins --json`` on rigid-with-engine: the defaults pass; the rigid phase margin required 1 degree above
    the computed one fails, in the JSON and in the text output."""
    base = load_vehicle("rigid-with-engine")
    assert main(["margins", "rigid-with-engine", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["requirements"]["passed"]
    pm = out["rigid"]["phase_margin_deg"]
    tight = dc.replace(base, requirements=Requirements(rigid_phase_margin_deg=pm + 1.0))
    path = tmp_path / "tight.toml"
    save_vehicle(tight, path)
    assert main(["margins", str(path), "--json"]) == 0
    req = json.loads(capsys.readouterr().out)["requirements"]
    assert not req["passed"]
    assert [c["requirement"] for c in req["checks"] if not c["passed"]] == ["rigid_phase_margin_deg"]
    assert main(["margins", str(path)]) == 0
    text = capsys.readouterr().out
    assert "FAIL  rigid phase margin" in text and "requirements NOT met" in text


def test_flutter_command_reports_its_requirement(capsys):
    """``flutter --json`` carries the flutter requirement: rigid-with-engine is in vacuum, so nothing depends on
    the speed and no elastic boundary is found (docs/cli.md): one passing check without a value, whose limit is
    the factor times the nominal max q (0 in vacuum)."""
    assert main(["flutter", "rigid-with-engine", "--json", "--points", "3"]) == 0
    out = json.loads(capsys.readouterr().out)
    req = out["requirements"]
    assert req["passed"] and len(req["checks"]) == 1 and req["checks"][0]["value"] is None
    assert req["checks"][0]["requirement"] == "flutter_q_factor"
