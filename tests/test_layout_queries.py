"""Selection by record fields (``rocketflex.eom.layout.pick``, ``Signals.pick``, ``slosh_damping_parameters``): the
queries the analyses use instead of parsing names (docs/architecture.md, "Signal layout"), on a layout with a
tank whose name holds a dot and a field that is a prefix of another (``slosh`` / ``slosh_dot``)."""

from __future__ import annotations

import numpy as np

from rocketflex.analysis.simulate import SimulationResult
from rocketflex.eom import layout as lay

LAYOUT = lay.Layout(modes=("bend_y.1", "bend_z.1"), slosh=("core.lox.1", "core.lox.2"), gimbals=("core_1",))


def _outputs():
    names = [lay.disp_name(a, k) for a in ("y", "z") for k in range(3)]
    names += [lay.load_name(c, k) for c in ("My", "Mz") for k in range(3)]
    names += [lay.slosh_name(s, d) for s in LAYOUT.slosh for d in lay.LATERAL]
    names += [lay.slosh_elastic_name(s, d) for s in LAYOUT.slosh for d in lay.LATERAL]
    names += ["quat_norm_error", "airspeed", "alpha_total", "dynamic_pressure"]
    units = ["m"] * len(names)
    return names, units


def test_pick_selects_by_quantity_and_axis():
    names, units = _outputs()
    recs = [lay.output_record(n, u) for n, u in zip(names, units, strict=True)]
    assert [names[i] for i in lay.pick(recs, quantity="disp", axis="y")] == [lay.disp_name("y", k) for k in range(3)]
    assert [names[i] for i in lay.pick(recs, quantity="load.Mz")] == [lay.load_name("Mz", k) for k in range(3)]
    assert [names[i] for i in lay.pick(recs, quantity="slosh", axis="z")] == [
        lay.slosh_name(s, "z") for s in LAYOUT.slosh]          # not the slosh_elastic outputs
    states = LAYOUT.states
    assert [states.names[i] for i in states.pick(quantity="slosh", axis="y")] == [
        lay.slosh_name(s, "y") for s in LAYOUT.slosh]          # coordinates only, not the slosh_dot speeds
    assert states.pick(kind=lay.SPEED) == list(range(len(LAYOUT.coords), len(states)))
    assert lay.pick(recs, quantity="nothing") == []


def test_slosh_damping_parameters():
    packed = ["K", "bend_y.1.zeta", *(lay.slosh_parameter_name(s, f) for s in LAYOUT.slosh for f in ("m", "zeta")),
              "slosh.zeta"]
    assert lay.slosh_damping_parameters(packed) == [lay.slosh_parameter_name(s, "zeta") for s in LAYOUT.slosh]


def test_simulation_summary_and_signals_select_by_record():
    names, units = _outputs()
    n = 4
    rng = np.random.default_rng(3)
    y = rng.normal(size=(n, len(names)))
    col = {nm: i for i, nm in enumerate(names)}
    y[:, col["airspeed"]] = 100.0
    y[:, col[lay.slosh_elastic_name("core.lox.1", "y")]] = 50.0     # larger than every slosh displacement
    states = LAYOUT.states
    res = SimulationResult(np.arange(n, dtype=float), rng.normal(size=(n, len(states))), np.zeros((n, 0)),
                           np.zeros((n, 0)), y, states.names, (), (), tuple(names), tuple(units))
    s = res.summary()
    sy = [col[lay.slosh_name(m, "y")] for m in LAYOUT.slosh]
    sz = [col[lay.slosh_name(m, "z")] for m in LAYOUT.slosh]
    assert s["max_slosh_displacement_m"] == float(np.max(np.hypot(y[:, sy], y[:, sz])))
    dy = [col[lay.disp_name("y", k)] for k in range(3)]
    dz = [col[lay.disp_name("z", k)] for k in range(3)]
    assert s["max_bending_deflection_m"] == float(np.max(np.hypot(y[:, dy], y[:, dz])))
    assert s["max_quat_norm_error"] == float(np.max(np.abs(y[:, col["quat_norm_error"]])))
    eta = res.signals("eta")
    assert sorted(eta) == sorted(lay.eta_name(m) for m in LAYOUT.modes)   # a whole field: no eta_dot
    assert sorted(res.signals("slosh.")) == sorted(
        [lay.slosh_name(m, d) for m in LAYOUT.slosh for d in lay.LATERAL])
