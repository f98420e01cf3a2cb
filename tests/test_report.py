"""``rocketflex report`` in quick mode: every section is there, the Markdown and HTML agree, every figure they
reference exists, and the numbers in report.json are the vehicle's."""

import json
import re

import pytest

from rocketflex.cli import main
from rocketflex.report import _grouped, to_html, to_markdown
from rocketflex.studies import nominal_flight
from rocketflex.vehicle.io import load_vehicle

SECTIONS = ("Vehicle and nominal ascent", "Mass properties over the flight", "Free-free structural modes",
            "Propellant slosh", "Nominal flight of the four model variants",
            "Eigenvalues of the open-loop linear model", "Flutter and divergence boundaries", "Attitude-loop margins")


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    assert main(["report", "--quick", "--workers", "1", "--out", str(out)]) == 0
    return out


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
    margins = numbers["margins"]
    assert margins and all(m["rigid"]["phase_margin_deg"] > 30 for m in margins)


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
    lam = complex(-35.19, 35.9)
    modes = [Eigenmode(f"actuator.core_{k}.pitch", lam, 5.7, 0.7) for k in range(1, 5)]
    modes.append(Eigenmode("bend_y.1", complex(-0.07, 14.38), 2.29, 0.005))
    assert [g[0] for g in _grouped(modes)] == ["actuator.* (×4)", "bend_y.1"]


def test_report_on_a_vehicle_without_aerodynamics_or_gimbals(tmp_path, capsys):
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
