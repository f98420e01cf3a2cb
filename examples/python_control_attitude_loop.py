"""python-control on a rocketflex linear model: the pitch attitude loop by signal names.

What it does (``docs/python-control.md`` explains each step):

1. a named ``control.StateSpace`` of the vehicle at max q (``LinearModel.to_statespace()``: every '.' of a
   rocketflex name becomes '_', ``omega_b.z`` -> ``omega_b_z``);
2. the shipped attitude hold (``rf.attitude_hold``: per channel u = -(K_p e + K_d omega)/(tau s + 1)) as three
   named controllers (``hold.controller(t, channel)``), closed around the plant by ``control.interconnect`` on
   the signal names alone, next to rocketflex's closed loop ``hold.closed_loop(lm)``;
3. the step response of that closed loop to a 1 m/s downrange gust (``wind_gust.y``);
4. the loop broken at ``delta_cmd.pitch``, L = -K G, and its margins with ``control.frd`` + ``stability_margins``:
   of the full loop (what python-control reports) and of the rigid loop with the flex and slosh modes
   residualised (the definition of ``rf.loop_margins``' rigid margins, ``docs/margins.md``), next to
   ``rf.loop_margins``;
5. an LQR design on the pitch-plane states (``rf.pitch_plane_states``) with weights by signal name
   (``control.lqr``), next to ``rf.lqr_design``.

python-control 0.10 needs workarounds here (``docs/python-control.md`` lists them): ``step_response`` takes no
signal names (``input="..."`` raises NotImplementedError; a subsystem indexed by names, ``sys[outputs, inputs]``,
does the job); ``stability_margins`` of a state space goes through a transfer function and polynomial roots,
which at this order overflow (the 96-state loop of the full model: 95 plant states and the roll-off, LinAlgError)
or give wrong margins (the 68-state loop of the light model), so the loop goes through ``control.frd`` on a grid
dense at the lightly damped poles; indexing a system by names drops its state names; ``modal_form`` needs slycot.

Run it (headless; it writes files only with ``--out``)::

    python examples/python_control_attitude_loop.py                 # default vehicle, full model (~30 s)
    python examples/python_control_attitude_loop.py --light --out out/pc

``main()`` returns the numbers as a dict (``tests/test_examples.py`` checks them against rocketflex's own).
"""

from __future__ import annotations

import argparse
import json
import warnings
from pathlib import Path

import control
import numpy as np
import scipy.linalg

import rocketflex as rf

#: eigenmode labels (``rf.eigenmodes``) of the flex and slosh modes, residualised in the rigid loop
FLEX_SLOSH = ("bend_", "torsion", "axial", "booster", "slosh.")
#: the light model of the test: the first pitch bending mode, all slosh tanks, one modal slice
LIGHT_MODES = {"bend_y": 1, "bend_z": 0, "torsion": 0, "axial": 0, "booster": 0}
CHANNELS = (("pitch", "z"), ("yaw", "y"), ("roll", "x"))
LIGHT_DAMPING = 0.05
#: LQR weights by rocketflex signal name (states on the diagonal, an output as w c' c), and R
LQR_WEIGHTS = {"phi.z": 10.0, "omega_b.z": 1.0, "alpha": 1.0}
LQR_R = 1.0


# ------------------------------------------------------------------------------------------------ systems
def attitude_hold_controller(hold, time: float, channel: str, axis: str) -> control.StateSpace:
    """One channel of the shipped hold at ``time`` (``hold.controller``: tau du/dt = -(K_p e + K_d omega) - u),
    its inputs the plant outputs ``att_err_<axis>``, ``omega_b_<axis>``, its output ``delta_cmd_<channel>``."""
    k = hold.controller(time, channel)
    wanted = [rf.control_name(f"att_err.{axis}"), rf.control_name(f"omega_b.{axis}")]
    if list(k.input_labels) != wanted:
        raise ValueError(f"the {channel} controller reads {k.input_labels}, not {wanted}")
    return k


def close_attitude_loop(plant: control.StateSpace, controllers) -> control.StateSpace:
    """The plant with the controllers closed around it by signal names: each controller's inputs
    (att_err_*, omega_b_*) are plant outputs of the same name, its output (delta_cmd_*) a plant input.
    The closed loop keeps the plant's other inputs (the gusts) and all its outputs."""
    commands = {k.output_labels[0] for k in controllers}
    return control.interconnect([plant, *controllers],
                                inputs=[u for u in plant.input_labels if u not in commands],
                                outputs=list(plant.output_labels), name="closed_loop")


