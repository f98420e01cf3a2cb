"""Examples double as tests: each script in ``examples/`` is imported, run on a light model, and its numbers are
checked against rocketflex's own results (``docs/python-control.md``).

``examples/python_control_attitude_loop.py`` (default vehicle at max q; rigid-elastic-slosh with the first pitch
bending mode, all slosh tanks and one modal slice, as the example's ``--light``):

- the attitude hold closed by ``control.interconnect`` on signal names has the eigenvalues of rocketflex's closed
  loop (``rf.classical_design(model)`` with its defaults is the shipped hold: same gains, rigid rates, no filter, no
  delay; ``docs/control-design.md``), to the first-order eigenvalue bound n eps ||A||_F kappa_i (kappa_i =
  1/|y_i^H x_i|, unit left/right eigenvectors; Golub & Van Loan, *Matrix Computations*, 4th ed., sec. 7.2.2);
- its gust step response is the matrix-exponential closed form of rocketflex's closed loop;
- the loops are rocketflex's loops: L(jw) of the full and of the residualised rigid loop equal ``Margins.L`` and
  ``Margins.L_rigid`` on rocketflex's grid;
- the margins from ``control.frd`` + ``stability_margins`` equal ``rf.loop_margins``' within a tolerance derived from
  the frequency grid (below), for the rigid margins and the phase-stabilised modes' phase margins, and the full
  loop's python-control margins differ from them (by definition, ``docs/margins.md``);
- ``stability_margins`` on the state space itself (python-control 0.10 converts to a transfer function) gives
  margins that the loop's own frequency response contradicts (the workaround the docs state);
- the LQR gain by signal names equals ``rf.lqr_design``'s.

Tolerance of the frd margins. ``stability_margins`` of an FRD fits an interpolating cubic spline S through the
samples (scipy ``splprep``, s = 0) in Re L and Im L and finds the crossings on S. On an interval of width h the
spline error is at most C h^4 max|f''''| (Hall & Meyer, J. Approx. Theory 16, 1976: C = 5/384 for the complete
cubic spline on any mesh); we take C = 1/24 (3.2x that, for the not-a-knot ends and the locally varying mesh) and
sqrt(2) for Re and Im together, per interval, the largest over the 8 intervals on each side of the crossing (the
spline's dependence on farther data decays by 2 - sqrt(3) per knot), plus the measured rounding of the samples.
L'''' is exact: in modal form L = sum r_i/(jw - l_i) + d, d^k L/dw^k = k! (-j)^k sum r_i (jw - l_i)^-(k+1). The
bound eps is checked against the actual spline error near each crossing. To first order a gain crossing moves by
dw = eps/|d|L|/dw| and its phase by eps/|L| + |d phi/dw| dw; a -180 deg crossing moves by eps/|d Im L/dw| and its
|L| by eps + |d|L|/dw| dw; the tolerance is twice that (the second-order terms are below eps^2 relative).
"""

from __future__ import annotations

import contextlib
import importlib.util
import io
import json
import sys
from math import factorial
from pathlib import Path

import control
import numpy as np
import pytest
import scipy.linalg
from scipy.optimize import linear_sum_assignment

import rocketflex as rf

ROOT = Path(__file__).resolve().parents[1]
EPS = np.finfo(float).eps


