"""Every file rocketflex writes describes itself (docs/file-formats.md): format version, rocketflex version, vehicle
name and data hash, the operating point where there is one, and the unit (and station) of every signal, read back
from each container (.npz, .mat, CSV + sidecar, JSON); the short reprs; progress bars on stderr, none under --json.

One cheap vehicle throughout: the built-in rigid-with-engine, rigid variant (a gimballed engine, so the operating
point has trim values; the load and displacement outputs along the body have stations)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
import scipy.io

import rocketflex as rf
from rocketflex import metadata, progress
from rocketflex.analysis.linearize import LinearModel, linearize
from rocketflex.analysis.simulate import simulate
from rocketflex.analysis.stability import sweep
from rocketflex.cli import main
from rocketflex.eom import layout as lay
from rocketflex.eom.model import build_model
from rocketflex.vehicle.io import dumps_vehicle, load_vehicle


@pytest.fixture(scope="module")
def model():
    return build_model(load_vehicle("rigid-with-engine"), "rigid")


@pytest.fixture(scope="module")
def lm(model):
    return linearize(model, 5.0, outputs=("alpha", "att_err.", "omega_b.", "load.My.", "disp.y."))


@pytest.fixture(scope="module")
def flight(model):
    return simulate(model, 0.5, dt=0.1)


def _check_header(meta, fmt, vehicle):
    assert meta["format"] == fmt and meta["format_version"] == metadata.FORMAT_VERSIONS[fmt] == 1
    assert meta["rocketflex_version"] == rf.__version__
    assert meta["vehicle"]["name"] == vehicle.name
    assert meta["vehicle"]["sha256"] == metadata.vehicle_sha256(vehicle) and len(meta["vehicle"]["sha256"]) == 64


def _check_stations(table, model):
    """Every load.My.k / disp.y.k carries the model's output station k [m]; the rigid states have none."""
    n = 0
    for name, unit, st in zip(table["names"], table["units"], table["stations_m"], strict=True):
        if name.startswith(("load.My.", "disp.y.")):
            k = int(name.rsplit(".", 1)[1])
            assert st == pytest.approx(float(model.output_stations[k]), abs=0.0), name
            assert unit == ("N m" if name.startswith("load.") else "m"), name
            n += 1
    assert n == 2 * len(model.output_stations)


def test_vehicle_hash_is_of_the_data_not_the_text(tmp_path):
    """The same data from the commented built-in file and from its complete re-export hash alike; one changed
    value changes the hash."""
    v = load_vehicle("rigid-with-engine")
    path = tmp_path / "v.toml"
    path.write_text(dumps_vehicle(v))
    assert metadata.vehicle_sha256(load_vehicle(str(path))) == metadata.vehicle_sha256(v)
    path.write_text(dumps_vehicle(v).replace(f'name = "{v.name}"', 'name = "other"'))
    assert metadata.vehicle_sha256(load_vehicle(str(path))) != metadata.vehicle_sha256(v)