def pitch_plant(plant: control.StateSpace) -> control.StateSpace:
    """delta_cmd_pitch -> (att_err_z, omega_b_z), indexed by names; python-control 0.10 drops the state names
    when indexing (they come back as x[i]), so they are set again."""
    g = plant[["att_err_z", "omega_b_z"], "delta_cmd_pitch"]
    return control.ss(g.A, g.B, g.C, g.D, states=list(plant.state_labels), inputs=list(g.input_labels),
                      outputs=list(g.output_labels), name="pitch_plant")


def rigid_plant(g: control.StateSpace, modes) -> control.StateSpace:
    """``g`` with the flex and slosh eigenvalues (labels of ``rf.eigenmodes``) residualised: a real modal form
    (scipy's cdf2rdf: python-control's ``modal_form`` needs slycot) and ``model_reduction(method="matchdc")``,
    which keeps the static contribution of the eliminated modes (the decoupled blocks make it exact)."""
    lam, vec = np.linalg.eig(g.A)
    flex = np.array([m.eigenvalue for m in modes if m.label.startswith(FLEX_SLOSH)])
    tol = 1e-7 * max(1.0, float(np.max(np.abs(lam))))
    # cdf2rdf keeps the order of lam: eigenvalue k is real coordinate k (a conjugate pair: k and k + 1)
    elim = [i for i, z in enumerate(lam) if flex.size and np.min(np.abs(flex - z)) < tol]
    _, v_real = scipy.linalg.cdf2rdf(lam, vec)
    modal = control.similarity_transform(g, np.linalg.inv(v_real))
    rigid = control.model_reduction(modal, elim_states=elim, method="matchdc", warn_unstable=False)
    return control.ss(rigid.A, rigid.B, rigid.C, rigid.D, inputs=list(g.input_labels),
                      outputs=list(g.output_labels), name="rigid_pitch_plant")


def loop_at_actuator(g: control.StateSpace, k: control.StateSpace) -> control.StateSpace:
    """L = -K G broken at delta_cmd_pitch (negative-feedback convention of ``stability_margins``)."""
    return -control.series(g, k)


def frequency_grid(poles, w_min: float = 1e-2, w_max: float | None = None, n: int = 2000) -> np.ndarray:
    """Log-spaced from w_min to 3x the largest pole, plus points on both sides of every lightly damped pole p
    (|Re p| < 0.05 |p|) at distances |Re p| 10^k, k from -2 to 3 in 100 steps: near a resonance the loop
    changes on the scale of the distance to it, so the spacing stays 12 % of that distance."""
    poles = np.asarray(poles)
    if w_max is None:
        w_max = 3.0 * max(float(np.max(np.abs(poles))), 10.0)
    w = [np.logspace(np.log10(w_min), np.log10(w_max), n)]
    d = np.logspace(-2.0, 3.0, 100)
    for p in poles:
        if p.imag > 0 and abs(p.real) < LIGHT_DAMPING * abs(p) and w_min < p.imag < w_max:
            s = max(abs(p.real), 1e-6 * p.imag)
            w.append(p.imag + s * np.concatenate([-d[::-1], [0.0], d]))
    w = np.unique(np.concatenate(w))
    return w[(w >= w_min) & (w <= w_max)]


# ------------------------------------------------------------------------------------------------ margins
def frd_margins(loop, omega) -> dict:
    """``stability_margins`` of the loop's frequency response on ``omega`` (python-control fits a cubic spline
    through the samples and finds the crossings on it), all crossings, and the rocketflex definitions
    (``docs/margins.md``): the upper gain margin (smallest over the -180 deg crossings with |L| < 1), the lower
    (aerodynamic) one (|L| > 1) and the phase margin of smallest magnitude."""
    frd = loop if isinstance(loop, control.FrequencyResponseData) else control.frd(loop, omega)
    gm, pm, _, w180, wc, _ = control.stability_margins(frd, returnall=True)
    gm_db = 20 * np.log10(gm)
    upper, lower = gm_db[gm_db > 0], -gm_db[gm_db < 0]
    first = control.stability_margins(frd)                   # python-control's own pick (returnall=False)
    return {"gain_margin_db": float(np.min(upper)) if upper.size else None,
            "phase_margin_deg": float(pm[np.argmin(np.abs(pm))]) if pm.size else None,
            "aero_gain_margin_db": float(np.min(lower)) if lower.size else None,
            "gain_crossovers": wc, "phase_margins_deg": pm, "phase_crossovers": w180, "gain_margins_db": gm_db,
            "python_control": {"gain_margin_db": float(20 * np.log10(first[0])), "phase_margin_deg": float(first[1]),
                               "phase_crossover": float(first[3]), "gain_crossover": float(first[4])}}


