"""One flutter-boundary routine everywhere (issue 10): `rocketflex flutter`, the `flutter_boundary` study, the report's
flutter section and the Monte Carlo's ``flutter_speed_mps`` all take their boundaries from
``StabilitySweep.boundaries`` (the bracketing root finder of ``FlutterSweep.boundaries``), so on the same vehicle,
time and speed range they give the same boundary speeds, whatever grid brackets them.

Tolerance: ``brentq`` stops within ``xtol + rtol |V|`` of a zero of the margin function, ``xtol = rtol max(|a|,
|b|)`` and ``rtol = 1e-12`` (``FlutterSweep.boundaries``); the bracket ends are at most the top of the range
``v_max``, so two locations of the same zero from different brackets differ by at most
``2e-12 (v_max + V)`` (the margin function is the same at a given speed: the same model, solved anew). Measured:
4e-14 to 8e-14 relative. Before, the study and the report interpolated the damping ratio linearly on their grid
and the Monte Carlo the least elastic damping ratio on its own: 57 and 67 m/s (10 %) below the command's
bend flutter speeds (study, 12 points), 5.5 m/s (0.85 %) below it (Monte Carlo, 8 points).

Vehicles: the default vehicle with its bending stiffness divided by 100 (open-loop bend flutter near 1.2 times the
speed of max q) and by 10 (closed-loop bend flutter near 1.3 times), the gimbal limit raised to 45 deg so that
these floppy vehicles trim.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

import rocketflex.analysis.flutter as flutter_module
from rocketflex.analysis.dispersion import LIN_OUTPUTS, Dispersion, dispersed_parameters, monte_carlo, prepared
from rocketflex.analysis.linearize import linearize, operating_point
from rocketflex.analysis.stability import sweep
from rocketflex.cli import main
from rocketflex.eom.model import build_model
from rocketflex.errors import VehicleError
from rocketflex.report import _flutter_section, _Report
from rocketflex.vehicle.io import load_vehicle, save_vehicle

ELASTIC = ("bend_", "torsion", "axial", "booster")
RTOL = 1e-12                         # FlutterSweep.boundaries' default rtol (brentq xtol = rtol max(|a|, |b|))


def soft(scale: float):
    """The default vehicle with every bending stiffness times ``scale`` and a 45 deg gimbal limit."""
    v = load_vehicle("default")
    segs = tuple(dataclasses.replace(s, ei_y=s.ei_y * scale, ei_z=s.ei_z * scale) for s in v.segments)
    engines = tuple(dataclasses.replace(e, actuator=dataclasses.replace(e.actuator, angle_limit_deg=45.0))
                    if e.gimballed else e for e in v.engines)
    return dataclasses.replace(v, name=f"default-ei-x{scale:g}", segments=segs, engines=engines)


def cli_onsets(capsys, vehicle, tmp_path, *argv) -> list[dict]:
    """`rocketflex flutter --json` on ``vehicle`` (written to a file): its elastic boundaries, not the modes unstable
    from the start, by speed."""
    path = tmp_path / "vehicle.toml"
    save_vehicle(vehicle, path)
    capsys.readouterr()
    assert main(["flutter", str(path), "--json", *argv]) == 0
    out = json.loads(capsys.readouterr().out)
    return sorted((b for b in out["boundaries"] if b["label"].startswith(ELASTIC) and not b["unstable_from_start"]),
                  key=lambda b: b["speed_mps"])


def tolerance(v_max: float, speed: float) -> float:
    return 2 * RTOL * (v_max + speed)


@pytest.mark.slow
def test_study_and_report_boundaries_equal_the_command(capsys, tmp_path, shared_models):
    """EI / 100, open loop (`rigid-elastic`, the study's variant), max q, 1 m/s to 3 times the nominal speed: the
    study's speed-sweep elastic boundaries (12 points, quick) and the report's elastic flutter speed (the lowest
    of them) and table are the command's (40 points), to the root finder's tolerance."""
    vehicle = soft(0.01)
    r = _Report(tmp_path)
    _flutter_section(r, vehicle, quick=True)
    s = json.loads((tmp_path / "flutter_boundary" / "summary.json").read_text())
    t, v_max = s["time_of_max_q"], 3.0 * s["nominal_speed_mps"]
    study = [b for b in s["speed_sweep"]["elastic_boundaries"] if b["unstable_side"] == "above"]
    cli = cli_onsets(capsys, vehicle, tmp_path, "--variant", "rigid-elastic", "--time", str(t),
                     "--max-speed", str(v_max))
    print("\nstudy:  ", [(b["label"], b["kind"], b["value"]) for b in study],
          "\ncommand:", [(b["label"], b["kind"], b["speed_mps"]) for b in cli])
    assert len(study) == len(cli) == 2                   # bend flutter in each plane (the wind breaks the symmetry)
    for a, b in zip(study, cli, strict=True):
        print(f"  {a['value']:.13f} - {b['speed_mps']:.13f} = {a['value'] - b['speed_mps']:+.2e} m/s "
              f"(tolerance {tolerance(v_max, b['speed_mps']):.1e})")
        assert a["kind"] == b["kind"] == "flutter" and a["label"].startswith("bend_")
        assert abs(a["value"] - b["speed_mps"]) <= tolerance(v_max, b["speed_mps"])
        assert a["frequency_hz"] == pytest.approx(b["frequency_hz"], rel=1e-6)
    flutter = r.numbers["flutter_boundary"]["elastic_flutter_speed_mps"]
    assert abs(flutter - cli[0]["speed_mps"]) <= tolerance(v_max, cli[0]["speed_mps"])
    (rows,) = [blk[2] for blk in r.blocks if blk[0] == "table" and blk[1][0] == "sweep"]
    assert [row[3] for row in rows if row[0] == "speed" and row[5] == "above"] == \
        [format(b["speed_mps"], ".4g") for b in cli]


@pytest.mark.slow
def test_monte_carlo_flutter_speed_equals_the_command(capsys, tmp_path, shared_models):
    """EI / 10, closed loop (the shipped attitude hold, `rigid-elastic-slosh`), max q: the Monte Carlo's
    flutter_speed_mps of an undispersed sample (8 air speeds from the nominal to 3 times it) is the command's lowest
    elastic onset above the nominal air speed (`flutter --closed-loop`, 40 points from 1 m/s to the same top), to the
    root finder's tolerance."""
    vehicle = soft(0.1)
    mc = monte_carlo(vehicle, 1, seed=0, dispersion=Dispersion.none(), flutter_speeds=8, flutter_max_factor=3.0)
    row = mc.table.iloc[0]
    pr = prepared(mc.setup)
    v_nom = operating_point(pr.model, pr.time).conditions["airspeed"]
    v_max = 3.0 * v_nom
    cli = [b for b in cli_onsets(capsys, vehicle, tmp_path, "--closed-loop", "--time", str(row["time_s"]),
                                 "--max-speed", str(v_max)) if b["speed_mps"] > v_nom]
    print(f"\nMonte Carlo {row['flutter_speed_mps']:.13f} m/s; command:",
          [(b["label"], b["kind"], b["speed_mps"]) for b in cli])
    assert cli and cli[0]["kind"] == "flutter" and cli[0]["label"].startswith("bend_")
    print(f"  difference {row['flutter_speed_mps'] - cli[0]['speed_mps']:+.2e} m/s "
          f"(tolerance {tolerance(v_max, cli[0]['speed_mps']):.1e})")
    assert abs(row["flutter_speed_mps"] - cli[0]["speed_mps"]) <= tolerance(v_max, cli[0]["speed_mps"])


def test_selected_modes_are_the_full_list_filtered_and_cost_less(monkeypatch):
    """Beal's follower-thrust beam (tests/test_sweep_boundaries.py) swept in stiffness_scale, both bending planes:
    ``boundaries(labels=("bend_z.",))`` is the full list's bend_z entries (one flutter boundary, besides the mode
    unstable from the first point), and the root
    finder solves fewer points for it (the bend_y crossing is not located)."""
    from test_sweep_boundaries import follower_beam

    model = build_model(follower_beam(100.0), "rigid-elastic")
    sw = sweep(model, "stiffness_scale", np.linspace(0.5, 1.5, 11), time=0.0)
    calls = []
    solve = flutter_module._solve_point
    monkeypatch.setattr(flutter_module, "_solve_point", lambda *a: calls.append(a[-1]) or solve(*a))
    full = sw.boundaries()
    n_full = len(calls)
    calls.clear()
    selected = sw.boundaries(labels=("bend_z.",))
    print(f"\n{n_full} root-finder solves for all modes, {len(calls)} for bend_z: {selected}")
    assert selected == [b for b in full if b["label"].startswith("bend_z.")]
    crossings = [b for b in selected if not b["unstable_from_start"]]
    assert len(crossings) == 1 and crossings[0]["kind"] == "flutter"
    assert 0 < len(calls) < n_full


def test_sweep_of_a_dispersed_operating_point():
    """A speed sweep of an operating point at other data (C_N_alpha times 1.3, through the datum cn_scale, as the
    Monte Carlo's aero knob): at the operating point's own speed its state matrix is the exact linear model at that
    point (``linearize``), to 1e-12 of max |A| (measured: 0, the same Function at the same arguments), and differs from
    the nominal one by far more (measured 9e-3 against max |A| 1.6e4); a time sweep of a given point is refused."""
    from test_parallel import MODES, small_vehicle

    model = build_model(small_vehicle(), n_modes=MODES)
    p = dispersed_parameters(model, model.parameters_at(5.0), {"aero_cn_scale": 1.3})
    op = operating_point(model, 5.0, p=p)
    nominal = operating_point(model, 5.0)
    v = op.conditions["airspeed"]
    sw = sweep(model, "speed", [v, 2 * v], op=op)
    A = linearize(model, op, outputs=LIN_OUTPUTS).A
    err = np.max(np.abs(sw.flutter.model.A(v) - A))
    print(f"\nmax |A_sweep - A_linearize| = {err:.1e} of max |A| = {np.max(np.abs(A)):.1e}")
    assert err <= 1e-12 * np.max(np.abs(A))
    change = np.max(np.abs(linearize(model, nominal, outputs=LIN_OUTPUTS).A - A))
    print(f"max |A_nominal - A| = {change:.1e}")
    assert change > 1e3 * 1e-12 * np.max(np.abs(A))
    with pytest.raises(VehicleError, match="a sweep that holds the condition"):
        sweep(model, "time", [4.0, 5.0], op=op)
