"""``rocketflex dispersion --out DIR`` is a result folder (rocketflex/files.py, docs/cli.md "Output folders"):
``INCOMPLETE`` from the first flight to the last file, naming the command and why a stopped run stopped; a manifest
of the final files when it completes; ``rows/`` kept out of both, so that the next run reads the rows back.

Small problem of tests/test_flights.py: tests/problems.py's small vehicle without its side wind, ``--quick``
(max q +- 1.5 s, one bending mode per plane), 2 samples: a few seconds per flown run, well under a second per run
that reads every row back.
"""

from __future__ import annotations

import errno
import json

import pytest

from rocketflex import files
from rocketflex.analysis import flights
from rocketflex.cli import main

from problems import small_vehicle, windless

#: the files a run writes at the top of DIR (docs/cli.md, docs/file-formats.md)
DISPERSION_FILES = ("flights.csv", "flights.csv.json", "envelope.json", "histograms.png", "time_envelope.csv",
                    "time_envelope.csv.json", "time_envelope.png", "station_envelope.csv",
                    "station_envelope.csv.json", "station_envelope.png")


@pytest.fixture(scope="module")
def vehicle_file(tmp_path_factory):
    from rocketflex.vehicle.io import save_vehicle

    path = tmp_path_factory.mktemp("vehicle") / "small.toml"
    save_vehicle(windless(small_vehicle()), path)
    return path


def _argv(vehicle_file, out, seed=4):
    return ["dispersion", str(vehicle_file), "--samples", "2", "--seed", str(seed), "--quick", "--out", str(out),
            "--json"]


def _manifest(out):
    return json.loads((out / files.MANIFEST).read_text())


def test_a_failure_while_writing_leaves_incomplete_and_the_rerun_resumes_and_completes(vehicle_file, tmp_path,
                                                                                      monkeypatch, capsys):
    out = tmp_path / "d"

    def full_disk(*_a, **_k):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(flights, "histograms", full_disk)
    assert main(_argv(vehicle_file, out)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "No space left on device" in err            # one line, no traceback
    marker = (out / files.INCOMPLETE).read_text()
    assert "rocketflex dispersion" in marker and "failed: OSError" in marker and "No space left" in marker
    assert not (out / files.MANIFEST).exists()
    assert sorted(p.name for p in (out / "rows").iterdir()) == ["sample_000000.json", "sample_000001.json"]
    assert not (out / "histograms.png").exists()

    monkeypatch.undo()
    assert main(_argv(vehicle_file, out)) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["resumed"] == 2 and doc["envelope"]["n_flights"] == 2                # both rows read back
    assert not (out / files.INCOMPLETE).exists()
    # the manifest is the final files, exactly; never a row (the next run would remove it as stale)
    assert sorted(_manifest(out)) == sorted(DISPERSION_FILES)
    for name in DISPERSION_FILES:
        assert (out / name).stat().st_size > 0, name

    # a finished folder run again: the rows survive the older run's clean-up and are read back once more
    assert main(_argv(vehicle_file, out)) == 0
    assert json.loads(capsys.readouterr().out)["resumed"] == 2
    assert sorted(_manifest(out)) == sorted(DISPERSION_FILES) and not (out / files.INCOMPLETE).exists()

    # another run's arguments into this folder: refused in one line before the folder is touched
    before = {name: (out / name).stat().st_mtime_ns for name in (*DISPERSION_FILES, files.MANIFEST)}
    assert main(_argv(vehicle_file, out, seed=5)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--out" in err and "another run" in err
    assert not (out / files.INCOMPLETE).exists()
    assert {name: (out / name).stat().st_mtime_ns for name in before} == before


def test_ctrl_c_during_the_flights_marks_the_folder_and_the_rerun_flies_only_the_missing_flight(
        vehicle_file, tmp_path, monkeypatch, capsys):
    out = tmp_path / "d"
    real = flights.flight_row

    def interrupted_at_sample_1(job):
        if job[2] == 1:
            raise KeyboardInterrupt
        return real(job)

    monkeypatch.setattr(flights, "flight_row", interrupted_at_sample_1)
    assert main(_argv(vehicle_file, out)) == 130
    assert "incomplete (see its INCOMPLETE file)" in capsys.readouterr().err
    marker = (out / files.INCOMPLETE).read_text()
    assert "rocketflex dispersion" in marker and "interrupted (SIGINT)" in marker
    assert [p.name for p in (out / "rows").iterdir()] == ["sample_000000.json"]
    assert not (out / "flights.csv").exists()

    monkeypatch.undo()
    assert main(_argv(vehicle_file, out)) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["resumed"] == 1 and doc["envelope"]["n_flights"] == 2
    # the row flown by this run is not in the manifest: the next run keeps it and reads both back
    assert not (out / files.INCOMPLETE).exists() and sorted(_manifest(out)) == sorted(DISPERSION_FILES)
    assert main(_argv(vehicle_file, out)) == 0
    assert json.loads(capsys.readouterr().out)["resumed"] == 2


def test_a_second_run_into_a_folder_being_written_is_refused(vehicle_file, tmp_path, capsys):
    """Two runs would fly the same samples twice and write one table over the other: the second is refused at once
    (a dispersed-flight run lasts minutes to hours; waiting for it silently would look like a hang)."""
    out = tmp_path / "d"
    with files.ResultFolder(out, "another rocketflex dispersion", DISPERSION_FILES):
        assert main(_argv(vehicle_file, out)) == 2
        assert "is being written by another rocketflex run" in capsys.readouterr().err
        assert not (out / "rows").exists()                   # refused before any flight


def test_in_process_each_result_is_delivered_before_the_next_item_runs():
    """The cause of the row lost above: the in-process executor runs an item at its submission, and map_ordered
    delivered the results (on_result: the row file) only after every item had been submitted, so a Ctrl-C in flight
    k lost the rows of flights 0 .. k-1 of the run."""
    from rocketflex.analysis.parallel import SerialExecutor, map_ordered

    saved = []

    def item(k):
        if k == 2:
            raise KeyboardInterrupt
        return 10 * k

    with pytest.raises(KeyboardInterrupt):
        map_ordered(item, range(4), SerialExecutor(), on_result=lambda i, r: saved.append((i, r)))
    assert saved == [(0, 0), (1, 10)]
    assert map_ordered(item, [0, 1, 3], SerialExecutor(), on_result=lambda i, r: saved.append((i, r))) == [0, 10, 30]


def test_a_kept_sub_folder_is_neither_in_the_manifest_nor_removed(tmp_path):
    """ResultFolder(keep=...): files written under a kept sub-folder during the run are not listed, and an older
    manifest that lists some (a folder written before they were kept) does not get them removed."""
    (tmp_path / "rows").mkdir()
    (tmp_path / "rows" / "old.json").write_text("{}")
    (tmp_path / "table.csv").write_text("old")
    files.write_json(tmp_path / files.MANIFEST, ["table.csv", "rows/old.json", "./rows/../rows/old.json"])
    with files.ResultFolder(tmp_path, "test", ("table.csv",), keep=("rows",)):
        assert not (tmp_path / "table.csv").exists()                     # the older run's output: removed
        files.write_text(tmp_path / "rows" / "new.json", "{}")
        files.write_text(tmp_path / "table.csv", "new")
    assert sorted(p.name for p in (tmp_path / "rows").iterdir()) == ["new.json", "old.json"]
    assert _manifest(tmp_path) == ["table.csv"]
