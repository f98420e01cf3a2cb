"""Option values are checked before the work: a bad value is one error line naming the flag, the value and what was
expected, exit status 2, and no model is built (no vehicle even loaded, for the values that do not depend on it).

"Before the work" is asserted structurally, not by timing: ``build_model`` (and, for the vehicle-free checks,
``load_vehicle``) are replaced by functions that fail the test if they are called. Before these checks, e.g.
``rocketflex linearize --out lin.txt`` failed only after the 11 s linearisation, and ``--param``/``--channel``
after the 3-5 s model build.
"""

from __future__ import annotations

import os
import sys
from types import SimpleNamespace

import pytest

import rocketflex.eom.model as eom_model
import rocketflex.vehicle.io as vehicle_io
from rocketflex.cli import main
from rocketflex.errors import ArgumentError, VehicleError


def _fail(what):
    def fn(*args, **kwargs):
        raise AssertionError(f"{what} called before the option values were checked")

    return fn


@pytest.fixture
def no_model(monkeypatch):
    """Building a model fails the test."""
    monkeypatch.setattr(eom_model, "build_model", _fail("build_model"))


@pytest.fixture
def no_work(monkeypatch, no_model):
    """Loading a vehicle or building a model fails the test."""
    monkeypatch.setattr(vehicle_io, "load_vehicle", _fail("load_vehicle"))


@pytest.fixture
def files(tmp_path):
    """An existing file, an existing folder (with folders named like files in it) and a path under the file."""
    (tmp_path / "a_file.toml").write_text("x")
    (tmp_path / "a_folder" / "x.toml").mkdir(parents=True)
    (tmp_path / "a_folder" / "lin.mat").mkdir()
    return SimpleNamespace(file=str(tmp_path / "a_file.toml"), folder=str(tmp_path / "a_folder"),
                           under_file=str(tmp_path / "a_file.toml" / "sub"), tmp=tmp_path)


def _one_line_error(capsys, argv, *expected):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    lines = err.splitlines()
    assert rc == 2, (rc, err)
    assert out == "" and len(lines) == 1, err
    assert lines[0].startswith(f"rocketflex {argv[0]}: error: ") and "Traceback" not in err
    for text in expected:
        assert text in lines[0], (text, lines[0])
    return lines[0]


# the value-only checks: (argv, texts the error line must contain: the flag, the value, the expectation)
NO_VEHICLE_CASES = {
    "linearize-out-extension": (["linearize", "--out", "lin.txt"], "--out", "lin.txt", ".mat or .npz"),
    "linearize-variant": (["linearize", "--variant", "flexible"], "--variant", "flexible", "rigid-elastic-slosh"),
    "sweep-param": (["sweep", "--param", "mach", "--range", "1", "2"], "--param", "mach", "dynamic_pressure"),
    "sweep-range-order": (["sweep", "--param", "speed", "--range", "200", "100"], "--range", "200", "A < B"),
    "sweep-range-nan": (["sweep", "--param", "speed", "--range", "0", "nan"], "--range", "nan", "finite"),
    "sweep-range-negative-speed": (["sweep", "--param", "speed", "--range", "-10", "10"], "--range", "-10", ">= 0"),
    "sweep-range-fill-above-1": (["sweep", "--param", "fill", "--range", "0.2", "1.5"], "--range", "1.5", "[0, 1]"),
    "sweep-points": (["sweep", "--param", "speed", "--range", "1", "2", "--points", "1"], "--points", "1", ">= 2"),
    "flutter-points": (["flutter", "--points", "0"], "--points", "0", ">= 2"),
    "flutter-max-speed": (["flutter", "--max-speed", "1"], "--max-speed", "1", "above 1 m/s"),
    "flutter-max-speed-inf": (["flutter", "--max-speed", "inf"], "--max-speed", "inf", "finite"),
    "flutter-max-speed-1e300": (["flutter", "--max-speed", "1e300"], "--max-speed", "1e+300", "at most 100000 m/s"),
    "flutter-points-1": (["flutter", "--points", "1"], "--points", "1", "<= 10000"),
    "flutter-points-negative": (["flutter", "--points", "-3"], "--points", "-3", "<= 10000"),
    "sweep-points-huge": (["sweep", "--param", "speed", "--range", "1", "2", "--points", "100000000000"], "--points",
                          "100000000000", "<= 10000"),
    "simulate-dt-negative": (["simulate", "--dt", "-0.1"], "--dt", "-0.1", "positive"),
    "simulate-dt-nan": (["simulate", "--dt", "nan"], "--dt", "nan", "finite"),
    "simulate-rtol-negative": (["simulate", "--rtol", "-1"], "--rtol", "-1", "positive"),
    "margins-channel": (["margins", "--channel", "roll"], "--channel", "roll", "pitch, yaw"),
    "margins-design": (["margins", "--design", "pid"], "--design", "pid", "hold, classical"),
    "simulate-dt": (["simulate", "--dt", "0"], "--dt", "0", "positive"),
    "simulate-rtol": (["simulate", "--rtol=-1e-6"], "--rtol", "-1e-06", "positive"),
    "simulate-atol": (["simulate", "--atol", "nan"], "--atol", "nan", "finite"),
    "simulate-t-final-inf": (["simulate", "--t-final", "inf"], "--t-final", "inf", "finite"),
    "simulate-variant": (["simulate", "--variant", "rigid-flex"], "--variant", "rigid-flex", "rigid-slosh"),
    "report-workers": (["report", "--workers", "0"], "--workers", "0", "positive"),
    "check-export-extension": (["check", "--export", "my_rocket.txt"], "--export", "my_rocket.txt", ".toml"),
}