def load_example(name: str):
    """Import ``examples/<name>.py`` as a module (the folder is not a package)."""
    spec = importlib.util.spec_from_file_location(f"example_{name}", ROOT / "examples" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def attitude_loop(tmp_path_factory):
    ex = load_example("python_control_attitude_loop")
    model, t = ex.build(light=True)
    cwd, printed = tmp_path_factory.mktemp("cwd"), io.StringIO()
    with contextlib.chdir(cwd), contextlib.redirect_stdout(printed):
        numbers = ex.main(model=model)
    numbers["_run"] = {"cwd": cwd, "printed": printed.getvalue()}
    lm = rf.linearize(model, t)
    gains = rf.attitude_hold(model)
    plant = ex.pitch_plant(lm.to_statespace())
    hold = ex.attitude_hold_controller(gains, t, "pitch", "z")
    loops = {"full": ex.loop_at_actuator(plant, hold),
             "rigid": ex.loop_at_actuator(ex.rigid_plant(plant, rf.eigenmodes(lm)), hold)}
    return ex, model, lm, gains, numbers, plant, loops, rf.loop_margins(lm, gains)


def test_example_runs_headless_and_writes_only_when_asked(attitude_loop, tmp_path):
    ex, _, _, _, numbers, *_ = attitude_loop
    assert list(numbers["_run"]["cwd"].iterdir()) == []         # main() without an output folder wrote nothing
    assert "rf.loop_margins, rigid" in numbers["_run"]["printed"]
    ex.write({k: v for k, v in numbers.items() if k != "_run"}, tmp_path / "out")    # what main(out=...) calls
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["loop.png", "numbers.json"]
    assert json.loads((tmp_path / "out" / "numbers.json").read_text())["time"] == numbers["time"]


# ---------------------------------------------------------------------------------------------- closed loop
def test_closed_loop_by_signal_names_has_rocketflex_poles(attitude_loop):
    _, model, lm, _, numbers, *_ = attitude_loop
    A = rf.classical_design(model).closed_loop(lm).A
    lam, left, right = scipy.linalg.eig(A, left=True, right=True)
    kappa = 1.0 / np.abs(np.sum(left.conj() * right, axis=0))
    ev = numbers["closed_loop"]["eigenvalues"]
    assert numbers["closed_loop"]["states"] == A.shape[0] == lm.A.shape[0] + 3
    i, j = linear_sum_assignment(np.abs(lam[:, None] - ev[None, :]))
    tol = A.shape[0] * EPS * np.linalg.norm(A) * kappa[i]
    assert np.all(np.abs(lam[i] - ev[j]) <= tol)
    assert numbers["closed_loop"]["max_real_part"] < 0.0        # the hold is stable at max q (light model)


def test_gust_step_response_is_the_matrix_exponential_of_rocketflex_closed_loop(attitude_loop):
    """y(t) = C int_0^t e^{As} ds b + d: the top-right block of expm([[A, b], [0, 0]] t) (Van Loan 1978).
    forced_response steps the exact zero-order-hold map; rounding grows at most by the closed loop's eigenvector
    condition number per step, hence the tolerance n_steps eps cond(V) max|y|."""
    _, model, lm, _, numbers, *_ = attitude_loop
    cl = rf.classical_design(model).closed_loop(lm)
    iu, n = cl.inputs.index("wind_gust.y"), cl.A.shape[0]
    times = numbers["gust_step"]["times"]
    tol_scale = len(times) * EPS * np.linalg.cond(np.linalg.eig(cl.A)[1])
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n] = cl.A, cl.B[:, iu]
    for key in ("alpha", "att_err_z"):
        y = numbers["gust_step"][key]
        io = cl.outputs.index(key.replace("_z", ".z"))
        for k in (len(times) // 10, len(times) // 2, len(times) - 1):
            ref = cl.C[io] @ scipy.linalg.expm(M * times[k])[:n, n] + cl.D[io, iu]
            assert y[k] == pytest.approx(ref, abs=tol_scale * np.max(np.abs(y)))
    assert abs(numbers["gust_step"]["alpha_peak_deg"]) > 0        # the gust moves the vehicle


# ---------------------------------------------------------------------------------------------- margins
class Modal:
    """A SISO state space in modal form: L(jw) and its derivatives with respect to w, exactly."""

    def __init__(self, ss):
        self.lam, vec = np.linalg.eig(ss.A)
        self.res = (ss.C @ vec)[0] * np.linalg.solve(vec, ss.B)[:, 0]
        self.d = complex(ss.D[0, 0])

    def __call__(self, w, k: int = 0):
        z = 1j * np.asarray(w, dtype=float)[..., None] - self.lam
        return factorial(k) * (-1j) ** k * np.sum(self.res / z ** (k + 1), axis=-1) + (self.d if k == 0 else 0.0)


def spline_bound(loop: Modal, omega, w0, data_error, reach=8):
    """eps at a crossing w0 (module docstring): sqrt(2) h^4 max|L''''|/24 per interval, the largest within
    ``reach`` intervals, plus the samples' rounding; and the actual spline error there."""
    i = int(np.searchsorted(omega, w0))
    lo, hi = max(i - reach, 0), min(i + reach, len(omega) - 1)
    eps = max(np.sqrt(2) * (omega[j + 1] - omega[j]) ** 4 / 24
              * np.max(np.abs(loop(np.linspace(omega[j], omega[j + 1], 9), 4))) for j in range(lo, hi))
    return eps + data_error, (omega[lo], omega[hi])


def crossing_tolerances(loop: Modal, spline, omega, crossings, kind):
    """{crossing: (tolerance of PM [deg] or of |L| [dB], tolerance of the frequency [rad/s])}; checks the bound."""
    data_error = float(np.max(np.abs(spline.frdata[0, 0] - loop(omega))))
    out = {}
    for w0 in crossings:
        eps, (a, b) = spline_bound(loop, omega, w0, data_error)
        ww = np.linspace(a, b, 4001)
        assert np.max(np.abs(spline(1j * ww).ravel() - loop(ww))) <= eps        # the bound holds here
        L0, L1 = loop(w0), loop(w0, 1)
        dmag, dphase = (np.conj(L0) * L1).real / abs(L0), (L1 / L0).imag
        if kind == "gain":
            dw = eps / abs(dmag)
            out[w0] = (2 * np.degrees(eps / abs(L0) + abs(dphase) * dw), 2 * dw)
        else:
            dw = eps / abs(L1.imag)
            out[w0] = (2 * 20 / np.log(10) * (eps + abs(dmag) * dw) / abs(L0), 2 * dw)
    return out


def at(tols: dict, w: float):
    """The tolerances of the crossing nearest to w."""
    return tols[min(tols, key=lambda x: abs(x - w))]


def test_frd_margins_equal_loop_margins_within_the_grid_bound(attitude_loop):
    _, _, lm, _, numbers, plant, loops, ref = attitude_loop
    m = numbers["margins"]
    omega = m["omega"]
    # the loops are rocketflex's: each evaluation carries the plant's modal rounding, <= cond(V) n eps relative
    scale = 2 * np.linalg.cond(np.linalg.eig(plant.A)[1]) * plant.nstates * EPS
    for key, L_ref in (("full", ref.L), ("rigid", ref.L_rigid)):
        L = loops[key](1j * ref.omega).ravel()
        assert np.max(np.abs(L - L_ref) / np.abs(L_ref)) < scale, key
    tol = {}
    for key in ("full", "rigid"):
        loop, spline = Modal(loops[key]), control.frd(loops[key], omega, smooth=True)
        tol[key] = {k: crossing_tolerances(loop, spline, omega, m[key][c], k)
                    for k, c in (("gain", "gain_crossovers"), ("phase", "phase_crossovers"))}
    rigid = m["rigid"]
    # every crossing of the rigid loop is one of rocketflex's, at its frequency
    for kind, found in (("gain", rigid["gain_crossovers"]), ("phase", rigid["phase_crossovers"])):
        assert len(found) == len(ref.crossings[kind])
        for w0, w_ref in zip(np.sort(found), np.sort(ref.crossings[kind]), strict=True):
            assert abs(w0 - w_ref) <= at(tol["rigid"][kind], w0)[1] + 1e-12 * w_ref, (kind, w0)   # + rf's brentq xtol
    # each margin within the tolerance of the crossing it comes from
    gm_db, w180 = rigid["gain_margins_db"], rigid["phase_crossovers"]
    for key, sign in (("gain_margin_db", 1.0), ("aero_gain_margin_db", -1.0)):
        w0 = w180[np.argmin(np.where(sign * gm_db > 0, sign * gm_db, np.inf))]
        assert rigid[key] == pytest.approx(ref.rigid[key], abs=at(tol["rigid"]["phase"], w0)[0]), key
    w0 = rigid["gain_crossovers"][np.argmin(np.abs(rigid["phase_margins_deg"]))]
    pm_tol = at(tol["rigid"]["gain"], w0)[0]
    assert rigid["phase_margin_deg"] == pytest.approx(ref.rigid["phase_margin_deg"], abs=pm_tol)
    # the phase-stabilised modes: the smaller |PM| of the two full-loop crossings bounding the peak
    phase_modes = {mm["label"]: mm["phase_margin_deg"] for mm in ref.modes if mm["stabilisation"] == "phase"}
    found = {mm["label"]: mm["phase_margin_deg"] for mm in m["modes"]}
    assert set(found) == set(phase_modes) and len(phase_modes) >= 2
    wc, pm = m["full"]["gain_crossovers"], np.abs(m["full"]["phase_margins_deg"])
    for label, pm_ref in phase_modes.items():
        w0 = wc[np.argmin(np.abs(pm - found[label]))]
        assert found[label] == pytest.approx(pm_ref, abs=at(tol["full"]["gain"], w0)[0]), label
    # python-control's margins of the full loop are another quantity: the smallest |PM| is at a slosh crossing and
    # its gain margin pick is the lower (aerodynamic) one
    pc = m["full"]["python_control"]
    assert abs(pc["phase_margin_deg"] - ref.rigid["phase_margin_deg"]) > 1.0
    assert pc["phase_margin_deg"] == pytest.approx(min(phase_modes.values()),
                                                   abs=at(tol["full"]["gain"], pc["gain_crossover"])[0])
    assert pc["gain_margin_db"] < 0 and pc["phase_crossover"] < min(ref.crossings["gain"])


def test_stability_margins_of_the_state_space_are_wrong_at_this_order(attitude_loop):
    """python-control 0.10 converts the 68-state loop to a transfer function: the gain crossover it reports is not
    a crossing of the loop's own frequency response (the docs' reason for ``control.frd``). A true crossing has
    |L| = 1 to rounding; measured: |L| = 0.40 at its gain crossover with the former controller realisation, and
    with the AttitudeHold's (its roll-off state is the filtered command) PM 3.6 deg at 5.22 rad/s where the loop's
    |L| is far from 1, so 10 % separates wrong from right with room. Its phase crossover is now the true
    aerodynamic one (0.227 rad/s, arg L = -180 deg to 4e-14; with the former realisation it was 56 deg away), so
    only the gain crossover is asserted wrong."""
    *_, numbers, _, loops, _ = attitude_loop
    naive = numbers["margins"]["naive_polynomial"]
    assert "error" not in naive, naive                      # the 96-state loop of the full model raises instead
    L = Modal(loops["full"])
    assert abs(abs(L(naive["gain_crossover"])) - 1.0) > 0.1, "stability_margins(ss) now right: update the docs"


# ---------------------------------------------------------------------------------------------- LQR
def test_lqr_by_signal_names_equals_lqr_design(attitude_loop):
    """The same Riccati solver (``control.lqr``) on the same matrices: the state subset and Q that the example
    assembles from python-control names equal rocketflex's (bitwise here). rtol 1e-10 leaves room for another
    summation order in Q: measured on this model, a relative change 1e3 eps of Q changes K by at most 3 times
    that, relative (5 random symmetric perturbations), i.e. < 1e-12."""
    _, _, lm, _, numbers, *_ = attitude_loop
    lq = numbers["lqr"]
    K, poles = rf.lqr_design(lm, lq["weights"], lq["R"], states=lq["states"])
    np.testing.assert_allclose(lq["K"], K, rtol=1e-10, atol=0)
    i, j = linear_sum_assignment(np.abs(poles[:, None] - lq["poles"][None, :]))
    np.testing.assert_allclose(lq["poles"][j], poles[i], rtol=1e-10)
    assert np.all(poles.real < 0)
    # the pitch plane by names: attitude and rate about z, lateral speed, no yaw-plane slosh or bending
    assert {"phi.z", "omega_b.z", "v_b.y", "eta.bend_y.1"} <= set(lq["states"])
    assert not any(s.startswith(("slosh", "slosh_dot")) and s.endswith(".z") or "bend_z" in s for s in lq["states"])
