"""``rocketflex margins --out DIR`` (issue 12 parts 3 and 4): the margins against time per channel (CSV with its
sidecar, figure with the requirement lines), Bode and Nichols at max q, and margins.json, the ``--json`` document
extended with its metadata; the requirement lines of the margins figures; python-control's margins beside
rocketflex's."""

import csv
import json

import numpy as np
import pytest

import rocketflex.eom.model as eom_model
from rocketflex import __version__, metadata
from rocketflex.cli import main
from rocketflex.files import INCOMPLETE, MANIFEST
from rocketflex.vehicle.io import load_vehicle

from problems import shared_build


@pytest.fixture(scope="module")
def margins_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("margins") / "out"
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), pytest.MonkeyPatch.context() as mp:
        mp.setattr(eom_model, "build_model", shared_build)     # default builds shared (tests/conftest.py)
        assert main(["margins", "--out", str(out), "--times", "2", "--json"]) == 0
    return out, json.loads(buf.getvalue())


def test_margins_out_files_read_back(margins_out):
    out, printed = margins_out
    vehicle = load_vehicle("default")
    names = ("margins.json", "margins.csv", "margins.csv.json", "margins_modes.csv", "margins_modes.csv.json",
             "margins_against_time.png", "loop_pitch_max_q.png", "loop_yaw_max_q.png")
    for name in names:
        assert (out / name).is_file(), name
    for png in (p for p in names if p.endswith(".png")):
        assert (out / png).stat().st_size > 20_000, png
    # a complete ResultFolder: no INCOMPLETE marker, the manifest lists what was written
    assert not (out / INCOMPLETE).exists()
    assert set(names) <= set(json.loads((out / MANIFEST).read_text()))
    doc = json.loads((out / "margins.json").read_text())
    # the --json document is a contract: margins.json has its keys and values, and only adds
    added = ("metadata", "python_control", "against_time", "files")
    assert {k: v for k, v in doc.items() if k not in added} == printed and set(added) <= set(doc)
    assert set(printed) == {"time", "rigid", "modes", "requirements"}
    for path in (out / "margins.json", out / "margins.csv", out / "margins_modes.csv"):
        meta = metadata.read(path)
        assert (meta["format"], meta["format_version"], meta["rocketflex_version"]) == ("margins", 1, __version__)
        assert meta["vehicle"]["sha256"] == metadata.vehicle_sha256(vehicle)
        assert meta["variant"] == "rigid-elastic-slosh" and meta["design"] == "hold"
        op = meta["operating_point"]                 # --time defaults to max q of the nominal ascent
        assert op["time"] == pytest.approx(63.5, abs=0.5) == meta["time_of_max_q_s"] == printed["time"]
        assert op["trimmed"] and op["conditions"]["dynamic_pressure"] > 40e3
        assert op["units"]["dynamic_pressure"] == "Pa" and op["units"]["delta_cmd.pitch"] == "rad"
    # the CSV: one row per time and channel, units from the sidecar, values those of margins.json
    cols = metadata.read(out / "margins.csv")["columns"]
    units = dict(zip(cols["names"], cols["units"], strict=True))
    assert units["time_s"] == "s" and units["gain_margin_db"] == "dB" and units["phase_margin_deg"] == "deg"
    with open(out / "margins.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == cols["names"]
    times = metadata.read(out / "margins.csv")["times_s"]
    assert len(times) == 3 and len(rows) == 2 * len(times)          # 10 s, max q, 2 s before TVC ends; 2 channels
    assert {r["channel"] for r in rows} == {"pitch", "yaw"}
    by_key = {(e["time"], e["channel"]): e for e in doc["against_time"]}
    for r in rows:
        e = by_key[(float(r["time_s"]), r["channel"])]
        for k in ("gain_margin_db", "phase_margin_deg", "aero_gain_margin_db"):
            assert (r[k] == "") == (e["rigid"][k] is None)
            if r[k]:
                assert float(r[k]) == pytest.approx(e["rigid"][k], rel=1e-12)
        assert r["requirements_passed"] == str(e["requirements"]["passed"])
    at_q = by_key[(printed["time"], "pitch")]
    assert at_q["rigid"] == printed["rigid"]
    with open(out / "margins_modes.csv", newline="") as fh:
        modes = list(csv.DictReader(fh))
    assert len(modes) == sum(len(e["modes"]) for e in doc["against_time"])
    assert metadata.read(out / "margins_modes.csv")["columns"]["units"][3] == "Hz"


def test_python_control_margins_beside_rocketflex(margins_out):
    """docs/margins.md: python-control's stability_margins on the rigid loop (flex and slosh residualised) gives
    rocketflex's rigid margins; on the full loop it does not (its phase margin is a slosh crossing)."""
    out, printed = margins_out
    pc = json.loads((out / "margins.json").read_text())["python_control"]
    rf_rigid = printed["rigid"]
    assert pc["rocketflex_rigid"] == rf_rigid
    # measured agreement on the rigid loop: 4e-10 dB, 3e-10 deg, 1.2e-6 dB (python-control's spline through the
    # grid); 1e-3 is a margin of ~1000 over the worst
    for k in ("gain_margin_db", "phase_margin_deg", "aero_gain_margin_db"):
        assert pc["rigid_loop"][k] == pytest.approx(rf_rigid[k], abs=1e-3)
    # the full loop differs by definition: its smallest phase margin is a phase-stabilised slosh mode's crossing
    slosh_pm = [m["phase_margin_deg"] for m in printed["modes"] if m["stabilisation"] == "phase"]
    assert pc["full_loop"]["phase_margin_deg"] < rf_rigid["phase_margin_deg"] - 5.0
    assert min(abs(pc["full_loop"]["phase_margin_deg"] - p) for p in slosh_pm) < 1e-3
    # python-control's single pick on the full loop is the lower (aerodynamic) margin, as a negative gain margin
    assert pc["full_loop"]["single_pick"]["gain_margin_db"] == pytest.approx(-rf_rigid["aero_gain_margin_db"],
                                                                              abs=1e-2)


def _requirement_lines(fig):
    return {(ax_i, round(float(line.get_ydata()[0]), 9), line.get_label())
            for ax_i, ax in enumerate(fig.axes) for line in ax.get_lines() if line.get_gid() == "requirement"}


def test_requirement_lines_on_the_margins_figures():
    """Issue 12 part 3: the margins-against-time figure has the required margins of the vehicle's [requirements]
    as labelled horizontal lines (and moves them when the requirement changes); Bode and Nichols draw the
    requirement lines and the exclusion region."""
    from matplotlib.patches import Rectangle

    from rocketflex.design.margins import Margins
    from rocketflex.plots import loop_frequency_response, margins_against_time
    from rocketflex.vehicle.schema import Requirements

    rec = [{"rigid": {"gain_margin_db": 20.0, "phase_margin_deg": 40.0, "aero_gain_margin_db": 10.0}}] * 3
    times = np.array([10.0, 60.0, 120.0])
    assert _requirement_lines(margins_against_time(times, {"hold": rec})) == set()
    lines = _requirement_lines(margins_against_time(times, {"hold": rec}, requirements=Requirements()))
    assert lines == {(0, 6.0, "required rigid and aero GM >= 6 dB"), (1, 30.0, "required rigid PM >= 30 deg")}
    tight = Requirements(rigid_gain_margin_db=8.0, aero_gain_margin_db=4.0, rigid_phase_margin_deg=35.0)
    lines = _requirement_lines(margins_against_time(times, {"hold": rec}, requirements=tight))
    assert lines == {(0, 8.0, "required rigid GM >= 8 dB"), (0, 4.0, "required aero GM >= 4 dB"),
                     (1, 35.0, "required rigid PM >= 35 deg")}
    # Bode and Nichols of a loop L = 2/(s (s + 1)): gain lines at -GM and +aero GM, phase bands, exclusion regions
    w = np.logspace(-2, 2, 400)
    L = 2.0 / (1j * w * (1j * w + 1.0))
    m = Margins(1.0, "pitch", {"gain_margin_db": None, "phase_margin_deg": 38.7, "aero_gain_margin_db": None}, [],
                w, L, L, [], {})
    fig = loop_frequency_response(m, requirements=tight)
    a_gain, a_phase, a_nichols = fig.axes
    assert {(0, -8.0), (0, 4.0)} == {(i, y) for i, y, _ in _requirement_lines(fig)}
    assert len([p for p in a_phase.patches if p.get_gid() == "requirement"]) == 2     # -180 + PM and 180 - PM
    boxes = [p for p in a_nichols.patches if isinstance(p, Rectangle) and p.get_gid() == "requirement"]
    assert boxes and all((b.get_width(), b.get_height(), b.get_y()) == (70.0, 12.0, -8.0) for b in boxes)
    assert all(b.get_x() + 35.0 in (-180.0, 180.0, -540.0, 540.0) for b in boxes)
    assert not any(p.get_gid() == "requirement" for ax in fig.axes for p in ax.patches
                   if ax is not a_phase and ax is not a_nichols)
    fig_plain = loop_frequency_response(m)
    assert not any(p.get_gid() == "requirement" for ax in fig_plain.axes for p in ax.patches)
    assert _requirement_lines(fig_plain) == set()


def test_margins_out_bad_times_is_one_line_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "m"
    assert main(["margins", "--out", str(out), "--times", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--times" in err[0] and "at least 2" in err[0]
    assert not out.exists()