@pytest.mark.parametrize("case", NO_VEHICLE_CASES)
def test_bad_value_is_one_line_before_any_work(capsys, no_work, case):
    argv, *expected = NO_VEHICLE_CASES[case]
    _one_line_error(capsys, argv, *expected)


# output paths: (argv with {file}, {folder}, {under_file} placeholders, texts of the error line)
OUTPUT_CASES = {
    "linearize-out-is-folder": (["linearize", "--out", "{folder}/lin.mat"], "--out", "lin.mat", "existing folder"),
    "linearize-out-under-file": (["linearize", "--out", "{under_file}/lin.mat"], "--out", "a_file.toml is a file"),
    "simulate-out-is-file": (["simulate", "--out", "{file}"], "--out", "a_file.toml", "a folder"),
    "sweep-out-is-file": (["sweep", "--param", "speed", "--range", "1", "2", "--out", "{file}"], "--out", "a folder"),
    "sweep-out-under-file": (["sweep", "--param", "speed", "--range", "1", "2", "--out", "{under_file}"],
                             "--out", "a_file.toml is a file"),
    "report-out-is-file": (["report", "--out", "{file}"], "--out", "a_file.toml", "a folder"),
    "report-out-under-file": (["report", "--out", "{under_file}/deeper"], "--out", "a_file.toml is a file"),
    "study-out-is-file": (["study", "variants", "--quick", "--out", "{file}"], "--out", "a_file.toml", "a folder"),
    "check-export-exists": (["check", "--export", "{file}"], "--export", "a_file.toml", "does not exist yet"),
    "check-export-is-folder": (["check", "--export", "{folder}/x.toml"], "--export", "existing folder"),
}


@pytest.mark.parametrize("case", OUTPUT_CASES)
def test_bad_output_path_is_one_line_before_any_work(capsys, no_work, files, case):
    argv, *expected = OUTPUT_CASES[case]
    argv = [a.format(file=files.file, folder=files.folder, under_file=files.under_file) for a in argv]
    _one_line_error(capsys, argv, *expected)
    assert (files.tmp / "a_file.toml").read_text() == "x"             # nothing overwritten