def polynomial_margins(loop) -> dict:
    """``stability_margins`` of the state space itself, as python-control 0.10 does it: through a transfer
    function and polynomial roots. At this order the result is wrong (68 states, light model) or the polynomial
    coefficients overflow (96 states: numpy raises LinAlgError on infs/NaNs); the error is returned as text."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            gm, pm, _, w180, wc, _ = control.stability_margins(loop)
    except (np.linalg.LinAlgError, ValueError, FloatingPointError) as exc:
        return {"error": f"{type(exc).__name__}: {exc}"}
    return {"gain_margin_db": float(20 * np.log10(gm)), "phase_margin_deg": float(pm),
            "phase_crossover": float(w180), "gain_crossover": float(wc)}


def mode_phase_margins(full: dict, frd, modes, omega) -> list[dict]:
    """rocketflex's per-mode verdict from python-control's crossings: for each pitch-plane flex/slosh mode whose
    peak of |L| (on the samples, in +- max(3 |Re l|, 1e-3 |l|) about |Im l|) is above 0 dB, the smaller |PM|
    of the two full-loop 0 dB crossings that bound the peak."""
    mag = np.abs(frd.frdata[0, 0])
    wc, pm = full["gain_crossovers"], full["phase_margins_deg"]
    out = []
    for m in modes:
        lam = m.eigenvalue
        if not m.label.startswith(FLEX_SLOSH) or lam.imag <= 0 or m.label.startswith("bend_z") or \
                m.label.endswith(".z"):
            continue
        h = max(3 * abs(lam.real), 1e-3 * abs(lam))
        win = np.abs(omega - lam.imag) <= h
        if not np.any(win) or np.max(mag[win]) < 1.0:
            continue
        w_peak = omega[win][np.argmax(mag[win])]
        below, above = wc[wc < w_peak], wc[wc > w_peak]
        pms = [abs(pm[wc == below.max()][0])] if below.size else []
        pms += [abs(pm[wc == above.min()][0])] if above.size else []
        out.append({"label": m.label, "phase_margin_deg": float(min(pms)) if pms else None})
    return out


# ------------------------------------------------------------------------------------------------ LQR
def lqr_by_names(plant: control.StateSpace, states, weights: dict, r: float):
    """``control.lqr`` on the named state subset; Q from weights by name: a state (diagonal) or an output
    (w c' c, c its row of C on the subset, e.g. the angle of attack)."""
    si = [plant.state_index[s] for s in states]
    a = plant.A[np.ix_(si, si)]
    b = plant.B[si][:, [plant.input_index["delta_cmd_pitch"]]]
    q = np.zeros((len(si), len(si)))
    for name, wgt in weights.items():
        if name in states:
            q[states.index(name), states.index(name)] += wgt
        else:
            c = plant.C[plant.output_index[name], si]
            q += wgt * np.outer(c, c)
    k, _, poles = control.lqr(a, b, q, r)
    return np.asarray(k), np.asarray(poles)


# ------------------------------------------------------------------------------------------------ main
def build(vehicle="default", variant: str = "rigid-elastic-slosh", *, light: bool = False):
    """The model (``light``: ``LIGHT_MODES`` and one modal slice at max q) and the time of max q."""
    v = rf.load_vehicle(vehicle) if isinstance(vehicle, str) else vehicle
    traj = rf.nominal_trajectory(v)
    t = float(traj.time_of_max_q)
    kw = {"n_modes": LIGHT_MODES, "times": [t]} if light else {}
    return rf.build_model(v, variant, trajectory=traj, **kw), t


def main(vehicle="default", *, variant: str = "rigid-elastic-slosh", light: bool = False, out=None, model=None,
         time: float | None = None, verbose: bool = True) -> dict:
    """Run the five steps (module docstring) and return their numbers; ``out``: a folder for ``numbers.json``
    and ``loop.png`` (nothing is written without it)."""
    if model is None:
        model, t_max_q = build(vehicle, variant, light=light)
    else:
        t_max_q = float(model.trajectory.time_of_max_q)
    t = t_max_q if time is None else float(time)
    lm = rf.linearize(model, t)
    hold = rf.attitude_hold(model)

    # 1. named plant, 2. closed loop by names (rocketflex's own: hold.closed_loop(lm), the same matrix)
    plant = lm.to_statespace()
    holds = [attitude_hold_controller(hold, t, ch, ax) for ch, ax in CHANNELS]
    closed = close_attitude_loop(plant, holds)
    ev = np.linalg.eigvals(closed.A)
    ev_rf = np.linalg.eigvals(hold.closed_loop(lm).A)

    # 3. gust step response: step_response(closed, input="wind_gust_y") raises NotImplementedError in 0.10
    times = np.linspace(0.0, 10.0, 2001)
    step = control.step_response(closed[["alpha", "att_err_z"], "wind_gust_y"], times)
    alpha, att = np.asarray(step.outputs[0, 0]), np.asarray(step.outputs[1, 0])

    # 4. margins: naive (polynomials), then frd of the full and of the rigid loop
    g = pitch_plant(plant)
    k = holds[0]
    loop = loop_at_actuator(g, k)
    naive = polynomial_margins(loop)
    modes = rf.eigenmodes(lm)
    loop_rigid = loop_at_actuator(rigid_plant(g, modes), k)
    omega = frequency_grid(np.concatenate([np.linalg.eigvals(loop.A), np.linalg.eigvals(loop_rigid.A)]))
    frd_full, frd_rigid = control.frd(loop, omega), control.frd(loop_rigid, omega)
    full, rigid = frd_margins(frd_full, omega), frd_margins(frd_rigid, omega)
    per_mode = mode_phase_margins(full, frd_full, modes, omega)
    ref = rf.loop_margins(lm, hold)

    # 5. LQR by names
    states = [rf.control_name(s) for s in rf.pitch_plane_states(lm)]
    weights = {rf.control_name(name): w for name, w in LQR_WEIGHTS.items()}
    k_lqr, poles_lqr = lqr_by_names(plant, states, weights, LQR_R)

    numbers = {
        "time": t, "plant_states": plant.nstates, "loop_states": loop.nstates,
        "closed_loop": {"states": closed.nstates, "eigenvalues": ev, "max_real_part": float(np.max(ev.real)),
                        "rocketflex_max_real_part": float(np.max(ev_rf.real))},
        "gust_step": {"times": times, "alpha": alpha, "att_err_z": att,
                      "alpha_peak_deg": float(np.degrees(alpha[np.argmax(np.abs(alpha))])),
                      "att_err_z_peak_deg": float(np.degrees(att[np.argmax(np.abs(att))]))},
        "margins": {"naive_polynomial": naive,
                    "full": full, "rigid": rigid, "modes": per_mode, "omega": omega,
                    "L_full": frd_full.frdata[0, 0], "L_rigid": frd_rigid.frdata[0, 0],
                    "rocketflex": ref.to_dict()},
        "lqr": {"states": list(rf.pitch_plane_states(lm)), "weights": LQR_WEIGHTS, "R": LQR_R,
                "K": k_lqr, "poles": poles_lqr},
    }
    if verbose:
        print(report(numbers))
    if out is not None:
        write(numbers, Path(out))
    return numbers


def report(n: dict) -> str:
    """The key numbers as text: python-control next to rocketflex."""
    m, r = n["margins"], n["margins"]["rocketflex"]["rigid"]

    def f(v, fmt=".2f"):
        return "n/a" if v is None else format(v, fmt)

    pc, nv = m["full"]["python_control"], m["naive_polynomial"]
    lines = [f"t = {n['time']:g} s: plant {n['plant_states']} states, loop {n['loop_states']}, closed loop "
             f"{n['closed_loop']['states']} (max Re = {n['closed_loop']['max_real_part']:.3g} 1/s; "
             f"rocketflex's hold.closed_loop: {n['closed_loop']['rocketflex_max_real_part']:.3g} 1/s)",
             f"gust step 1 m/s (wind_gust.y): alpha peak {n['gust_step']['alpha_peak_deg']:.3f} deg, "
             f"att_err.z peak {n['gust_step']['att_err_z_peak_deg']:.3f} deg",
             "stability_margins(ss) [polynomials]: " + (
                 nv["error"] if "error" in nv else
                 f"GM {nv['gain_margin_db']:.2f} dB at {nv['phase_crossover']:.3f} rad/s, PM "
                 f"{nv['phase_margin_deg']:.2f} deg at {nv['gain_crossover']:.3f} rad/s (wrong)"),
             f"stability_margins(frd), full loop [python-control's pick]: GM {pc['gain_margin_db']:.2f} dB at "
             f"{pc['phase_crossover']:.3f} rad/s, PM {pc['phase_margin_deg']:.2f} deg at {pc['gain_crossover']:.3f} "
             "rad/s",
             f"{'':34s} {'GM [dB]':>9s} {'PM [deg]':>9s} {'aero GM [dB]':>13s}"]
    for name, d in (("frd, full loop", m["full"]), ("frd, rigid loop (residualised)", m["rigid"]),
                    ("rf.loop_margins, rigid", r)):
        lines.append(f"{name:34s} {f(d['gain_margin_db']):>9s} {f(d['phase_margin_deg']):>9s} "
                     f"{f(d['aero_gain_margin_db']):>13s}")
    rf_modes = {mm["label"]: mm for mm in n["margins"]["rocketflex"]["modes"]}
    for mm in m["modes"]:
        ref = rf_modes.get(mm["label"], {}).get("phase_margin_deg")
        lines.append(f"phase-stabilised {mm['label']:24s} PM {f(mm['phase_margin_deg'], '.3f')} deg "
                     f"(rf.loop_margins {f(ref, '.3f')})")
    lines.append(f"LQR on {len(n['lqr']['states'])} pitch-plane states: slowest pole "
                 f"{n['lqr']['poles'][np.argmax(n['lqr']['poles'].real)]:.4f}, "
                 f"K[phi.z] = {n['lqr']['K'][0, n['lqr']['states'].index('phi.z')]:.4f}")
    return "\n".join(lines)


def write(numbers: dict, out: Path) -> None:
    """``numbers.json`` (arrays as lists, complex as [re, im]) and ``loop.png`` (Bode of both loops)."""
    from matplotlib.figure import Figure

    out.mkdir(parents=True, exist_ok=True)

    def plain(v):
        if isinstance(v, dict):
            return {k: plain(x) for k, x in v.items()}
        if isinstance(v, (list, tuple, np.ndarray)):
            return [plain(x) for x in v]
        if isinstance(v, complex | np.complexfloating):
            return [float(v.real), float(v.imag)]
        return v.item() if isinstance(v, np.generic) else v

    (out / "numbers.json").write_text(json.dumps(plain(numbers), indent=1))
    fig = Figure(figsize=(8, 6))
    a1, a2 = fig.add_subplot(211), fig.add_subplot(212)
    m = numbers["margins"]
    for key, lab, st in (("L_full", "full loop", "-"), ("L_rigid", "rigid loop (residualised)", "--")):
        a1.semilogx(m["omega"], 20 * np.log10(np.abs(m[key])), st, label=lab)
        a2.semilogx(m["omega"], np.degrees(np.angle(m[key])), st, label=lab)
    a1.axhline(0.0, color="k", lw=0.5)
    a2.axhline(-180.0, color="k", lw=0.5)
    a1.set_ylabel("gain [dB]")
    a2.set_ylabel("phase [deg]")
    a2.set_xlabel("frequency [rad/s]")
    a1.set_title(f"Pitch loop at the actuator, t = {numbers['time']:g} s (python-control frd)")
    a1.legend()
    a1.grid(True, which="both")
    a2.grid(True, which="both")
    fig.savefig(out / "loop.png", dpi=120)


def _cli(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("vehicle", nargs="?", default="default", help="vehicle file or built-in name (default: default)")
    p.add_argument("--variant", default="rigid-elastic-slosh")
    p.add_argument("--light", action="store_true", help="one pitch bending mode, one modal slice at max q (seconds)")
    p.add_argument("--time", type=float, default=None, help="time of flight [s] (default: max q)")
    p.add_argument("--out", default=None, help="folder for numbers.json and loop.png (default: write nothing)")
    a = p.parse_args(argv)
    main(a.vehicle, variant=a.variant, light=a.light, out=a.out, time=a.time)
    return 0


if __name__ == "__main__":
    raise SystemExit(_cli())
