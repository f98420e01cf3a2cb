"""Physics the loader must reject (issue 16, items 4 and 13): each is the vehicle-format example with one edit,
and ``load_vehicle`` (so ``rocketflex check``) must fail with one line naming the file, field, value and
expectation, where the analyses used to fail later with a traceback, or not at all."""

from __future__ import annotations

import copy
import re
import tomllib
from pathlib import Path

import pytest
import tomli_w

from rocketflex.errors import VehicleError
from rocketflex.vehicle.io import load_vehicle

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = tomllib.loads(re.findall(r"^```toml\n(.*?)^```", (ROOT / "docs" / "vehicle-format.md").read_text(),
                                   flags=re.MULTILINE | re.DOTALL)[0])


def _load(tmp_path, edit) -> object:
    data = copy.deepcopy(EXAMPLE)
    edit(data)
    path = tmp_path / "v.toml"
    path.write_text(tomli_w.dumps(data))
    return load_vehicle(path)


def _rejects(tmp_path, edit, field: str, expected: str) -> str:
    with pytest.raises(VehicleError) as err:
        _load(tmp_path, edit)
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith(f"{tmp_path / 'v.toml'}: {field} = "), msg
    assert expected in msg, msg
    return msg


def test_example_loads_unchanged(tmp_path):
    assert _load(tmp_path, lambda d: None).name == "example-small"


# ---------------------------------------------------------------------------------------------- item 4
def test_vehicle_that_cannot_lift_off_is_a_load_error(tmp_path):
    """2e5 N vacuum thrust: 149 kN at sea level against 421.7 kN of weight (thrust-to-weight 0.354)."""
    msg = _rejects(tmp_path, lambda d: d["engines"][0].update(thrust_vac=2.0e5), "engines[0].thrust_vac",
                   "enough thrust to lift off")
    assert "thrust-to-weight 0.354" in msg


def test_vehicle_without_engines_under_gravity_is_a_load_error(tmp_path):
    def no_engines(d):
        d.pop("engines")
        for t in d["tanks"]:
            t.pop("engines", None)
    _rejects(tmp_path, no_engines, "engines", "at least one engine")


def test_vehicle_without_engines_and_gravity_is_a_validation_case(tmp_path):
    """flight.gravity = false: the free-beam and tank cases (the built-in uniform-beam) need no engine."""
    def no_engines(d):
        d.pop("engines")
        for t in d["tanks"]:
            t.pop("engines", None)
        d["flight"]["gravity"] = False
    assert _load(tmp_path, no_engines).engines == ()
    assert load_vehicle("uniform-beam").engines == ()


def test_lift_off_at_a_later_ignition_is_accepted(tmp_path):
    """The pad hold of the nominal ascent: a weak engine at 0 s and the main engine at 2 s lift off at 2 s."""
    def staged(d):
        weak = dict(d["engines"][0], name="vernier", thrust_vac=1.0e5, gimballed=False, cutoff_time=10.0)
        weak.pop("actuator")
        d["engines"][0]["ignition_time"] = 2.0
        d["engines"].append(weak)
        d["tanks"][0]["engines"].append("vernier")
    assert len(_load(tmp_path, staged).engines) == 2


# ---------------------------------------------------------------------------------------------- item 13
def test_booster_joints_without_rotational_stiffness_fail_at_load(tmp_path):
    _rejects(tmp_path, lambda d: d["boosters"][0]["attachments"][0].update(rotational_stiffness=[0.0, 0.0, 0.0]),
             "boosters[0].attachments[0].rotational_stiffness", "turn freely about the line through them")


def test_booster_axis_inside_the_core_is_a_load_error(tmp_path):
    """Core radius 1.0 m and pod radius 0.5 m: the pod's axis is at least 1.5 m from the core's."""
    _rejects(tmp_path, lambda d: d["boosters"][0].update(radial_offset=0.5), "boosters[0].radial_offset",
             "at least the core radius plus the booster radius, 1.5 m")


def test_engine_off_its_body_is_a_load_error(tmp_path):
    _rejects(tmp_path, lambda d: d["engines"][0].update(radial_offset=10.0), "engines[0].radial_offset",
             "at most the radius of its body 'core', 1 m")


def test_exit_area_giving_negative_pad_thrust_is_a_load_error(tmp_path):
    """6e5 N over 101325 Pa: an exit area above 5.92 m^2 gives a negative thrust at the pad."""
    _rejects(tmp_path, lambda d: d["engines"][0].update(exit_area=10.0), "engines[0].exit_area",
             "at most thrust_vac / p_pad = 5.92154 m^2")


@pytest.mark.parametrize(("field", "value", "expected"), [
    ("mass_per_length", 1e-300, "a positive number of at least 1e-100"),
    ("mass_per_length", 1e-8, "at least 1e-06 of the core's largest mass_per_length, 0.00018"),
    ("ei_y", 1e-300, "a positive number of at least 1e-100"),
    ("ei_y", 1e-3, "at least 1e-06 of the core's largest ei_y, 2200"),
])
def test_vanishing_section_properties_are_load_errors(tmp_path, field, value, expected):
    _rejects(tmp_path, lambda d: d["segments"][2].update({field: value}), f"segments[2].{field}", expected)


@pytest.mark.parametrize(("value", "expected"), [
    (5e-324, "a positive number of at least 1e-100"),
    (1e-4, "at least 0.001 of the body radius 1 m"),
])
def test_vanishing_tank_radius_is_a_load_error(tmp_path, value, expected):
    _rejects(tmp_path, lambda d: d["tanks"][0].update(radius=value), "tanks[0].radius", expected)
