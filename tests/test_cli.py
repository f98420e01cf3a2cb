"""The ``rocketflex`` command: every command on the default vehicle, the JSON contracts, one-line errors.

The JSON layouts are contracts with scripts outside the test suite (``docs/cli.md``): the key sets are
checked exactly, and the values are cross-checked against the library (``MassModel``, ``modes_at``,
``tank_states`` and ``nominal_trajectory``), so a command that prints well-formed but wrong numbers fails.

Tolerances: rel 1e-12 compares a printed value with the library's: JSON floats round-trip exactly (``repr``), and
the two sides run the same arithmetic (measured difference 0); the allowance covers a reordered sum of the 34
mass parts or 10 tanks, <= 33 u = 3.7e-15 (Higham's bound), 270x. rel 1e-9 on derived quantities (omega^2 = a/L,
analog mass balance, frequencies through modes_at) sits 1e6x above the measured <= 4e-16.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from rocketflex.cli import main
from rocketflex.guidance.trajectory import nominal_trajectory
from rocketflex.structure.build import modes_at
from rocketflex.vehicle.io import load_vehicle
from rocketflex.vehicle.mass import MassModel

MASS_KEYS = {"times", "mass_kg", "cg_station_m", "inertia_kgm2"}
MODES_KEYS = {"time", "families", "mass_model"}
MODE_KEYS = {"index", "frequency_hz", "damping_ratio", "generalized_mass", "generalized_mass_unit"}
SLOSH_KEYS = {"time", "tanks"}
TANK_KEYS = {"name", "radius_m", "fill_height_m", "liquid_mass_kg", "axial_accel_mps2", "modes", "fixed_mass_kg",
             "fixed_mass_station_m"}
SLOSH_MODE_KEYS = {"frequency_hz", "slosh_mass_kg", "station_m", "pendulum_length_m", "hinge_station_m",
                   "damping_ratio"}


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle()


def run(capsys, *argv) -> tuple[int, str, str]:
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def run_json(capsys, *argv):
    rc, out, err = run(capsys, *argv)
    assert rc == 0 and err == "", err
    return json.loads(out)


def assert_one_line_error(rc, out: str, err: str, command: str) -> None:
    assert rc not in (0, None)
    assert out == ""
    lines = err.splitlines()
    assert len(lines) == 1, f"expected one line on stderr, got {len(lines)}:\n{err}"
    assert lines[0].startswith(f"rocketflex {command}: error: ")
    assert "Traceback" not in err


# ---------------------------------------------------------------------------------------------- commands
def test_check_prints_one_line(capsys):
    rc, out, err = run(capsys, "check", "default")
    assert rc == 0 and err == ""
    assert len(out.splitlines()) == 1
    assert out.startswith("ok: default: 'generic-3.35m-4-booster', 8 segments, 10 tanks, 8 engines, 4 boosters")


def test_mass_json_contract_and_values(capsys, vehicle):
    data = run_json(capsys, "mass", "--json")
    assert set(data) == MASS_KEYS
    n = len(data["times"])
    assert n > 10 and all(len(data[k]) == n for k in MASS_KEYS)
    assert data["times"][0] == 0.0 and data["times"][-1] == 145.0 and 127.0 in data["times"]
    assert np.all(np.diff(data["times"]) > 0)
    assert all(len(row) == 3 for row in data["inertia_kgm2"])
    mm = MassModel(vehicle)
    for k in (0, n // 2, n - 1):
        mp = mm.at(data["times"][k])
        assert data["mass_kg"][k] == pytest.approx(mp.mass, rel=1e-12)
        assert data["cg_station_m"][k] == pytest.approx(mp.cg_station, rel=1e-12)
        np.testing.assert_allclose(data["inertia_kgm2"][k], np.diag(mp.inertia), rtol=1e-12)
    assert np.all(np.diff(data["mass_kg"]) <= 0)                # it only burns propellant


@pytest.mark.parametrize("argv, t", [(("modes", "--json"), 0.0),
                                     (("modes", "default", "--time", "60", "--json"), 60.0)])
def test_modes_json_contract_and_values(capsys, vehicle, argv, t):
    data = run_json(capsys, *argv)
    assert set(data) == MODES_KEYS
    assert data["time"] == t
    fams = data["families"]
    assert list(fams)[:4] == ["bend_y", "bend_z", "torsion", "axial"]
    assert set(fams) <= {"bend_y", "bend_z", "torsion", "axial", "booster"}
    basis = modes_at(vehicle, t)
    for fam, modes in fams.items():
        assert modes, f"no {fam} modes"
        assert [m["index"] for m in modes] == list(range(1, len(modes) + 1))
        for m in modes:
            assert set(m) == MODE_KEYS
            assert isinstance(m["index"], int)
            assert m["damping_ratio"] == getattr(vehicle.damping, fam)
            assert m["frequency_hz"] > 0 and m["generalized_mass"] > 0
        ref = [md for md in basis.modes if md.family == fam]
        np.testing.assert_allclose([m["frequency_hz"] for m in modes], [md.omega / (2 * math.pi) for md in ref],
                                   rtol=1e-9)
    assert fams["bend_y"][0]["frequency_hz"] == pytest.approx(fams["bend_z"][0]["frequency_hz"], rel=1e-6)


@pytest.mark.parametrize("t", [0.0, 100.0])
def test_slosh_json_contract_and_values(capsys, vehicle, t):
    data = run_json(capsys, "slosh", "--time", str(t), "--json")
    assert set(data) == SLOSH_KEYS
    assert data["time"] == t
    assert [tk["name"] for tk in data["tanks"]] == [tk.name for tk in vehicle.tanks]
    traj = nominal_trajectory(vehicle)
    a_x = float(np.interp(t, traj.times, traj.axial_accel))
    liquid = MassModel(vehicle).timeline.tank_masses(t)
    for tk, spec, m_liquid in zip(data["tanks"], vehicle.tanks, liquid, strict=True):
        assert set(tk) == TANK_KEYS
        assert tk["radius_m"] == spec.radius
        assert tk["liquid_mass_kg"] == pytest.approx(m_liquid, rel=1e-12)
        assert tk["fill_height_m"] == pytest.approx(m_liquid / (spec.density * math.pi * spec.radius**2), rel=1e-12)
        assert tk["axial_accel_mps2"] == pytest.approx(a_x, rel=1e-12)
        assert len(tk["modes"]) == spec.slosh_modes
        for md in tk["modes"]:
            assert set(md) == SLOSH_MODE_KEYS
            # pendulum analog: omega^2 = a / L (NASA SP-106, ch. 6)
            assert (2 * math.pi * md["frequency_hz"]) ** 2 == pytest.approx(a_x / md["pendulum_length_m"], rel=1e-9)
            assert md["hinge_station_m"] == pytest.approx(md["station_m"] - md["pendulum_length_m"], rel=1e-12)
        # the analog keeps the liquid's mass
        total = tk["fixed_mass_kg"] + sum(md["slosh_mass_kg"] for md in tk["modes"])
        assert total == pytest.approx(tk["liquid_mass_kg"], rel=1e-9)


@pytest.mark.parametrize("argv, first", [
    (("mass",), "generic-3.35m-4-booster: mass properties"),
    (("modes", "--time", "30"), "generic-3.35m-4-booster: free-free modes at t = 30 s"),
    (("slosh",), "generic-3.35m-4-booster: slosh analogs at t = 0 s"),
])
def test_text_outputs(capsys, argv, first):
    rc, out, err = run(capsys, *argv)
    assert rc == 0 and err == ""
    assert out.splitlines()[0].startswith(first)


def test_summary_runs_every_section(capsys):
    rc, out, err = run(capsys, "summary")
    assert rc == 0 and err == ""
    for text in ("ok: default:", "mass properties", "free-free modes at t = 0 s", "slosh analogs at t = 0 s",
                 "bend_y.1", "core_lox"):
        assert text in out


def test_simulate_is_documented_by_its_help(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["simulate", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "--variant" in out and "--t-final" in out


def test_console_script_runs_in_a_subprocess(tmp_path):
    exe = shutil.which("rocketflex", path=os.path.dirname(sys.executable)) or shutil.which("rocketflex")
    assert exe, "the rocketflex console script is not installed"
    res = subprocess.run([exe, "mass", "--json"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert set(json.loads(res.stdout)) == MASS_KEYS
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\nsegments = 3\n')
    res = subprocess.run([exe, "check", str(bad)], capture_output=True, text=True, timeout=120)
    assert_one_line_error(res.returncode, res.stdout, res.stderr, "check")
    assert "segments" in res.stderr


# ---------------------------------------------------------------------------------------------- user mistakes
BAD_FILES = {
    "syntax": "name = \n",
    "unknown_key": 'name = "x"\nsegmnets = []\n',
    "bad_value": ('name = "x"\n[[segments]]\nstart = 0.0\nend = 10.0\nmass_per_length = -5.0\nei_y = 1e9\n'
                  'ei_z = 1e9\ngj = 1e9\nea = 1e9\ndiameter = 2.0\n'),
    "empty": "",
}


@pytest.mark.parametrize("case", [*BAD_FILES, "missing", "binary", "directory", "starved"])
def test_check_bad_file_is_one_line_and_nonzero(capsys, tmp_path, case):
    path = tmp_path / f"{case}.toml"
    if case in BAD_FILES:
        path.write_text(BAD_FILES[case])
    elif case == "binary":
        path.write_bytes(b"\x00\xff\xfe")
    elif case == "directory":
        path.mkdir()
    elif case == "starved":     # valid file, but the core LOX runs dry at 46 s of a 145 s burn
        from importlib import resources
        text = resources.files("rocketflex.data").joinpath("default_vehicle.toml").read_text()
        path.write_text(text.replace("fill = 0.952", "fill = 0.3"))
    rc, out, err = run(capsys, "check", str(path))
    assert_one_line_error(rc, out, err, "check")
    expected = {"syntax": "valid TOML", "unknown_key": "did you mean 'segments'", "bad_value": "mass_per_length",
                "empty": "name", "missing": "existing vehicle TOML file", "binary": "UTF-8",
                "directory": "existing vehicle TOML file", "starved": "runs dry"}[case]
    assert expected in err


@pytest.mark.parametrize("argv", [("modes", "--time", "200"), ("slosh", "--time", "-1"),
                                  ("modes", "--time", "nan"), ("slosh", "--json", "--time", "145.5")])
def test_time_outside_the_flight_is_a_one_line_error(capsys, argv):
    rc, out, err = run(capsys, *argv)
    assert_one_line_error(rc, out, err, argv[0])
    assert "--time" in err and "[0, 145] s" in err


@pytest.mark.parametrize("argv, prog", [(("modes", "--time", "abc"), "rocketflex modes"),
                                        (("sweep",), "rocketflex sweep"), (("slosh", "--frobnicate"), "rocketflex")])
def test_bad_arguments_are_one_line_errors(capsys, argv, prog):
    """argparse's own errors (bad option value, missing argument) are one line too, without the usage block."""
    with pytest.raises(SystemExit) as exc:
        main(list(argv))
    out, err = capsys.readouterr()
    lines = err.splitlines()
    assert exc.value.code == 2 and out == ""
    assert len(lines) == 1, err
    assert lines[0].startswith(f"{prog}: error: ") and "usage:" not in err


def test_package_surface_resolves_every_public_name():
    """Every name in ``rocketflex.__all__`` resolves to the object of the module that defines it (lazy imports),
    and an unknown name is an AttributeError."""
    import importlib

    import rocketflex as rf

    for name in rf.__all__:
        obj = getattr(rf, name)
        module = rf._LAZY.get(name)
        if module is not None:
            assert obj is getattr(importlib.import_module(module), name)
    with pytest.raises(AttributeError, match="no_such_name"):
        _ = rf.no_such_name


def test_version_flag(capsys):
    """``rocketflex --version`` prints the installed package version (rocketflex.__version__)."""
    import rocketflex

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"rocketflex {rocketflex.__version__}"