def test_study_default_folder_is_checked(capsys, no_work, tmp_path, monkeypatch):
    """``study NAME`` writes to out/NAME by default: an ``out`` file in the way is found before the study runs."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "out").write_text("not a folder")
    _one_line_error(capsys, ["study", "variants", "--quick"], "--out", "out/variants", "out is a file")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc is Linux's")
def test_unwritable_parent_is_one_line_before_any_work(capsys, no_work):
    """/proc accepts no new files, even from root (for whom a permission check alone would pass)."""
    _one_line_error(capsys, ["linearize", "--out", "/proc/rocketflex-test/lin.mat"], "--out",
                    "/proc/rocketflex-test/lin.mat", "cannot create a file in /proc")


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0, reason="root may write to a read-only folder")
def test_read_only_folder_is_one_line_before_any_work(capsys, no_work, tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        _one_line_error(capsys, ["simulate", "--out", str(locked / "sim")], "--out", "cannot create a file in")
    finally:
        locked.chmod(0o700)


# the checks that need the vehicle (its flight time, its tanks): done after loading it, before building a model
VEHICLE_CASES = {
    "linearize-time": (["linearize", "--time", "200"], "--time", "200", "[0, 145] s"),
    "margins-time": (["margins", "--time", "-1"], "--time", "-1", "[0, 145] s"),
    "flutter-time-nan": (["flutter", "--time", "nan"], "--time", "nan", "[0, 145] s"),
    "sweep-time": (["sweep", "--param", "speed", "--range", "1", "2", "--time", "146"], "--time", "146", "[0, 145]"),
    "simulate-t-final": (["simulate", "--t-final", "500"], "--t-final", "500", "(0, 145] s"),
    "sweep-range-time": (["sweep", "--param", "time", "--range", "0", "300"], "--range", "300", "[0, 145] s"),
    "sweep-range-fill": (["sweep", "--param", "fill", "--range", "0.005", "0.5"], "--range", "0.005",
                         "reached in flight", "core_lox"),
    "margins-time-other-vehicle": (["margins", "rigid-with-engine", "--time", "1e3"], "--time", "1000.0", "[0, "),
}


@pytest.mark.parametrize("case", VEHICLE_CASES)
def test_vehicle_dependent_value_is_one_line_before_the_model(capsys, no_model, case):
    argv, *expected = VEHICLE_CASES[case]
    _one_line_error(capsys, argv, *expected)


def test_fill_check_agrees_with_the_sweep():
    """The pre-build fill check accepts exactly the fills ``time_of_fill`` (the sweep) accepts: from the largest core
    tank's fill at burnout to its fill at lift-off (``fill_at`` of the sweep's own definition)."""
    from rocketflex.analysis.stability import fill_at, time_of_fill
    from rocketflex.cli import _check_sweep_range, _flight_end
    from rocketflex.guidance.trajectory import nominal_trajectory

    v = vehicle_io.load_vehicle()
    stub = SimpleNamespace(vehicle=v, trajectory=nominal_trajectory(v))        # all that fill_at/time_of_fill read
    lo, hi = fill_at(stub, _flight_end(v)), fill_at(stub, 0.0)
    assert 0.0 < lo < 0.1 and 0.9 < hi <= 1.0
    _check_sweep_range(v, "fill", (lo, hi))
    time_of_fill(stub, lo), time_of_fill(stub, hi)
    for bad in ((lo - 1e-6, hi), (lo, hi + 1e-6)):
        with pytest.raises(VehicleError, match="--range"):
            _check_sweep_range(v, "fill", bad)
        with pytest.raises(ArgumentError, match="'values'"):
            time_of_fill(stub, bad[0] if bad[0] < lo else bad[1])


def test_output_error_after_the_work_is_one_line(capsys, monkeypatch):
    """An output that cannot be written after all (a folder removed meanwhile, a full disk) is one line too."""
    import rocketflex.cli as cli

    def fails(args):
        raise PermissionError(13, "Permission denied", "out/lin.mat")

    monkeypatch.setattr(cli, "cmd_check", fails)
    _one_line_error(capsys, ["check"], "Permission denied", "out/lin.mat")


def test_check_defaults_to_the_built_in_vehicle_and_exports_it(capsys, tmp_path):
    """``rocketflex check`` with no vehicle checks the built-in one (as every other command does); ``--export`` writes
    its commented TOML, which loads back to the same vehicle."""
    assert main(["check"]) == 0
    assert capsys.readouterr().out.startswith("ok: default: 'generic-3.35m-4-booster'")
    target = tmp_path / "new" / "my_rocket.toml"
    assert main(["check", "--export", str(target)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("ok: default:") and out[1] == f"wrote {target}"
    assert target.read_text().lstrip().startswith("#")                 # the packaged file, comments kept
    assert vehicle_io.load_vehicle(str(target)) == vehicle_io.load_vehicle("default")
    assert main(["check", str(target)]) == 0
    assert capsys.readouterr().out.startswith(f"ok: {target}: 'generic-3.35m-4-booster'")


def test_linearize_export_creates_its_folder(capsys, tmp_path):
    """``linearize --out out/lin.mat`` (the README's example) on a fresh checkout: the missing folder is created, as
    for the folder outputs, instead of a FileNotFoundError after the linearisation."""
    from rocketflex.analysis.linearize import LinearModel

    target = tmp_path / "new" / "deeper" / "lin.npz"
    assert main(["linearize", "rigid-with-engine", "--variant", "rigid", "--json", "--out", str(target)]) == 0
    capsys.readouterr()
    assert LinearModel.load(target).A.shape[0] > 0


def test_choice_lists_are_the_library_names():
    """The CLI checks --variant and --param against its own copies of the names (no CasADi import for a typo)."""
    from rocketflex.analysis.stability import SWEEP_PARAMETERS
    from rocketflex.cli import SWEEP_PARAMETER_NAMES, VARIANT_NAMES

    assert VARIANT_NAMES == tuple(eom_model.VARIANTS)
    assert SWEEP_PARAMETER_NAMES == tuple(SWEEP_PARAMETERS)