@pytest.mark.parametrize("suffix", ["npz", "mat"])
def test_linear_model_file_round_trips_the_operating_point_and_units(model, lm, tmp_path, suffix):
    path = tmp_path / f"lm.{suffix}"
    lm.save(path)
    back = LinearModel.load(path)
    meta = metadata.read(path)
    _check_header(meta, "linear_model", model.vehicle)
    assert meta["variant"] == "rigid" and back.metadata == meta
    # the operating point: exactly the arrays, conditions and trim flag of the original
    assert back.op is not None and back.op.trimmed and back.op.time == lm.op.time == 5.0
    for k in ("x", "a", "u", "p"):
        assert np.array_equal(getattr(back.op, k), getattr(lm.op, k)), k
    assert back.op.conditions == lm.op.conditions
    o = meta["operating_point"]
    for key in ("altitude", "mach", "dynamic_pressure", "airspeed"):
        assert o["conditions"][key] == lm.op.conditions[key] and o["units"][key], key
    assert o["units"] | {} == o["units"] and o["units"]["dynamic_pressure"] == "Pa" and o["units"]["mach"] == "-"
    assert o["trim"]["delta_cmd.pitch"] == lm.op.u[0] and o["units"]["delta_cmd.pitch"] == "rad"
    assert o["trim"]["delta.engine.pitch"] == lm.op.x[model.layout.coords.index("delta.engine.pitch")]
    # units of every signal, from the layout's records
    sig = meta["signals"]
    assert sig["states"]["names"] == list(lm.states) and sig["inputs"]["names"] == list(lm.inputs)
    assert sig["outputs"]["names"] == list(lm.outputs)
    assert all(sig[g]["units"][i] for g in ("states", "inputs") for i in range(len(sig[g]["names"])))
    units = back.units
    assert units["phi.z"] == "rad" and units["omega_b.z"] == "rad/s" and units["v_b.x"] == "m/s"
    assert units["delta_cmd.pitch"] == "rad" and units["wind_gust.y"] == "m/s" and units["alpha"] == "rad"
    recs = {r.name: r for r in lay.model_output_records(model)}
    assert sig["outputs"]["units"] == [recs[n].unit for n in lm.outputs]
    _check_stations(sig["outputs"], model)
    # the same tables as plain arrays, for MATLAB and numpy users
    d = scipy.io.loadmat(path) if suffix == "mat" else np.load(path)
    got = [str(np.ravel(u)[0]) if suffix == "mat" else str(u) for u in np.ravel(d["output_units"])]
    assert got == sig["outputs"]["units"]
    st = np.ravel(d["output_stations_m"])
    j = list(lm.outputs).index("load.My.3")
    assert st[j] == model.output_stations[3] and np.isnan(st[list(lm.outputs).index("alpha")])


def test_simulation_files_carry_units_and_stations(model, flight, tmp_path):
    flight.write(tmp_path)
    csv = tmp_path / "history.csv"
    # the CSV itself reads with one call, in pandas and in numpy
    df = pd.read_csv(csv)
    arr = np.genfromtxt(csv, delimiter=",", names=True)
    assert df.shape == (len(flight.times), len(arr.dtype.names))
    meta = metadata.read(csv)
    _check_header(meta, "simulation_history", model.vehicle)
    cols = meta["columns"]
    assert cols["names"] == list(df.columns)
    unit = dict(zip(cols["names"], cols["units"], strict=True))
    assert unit["time"] == "s" and unit["r_L.x"] == "m" and unit["q.0"] == "-" and unit["omega_b.z"] == "rad/s"
    assert unit["acc.v_b.x"] == "m/s^2" and unit["acc.omega_b.z"] == "rad/s^2" and unit["delta_cmd.pitch"] == "rad"
    assert unit["dynamic_pressure"] == "Pa" and unit["alpha_total"] == "rad"
    assert all(unit[n] for n in cols["names"])
    _check_stations(cols, model)
    npz = tmp_path / "history.npz"
    m = metadata.read(npz)
    _check_header(m, "simulation_history", model.vehicle)
    with np.load(npz) as d:
        for group, names in (("state", flight.state_names), ("acceleration", flight.acceleration_names),
                             ("input", flight.input_names), ("output", flight.output_names)):
            assert list(d[f"{group}_units"]) == m["signals"][group + "s"]["units"]
            assert len(d[f"{group}_units"]) == len(names) and all(d[f"{group}_units"])
        assert list(d["output_units"]) == list(flight.output_units)           # the existing key, unchanged
    _check_stations(m["signals"]["outputs"], model)
    summary = json.loads((tmp_path / "summary.json").read_text())
    _check_header(summary["metadata"], "simulation_summary", model.vehicle)
    assert {k: v for k, v in summary.items() if k != "metadata"} == flight.summary()


