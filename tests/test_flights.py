"""Dispersed nonlinear flights (rocketflex/analysis/flights.py) and dispersed winds
(rocketflex/aero/wind_dispersion.py): reproducibility, the nominal limit, gust scaling, resuming, wind files.

Small problem: tests/problems.py's small vehicle without its side wind, 1 bending mode per plane, a 1.5 s window
ending at the end of its burn (airspeed about 15 m/s, so the alpha gate is set to 0 here).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from rocketflex.aero.wind_dispersion import WindDispersion, read_wind_profile, sample_rng
from rocketflex.analysis.dispersion import Dispersion, fixed
from rocketflex.analysis.flights import (
    FlightDispersion,
    _law,
    _prepared,
    dispersed_flights,
    envelope,
    flight_metrics,
    quantile_confidence,
)
from rocketflex.errors import ArgumentError, VehicleError

from problems import small_vehicle, windless

MODES = {"bend_y": 1, "bend_z": 1, "torsion": 0, "axial": 0}
WINDOW = {"t0": 8.5, "t_final": 10.0, "dt": 0.05, "alpha_gate_mps": 0.0, "n_modes": MODES}


@pytest.fixture(scope="module")
def vehicle():
    return windless(small_vehicle())


@pytest.fixture(scope="module")
def serial(vehicle):
    return dispersed_flights(vehicle, 3, seed=5, **WINDOW)


def test_same_seed_bit_identical_in_process_and_on_two_processes(vehicle, serial):
    from rocketflex.analysis.parallel import executor

    again = dispersed_flights(vehicle, 3, seed=5, **WINDOW)
    with executor(2) as ex:
        two = dispersed_flights(vehicle, 3, seed=5, executor=ex, **WINDOW)
    assert (serial.table["status"] == "ok").all()
    pd.testing.assert_frame_equal(serial.table, again.table, check_exact=True)
    pd.testing.assert_frame_equal(serial.table, two.table, check_exact=True)
    # the samples differ from each other (the test could not pass with a constant row)
    assert serial.table["max_bending_moment_nm"].nunique() == 3


def test_interrupted_run_resumes_to_the_same_results(vehicle, serial, tmp_path):
    part = dispersed_flights(vehicle, 3, seed=5, out=tmp_path, samples=[0, 2], **WINDOW)
    assert len(part.table) == 2 and part.resumed == 0
    assert sorted(p.name for p in (tmp_path / "rows").iterdir()) == ["sample_000000.json", "sample_000002.json"]
    full = dispersed_flights(vehicle, 3, seed=5, out=tmp_path, **WINDOW)
    assert full.resumed == 2
    pd.testing.assert_frame_equal(full.table, serial.table, check_exact=True)
    # another run's rows in the same folder are refused in one line
    with pytest.raises(ArgumentError, match="another run"):
        dispersed_flights(vehicle, 3, seed=6, out=tmp_path, **WINDOW)


def test_dispersions_off_every_sample_is_the_nominal_flight(vehicle):
    from rocketflex.analysis.flights import FlightSetup
    from rocketflex.analysis.simulate import simulate

    r = dispersed_flights(vehicle, 2, seed=3, dispersion=FlightDispersion.none(), **WINDOW)
    setup = FlightSetup(vehicle, n_modes=tuple(sorted(MODES.items())), t0=8.5, t_final=10.0, dt=0.05,
                        alpha_gate_mps=0.0)
    pr = _prepared(setup)
    nom = simulate(pr.model, 10.0, t0=8.5, dt=0.05, feedback=pr.hold, progress=False)
    expect = flight_metrics(nom, pr.model, 0.0)
    for _, row in r.table.iterrows():
        for k, v in expect.items():
            assert row[k] == v, k
    # a failed or lost flight's empty maxima come in the same column order (a table's columns must not depend on
    # whether its first row failed)
    from rocketflex.analysis.flights import _none_row

    assert list(_none_row()) == list(expect)


def _gust_only(amplitude, band):
    lo, hi = band
    h = (hi - lo) / 3.0
    wind = WindDispersion(fixed(amplitude), fixed(h), fixed(0.0), direction_deg=(180.0, 180.0),
                          altitude_band_m=(lo + 0.1 * h, lo + 0.1 * h))
    return FlightDispersion(Dispersion.none(), fixed(1.0), wind)


def test_gust_only_q_alpha_increment_scales_with_the_amplitude(vehicle):
    """Only a head-wind 1-cosine gust dispersed (pitch plane, no baseline alpha: the windless vehicle). The
    increment of max q alpha over the no-wind flight is c1 A + O(A^2): the ratio of the increments at A and 2A is 2
    to first order. The second-order terms relative to the first are of the order of the gust over the airspeed
    (q = rho (V + w)^2 / 2 changes with w to first order; atan(w/V) departs from w/V at third order), so the
    tolerance on ratio/2 - 1 is A_2 / V at the time of the maximum (6.8 % here; measured 0.2 %)."""
    from rocketflex.analysis.flights import FlightSetup

    pr = _prepared(FlightSetup(vehicle, n_modes=tuple(sorted(MODES.items())), t0=8.5, t_final=10.0, dt=0.05,
                               alpha_gate_mps=0.0))
    q = {}
    for a in (0.0, 0.5, 1.0):
        row = dispersed_flights(vehicle, 1, seed=0, dispersion=_gust_only(a, pr.band), **WINDOW).table.iloc[0]
        assert row["status"] == "ok"
        q[a] = row
    d1 = q[0.5]["max_q_alpha_pa_rad"] - q[0.0]["max_q_alpha_pa_rad"]
    d2 = q[1.0]["max_q_alpha_pa_rad"] - q[0.0]["max_q_alpha_pa_rad"]
    assert d1 > 0 and d2 > 0
    airspeed = pr.model.trajectory.at(float(q[1.0]["time_of_max_q_alpha_pa_rad"]))["speed"]
    assert abs(d2 / d1 / 2.0 - 1.0) < 1.0 / airspeed


def test_wind_increment_of_the_law_is_the_wind_model(vehicle):
    """The law's wind_gust outputs are the sample's WindModel at the altitude output (no flight needed)."""
    import casadi as ca

    from rocketflex.analysis.flights import FlightSetup

    pr = _prepared(FlightSetup(vehicle, n_modes=tuple(sorted(MODES.items())), t0=8.5, t_final=10.0, dt=0.05,
                               alpha_gate_mps=0.0))
    disp = FlightDispersion(wind=WindDispersion(altitude_band_m=(60.0, 80.0)))
    s = disp.draw(7, 4, pr.band)
    law = _law(pr.model, pr.hold, s, disp.wind)
    inc = disp.wind.increment(s)
    y = np.zeros(len(pr.model.output_names))
    for h in (50.0, 70.0, 90.0, 200.0):
        y[pr.model.output_names.index("altitude")] = h
        u = np.array(law(9.0, ca.DM.zeros(3), y)[1]).ravel()
        np.testing.assert_allclose(u[3:], inc.velocity(h), rtol=0, atol=1e-12)
        np.testing.assert_allclose(u[:2], np.radians([s["thrust_misalignment_pitch_deg"],
                                                       s["thrust_misalignment_yaw_deg"]]), rtol=0, atol=1e-15)


def test_sample_rng_depends_only_on_seed_and_index():
    children = np.random.SeedSequence(11).spawn(5)
    for i in (0, 4):
        assert sample_rng(11, i).random() == np.random.default_rng(children[i]).random()


def test_measured_profile_csv_and_one_line_errors(tmp_path):
    good = tmp_path / "w.csv"
    good.write_text("altitude_m,speed_mps,direction_deg\n0,2,90\n1000,10,100\n")
    p = read_wind_profile(good)
    assert p.altitudes == (0.0, 1000.0) and p.speeds == (2.0, 10.0)
    np.testing.assert_allclose(p.model().velocity(0.0), [0.0, 2 * np.cos(np.pi / 2), 2.0], atol=1e-12)
    cases = {"altitude,speed,direction\n0,1,0\n": "header",
             "altitude_m,speed_mps,direction_deg\n": "no data row",
             "altitude_m,speed_mps,direction_deg\n0,x,0\n": "row 2",
             "altitude_m,speed_mps,direction_deg\n0,-1,0\n": "speed_mps",
             "altitude_m,speed_mps,direction_deg\n0,1,0\n0,1,0\n": "strictly increasing"}
    for text, word in cases.items():
        bad = tmp_path / "bad.csv"
        bad.write_text(text)
        with pytest.raises(VehicleError, match=word) as err:
            read_wind_profile(bad)
        assert "\n" not in str(err.value)
    with pytest.raises(VehicleError, match="readable"):
        read_wind_profile(tmp_path / "missing.csv")


def test_quantile_confidence_is_the_binomial_order_statistic_interval():
    from scipy.stats import binom

    for n, p in ((100, 0.5), (3000, 0.9973)):
        r, s = quantile_confidence(n, p, 0.95)
        assert binom.cdf(s - 1, n, p) - binom.cdf(r - 1, n, p) >= 0.95
        # the ranks are the tightest: one step inward drops a tail below 2.5 %
        assert binom.cdf(r, n, p) > 0.025 and binom.cdf(s - 2, n, p) < 0.975
    assert quantile_confidence(100, 0.9973)[1] is None        # too few samples for an upper bound


def test_envelope_counts_exceedances_and_failures():
    rows = [{"sample": i, "status": "ok", **{k: float(i) for k in ("max_alpha_deg", "max_q_alpha_pa_rad",
            "max_bending_moment_nm", "max_slosh_m", "max_gimbal_deg", "max_gimbal_rate_deg_s",
            "max_attitude_error_deg")}} for i in range(10)]
    rows[3] = {"sample": 3, "status": "failed: diverged", **{k: None for k in rows[0] if k.startswith("max")}}
    env = envelope(pd.DataFrame(rows), {"max_alpha_deg": 7.5})
    a = env["max_alpha_deg"]
    assert env["n_failed"] == 1 and a["n"] == 9 and a["max"] == 9.0 and a["max_sample"] == 9
    assert a["exceed_count"] == 3 and a["exceed_probability"] == 0.3      # samples 8, 9 and the failed 3


def test_dispersion_command_writes_and_resumes(vehicle, tmp_path, capsys):
    import json

    from rocketflex.cli import main
    from rocketflex.vehicle.io import save_vehicle

    path = tmp_path / "small.toml"
    save_vehicle(vehicle, path)
    argv = ["dispersion", str(path), "--samples", "2", "--seed", "4", "--quick", "--out", str(tmp_path / "d"),
            "--limit", "max_gimbal_deg=90", "--json"]
    assert main(argv) == 0
    first = json.loads(capsys.readouterr().out)
    assert first["resumed"] == 0 and first["envelope"]["max_gimbal_deg"]["exceed_count"] == 0
    for name in ("flights.csv", "envelope.json", "histograms.png"):
        assert (tmp_path / "d" / name).stat().st_size > 0
    assert main(argv) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["resumed"] == 2 and again["envelope"] == first["envelope"]
    assert main(["dispersion", "--samples", "0"]) == 2
    assert "--samples" in capsys.readouterr().err


def test_a_failed_flight_is_a_row_not_an_error(vehicle, monkeypatch):
    """An integrator error inside a flight (here: simulate raising, as IDAS does on a diverged flight) gives a row
    with a failure status and empty maxima; the run goes on."""
    import rocketflex.analysis.simulate as sim

    def diverged(*args, **kwargs):
        raise RuntimeError("IDAS: the corrector could not converge at t = 9.1 s")

    monkeypatch.setattr(sim, "simulate", diverged)
    r = dispersed_flights(vehicle, 2, seed=5, **WINDOW)
    assert list(r.table["status"]) == ["failed: IDAS: the corrector could not converge at t = 9.1 s"] * 2
    assert r.table["max_q_alpha_pa_rad"].isna().all()
    assert envelope(r.table)["n_failed"] == 2


def test_dask_cluster_gives_the_same_rows(vehicle, serial):
    distributed = pytest.importorskip("distributed")
    from rocketflex.analysis.parallel import executor

    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        with executor(scheduler=cl.scheduler_address) as ex:
            dask = dispersed_flights(vehicle, 3, seed=5, executor=ex, **WINDOW)
    pd.testing.assert_frame_equal(serial.table, dask.table, check_exact=True)


def test_measured_profile_replaces_the_own_profile_in_the_law(vehicle, tmp_path):
    """With one measured profile every sample's wind input is measured(h) - own(h) + shear/gust increment (the
    windless vehicle: own = 0)."""
    import casadi as ca

    from rocketflex.analysis.flights import FlightSetup

    f = tmp_path / "m.csv"
    f.write_text("altitude_m,speed_mps,direction_deg\n0,3,180\n100,8,200\n")
    prof = read_wind_profile(f)
    pr = _prepared(FlightSetup(vehicle, n_modes=tuple(sorted(MODES.items())), t0=8.5, t_final=10.0, dt=0.05,
                               alpha_gate_mps=0.0))
    disp = FlightDispersion(Dispersion.none(), wind=WindDispersion(profiles=(prof,)))
    s = disp.draw(2, 0, pr.band)
    assert s["wind_profile_index"] == 0.0
    law = _law(pr.model, pr.hold, s, disp.wind)
    y = np.zeros(len(pr.model.output_names))
    for h in (20.0, 75.0):
        y[pr.model.output_names.index("altitude")] = h
        u = np.array(law(9.0, ca.DM.zeros(3), y)[1]).ravel()
        np.testing.assert_allclose(u[3:], prof.model().velocity(h) + disp.wind.increment(s).velocity(h), atol=1e-12)


def test_thrust_scale_flies_the_dispersed_vehicle_on_the_nominal_program(vehicle):
    """A 5 % thrust excess: the model of the dispersed vehicle (every engine's vacuum thrust x 1.05) along the
    nominal reference ascent (the same trajectory object: pitch program and initial state), flown by the nominal
    hold; the flight runs to the end of the window."""
    from rocketflex.analysis.dispersion import normal
    from rocketflex.analysis.flights import FlightSetup, _sample_model

    hot = FlightDispersion(Dispersion.none(), normal(1.05, 0.0), WindDispersion.none())
    setup = FlightSetup(vehicle, n_modes=tuple(sorted(MODES.items())), t0=8.5, t_final=10.0, dt=0.05,
                        alpha_gate_mps=0.0)
    pr = _prepared(setup)
    s = hot.draw(0, 0, pr.band)
    model, hold = _sample_model(pr, setup, s)
    assert model.trajectory is pr.model.trajectory and hold is pr.hold
    assert [e.thrust_vac for e in model.vehicle.engines] == [1.05 * e.thrust_vac for e in vehicle.engines]
    r1 = dispersed_flights(vehicle, 1, seed=0, dispersion=hot, **WINDOW).table.iloc[0]
    assert r1["status"] == "ok" and r1["thrust_scale"] == 1.05 and r1["t_end_s"] == pytest.approx(10.0, abs=1e-9)


# ------------------------------------------------------------------------------------------------ issue 15, part 2
def test_actuator_bandwidth_datum_equals_a_model_with_scaled_actuators(vehicle):
    """The datum actuator_bw_scale = b of p against the model rebuilt with every actuator's frequency_hz x b:
    the same linear model at the same operating point (the actuator rows are linear below the limits)."""
    import dataclasses

    from rocketflex.analysis.dispersion import _get, _set
    from rocketflex.analysis.linearize import linearize, operating_point
    from rocketflex.eom.model import build_model

    b = 1.7
    m = build_model(vehicle, "rigid-elastic-slosh", n_modes=MODES)
    fast = dataclasses.replace(vehicle, engines=tuple(
        dataclasses.replace(e, actuator=dataclasses.replace(e.actuator, frequency_hz=b * e.actuator.frequency_hz))
        for e in vehicle.engines))
    mb = build_model(fast, "rigid-elastic-slosh", n_modes=MODES)
    op = operating_point(m, 5.0)
    p = np.array(op.p, dtype=float).ravel()
    _set(m.packer, p, "actuator_bw_scale", _get(m.packer, p, "actuator_bw_scale") * b)
    got = linearize(m, dataclasses.replace(op, p=p))
    want = linearize(mb, operating_point(mb, 5.0))
    nominal = linearize(m, op)
    # the scale is seen: the actuator block of A changes by b^2 on its stiffness term (far above the tolerance)
    assert np.max(np.abs(nominal.A - want.A)) > 0.1 * np.max(np.abs(want.A))
    for g, w in ((got.A, want.A), (got.B, want.B), (got.C, want.C)):
        np.testing.assert_allclose(g, w, rtol=1e-9, atol=1e-9 * np.max(np.abs(w)))


def test_actuator_bandwidth_is_drawn_last_and_reaches_the_flight(vehicle):
    """The new knob is drawn after the wind (every earlier draw of a sample unchanged) and a sample with only it
    dispersed flies a different gimbal history than the nominal."""
    from rocketflex.analysis.dispersion import normal

    base = FlightDispersion(actuator_bandwidth_scale=fixed(1.0)).draw(7, 3, (0.0, 100.0))
    disp = FlightDispersion(actuator_bandwidth_scale=normal(1.0, 0.3)).draw(7, 3, (0.0, 100.0))
    assert {k: v for k, v in disp.items() if k != "actuator_bandwidth_scale"} == \
        {k: v for k, v in base.items() if k != "actuator_bandwidth_scale"}
    assert disp["actuator_bandwidth_scale"] != 1.0
    only = FlightDispersion(Dispersion.none(), fixed(1.0), WindDispersion.none(), fixed(0.5))
    r = dispersed_flights(vehicle, 1, seed=0, dispersion=only, **WINDOW).table.iloc[0]
    n = dispersed_flights(vehicle, 1, seed=0, dispersion=FlightDispersion.none(), **WINDOW).table.iloc[0]
    assert r["status"] == "ok" and r["actuator_bandwidth_scale"] == 0.5
    assert r["max_gimbal_rate_deg_s"] != n["max_gimbal_rate_deg_s"]


def test_history_maxima_are_the_row_maxima_and_resume_keeps_them(vehicle, serial, tmp_path):
    """The decimated history keeps each bin's largest value: its maximum is the row's maximum (bit for bit); the
    histories are saved with the rows and read back by a resumed run."""
    from rocketflex.analysis.flights import HISTORY

    metric = {"alpha_deg": "max_alpha_deg", "q_alpha_pa_rad": "max_q_alpha_pa_rad",
              "bending_moment_nm": "max_bending_moment_nm", "slosh_m": "max_slosh_m", "gimbal_deg": "max_gimbal_deg",
              "gimbal_rate_deg_s": "max_gimbal_rate_deg_s", "attitude_error_deg": "max_attitude_error_deg"}
    assert set(metric) == set(HISTORY)
    assert sorted(serial.histories) == [0, 1, 2]
    for _, row in serial.table.iterrows():
        h = serial.histories[row["sample"]]
        assert len(h["t_s"]) == 31                       # 31 output points, under 300 bins: k = 1
        for name, col in metric.items():
            assert max(v for v in h[name] if v is not None) == row[col], name
    coarse = dispersed_flights(vehicle, 3, seed=5, history_points=4, out=tmp_path, samples=[1], **WINDOW)
    h = coarse.histories[1]
    assert len(h["t_s"]) == 4                            # ceil(31 / 4) = 8 points a bin
    for name, col in metric.items():
        assert max(v for v in h[name] if v is not None) == coarse.table.iloc[0][col], name
    again = dispersed_flights(vehicle, 3, seed=5, history_points=4, out=tmp_path, samples=[1], **WINDOW)
    assert again.resumed == 1 and again.histories == coarse.histories


def test_time_and_station_envelopes_are_order_statistics():
    """Three synthetic histories: the median and the rank-ceil(0.9973 n) order statistic per bin and per station
    (n = 3: the maximum), the flight that sets each station's maximum; a shorter (stopped) history is left out."""
    from rocketflex.analysis.flights import station_envelope, time_envelope

    def h(scale, n=2):
        return {"t_s": [0.0, 1.0][:n], **{k: [scale * 1.0, scale * 2.0][:n] for k in
                                           ("alpha_deg", "q_alpha_pa_rad", "bending_moment_nm", "slosh_m",
                                            "gimbal_deg", "gimbal_rate_deg_s", "attitude_error_deg")},
                "stations": {"station_m": [0.0, 5.0], "max_moment_nm": [scale, 10 - scale],
                             "max_shear_n": [1.0, 1.0], "max_compression_n": [scale, scale]}}

    hist = {0: h(1.0), 1: h(3.0), 2: h(2.0), 3: h(9.0, n=1)}
    hist[1]["alpha_deg"] = [None, 6.0]
    te = time_envelope(hist)
    assert te["n_flights"] == 3 and te["t_s"] == [0.0, 1.0]
    assert te["gimbal_deg"]["median"] == [2.0, 4.0] and te["gimbal_deg"]["p9973"] == [3.0, 6.0]
    assert te["alpha_deg"]["median"] == [1.5, 4.0] and te["alpha_deg"]["max"] == [2.0, 6.0]
    se = station_envelope({k: v for k, v in hist.items() if k != 3})
    assert se["max_moment_nm"]["max"] == [3.0, 9.0] and se["max_moment_nm"]["max_sample"] == [1, 0]
    assert se["max_moment_nm"]["median"] == [2.0, 8.0]


def test_warm_start_continues_the_nominal_flight_and_cold_does_not():
    """Dispersions off, the small vehicle with its side wind: a window started warm (the nominal flight's state at
    t0) flies on as the nominal flight from lift-off does over the window, within the integration tolerance; the
    cold start (trajectory state, no elastic or slosh deflection, actuators at zero) has a start-up transient.

    Bound: the warm restart re-initialises IDAS from the nominal state at t0, which the two runs hold to the
    absolute tolerance atol = 1e-6 (measured 3.6e-6 on the state vector); the angles (alpha, attitude error,
    gimbal) then agree to 10 atol [rad] (measured 2e-7 rad). The cold start differs by its transient: more than
    50 atol on alpha and the attitude error (measured 1.8e-3 and 1.6e-4 rad: margin 3x on the smaller). The
    bending moment is left out: on this small vehicle it is the ringing of a barely excited mode, at the level of
    atol on eta in both runs."""
    from rocketflex.analysis.flights import FlightSetup, _signals
    from rocketflex.analysis.simulate import simulate

    v = small_vehicle()
    none = FlightDispersion.none()
    warm = dispersed_flights(v, 1, seed=0, dispersion=none, warm=True, **WINDOW)
    cold = dispersed_flights(v, 1, seed=0, dispersion=none, **WINDOW)
    assert warm.table.iloc[0]["status"] == "ok" and warm.setup.x0 is not None and cold.setup.x0 is None
    pr = _prepared(FlightSetup(v, n_modes=tuple(sorted(MODES.items())), t0=8.5, t_final=10.0, dt=0.05,
                               alpha_gate_mps=0.0))
    whole = simulate(pr.model, 10.0, t0=0.0, dt=0.05, feedback=pr.hold, progress=False)
    w = whole.times >= 8.5 - 1e-9
    sig = _signals(whole, pr.model, 0.0)
    atol = 1e-6

    def diff(res, name):
        return float(np.max(np.abs(np.radians(np.array(res.histories[0][name], dtype=float)
                                              - np.asarray(sig[name])[w]))))

    for name in ("alpha_deg", "attitude_error_deg", "gimbal_deg"):
        assert diff(warm, name) < 10 * atol, name
    for name in ("alpha_deg", "attitude_error_deg"):
        assert diff(cold, name) > 50 * atol, name


def test_classical_controller_flies_and_differs_from_the_hold(vehicle):
    """controller="classical": the reference classical design (a ClassicalDesign) flies the same sample."""
    from rocketflex.analysis.flights import FlightSetup
    from rocketflex.design.classical import ClassicalDesign

    hold = dispersed_flights(vehicle, 1, seed=2, **WINDOW).table.iloc[0]
    cl = dispersed_flights(vehicle, 1, seed=2, controller="classical", **WINDOW).table.iloc[0]
    pr = _prepared(FlightSetup(vehicle, n_modes=tuple(sorted(MODES.items())), t0=8.5, t_final=10.0, dt=0.05,
                               alpha_gate_mps=0.0, controller="classical"))
    assert isinstance(pr.hold, ClassicalDesign)
    assert cl["status"] == "ok" and cl["stiffness_scale"] == hold["stiffness_scale"]
    # the same sample under another law: the attitude error differs (measured 0.46 against 0.34 deg; asked 1 %, far
    # above the integration tolerance). The gimbal angle peak is the misalignment at the cold start in both.
    assert abs(cl["max_attitude_error_deg"] / hold["max_attitude_error_deg"] - 1.0) > 0.01
    with pytest.raises(VehicleError, match="controller"):
        dispersed_flights(vehicle, 1, controller="pid", **WINDOW)


def test_dispersion_command_writes_the_envelopes_with_sidecars(vehicle, tmp_path, capsys):
    """--controller and --warm reach the run; time and station envelopes are written as CSV with metadata sidecars
    and as figures; --warm without --quick is one error line."""
    import json

    from rocketflex import metadata
    from rocketflex.cli import main
    from rocketflex.vehicle.io import save_vehicle

    path = tmp_path / "small.toml"
    save_vehicle(vehicle, path)
    out = tmp_path / "d"
    argv = ["dispersion", str(path), "--samples", "2", "--seed", "4", "--quick", "--warm", "--controller", "classical",
            "--out", str(out), "--json"]
    assert main(argv) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["controller"] == "classical" and doc["warm"] is True
    te = pd.read_csv(out / "time_envelope.csv")
    se = pd.read_csv(out / "station_envelope.csv")
    assert len(te) > 10 and "q_alpha_pa_rad_p9973" in te and (te["gimbal_deg_p9973"] >= te["gimbal_deg_median"]).all()
    assert len(se) == 26 and (se["max_moment_nm_max"] > 0).any()
    for name in ("flights.csv", "time_envelope.csv", "station_envelope.csv", "envelope.json"):
        meta = metadata.read(out / name)
        assert meta["format"] == "dispersed_flights" and meta["controller"] == "classical", name
    for name in ("time_envelope.png", "station_envelope.png"):
        assert (out / name).stat().st_size > 0
    assert main(["dispersion", str(path), "--samples", "1", "--warm", "--out", str(tmp_path / "e")]) == 2
    assert "--warm" in capsys.readouterr().err


def test_quick_study(tmp_path):
    """studies/dispersed_flights in quick mode (3 cold flights of max q +- 1.5 s, one bending mode per plane): every
    flight ok, its files, the envelopes ordered (median <= 99.73 % <= max) and the gimbal inside its limits."""
    import importlib.util
    import json
    from pathlib import Path

    from rocketflex import load_vehicle

    path = Path(__file__).resolve().parents[1] / "studies" / "dispersed_flights" / "study.py"
    spec = importlib.util.spec_from_file_location("dispersed_flights_study", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    s = mod.run(load_vehicle("default"), tmp_path, quick=True)
    assert json.loads((tmp_path / "summary.json").read_text()) == json.loads(json.dumps(s))
    for name in ("flights.csv", "histograms.png", "time_envelope.png", "station_envelope.png", "time_envelope.csv",
                 "station_envelope.csv"):
        assert (tmp_path / name).stat().st_size > 0, name
    env = s["envelope"]
    assert env["n_flights"] == 3 and env["n_failed"] == 0
    for k in ("max_gimbal_deg", "max_gimbal_rate_deg_s"):
        assert env[k]["exceed_count"] == 0, k
    te = pd.read_csv(tmp_path / "time_envelope.csv")
    for name in ("q_alpha_pa_rad", "gimbal_deg", "attitude_error_deg"):
        med, top, mx = (te[f"{name}_{x}"].to_numpy() for x in ("median", "p9973", "max"))
        assert (med <= top).all() and (top <= mx).all(), name
    m = s["max_moment_along_body_nm"]
    assert 0 < m["median"] <= m["p9973"] <= m["max"]


def test_settle_flies_before_the_window_and_counts_from_t0():
    """settle = 0.5 s, warm, dispersions off: the flight starts at t0 - 0.5 s from the nominal state there, its
    history and maxima count from t0 on (first bin at t0), and over the window it is the nominal flight to 10 atol
    on the angles (the bound of the warm-start test above); with settle larger than t0 the setup is refused."""
    from rocketflex.analysis.flights import FlightSetup, _signals
    from rocketflex.analysis.simulate import simulate

    v = small_vehicle()
    r = dispersed_flights(v, 1, seed=0, dispersion=FlightDispersion.none(), warm=True, settle=0.5, **WINDOW)
    row, h = r.table.iloc[0], r.histories[0]
    assert row["status"] == "ok" and h["t_s"][0] == pytest.approx(8.5, abs=1e-9) and len(h["t_s"]) == 31
    assert row["time_of_max_attitude_error_deg"] >= 8.5 - 1e-9
    pr = _prepared(FlightSetup(v, n_modes=tuple(sorted(MODES.items())), t0=8.5, t_final=10.0, dt=0.05,
                               alpha_gate_mps=0.0))
    whole = simulate(pr.model, 10.0, t0=0.0, dt=0.05, feedback=pr.hold, progress=False)
    sig = _signals(whole, pr.model, 0.0)
    w = whole.times >= 8.5 - 1e-9
    for name in ("alpha_deg", "attitude_error_deg", "gimbal_deg"):
        got = np.radians(np.array(h[name], dtype=float))
        assert np.max(np.abs(got - np.radians(np.asarray(sig[name])[w]))) < 10 * 1e-6, name
    with pytest.raises(VehicleError, match="settle"):
        dispersed_flights(v, 1, seed=0, settle=9.0, **WINDOW)
