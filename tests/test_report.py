"""``rocketflex report`` in quick mode: every section is there, the Markdown and HTML agree, every figure they
reference exists, and the numbers in report.json are the vehicle's."""

import json
import re

import numpy as np
import pytest

import rocketflex.eom.model as eom_model
from rocketflex.cli import main
from rocketflex.report import _grouped, to_html, to_markdown
from rocketflex.studies import nominal_flight
from rocketflex.vehicle.io import load_vehicle

from problems import shared_build

SECTIONS = ("Vehicle and nominal ascent", "Mass properties over the flight", "Free-free structural modes",
            "Propellant slosh", "Nominal flight of the four model variants", "Loads along the vehicle",
            "Eigenvalues of the open-loop linear model", "Flutter and divergence boundaries", "Attitude-loop margins",
            "Requirements")


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    with pytest.MonkeyPatch.context() as mp:          # default builds shared (tests/conftest.py: shared_models)
        mp.setattr(eom_model, "build_model", shared_build)
        assert main(["report", "--quick", "--workers", "1", "--out", str(out)]) == 0
    return out


def test_report_opens_with_the_summary_and_contents(report):
    """Issue 12 part 3: the key numbers and the requirements' verdict come first, then a table of contents whose
    links reach every section's heading (the Markdown anchors as GitHub makes them; ids in the HTML)."""
    md = (report / "report.md").read_text()
    page = (report / "report.html").read_text()
    numbers = json.loads((report / "report.json").read_text())["numbers"]
    headings = re.findall(r"^## (.+)$", md, flags=re.M)
    assert headings[:2] == ["Summary", "Contents"] and set(SECTIONS) <= set(headings)
    summary = md.split("## Summary", 1)[1].split("## Contents", 1)[0]
    verdict = "all requirements met" if numbers["requirements"]["passed"] else "requirements NOT met"
    assert verdict in summary
    for failed in (c["what"] for g in numbers["requirements"].values() if isinstance(g, dict)
                   for c in g.get("checks", ()) if not c["passed"]):
        assert failed in summary or summary.count(";") >= 7         # the first eight failed checks are named
    mass = f"{numbers['vehicle']['lift_off_mass_kg'] / 1000:.1f} t"
    assert mass in summary and "(quick: cold start)" in summary
    links = re.findall(r"^- \[([^\]]+)\]\(#([^)]+)\)$", md.split("## Contents", 1)[1], flags=re.M)
    assert [t for t, _ in links] == [h for h in headings if h != "Contents"]
    for title, anchor in links:
        assert anchor == "-".join("".join(c for c in title.lower() if c.isalnum() or c in " -_").split())
        assert f'id="{anchor}"' in page and f'href="#{anchor}"' in page


