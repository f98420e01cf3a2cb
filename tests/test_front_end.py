"""The front end is a thin layer over the library (issue 10, item 5).

* The tables of ``mass``, ``modes`` and ``slosh`` are library result objects (``MassTable``, ``ModesSummary``,
  ``SloshSummary`` of ``TankState``): their ``to_dict()`` is exactly what ``--json`` prints (the JSON contracts of
  docs/cli.md), and their ``to_dataframe()`` names the unit of every column.
* No module of the package or of the studies imports the command module (the command module imports the library,
  never the reverse); the report draws its figures with :mod:`rocketflex.plots`.
* The library says a bad argument in its own terms (``ArgumentError`` naming the API parameter); the command
  prints the flag that fed it.
"""

from __future__ import annotations

import ast
import json
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure

import rocketflex as rf
from rocketflex import plots
from rocketflex.cli import OPTION_OF, main
from rocketflex.errors import ArgumentError, RocketflexError
from rocketflex.slosh.tanks import SloshSummary, TankState, slosh_summary
from rocketflex.structure.build import MASS_MODELS, ModesSummary, modes_summary
from rocketflex.vehicle.io import load_vehicle
from rocketflex.vehicle.mass import MassTable, mass_table

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle()


def cli_json(capsys, *argv) -> dict:
    assert main(list(argv)) == 0
    out, err = capsys.readouterr()
    assert err == ""
    return json.loads(out)


# ---------------------------------------------------------------------------------------------- result objects
@pytest.mark.parametrize("name", ["default", "beam-with-tank"])
def test_mass_table_to_dict_is_the_mass_json(capsys, name):
    table = mass_table(load_vehicle(name))
    assert isinstance(table, MassTable)
    assert table.to_dict() == cli_json(capsys, "mass", name, "--json")


@pytest.mark.parametrize("argv, t", [(("modes", "--json"), 0.0), (("modes", "--time", "60", "--json"), 60.0)])
def test_modes_summary_to_dict_is_the_modes_json(capsys, vehicle, argv, t):
    summary = modes_summary(vehicle, t)
    assert isinstance(summary, ModesSummary) and summary.mass_model == "slosh-masses-removed"
    assert summary.to_dict() == cli_json(capsys, *argv)
    frozen = modes_summary(vehicle, t, slosh=False)
    assert frozen.mass_model == "liquid-frozen" and frozen.description == MASS_MODELS["liquid-frozen"]


@pytest.mark.parametrize("name, t", [("default", 0.0), ("default", 100.0), ("beam-with-tank", 0.0)])
def test_slosh_summary_to_dict_is_the_slosh_json(capsys, name, t):
    summary = slosh_summary(load_vehicle(name), t)
    assert isinstance(summary, SloshSummary) and all(isinstance(ts, TankState) for ts in summary.tanks)
    assert summary.to_dict() == cli_json(capsys, "slosh", name, "--time", str(t), "--json")


def _assert_units(df) -> None:
    """Every column has a unit in ``attrs["units"]``; a dimensional column's name ends in its unit."""
    units = df.attrs["units"]
    assert list(units) == list(df.columns)
    suffix = {"s": "_s", "kg": "_kg", "m": "_m", "kg m^2": "_kgm2", "Hz": "_hz", "m/s^2": "_mps2"}
    for col, unit in units.items():
        if unit in suffix:
            assert col.endswith(suffix[unit]), (col, unit)


def test_dataframes_name_their_units_and_hold_the_dict_values(vehicle):
    table = mass_table(vehicle)
    df = table.to_dataframe()
    _assert_units(df)
    d = table.to_dict()
    assert df["time_s"].tolist() == d["times"] and df["mass_kg"].tolist() == d["mass_kg"]
    assert df[["ixx_kgm2", "iyy_kgm2", "izz_kgm2"]].to_numpy().tolist() == d["inertia_kgm2"]

    modes = modes_summary(vehicle, 0.0)
    df = modes.to_dataframe()
    _assert_units(df)
    assert df.attrs["time_s"] == 0.0 and df.attrs["mass_model"] == "slosh-masses-removed"
    rows = [(fam, md["index"], md["frequency_hz"], md["generalized_mass_unit"])
            for fam, mds in modes.to_dict()["families"].items() for md in mds]
    assert list(df[["family", "index", "frequency_hz", "generalized_mass_unit"]].itertuples(index=False,
                                                                                          name=None)) == rows
    assert set(df.loc[df["family"] == "torsion", "generalized_mass_unit"]) == {"kg m^2"}

    slosh = slosh_summary(vehicle, 60.0)
    df = slosh.to_dataframe()
    _assert_units(df)
    assert df.attrs["time_s"] == 60.0
    assert len(df) == sum(len(tk["modes"]) for tk in slosh.to_dict()["tanks"])
    first = slosh.tanks[0].to_dict()
    assert df.loc[0, "tank"] == first["name"] and df.loc[0, "frequency_hz"] == first["modes"][0]["frequency_hz"]
    assert df.loc[0, "fixed_mass_kg"] == first["fixed_mass_kg"]