def test_sweep_files_carry_the_operating_point_and_units(model, tmp_path, capsys):
    assert main(["sweep", "rigid-with-engine", "--variant", "rigid", "--param", "speed", "--range", "10", "50",
                 "--points", "3", "--time", "5", "--out", str(tmp_path)]) == 0
    capsys.readouterr()
    table = pd.read_csv(tmp_path / "sweep.csv")
    meta = metadata.read(tmp_path / "sweep.csv")
    _check_header(meta, "sweep", model.vehicle)
    assert meta["parameter"] == "speed" and meta["parameter_unit"] == "m/s"
    assert meta["operating_point"]["time"] == 5.0 and meta["operating_point"]["trimmed"]
    assert meta["operating_point"]["units"]["airspeed"] == "m/s"
    unit = dict(zip(meta["columns"]["names"], meta["columns"]["units"], strict=True))
    assert list(unit) == list(table.columns)
    assert unit["speed"] == "m/s" and unit["eig_real"] == "1/s" and unit["frequency_hz"] == "Hz"
    doc = json.loads((tmp_path / "sweep.json").read_text())
    assert doc["metadata"] == {k: v for k, v in meta.items() if k != "columns"}
    assert doc["boundaries"] == json.loads((tmp_path / "boundaries.json").read_text())   # the old file, unchanged


def test_reprs_are_short_and_informative(model, lm, flight):
    sw = sweep(model, "speed", np.linspace(10.0, 50.0, 3), time=5.0)
    for obj, words in ((lm, ("LinearModel", "t = 5 s", "states", "dynamic_pressure", "rigid-with-engine")),
                       (flight, ("SimulationResult", "rigid", "ok", "samples", "outputs")),
                       (sw, ("StabilitySweep", "speed", "3 points", "m/s", "holds")),
                       (sw.flutter, ("FlutterSweep", "3 points", "tracked modes"))):
        text = repr(obj)
        print(f"\n{text}")
        assert len(text.splitlines()) < 15 and len(text) < 2000, type(obj).__name__
        for w in words:
            assert w in text, (type(obj).__name__, w)
    assert len(str(flight)) < 2000                        # print(result) is the repr (a dataclass defines no str)


def test_progress_policy(monkeypatch, capsys):
    """Explicit progress wins, --json (silenced) wins over everything, else $ROCKETFLEX_PROGRESS, else a terminal:
    the suite's captured stderr is none, so the tests stay quiet. A step inside a bar is not drawn."""
    monkeypatch.delenv(progress.ENV, raising=False)
    assert not progress.active()                          # stderr captured by pytest: not a terminal
    assert progress.active(True) and not progress.active(False)
    monkeypatch.setenv(progress.ENV, "1")
    assert progress.active()
    with progress.silenced():
        assert not progress.active() and not progress.active(True)
    with progress.bar(range(2), desc="outer loop") as b:
        for _ in b:
            with progress.step("inner step"):
                pass
    err = capsys.readouterr().err
    assert "outer loop" in err and "inner step" not in err
    with progress.step("lonely step"):
        pass
    assert "lonely step" in capsys.readouterr().err
    monkeypatch.setenv(progress.ENV, "0")
    assert not progress.active()


def _cli(*args):
    env = {**os.environ, progress.ENV: "1", "ROCKETFLEX_BACKEND": "vm"}
    return subprocess.run([sys.executable, "-m", "rocketflex.cli", *args], capture_output=True, text=True, env=env,
                          timeout=600)


def test_cli_progress_on_stderr_and_none_with_json():
    """A quick command (a rigid linearisation): its step on stderr; with --json none, stdout pure JSON."""
    plain = _cli("linearize", "rigid-with-engine", "--variant", "rigid", "--time", "5")
    assert plain.returncode == 0, plain.stderr
    assert "linearise at t = 5 s" in plain.stderr
    quiet = _cli("linearize", "rigid-with-engine", "--variant", "rigid", "--time", "5", "--json")
    assert quiet.returncode == 0 and quiet.stderr == ""
    assert json.loads(quiet.stdout)["time"] == 5.0