def test_report_sections_figures_and_numbers(report):
    md = (report / "report.md").read_text()
    page = (report / "report.html").read_text()
    for title in SECTIONS:
        assert f"## {title}" in md
        assert title in page
    images = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)
    assert len(images) >= 8
    for img in images:
        assert (report / img).stat().st_size > 10_000, img
        assert f'src="{img}"' in page
    def no_nan(const):
        raise AssertionError(f"report.json is not strict JSON: {const}")

    numbers = json.loads((report / "report.json").read_text(), parse_constant=no_nan)["numbers"]
    assert numbers["vehicle"]["lift_off_mass_kg"] == pytest.approx(418_380, rel=1e-3)
    assert numbers["vehicle"]["time_of_max_q_s"] == pytest.approx(63.5, abs=0.5)
    assert numbers["modes"]["lift-off"]["bend_y.1"] == pytest.approx(2.28, abs=0.01)     # 2 decimals: 2x rounding
    # the open-loop vehicle is statically unstable at max q: a real rigid pitch/yaw root in the right half plane
    unstable = numbers["eigenvalues"]["max q"]["unstable"]
    assert any(u["label"].startswith("rigid.") and u["eigenvalue_re"] > 0.1 and u["eigenvalue_im"] == 0
               for u in unstable)
    rows = {v["variant"]: v for v in numbers["variants"]}
    assert set(rows) == {"rigid", "rigid-elastic", "rigid-slosh", "rigid-elastic-slosh"}
    # the flights were put into the shared cache: the study flights of the same vehicle data are the same objects
    _, res = nominal_flight(load_vehicle("default"), "rigid", True)
    # the same cached flight object: measured identical (0); rel 1e-12 is a round-off allowance only
    assert res.summary()["max_abs_alpha_deg"] == pytest.approx(rows["rigid"]["max_alpha_deg"], rel=1e-12)
    assert json.loads((report / "report.json").read_text())["sections_not_computed"] == {}
    # report.json describes itself (docs/file-formats.md): format, versions, the vehicle's name and data hash
    from rocketflex import __version__, metadata

    meta = metadata.read(report / "report.json")
    assert (meta["format"], meta["format_version"], meta["rocketflex_version"]) == ("report", 1, __version__)
    assert meta["vehicle"]["sha256"] == metadata.vehicle_sha256(load_vehicle("default")) and meta["quick"]
    study = metadata.read(report / "variants" / "summary.json")
    assert study["format"] == "study_summary" and study["study"] == "variants"
    margins = numbers["margins"]
    assert margins and all(m["rigid"]["phase_margin_deg"] > 30 for m in margins)
    # the loads envelope of the quick coupled flight: its peak moment is a station's and a time's of that window
    loads = numbers["loads"]
    assert loads["variant"] == "rigid-elastic-slosh" and loads["max_moment_nm"] > 0
    assert 0 < loads["station_of_max_moment_m"] < 50.0 and abs(loads["time_of_max_moment_s"] - 63.5) <= 3.5
    assert (report / "loads_envelope.png").stat().st_size > 10_000
    # the default requirements against the margins above (rigid PM > 30 deg asserted just above) and flutter
    req = numbers["requirements"]
    assert {"margins", "flutter", "flight"} <= set(req) and req["flight"]["checks"] == []
    assert all(c["passed"] for c in req["margins"]["checks"] if c["requirement"] == "rigid_phase_margin_deg")
    # both channels are checked, at every time of the margins table (the booster tanks are not y/z symmetric)
    assert [m["time"] for m in numbers["margins_yaw"]] == [m["time"] for m in margins]
    assert {c["what"].split(":")[0] for c in req["margins"]["checks"]} == {"pitch", "yaw"}
    assert req["passed"] == all(g["passed"] for k, g in req.items() if k != "passed")


def test_report_says_where_its_numbers_come_from(report):
    """Issue 11: every modal table names its mass model and each variant's first bending is the one of its own
    basis (item 5); max q is the nominal no-wind one and the windy operating point is labelled as such (item 7);
    the quick flights are marked as cold starts, which they are (item 8); max alpha is counted above the one gate
    (item 9)."""
    from rocketflex.analysis.linearize import operating_point
    from rocketflex.analysis.simulate import ALPHA_GATE_AIRSPEED
    from rocketflex.structure.build import modes_at

    md = (report / "report.md").read_text()
    numbers = json.loads((report / "report.json").read_text())["numbers"]
    vehicle = load_vehicle("default")
    rows = {v["variant"]: v for v in numbers["variants"]}
    # item 5: the two bases, each matching its variant (the issue: 2.796 Hz shown as "liquid frozen", 2.678 Hz)
    assert numbers["modes_mass_model"] == "slosh-masses-removed"
    assert "liquid frozen into the structure" not in md
    assert "Mass model `slosh-masses-removed` (rigid-elastic-slosh):" in md
    assert "Mass model `liquid-frozen` (rigid-elastic):" in md
    t_q = numbers["vehicle"]["time_of_max_q_s"]
    for key, slosh, variant in (("modes", True, "rigid-elastic-slosh"), ("modes_liquid_frozen", False,
                                                                         "rigid-elastic")):
        f = [m for m in modes_at(vehicle, t_q, slosh=slosh).modes if m.family == "bend_y"][0].omega / (2 * np.pi)
        assert numbers[key]["max q"]["bend_y.1"] == pytest.approx(f, rel=1e-12)
        assert rows[variant]["first_bending_hz"] == pytest.approx(f, rel=1e-12)
    # item 7: one max q (nominal, no wind); the operating point at that time is windier and says so
    assert numbers["vehicle"]["max_q_source"] == "nominal ascent, no wind"
    assert "Nominal 3-DOF ascent (gravity turn, no wind): maximum dynamic pressure 41.9 kPa" in md
    cond = numbers["eigenvalues"]["max q"]["conditions"]
    assert cond["source"] == "trimmed operating point, with the vehicle's wind profile"
    assert cond["dynamic_pressure_pa"] > 1.05 * numbers["vehicle"]["max_q_pa"]
    assert f"q {cond['dynamic_pressure_pa'] / 1000:.3g} kPa" in md
    # item 8: quick flights are cold starts (no elastic deflection at t0, while the trimmed state has one), marked
    flights = numbers["flights"]
    assert flights["quick"] and "cold start" in flights["start"] and "not flight values" in flights["start"]
    assert "**Quick mode: these are not flight values.**" in md
    assert md.count("(quick: cold start)") >= 5
    model, res = nominal_flight(vehicle, "rigid-elastic", True)
    assert res.times[0] == pytest.approx(flights["t_start_s"]) and flights["t_start_s"] == pytest.approx(t_q - 3.0)
    eta = model.layout.sl_eta
    assert np.all(res.states[0, eta] == 0.0)
    assert np.max(np.abs(operating_point(model, res.times[0]).x[eta])) > 1e-3   # static bending at t0 [m]
    # item 9: max alpha above the one gate, where it is
    assert flights["alpha_gate_airspeed_mps"] == ALPHA_GATE_AIRSPEED
    for variant, a in flights["alpha"].items():
        assert flights["t_start_s"] <= a["time_of_max_alpha_s"] <= flights["t_final_s"]
        assert a["airspeed_at_max_alpha_mps"] > ALPHA_GATE_AIRSPEED, variant
    assert f"gate of {ALPHA_GATE_AIRSPEED:g} m/s" in md