def test_result_objects_are_exported_lazily():
    for name in ("mass_table", "MassTable", "modes_summary", "ModesSummary", "slosh_summary", "SloshSummary",
                 "TankState", "ArgumentError"):
        assert name in rf.__all__
    assert rf.mass_table is mass_table and rf.ModesSummary is ModesSummary and rf.slosh_summary is slosh_summary


# ---------------------------------------------------------------------------------------------- package layering
def _python_files():
    files = sorted((ROOT / "rocketflex").rglob("*.py")) + sorted((ROOT / "studies").rglob("*.py"))
    assert len(files) > 30
    return files


def _imports_cli(tree: ast.AST) -> list[int]:
    """Lines that import rocketflex.cli in any spelling (absolute, ``from rocketflex import cli``, relative,
    ``import_module("rocketflex.cli")``)."""
    lines = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import) and any(a.name == "rocketflex.cli" or a.name.startswith("rocketflex.cli.")
                                                for a in node.names):
            lines.append(node.lineno)
        elif isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            if mod in ("rocketflex.cli", "cli") or mod.startswith("rocketflex.cli.") or mod.endswith(".cli") \
                    or (mod in ("rocketflex", "") and any(a.name == "cli" for a in node.names)):
                lines.append(node.lineno)
        elif isinstance(node, ast.Constant) and node.value == "rocketflex.cli":
            lines.append(node.lineno)
    return lines


def test_no_library_or_study_module_imports_the_command_module():
    offenders = {}
    for path in _python_files():
        rel = path.relative_to(ROOT).as_posix()
        if rel in ("rocketflex/cli.py", "rocketflex/__main__.py"):
            continue
        lines = _imports_cli(ast.parse(path.read_text(), rel))
        if lines:
            offenders[rel] = lines
    assert offenders == {}


def test_the_scan_sees_every_spelling_of_the_import():
    for src in ("from rocketflex.cli import main", "import rocketflex.cli", "from rocketflex import cli",
                "from . import cli", "from .cli import main", "importlib.import_module('rocketflex.cli')"):
        assert _imports_cli(ast.parse(src)), src
    assert not _imports_cli(ast.parse("from rocketflex.plots import vg_vf\nimport rocketflex.client_tools"))


def test_no_library_error_names_a_command_line_flag():
    """Outside the command module, no error is raised with a first argument that is a flag (``"--param"``)."""
    offenders = []
    for path in _python_files():
        rel = path.relative_to(ROOT).as_posix()
        if rel == "rocketflex/cli.py":
            continue
        for node in ast.walk(ast.parse(path.read_text(), rel)):
            if isinstance(node, ast.Raise) and isinstance(node.exc, ast.Call) and node.exc.args:
                first = node.exc.args[0]
                if isinstance(first, ast.Constant) and isinstance(first.value, str) and first.value.startswith("--"):
                    offenders.append(f"{rel}:{node.lineno}")
    assert offenders == []


def test_the_report_draws_no_figure_itself():
    """Every figure of the report comes from rocketflex.plots (the report only saves them)."""
    tree = ast.parse((ROOT / "rocketflex" / "report.py").read_text())
    imported = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    imported |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    assert not any(m.startswith("matplotlib") for m in imported)
    drawing = {"subplots", "plot", "scatter", "Figure", "add_subplot", "set_xlabel"}
    calls = {n.func.attr if isinstance(n.func, ast.Attribute) else getattr(n.func, "id", "")
             for n in ast.walk(tree) if isinstance(n, ast.Call)}
    assert not calls & drawing


