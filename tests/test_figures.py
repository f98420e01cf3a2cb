"""Figures that can be read (issue 12 part 4): the V-g/V-f diagrams (rocketflex.plots.vg_vf) and the eigenvalue
map (rocketflex.plots.eigenvalue_map), checked from the figure objects, and the files of `flutter --out` and the
message of `sweep --out`, read back.

The V-g/V-f tests use a synthetic sweep with rocketflex labels and known curves (rigid-body real roots at damping
ratio +-1, two slosh pairs at zeta ~ 1e-3, elastic pairs at zeta ~ 1e-2 of which one crosses zero), so that what
is drawn where is known exactly; the CLI tests run on the built-in beam-with-tank (elastic and slosh modes, a few
seconds)."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from matplotlib.figure import Figure

import rocketflex.eom.model as eom_model
from rocketflex import metadata
from rocketflex.analysis.flutter import FlutterSweep
from rocketflex.analysis.stability import StabilitySweep
from rocketflex.cli import main
from rocketflex.plots import eigenvalue_map, mode_style, sweep_title, vg_vf

from problems import shared_build

SPEEDS = np.linspace(1.0, 1500.0, 31)
FLUTTER_AT = 1000.0


def _pair(f_hz, zeta):
    """The conjugate pair of frequency f_hz [Hz] (array over the speeds) and damping ratio zeta."""
    wn = 2 * np.pi * np.asarray(f_hz) / np.sqrt(1 - np.asarray(zeta) ** 2)
    lam = -zeta * wn + 1j * wn * np.sqrt(1 - zeta ** 2)
    return [lam, np.conj(lam)]


def synthetic_sweep(n_elastic: int = 3) -> FlutterSweep:
    n = len(SPEEDS)
    one = np.ones(n)
    cols, labels = [], []
    for lab, value in (("rigid.pitch", 0.6), ("rigid.roll", -0.05), ("rigid.axial", -0.2)):   # real roots
        cols.append(value * one)
        labels.append(lab)
    cols += _pair(0.8 * one, 1e-3 * one) + _pair(0.95 * one, 2e-3 * one)
    labels += ["slosh.core_lox.1.y"] * 2 + ["slosh.core_fuel.1.y"] * 2
    for k in range(n_elastic):
        zeta = 0.01 - 0.01 * SPEEDS / FLUTTER_AT if k == 0 else (0.005 + 0.001 * k) * one  # bend_y.1 flutters
        cols += _pair((2.0 + 1.5 * k) * one, zeta)
        labels += [f"bend_y.{k + 1}"] * 2
    cols += [-25.0 + 0 * one]                                                        # an actuator root
    labels.append("actuator.core_1.pitch")
    E = np.column_stack(cols)
    m = E.shape[1]
    return FlutterSweep(SPEEDS, E, np.zeros((n, m, m), dtype=complex), np.ones((n, m)), tuple(labels),
                        tuple(f"x{i}" for i in range(m)), m // 2, model=None)


BOUNDS = [{"label": "bend_y.1", "kind": "flutter", "speed": FLUTTER_AT, "frequency_hz": 2.0,
           "unstable_from_start": False, "unstable_throughout": False, "unstable_side": "above"},
          {"label": "rigid.roll", "kind": "rigid-instability", "speed": 112.5, "frequency_hz": 0.0,
           "unstable_from_start": False, "unstable_throughout": False, "unstable_side": "above"},
          {"label": "rigid.pitch", "kind": "rigid-instability", "speed": 1.0, "frequency_hz": 0.0,
           "unstable_from_start": True, "unstable_throughout": True}]


def stability_sweep(fs) -> StabilitySweep:
    op = SimpleNamespace(conditions={"altitude": 11085.3, "airspeed": 499.5, "mach": 1.693,
                                     "dynamic_pressure": 44925.6})
    meta = {"vehicle": {"name": "test-vehicle"}, "variant": "rigid-elastic-slosh", "parameter_unit": "m/s"}
    return StabilitySweep("speed", SPEEDS, 63.5, "altitude, mass, ...", fs, False, None, op, meta)


def _mode_lines(fig):
    return [ln for ax in fig.axes for ln in ax.lines if not ln.get_label().startswith("_")]


def _texts(fig, gid):
    return [t.get_text() for t in fig.texts + [t for ax in fig.axes for t in ax.texts] if t.get_gid() == gid]


def test_rigid_roots_are_left_out_with_a_note_and_do_not_flatten_the_flex_curves():
    fig = vg_vf(stability_sweep(synthetic_sweep()), boundaries=BOUNDS)
    labels = {ln.get_label() for ln in _mode_lines(fig)}
    assert labels == {"slosh.core_lox.1.y", "slosh.core_fuel.1.y", "bend_y.1", "bend_y.2", "bend_y.3"}
    titles = [ax.get_title() for ax in fig.axes]
    assert titles[:2] == ["slosh roots (2 lines)", "elastic roots (3 lines)"]
    # damping axes zoomed on their own roots: the slosh ones (zeta <= 2e-3) span well under the +-1 of a real root
    ax_slosh, ax_elastic = fig.axes[0], fig.axes[1]
    assert np.ptp(ax_slosh.get_ylim()) < 0.01 and np.ptp(ax_elastic.get_ylim()) < 0.05
    assert all(ln.get_label().startswith("slosh") for ln in ax_slosh.lines if ln.get_label()[0] != "_")
    note = " ".join(_texts(fig, "note"))
    assert "not drawn: 4 rigid-body, actuator and controller roots" in note
    assert "rigid-instability onset rigid.roll at 112.5" in note          # the rigid boundary, named in the note
    assert "unstable from the first point (not boundaries): rigid.pitch" in note


def test_rigid_panel_draws_them_in_a_column_of_their_own():
    fig = vg_vf(synthetic_sweep(), boundaries=BOUNDS, rigid="panel")
    ax_rigid = fig.axes[0]
    assert ax_rigid.get_title() == "rigid-body, actuator and controller roots (4 lines)"
    rigid_lines = {ln.get_label() for ln in ax_rigid.lines if ln.get_label()[0] != "_"}
    assert rigid_lines == {"rigid.pitch", "rigid.roll", "rigid.axial", "actuator.core_1.pitch"}
    for ax in fig.axes[1:3] + fig.axes[4:]:         # 2 x 3 panels, row-major: column 0 is the rigid one
        assert not any(ln.get_label().startswith(("rigid.", "actuator.")) for ln in ax.lines)
    assert any(t.startswith("rigid-instability onset: rigid.roll") for t in
               [t.get_text() for t in ax_rigid.texts if t.get_gid() == "boundary-label"])


def test_every_mode_line_has_its_own_colour_and_line_style():
    fig = vg_vf(synthetic_sweep(n_elastic=40), boundaries=[], rigid="with")
    lines = [ln for ln in _mode_lines(fig) if ln.axes is fig.axes[0]]       # the damping panel
    assert len(lines) == 3 + 2 + 40 + 1
    pairs = [(ln.get_color(), ln.get_linestyle()) for ln in lines]
    assert len(set(pairs)) == len(pairs)
    styles = [mode_style(i) for i in range(76)]
    assert len(set(styles)) == 76                                  # 19 colours x 4 styles, coprime (plots.py)


def test_legends_fit_inside_the_figure_and_list_each_mode_once():
    fig = vg_vf(synthetic_sweep(n_elastic=20), boundaries=BOUNDS)
    fig.canvas.draw()
    box = fig.bbox
    legends = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None]
    assert len(legends) == 2                                       # one per column (slosh, elastic)
    n_entries = [len(leg.get_texts()) for leg in legends]
    assert n_entries == [2, 20]
    for leg in legends:
        ext = leg.get_window_extent()
        assert box.x0 <= ext.x0 and ext.x1 <= box.x1 and box.y0 <= ext.y0 and ext.y1 <= box.y1
        assert len({t.get_text() for t in leg.get_texts()}) == len(leg.get_texts())


def test_title_says_what_the_sweep_holds():
    sw = stability_sweep(synthetic_sweep())
    fig = vg_vf(sw, boundaries=BOUNDS)
    title = fig._suptitle.get_text()
    assert title == sweep_title(sw)
    for words in ("test-vehicle", "rigid-elastic-slosh", "open loop", "speed swept from 1 to 1500 m/s",
                  "t = 63.5 s", "altitude 11.09 km", "nominal V 500 m/s", "nominal q 44.9 kPa", "Mach 1.69"):
        assert words in title, words
    vacuum = StabilitySweep("speed", SPEEDS, 0.0, "altitude, ...; no atmosphere: the roots do not depend on the "
                            "speed", sw.flutter, False, None, sw.op, sw.metadata)
    assert sweep_title(vacuum).endswith("; no atmosphere: the roots do not depend on the speed")
    time_sweep = StabilitySweep("time", SPEEDS, 63.5, "nothing", sw.flutter, True, None, sw.op, sw.metadata)
    assert "re-trimmed" in sweep_title(time_sweep) and "closed loop" in sweep_title(time_sweep)


def test_boundaries_are_marked_with_their_kind_and_mode():
    fig = vg_vf(synthetic_sweep(), boundaries=BOUNDS)
    labels = _texts(fig, "boundary-label")
    assert labels == ["flutter onset: bend_y.1\n1000"]
    ax_elastic = fig.axes[1]
    assert [t.get_text() for t in ax_elastic.texts if t.get_gid() == "boundary-label"] == labels
    markers = [ln for ax in fig.axes for ln in ax.lines if ln.get_gid() == "boundary"]
    assert sorted(float(ln.get_xdata()[0]) for ln in markers) == [FLUTTER_AT, FLUTTER_AT]  # V-g and V-f


def test_given_axes_still_get_every_selected_line():
    fs = synthetic_sweep()
    fig = Figure()
    ax_g, ax_f = fig.subplots(2, 1)
    cols = [j for j, lab in enumerate(fs.labels) if lab.startswith("bend_y")]
    assert vg_vf(fs, ax_g, ax_f, columns=cols, boundaries=[]) is fig
    assert {ln.get_label() for ln in ax_g.lines if ln.get_label()[0] != "_"} == {"bend_y.1", "bend_y.2", "bend_y.3"}
    with pytest.raises(ValueError, match="rigid"):
        vg_vf(fs, rigid="no")


def _roots():
    lam = {"lift-off (0 s)": [0.3, -0.2, -1e-3 + 2j * np.pi * 0.8, -1e-3 - 2j * np.pi * 0.8,
                              -0.1 + 2j * np.pi * 2.5, -0.1 - 2j * np.pi * 2.5, -0.1 + 2j * np.pi * 2.5001],
           "max q (60 s)": [0.6, -0.6, -2e-3 + 2j * np.pi * 0.9, -2e-3 - 2j * np.pi * 0.9,
                            -0.12 + 2j * np.pi * 2.4, -0.12 - 2j * np.pi * 2.4, -0.12 + 2j * np.pi * 2.4001]}
    labs = ["rigid.pitch", "rigid.yaw", "slosh.core_lox.1.y", "slosh.core_lox.1.y", "bend_y.1", "bend_y.1",
            "bend_z.1"]
    return lam, {k: labs for k in lam}


def test_eigenvalue_map_has_one_labelled_panel_per_group():
    roots, labels = _roots()
    fig = eigenvalue_map(roots, labels=labels, annotate="max q (60 s)")
    axes = [ax for ax in fig.axes if ax.get_visible()]
    assert [ax.get_title().split(" (")[0] for ax in axes] == ["rigid-body roots", "slosh roots", "elastic roots"]
    rigid, slosh, elastic = axes
    # the rigid roots only in the rigid panel (the complex plane), at their real parts
    x_rigid = np.concatenate([c.get_offsets()[:, 0] for c in rigid.collections])
    assert sorted(x_rigid) == [-0.6, -0.2, 0.3, 0.6]
    assert "Re" in rigid.get_xlabel() and "damping ratio" in slosh.get_xlabel()
    # slosh and elastic panels: frequency [Hz] against damping ratio, the upper root of each pair only
    pts = np.asarray(np.concatenate([c.get_offsets() for c in slosh.collections]))
    assert list(pts[:, 1]) == pytest.approx([0.8, 0.9], rel=1e-9)
    wn = np.abs(-2e-3 + 2j * np.pi * 0.9)
    assert pts[1, 0] == pytest.approx(2e-3 / wn, rel=1e-9)
    assert len(np.concatenate([c.get_offsets() for c in elastic.collections])) == 4
    # labels of the max-q roots, the two coincident bending planes in one annotation
    texts = sorted(t.get_text() for ax in axes for t in ax.texts if t.get_gid() == "root-label")
    assert texts == ["bend_y.1, bend_z.1", "rigid.pitch", "rigid.yaw", "slosh.core_lox.1.y"]
    with pytest.raises(ValueError, match="labels"):
        eigenvalue_map(roots, labels={k: v[:2] for k, v in labels.items()})


# ------------------------------------------------------------------------------------------------------ CLI
@pytest.fixture(scope="module")
def flutter_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("flutter")
    with pytest.MonkeyPatch.context() as mp:          # default builds shared (tests/conftest.py: shared_models)
        mp.setattr(eom_model, "build_model", shared_build)
        return out, main(["flutter", "beam-with-tank", "--points", "6", "--out", str(out / "run"), "--json"])


def test_flutter_out_writes_csv_json_and_figures(flutter_out, capsys):
    out, rc = flutter_out
    assert rc == 0
    run = out / "run"
    assert sorted(p.name for p in run.iterdir() if not p.name.startswith(".")) == sorted(
        ["flutter.csv", "flutter.csv.json", "flutter.json", "vg_vf.png", "vg_vf_rigid.png"])
    assert not (run / "INCOMPLETE").exists()
    table = pd.read_csv(run / "flutter.csv")
    meta = metadata.read(run / "flutter.csv")
    assert meta["format"] == "flutter" and meta["format_version"] == metadata.FORMAT_VERSIONS["flutter"] == 1
    assert meta["vehicle"]["name"] == "beam-with-tank" and meta["parameter"] == "speed"
    unit = dict(zip(meta["columns"]["names"], meta["columns"]["units"], strict=True))
    assert list(unit) == list(table.columns)
    assert unit["speed"] == "m/s" and unit["dynamic_pressure"] == "Pa" and unit["frequency_hz"] == "Hz"
    rho = meta["density_kg_m3"]
    assert table["dynamic_pressure"].to_numpy() == pytest.approx(0.5 * rho * table["speed"].to_numpy() ** 2)
    assert table["speed"].min() == 1.0 and table["speed"].nunique() == 6
    doc = json.loads((run / "flutter.json").read_text())
    assert doc["metadata"]["format"] == "flutter" and set(doc) >= {"time", "boundaries", "requirements", "written"}
    assert doc["written"] == {"folder": str(run), "files": ["flutter.csv", "flutter.csv.json", "flutter.json",
                                                            "vg_vf.png", "vg_vf_rigid.png"]}
    for png in ("vg_vf.png", "vg_vf_rigid.png"):
        assert (run / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and (run / png).stat().st_size > 10_000


def test_flutter_json_keeps_its_keys_and_adds_written(tmp_path, capsys, shared_models):
    assert main(["flutter", "beam-with-tank", "--points", "3", "--json"]) == 0
    plain = json.loads(capsys.readouterr().out)
    assert set(plain) == {"time", "boundaries", "requirements"}          # no --out: the contract, unchanged
    assert main(["flutter", "beam-with-tank", "--points", "3", "--out", str(tmp_path / "f")]) == 0
    text = capsys.readouterr().out
    assert f"wrote {tmp_path / 'f'}: flutter.csv, flutter.csv.json, flutter.json, vg_vf.png, vg_vf_rigid.png" in text


def test_sweep_out_says_what_it_wrote(tmp_path, capsys, shared_models):
    args = ["sweep", "beam-with-tank", "--param", "stiffness_scale", "--range", "0.5", "1.5", "--points", "3"]
    assert main([*args, "--out", str(tmp_path / "s")]) == 0
    text = capsys.readouterr().out
    assert (f"wrote {tmp_path / 's'}: sweep.csv, sweep.csv.json, sweep.json, vg_vf.png, boundaries.json"
            in text)
    assert main([*args, "--out", str(tmp_path / "j"), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["written"] == {"folder": str(tmp_path / "j"), "files": ["sweep.csv", "sweep.csv.json", "sweep.json",
                                                                       "vg_vf.png", "boundaries.json"]}
    assert set(doc) >= {"time", "parameter", "holds", "closed_loop", "values", "modes", "boundaries"}
    assert json.loads((tmp_path / "j" / "sweep.json").read_text())["written"] == doc["written"]


def test_dispersion_histograms_are_in_the_envelopes_units(tmp_path, monkeypatch):
    """The histograms of the per-flight maxima label each axis as the envelope figures do (the bending moment in
    kN m, not the column name in N m) and draw the median and 99.73 % lines at the scaled values."""
    import matplotlib.pyplot as plt

    from rocketflex.analysis.flights import METRICS, envelope, histograms

    rng = np.random.default_rng(1)
    table = pd.DataFrame({k: rng.uniform(1.0, 2.0, 20) * (5e5 if k == "max_bending_moment_nm" else 1.0)
                          for k in METRICS} | {"status": ["ok"] * 20, "sample": np.arange(20)})
    env = envelope(table)
    kept = []
    monkeypatch.setattr(plt, "close", lambda fig=None: kept.append(fig))
    histograms(table, env, tmp_path / "h.png")
    ax = kept[0].axes[list(METRICS).index("max_bending_moment_nm")]
    assert "[kN m]" in ax.get_xlabel() and "max_bending_moment_nm" not in ax.get_xlabel()
    median = next(line for line in ax.get_lines() if line.get_label().startswith("median"))
    assert median.get_xdata()[0] == pytest.approx(1e-3 * env["max_bending_moment_nm"]["median"], rel=1e-12)