def test_bad_vehicle_is_one_line_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "rep"
    assert main(["report", str(tmp_path / "missing.toml"), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "missing.toml" in err[0]
    assert not out.exists()


def test_rendering_escapes_and_groups_repeated_roots():
    from rocketflex.analysis.stability import Eigenmode

    blocks = [("h", 1, "a <b>"), ("p", "x `code` and **bold**"), ("table", ["h1", "h2"], [["1", "<2>"]])]
    page = to_html(blocks, "t")
    assert "a &lt;b&gt;" in page and "<code>code</code>" in page and "<b>bold</b>" in page
    assert "&lt;2&gt;" in page
    assert "| 1 | <2> |" in to_markdown(blocks)
    # a caption's brackets are escaped in the Markdown alt text (a bare "]" would end it), kept in the line below
    img = to_markdown([("img", "m.png", "margin [dB] against `[requirements]`")])
    assert img.startswith("![margin \\[dB\\] against `\\[requirements\\]`](m.png)\n")
    assert "*margin [dB] against `[requirements]`*" in img
    lam = complex(-35.19, 35.9)
    modes = [Eigenmode(f"actuator.core_{k}.pitch", lam, 5.7, 0.7) for k in range(1, 5)]
    modes.append(Eigenmode("bend_y.1", complex(-0.07, 14.38), 2.29, 0.005))
    assert [g[0] for g in _grouped(modes)] == ["actuator.* (×4)", "bend_y.1"]


def test_report_on_a_vehicle_without_aerodynamics_or_gimbals(tmp_path, capsys, shared_models):
    """beam-with-tank (vacuum, no gimballed engine): the report is written; the flutter and margins sections say
    why they do not apply (one line each, also in report.json) instead of failing, and `rocketflex margins` on
    it is a one-line error."""
    out = tmp_path / "rep"
    assert main(["report", "beam-with-tank", "--quick", "--workers", "1", "--out", str(out)]) == 0
    md = (out / "report.md").read_text()
    missing = json.loads((out / "report.json").read_text())["sections_not_computed"]
    assert set(missing) == {"flutter", "margins"}
    assert "no aerodynamic loads" in missing["flutter"] and "no gimballed engine" in missing["margins"]
    for title in SECTIONS[:6]:
        assert f"## {title}" in md
    assert "## Flutter: not computed" in md and "## Margins: not computed" in md
    capsys.readouterr()
    assert main(["margins", "beam-with-tank"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "delta_cmd.pitch does not act" in err[0]


def test_report_full_modes_table_loop_figures_and_captions(report):
    """Issue 12 part 3: the full modes table (every elastic mode of the basis, frequency, damping, generalized mass,
    slopes at the rate gyros), Bode and Nichols at max q per channel, the margins figure's requirement lines named,
    rocketflex's margins beside python-control's, and a caption saying what each figure shows, in both renderings."""
    from rocketflex.structure.build import modes_at

    md = (report / "report.md").read_text()
    page = (report / "report.html").read_text()
    numbers = json.loads((report / "report.json").read_text())["numbers"]
    vehicle = load_vehicle("default")
    gyros = [s for s in vehicle.sensors if s.kind == "rate_gyro"]
    assert len(gyros) == 2
    full = numbers["modes_table"]
    assert set(full) == {"lift-off", "max q", "burnout"}
    section = md.split("### Full modes table", 1)[1].split("\n## ", 1)[0]
    for name, rec in full.items():
        basis = modes_at(vehicle, rec["time"], slosh=True)
        assert [m["label"] for m in rec["modes"]] == [f"{m.family}.{m.index}" for m in basis.modes]
        assert len(rec["modes"]) == 15                      # DEFAULT_MODES of a vehicle with boosters
        block = section.split(f"**{name} (t = {rec['time']:.1f} s)**", 1)[1].split("\n\n**", 1)[0]
        header = next(line for line in block.splitlines() if line.startswith("| mode"))
        assert [f"slope at {g.name} ({g.station:g} m) [rad/m]" in header for g in gyros] == [True, True]
        assert "generalized mass" in header and "ζ [-]" in header
        table_rows = [line for line in block.splitlines() if line.startswith("| ") and line != header]
        assert len(table_rows) == len(basis.modes)
        rot = basis.rotation([g.station for g in gyros])
        for j, (m, r) in enumerate(zip(basis.modes, rec["modes"], strict=True)):
            assert r["frequency_hz"] == pytest.approx(m.omega / (2 * np.pi), rel=1e-12)
            assert r["generalized_mass"] == pytest.approx(m.generalized_mass, rel=1e-12)
            if m.family == "bend_y":           # the pitch gyro senses theta_z of a bending mode along y
                for k, g in enumerate(gyros):
                    assert r["gyro_slopes"][g.name] == {"axis": "z", "rad_per_m": pytest.approx(rot[j, k, 2])}
                    assert abs(rot[j, k, 2]) > 1e-3
    # the first bending slopes at the two gyros have opposite signs (the gyros straddle an antinode of slope)
    b1 = full["max q"]["modes"][0]["gyro_slopes"]
    assert b1["gyro_iu"]["rad_per_m"] * b1["gyro_aft"]["rad_per_m"] < 0
    # Bode and Nichols at max q, per channel, and the python-control comparison
    for channel in ("pitch", "yaw"):
        assert (report / f"loop_{channel}_max_q.png").stat().st_size > 20_000
        assert f"](loop_{channel}_max_q.png)" in md
    pc = numbers["margins_python_control"]
    assert pc["time"] == pytest.approx(numbers["vehicle"]["time_of_max_q_s"])
    rigid = next(m for m in numbers["margins"] if m["time"] == pytest.approx(pc["time"]))["rigid"]
    assert pc["pitch"]["rocketflex_rigid"] == pytest.approx(rigid)
    assert pc["pitch"]["rigid_loop"]["phase_margin_deg"] == pytest.approx(rigid["phase_margin_deg"], abs=1e-3)
    assert "### rocketflex's margins and python-control's" in md and "They differ by definition" in md
    assert f"| python-control, full loop, all crossings (smallest of each kind) | " \
           f"{pc['pitch']['full_loop']['gain_margin_db']:.2f} | " in md
    # every figure has a caption that says what it shows: in the Markdown (alt text and the italic line below),
    # and in the HTML (alt and figcaption); none is a file name turned into words (the study figures' captions
    # were "<study>: <file stem>"); brackets in the alt text are escaped (a bare ']' would end it)
    figures = re.findall(r"!\[((?:\\.|[^\]\\])*)\]\(([^)]+)\)\n\n\*([^\n]*)\*\n", md)
    assert len(figures) == len(re.findall(r"!\[", md)) == page.count("<figure>") == page.count("<figcaption>")
    assert len(figures) >= 11
    for alt, path, caption in figures:
        assert alt.replace("\\[", "[").replace("\\]", "]") == caption and len(caption.split()) >= 20, path
        folder, _, name = path.rpartition("/")
        assert not caption.startswith(f"{folder}: {name.removesuffix('.png').replace('_', ' ')}"), path
        assert f"<figcaption>{caption.split('`')[0].replace(chr(39), '&#x27;')}" in page, path
    req = vehicle.requirements
    cap = next(c for _, p, c in figures if p == "margins.png")
    assert f"rigid GM ≥ {req.rigid_gain_margin_db:g} dB" in cap and f"PM ≥ {req.rigid_phase_margin_deg:g} deg" in cap
    assert "margins.png" in md and "loop_pitch_max_q.png" in page