# ---------------------------------------------------------------------------------------------- report figures
def test_report_figures_are_plots_functions_returning_figures(vehicle):
    from rocketflex.guidance.trajectory import nominal_trajectory

    figs = {"ascent": plots.nominal_ascent(nominal_trajectory(vehicle), title="t"),
            "mass": plots.mass_properties(mass_table(vehicle)),
            "modes": plots.modal_frequencies([0.0, 1.0], {"bend_y.1": [2.0, 2.1], "torsion.1": [5.0, 5.2]},
                                             reference=("bend_y.1, liquid-frozen", [1.9, 2.0])),
            "roots": plots.eigenvalue_map({"a": [-1 + 2j, -1 - 2j, 0.5], "b": [-30.0, -0.1 + 200j]}),
            "margins": plots.margins_against_time(
                [10.0, 20.0], {"hold": [{"rigid": {"gain_margin_db": 6.0, "aero_gain_margin_db": None,
                                                   "phase_margin_deg": 40.0}}] * 2}, mark_time=15.0)}
    assert all(isinstance(f, Figure) for f in figs.values())
    assert [len(f.axes) for f in figs.values()] == [4, 3, 1, 1, 2]
    assert len(figs["modes"].axes[0].lines) == 3                     # two modes and the reference curve
    # the map keeps |Im| < 2 pi 15 Hz and Re > -15 1/s: 3 roots of "a", 0 of "b" (one too fast, one too damped)
    assert [len(c.get_offsets()) for c in figs["roots"].axes[0].collections] == [3, 0]
    with pytest.raises(ValueError, match="3 frequencies of bend_y.1 for 2 times"):
        plots.modal_frequencies([0.0, 1.0], {"bend_y.1": [1.0, 2.0, 3.0]})


# ---------------------------------------------------------------------------------------------- errors
def test_argument_error_speaks_the_api_and_the_cli_names_the_flag():
    err = ArgumentError("parameter", "foo", "one of speed, time")
    assert isinstance(err, RocketflexError) and isinstance(err, ValueError)
    assert str(err) == "argument 'parameter' = 'foo': expected one of speed, time"
    assert err.named("--param") == "--param = 'foo': expected one of speed, time"
    assert OPTION_OF["parameter"] == "--param" and OPTION_OF["values"] == "--range" and OPTION_OF["time"] == "--time"


@pytest.fixture(scope="module")
def tank_model():
    return rf.build_model(load_vehicle("beam-with-tank"), "rigid")


def test_sweep_errors_name_the_api_parameters(tank_model):
    from rocketflex.analysis.stability import time_of_fill

    with pytest.raises(ArgumentError, match=r"^argument 'parameter' = 'foo': expected one of speed") as e:
        rf.sweep(tank_model, "foo", [1.0, 2.0])
    assert e.value.argument == "parameter"
    with pytest.raises(ArgumentError, match=r"^argument 'values' = 2.0: expected a fill fraction reached") as e:
        time_of_fill(tank_model, 2.0)
    with pytest.raises(ArgumentError, match=r"^argument 'time' = 1000.0: expected a time of flight"):
        rf.operating_point(tank_model, 1000.0)


def test_linear_model_save_error_names_path(tmp_path):
    from rocketflex.analysis.linearize import LinearModel

    lm = LinearModel(np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)), ("x",), ("u",),
                     ("y",), 0.0)
    with pytest.raises(ArgumentError, match=r"^argument 'path' = '.*lm.txt': expected a file name ending in .mat"):
        lm.save(tmp_path / "lm.txt")


@pytest.mark.parametrize("argv, line", [
    (("sweep", "beam-with-tank", "--variant", "rigid", "--param", "foo", "--range", "1", "2", "--points", "2"),
     "rocketflex sweep: error: --param = 'foo': expected one of speed, dynamic_pressure, time, fill, "
     "stiffness_scale, slosh_damping_scale"),
    (("sweep", "beam-with-tank", "--variant", "rigid", "--param", "fill", "--range", "0.5", "2", "--points", "2"),
     "rocketflex sweep: error: --range = (0.5, 2.0): expected fill fractions in [0, 1]"),
    (("linearize", "beam-with-tank", "--variant", "rigid", "--out", "lm.txt"),
     "rocketflex linearize: error: --out = 'lm.txt': expected a file name ending in .mat or .npz"),
])
def test_cli_prints_the_flag_of_a_library_argument_error(capsys, tmp_path, monkeypatch, argv, line):
    monkeypatch.chdir(tmp_path)
    assert main(list(argv)) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.splitlines() == [err.strip()] and err.startswith(line), err
    assert "argument '" not in err


def test_cli_translates_an_argument_error_raised_inside_the_library(capsys, monkeypatch):
    """The CLI checks most option values itself before any work (tests/test_cli_validation.py); an
    ArgumentError that the library raises during the work is translated too: its argument name becomes the flag
    (cli.OPTION_OF), value and expectation unchanged."""
    import rocketflex.analysis.stability as stability

    def refuse(*args, **kwargs):
        raise ArgumentError("values", 0.5, "a fill fraction reached in flight")

    monkeypatch.setattr(stability, "sweep", refuse)
    argv = ["sweep", "beam-with-tank", "--variant", "rigid", "--param", "speed", "--range", "1", "2", "--points", "2"]
    assert main(argv) == 2
    out, err = capsys.readouterr()
    assert out == "" and err == "rocketflex sweep: error: --range = 0.5: expected a fill fraction reached in flight\n"
