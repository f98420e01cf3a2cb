r"""Monte Carlo dispersions of the linearised vehicle: reproducible samples, per-sample margins and flutter metrics.

Samples. Sample ``i`` of a run with seed ``S`` draws its values from its own generator,
``numpy.random.default_rng(SeedSequence(S).spawn(n)[i])``, knob after knob in the fixed order of
:data:`KNOBS`; a sample's values therefore depend only on (S, i), never on the worker count or the order in
which the samples are evaluated.

Knobs (each a :class:`Spread`: normal with a 1-sigma, uniform over a range, or fixed). All of them act
on the vehicle data vector p(t) of the built model at the analysed time (the modes, slosh analogs and mass
invariants of the nominal vehicle, then changed), so the model is built and differentiated once per worker:

* ``stiffness_scale`` s: every modal stiffness K_k times s and every modal damping coefficient times sqrt(s),
  so the in-vacuo modal frequencies are sqrt(s) times nominal and the modal damping ratios are unchanged (the
  ``stiffness_scale`` sweep of :mod:`rocketflex.analysis.stability` scales K alone). The geometric stiffness
  of the axial load is a load, not a material property, and is not scaled.
* ``slosh_damping_scale``: every slosh damping ratio times the scale.
* ``slosh_frequency_scale`` f: every slosh analog's natural frequency times f at any axial acceleration:
  spring-mass stiffness per unit acceleration times f^2; pendulum length divided by f^2 with the hinge moved so
  that the slosh mass keeps its station (the hinge's modal shape is the nominal one's: a small shift). Slosh
  masses, their stations and damping ratios are unchanged.
* ``cg_shift_m`` d [m, positive aft, i.e. increasing station]: the structure's mass (dry structure, fixed
  liquid, boosters: everything but the slosh masses and the gimballed engines) is translated along the body
  axis by d m_total/m_structure relative to the body frame, its engines, aero strips, tanks and sensors, so the
  vehicle's centre of mass moves aft by d; first and second mass moments are updated exactly (parallel axes);
  the modes and the axial-load distribution are the nominal ones.
* ``aero_cn_scale`` c: the normal-force coefficient of every aerodynamic strip times c (the axial force is
  unchanged), through the datum ``cn_scale`` of p, which multiplies every strip's C_N_alpha in the model.
* ``thrust_misalignment_deg`` (drawn twice: pitch and yaw): a fixed angle of the gimballed engines' thrust lines
  relative to their gimbal readings. The engine (mass and thrust) is taken to turn with its thrust line, so
  the trimmed motion and the linear model are the nominal ones and the misalignment only offsets the trim
  command: trim gimbal angle = nominal trim - misalignment (the gimbal-authority metric). The misalignment of
  fixed (booster) engines, which would add a disturbance moment, is not modelled.

Per-sample evaluation (:func:`evaluate_sample`): trim at the analysed time (default max q) with the dispersed
data and exact linearisation there (:func:`rocketflex.analysis.linearize.operating_point` and
:func:`~rocketflex.analysis.linearize.linearize` with the data vector ``p``), the pitch-loop margins of the
shipped attitude hold (:func:`rocketflex.design.margins.loop_margins`: rigid GM, PM, aero GM, the first pitch-plane
bending mode's attenuation), and, on the closed loop, the least damping ratio of the elastic and of the slosh
modes and the largest real part of all roots. The flutter metric is the closed-loop least elastic damping ratio: on the
default vehicle no elastic flutter exists up to three times the flight speed (``studies/flutter_boundary``), so
a flutter speed would be "none" for every sample, whereas the damping ratio is cheap (one eigen-decomposition)
and says how far the elastic modes are from flutter. A flutter speed is computed when asked for
(``flutter_speeds`` > 1): the closed-loop ``speed`` sweep (:func:`rocketflex.analysis.stability.sweep`) of the
sample's frozen condition on ``flutter_speeds`` air speeds from the nominal to ``flutter_max_factor`` times it,
and the lowest onset of an elastic flutter or divergence boundary among its
:meth:`~rocketflex.analysis.stability.StabilitySweep.boundaries` (located by the root finder between the grid
points, as ``rocketflex flutter`` and the ``flutter_boundary`` study locate theirs; an elastic mode already
unstable at the nominal speed is no onset), NaN when there is none.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from rocketflex.eom import layout as lay
from rocketflex.errors import AnalysisError, VehicleError

#: knob order of the draws (do not reorder: it fixes which random numbers each knob gets)
KNOBS = ("stiffness_scale", "slosh_damping_scale", "slosh_frequency_scale", "cg_shift_m", "aero_cn_scale",
         "thrust_misalignment_pitch_deg", "thrust_misalignment_yaw_deg")
#: root selections of the damping metrics: a label kind, or an elastic family (rocketflex.eom.layout.label_record)
ELASTIC = (lay.ELASTIC,)
BENDING = ("bend_y", "bend_z")
SLOSH = (lay.SLOSH,)
#: the Dispersion field each knob draws from (both misalignment knobs share one spread)
KNOB_SPREAD = {"stiffness_scale": "stiffness_scale", "slosh_damping_scale": "slosh_damping_scale",
               "slosh_frequency_scale": "slosh_frequency_scale", "cg_shift_m": "cg_shift_m",
               "aero_cn_scale": "aero_cn_scale", "thrust_misalignment_pitch_deg": "thrust_misalignment_deg",
               "thrust_misalignment_yaw_deg": "thrust_misalignment_deg"}


@dataclass(frozen=True)
class Spread:
    """One knob's distribution: ``normal`` (a = mean, b = 1-sigma), ``uniform`` (a = low, b = high), ``fixed``.

    Parameters
    ----------
    kind : str
        ``"normal"``, ``"uniform"`` or ``"fixed"``.
    a : float
        Mean (normal), low end (uniform) or the value (fixed), in the knob's unit.
    b : float
        1-sigma (normal, >= 0) or high end (uniform, >= a), in the knob's unit; unused when fixed.

    Raises
    ------
    VehicleError
        For an unknown kind, a non-finite number, a negative sigma or ``high < low``.
    """

    kind: str
    a: float
    b: float = 0.0

    def __post_init__(self):
        if self.kind not in ("normal", "uniform", "fixed"):
            raise VehicleError("kind", self.kind, "'normal', 'uniform' or 'fixed'")
        for name in ("a", "b"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise VehicleError(name, v, "a finite number")
        if self.kind == "normal" and self.b < 0:
            raise VehicleError("sigma", self.b, "a 1-sigma >= 0")
        if self.kind == "uniform" and not self.b >= self.a:
            raise VehicleError("high", self.b, f"a value >= low = {self.a}")

    def draw(self, rng: np.random.Generator) -> float:
        """One value (always consumes exactly one random number, so knobs never shift each other's draws).

        Parameters
        ----------
        rng : numpy.random.Generator
            The sample's generator.

        Returns
        -------
        float
            The drawn value, in the knob's unit.
        """
        u = rng.standard_normal() if self.kind == "normal" else rng.random()
        if self.kind == "normal":
            return float(self.a + self.b * u)
        if self.kind == "uniform":
            return float(self.a + (self.b - self.a) * u)
        return float(self.a)


def normal(mean: float, sigma: float) -> Spread:
    return Spread("normal", mean, sigma)


def uniform(low: float, high: float) -> Spread:
    return Spread("uniform", low, high)


def fixed(value: float) -> Spread:
    return Spread("fixed", value)


@dataclass(frozen=True)
class Dispersion:
    """The knobs' distributions (see the module docstring for what each changes).

    Defaults: a typical launch-vehicle uncertainty set (5 % 1-sigma on modal frequency, i.e. 10 % on stiffness;
    slosh damping a factor 0.5 to 2; 5 % on slosh frequency; 5 cm on the CG; 10 % on C_N_alpha; 0.25 deg per
    axis).

    Parameters
    ----------
    stiffness_scale : Spread
        Factor on every modal stiffness [-] (default normal(1, 0.10)).
    slosh_damping_scale : Spread
        Factor on every slosh damping ratio [-] (default uniform(0.5, 2)).
    slosh_frequency_scale : Spread
        Factor on every slosh natural frequency [-] (default normal(1, 0.05)).
    cg_shift_m : Spread
        Aft shift of the centre of mass [m] (default normal(0, 0.05)).
    aero_cn_scale : Spread
        Factor on every strip's normal-force coefficient [-] (default normal(1, 0.10)).
    thrust_misalignment_deg : Spread
        Thrust-line misalignment of the gimballed engines [deg], drawn for pitch and for yaw (default
        normal(0, 0.25)).
    """

    stiffness_scale: Spread = field(default_factory=lambda: normal(1.0, 0.10))
    slosh_damping_scale: Spread = field(default_factory=lambda: uniform(0.5, 2.0))
    slosh_frequency_scale: Spread = field(default_factory=lambda: normal(1.0, 0.05))
    cg_shift_m: Spread = field(default_factory=lambda: normal(0.0, 0.05))
    aero_cn_scale: Spread = field(default_factory=lambda: normal(1.0, 0.10))
    thrust_misalignment_deg: Spread = field(default_factory=lambda: normal(0.0, 0.25))

    def spread_of(self, knob: str) -> Spread:
        """The distribution of one knob of :data:`KNOBS`.

        Parameters
        ----------
        knob : str
            A name of :data:`KNOBS` (both ``thrust_misalignment_*_deg`` use ``thrust_misalignment_deg``,
            :data:`KNOB_SPREAD`).

        Returns
        -------
        Spread
            The knob's distribution.
        """
        return getattr(self, KNOB_SPREAD.get(knob, knob))

    @classmethod
    def none(cls) -> Dispersion:
        """Every knob fixed at its nominal value.

        Returns
        -------
        Dispersion
            Scales fixed at 1, the CG shift and the misalignment at 0.
        """
        return cls(fixed(1.0), fixed(1.0), fixed(1.0), fixed(0.0), fixed(1.0), fixed(0.0))


def draw_samples(dispersion: Dispersion, n: int, seed: int) -> list[dict[str, float]]:
    """The ``n`` samples of a run: sample i from ``default_rng(SeedSequence(seed).spawn(n)[i])``."""
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise VehicleError("samples", n, "a positive integer")
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise VehicleError("seed", seed, "a non-negative integer")
    out = []
    for child in np.random.SeedSequence(seed).spawn(n):
        rng = np.random.default_rng(child)
        out.append({k: dispersion.spread_of(k).draw(rng) for k in KNOBS})
    for i, s in enumerate(out):
        for k in ("stiffness_scale", "slosh_damping_scale", "slosh_frequency_scale", "aero_cn_scale"):
            if not s[k] > 0:
                raise VehicleError(f"sample {i}: {k}", s[k], "a positive scale (reduce the spread of this knob)")
    return out


# ------------------------------------------------------------------------------------------------ dispersed data
def _get(packer, p: np.ndarray, name: str) -> np.ndarray:
    k = packer.names.index(name)
    off, shape = packer.offsets[k], packer.shapes[k]
    return p[off:off + shape[0] * shape[1]].reshape(shape, order="F").copy()


def _set(packer, p: np.ndarray, name: str, value: np.ndarray) -> None:
    k = packer.names.index(name)
    off, shape = packer.offsets[k], packer.shapes[k]
    p[off:off + shape[0] * shape[1]] = np.asarray(value, dtype=float).reshape(shape).ravel(order="F")


def dispersed_parameters(model, p: np.ndarray, sample: dict[str, float]) -> np.ndarray:
    """The vehicle data vector ``p`` with the p-level knobs of ``sample`` applied (module docstring)."""
    pk = model.packer
    p = np.array(p, dtype=float, copy=True)
    s = sample.get("stiffness_scale", 1.0)
    if s != 1.0 and "K" in pk.names:
        _set(pk, p, "K", _get(pk, p, "K") * s)
        _set(pk, p, "Dm", _get(pk, p, "Dm") * math.sqrt(s))
    zs, fs = sample.get("slosh_damping_scale", 1.0), sample.get("slosh_frequency_scale", 1.0)
    for name in model.layout.slosh:
        key = f"slosh.{name}"
        if zs != 1.0:
            _set(pk, p, key + ".zeta", _get(pk, p, key + ".zeta") * zs)
        if fs != 1.0:
            if model.options.slosh_kinds[lay.slosh_tank(name)] == "spring-mass":
                _set(pk, p, key + ".k_per_a", _get(pk, p, key + ".k_per_a") * fs**2)
            else:
                length = _get(pk, p, key + ".L")
                new = length / fs**2
                c = _get(pk, p, key + ".c")
                c[0] += (new - length).ravel()[0]      # hinge at body x c; the mass at c - L stays put
                _set(pk, p, key + ".L", new)
                _set(pk, p, key + ".c", c)
    c = sample.get("aero_cn_scale", 1.0)
    if c != 1.0:
        _set(pk, p, "cn_scale", _get(pk, p, "cn_scale") * c)
    d = sample.get("cg_shift_m", 0.0)
    if d != 0.0:
        m = float(_get(pk, p, "m")[0, 0])
        m_total = float(_get(pk, p, "m_total")[0, 0])
        shift = np.array([-d * m_total / m, 0.0, 0.0])      # body x = s_ref - s: aft is -x
        S0 = _get(pk, p, "S0").ravel()
        P0 = _get(pk, p, "P0")
        _set(pk, p, "P0", P0 + np.outer(S0, shift) + np.outer(shift, S0) + m * np.outer(shift, shift))
        _set(pk, p, "S0", S0 + m * shift)
        if "Seta" in pk.names and pk.shapes[pk.names.index("Seta")][1] > 0:
            Seta = _get(pk, p, "Seta")                          # (3, n): sum m A
            C1 = _get(pk, p, "C1")                              # (9, n): row a + 3 b of sum m c_a A_b
            for b in range(3):
                C1[3 * b] += shift[0] * Seta[b]
            _set(pk, p, "C1", C1)
    return p


# ------------------------------------------------------------------------------------------------ worker state
@dataclass(frozen=True)
class Setup:
    """What every sample shares (hashable: it keys the per-process model cache)."""

    vehicle: object
    variant: str = "rigid-elastic-slosh"
    time: float | None = None
    n_modes: tuple[tuple[str, int], ...] | None = None
    channel: str = "pitch"
    flutter_speeds: int = 0
    flutter_max_factor: float = 3.0


_WORKER: dict = {}
CACHE_SIZE = 4
LIN_OUTPUTS = ("alpha", "beta", "att_err.", "omega_b.")


class _Prepared:
    """The model, gains and analysed time of a :class:`Setup`, built once per process (the trim solver and the
    linearisation Functions are the model's own caches in :mod:`rocketflex.analysis.linearize`)."""

    def __init__(self, setup: Setup):
        from rocketflex.design.hold import attitude_hold
        from rocketflex.eom.model import build_model

        n_modes = dict(setup.n_modes) if setup.n_modes is not None else None
        self.model = build_model(setup.vehicle, setup.variant, n_modes=n_modes)
        m = self.model
        self.time = float(m.trajectory.time_of_max_q if setup.time is None else setup.time)
        t_end = float(m.trajectory.times[-1])
        if not 0.0 <= self.time <= t_end:
            raise VehicleError("time", self.time, f"a time of flight in [0, {t_end:g}] s")
        self.gains = attitude_hold(m)
        self.p_nominal = m.parameters_at(self.time)


def prepared(setup: Setup) -> _Prepared:
    """The per-process cache of :class:`_Prepared` (a worker builds each setup's models once)."""
    hit = _WORKER.pop(setup, None)
    if hit is None:
        hit = _Prepared(setup)
    _WORKER[setup] = hit                      # most recently used last; keep a few
    while len(_WORKER) > CACHE_SIZE:
        _WORKER.pop(next(iter(_WORKER)))
    return hit


def dispersed_linear_model(setup: Setup, sample: dict[str, float], *, trim: bool = True):
    """Trimmed operating point and exact linear model (outputs alpha, beta, att_err.*, omega_b.*) of one sample:
    :func:`rocketflex.analysis.linearize.operating_point` and :func:`~rocketflex.analysis.linearize.linearize` at
    the sample's data vector.

    Returns ``(linear_model, p)``, ``p`` the sample's data vector (:func:`dispersed_parameters`)."""
    from rocketflex.analysis.linearize import linearize, operating_point

    pr = prepared(setup)
    p = dispersed_parameters(pr.model, pr.p_nominal, sample)
    op = operating_point(pr.model, pr.time, trim=trim, p=p)
    return linearize(pr.model, op, outputs=LIN_OUTPUTS), p


def _least_damping(modes, kinds) -> float:
    """Least damping ratio of the roots (Im >= 0) whose label kind or elastic family is in ``kinds``."""
    recs = [(e, lay.label_record(e.label)) for e in modes]
    z = [e.damping_ratio for e, r in recs if (r.kind in kinds or r.family in kinds) and e.eigenvalue.imag >= 0]
    return float(min(z)) if z else float("nan")


def _flutter_speed(setup: Setup, pr: _Prepared, lm) -> float:
    """The lowest elastic flutter or divergence onset on the closed-loop ``speed`` sweep of the sample's trimmed
    operating point (:func:`rocketflex.analysis.stability.sweep`, ``flutter_speeds`` points from the nominal air
    speed to ``flutter_max_factor`` times it; the boundaries of :meth:`~rocketflex.analysis.stability.StabilitySweep.
    boundaries`, located by its root finder, as ``rocketflex flutter`` does); NaN if none."""
    from rocketflex.analysis.stability import sweep

    v_nom = lm.op.conditions["airspeed"]
    if not setup.flutter_max_factor * v_nom > v_nom:          # no speed range (at rest, or a factor <= 1)
        return float("nan")
    speeds = np.linspace(v_nom, setup.flutter_max_factor * v_nom, setup.flutter_speeds)
    sw = sweep(pr.model, "speed", speeds, closed_loop_gains=pr.gains, op=lm.op)
    onsets = [b["speed"] for b in sw.boundaries(labels=ELASTIC)
              if not b["unstable_from_start"] and b["unstable_side"] == "above"]
    return float(min(onsets, default=float("nan")))


def evaluate_sample(job: tuple[Setup, int, dict[str, float]]) -> dict[str, float]:
    """One row of the result table: the sample's index, drawn values and metrics (see the module docstring).

    Metrics: ``rigid_gm_db``, ``rigid_pm_deg``, ``aero_gm_db`` (the lower gain margin of the statically
    unstable vehicle), ``bend1_gm_db`` (attenuation of the first bending mode of the channel's plane; negative:
    phase-stabilised), ``min_slosh_gm_db``, ``cl_elastic_zeta_min``, ``cl_bending_zeta_min``, ``cl_slosh_zeta_min``,
    ``cl_max_real``
    [1/s] (> 0: closed loop unstable), ``trim_gimbal_pitch_deg``, ``trim_gimbal_yaw_deg``, ``cg_station_m``,
    ``flutter_speed_mps`` (NaN: none found or not asked for); NaN where a margin does not exist.
    """
    from rocketflex.analysis.stability import closed_loop, eigenmodes
    from rocketflex.design.margins import loop_margins

    setup, index, sample = job
    pr = prepared(setup)
    row: dict[str, float] = {"sample": int(index), "time_s": pr.time, **{k: float(sample[k]) for k in KNOBS}}
    try:
        lm, _ = dispersed_linear_model(setup, sample)
    except AnalysisError as err:          # e.g. trim beyond the gimbal limit: recorded, not fatal to the run
        row["error"] = str(err)
        return row
    modes = eigenmodes(lm)
    mg = loop_margins(lm, pr.gains, channel=setup.channel, modes=modes)

    def num(v):
        return float("nan") if v is None else float(v)

    family = "bend_y" if lay.CHANNEL_PLANE[setup.channel] == "y" else "bend_z"
    recs = [(md, lay.label_record(md["label"])) for md in mg.modes]
    bend = [(r.index, md) for md, r in recs if r.family == family and r.ordinal == 1]
    bend1 = min(bend, key=lambda x: x[0])[1] if bend else None
    slosh = [md["gain_margin_db"] for md, r in recs if r.kind == lay.SLOSH]
    cl = eigenmodes(closed_loop(lm, pr.model, pr.gains))
    mis = (np.radians(sample["thrust_misalignment_pitch_deg"]), np.radians(sample["thrust_misalignment_yaw_deg"]))
    row.update({
        "rigid_gm_db": num(mg.rigid["gain_margin_db"]), "rigid_pm_deg": num(mg.rigid["phase_margin_deg"]),
        "aero_gm_db": num(mg.rigid["aero_gain_margin_db"]),
        "bend1_gm_db": num(bend1["gain_margin_db"]) if bend1 else float("nan"),
        "min_slosh_gm_db": float(min(slosh)) if slosh else float("nan"),
        "cl_elastic_zeta_min": _least_damping(cl, ELASTIC),
        "cl_bending_zeta_min": _least_damping(cl, BENDING),
        "cl_slosh_zeta_min": _least_damping(cl, SLOSH),
        "cl_max_real": float(max(e.eigenvalue.real for e in cl)),
        "trim_gimbal_pitch_deg": float(np.degrees(lm.op.u[0] - mis[0])),
        "trim_gimbal_yaw_deg": float(np.degrees(lm.op.u[1] - mis[1])),
        "cg_station_m": lm.op.conditions["cg_station"],
        "flutter_speed_mps": _flutter_speed(setup, pr, lm) if setup.flutter_speeds > 1 else float("nan"),
    })
    return row


# ------------------------------------------------------------------------------------------------ the run
@dataclass
class MonteCarloResult:
    """The table of a run (one row per sample) and how it was made.

    Attributes
    ----------
    table : pandas.DataFrame
        One row per sample (:func:`evaluate_sample`): ``sample``, ``time_s`` [s], the drawn knob values, the
        metrics (margins [dB, deg], closed-loop damping ratios [-], ``cl_max_real`` [1/s], trim gimbal angles
        [deg], ``cg_station_m`` [m], ``flutter_speed_mps`` [m/s]) and ``error`` for a sample that failed.
    seed : int
        The run's seed.
    setup : Setup
        What every sample shares (vehicle, variant, time, modes, channel, flutter grid).
    dispersion : Dispersion
        The knobs' distributions.
    """

    table: object            # pandas.DataFrame
    seed: int
    setup: Setup
    dispersion: Dispersion

    def to_csv(self, path) -> None:
        """Write :attr:`table` as CSV at full precision (17 significant digits).

        Parameters
        ----------
        path : str or Path
            The CSV file to write.
        """
        self.table.to_csv(path, index=False, float_format="%.17g")


def monte_carlo(vehicle, n: int, *, seed: int = 0, dispersion: Dispersion | None = None, executor=None,
                variant: str = "rigid-elastic-slosh", time: float | None = None, n_modes: dict | None = None,
                channel: str = "pitch", flutter_speeds: int = 0, flutter_max_factor: float = 3.0,
                progress: bool | None = None) -> MonteCarloResult:
    """``n`` dispersed samples of ``vehicle`` at ``time`` (default max q), evaluated on ``executor``.

    ``executor`` is any ``concurrent.futures.Executor`` (see :func:`rocketflex.analysis.parallel.executor`; default
    in-process). The same ``seed`` gives the same table on any number of workers (single-threaded BLAS in each).

    Parameters
    ----------
    vehicle : Vehicle
        The nominal vehicle.
    n : int
        Number of samples (positive).
    seed : int
        Seed of the run (non-negative); sample ``i`` depends only on ``(seed, i)``.
    dispersion : Dispersion, optional
        The knobs' distributions; default ``Dispersion()`` (the typical set).
    executor : concurrent.futures.Executor, optional
        Where the samples are evaluated; default in-process.
    variant : str
        Model variant (:func:`rocketflex.build_model`).
    time : float, optional
        Time of flight [s]; default the time of max q.
    n_modes : dict of str to int, optional
        Elastic modes per family.
    channel : str
        ``"pitch"`` or ``"yaw"``: the loop whose margins are computed.
    flutter_speeds : int
        Number of air speeds of the per-sample flutter-speed grid (0: no flutter speed; at least 2 to compute
        one).
    flutter_max_factor : float
        Top of the flutter-speed grid, as a factor on the nominal air speed [-].
    progress : bool or None
        Show a progress bar on stderr; None (default): on a terminal (:func:`rocketflex.progress.active`).

    Returns
    -------
    MonteCarloResult
        One row per sample with the drawn values and the metrics (units in the column names).

    Raises
    ------
    VehicleError
        For an unknown channel, a bad ``n`` or ``seed``, or a sample with a non-positive scale.
    """
    import pandas as pd

    from rocketflex.analysis.parallel import map_ordered

    if channel not in ("pitch", "yaw"):
        raise VehicleError("channel", channel, "pitch or yaw")
    dispersion = Dispersion() if dispersion is None else dispersion
    samples = draw_samples(dispersion, n, seed)
    setup = Setup(vehicle, variant, None if time is None else float(time),
                  None if n_modes is None else tuple(sorted(n_modes.items())), channel, int(flutter_speeds),
                  float(flutter_max_factor))
    rows = map_ordered(evaluate_sample, [(setup, i, s) for i, s in enumerate(samples)], executor,
                       progress=progress, description="Monte Carlo samples")
    return MonteCarloResult(pd.DataFrame(rows), seed, setup, dispersion)


def summarize(table, columns, *, thresholds: dict | None = None) -> dict:
    """Mean, std, min, max, 1st and 99th percentiles of ``columns`` (NaN rows left out, counted), and the
    fraction of samples meeting each ``thresholds`` entry {column: minimum}."""
    out = {}
    for col in columns:
        v = np.asarray(table[col], dtype=float)
        ok = v[np.isfinite(v)]
        d = {"n": int(ok.size), "n_missing": int(v.size - ok.size)}
        if ok.size:
            d.update(mean=float(ok.mean()), std=float(ok.std(ddof=1)) if ok.size > 1 else 0.0, min=float(ok.min()),
                     max=float(ok.max()), p01=float(np.percentile(ok, 1)), p99=float(np.percentile(ok, 99)))
        if thresholds and col in thresholds:
            d["threshold"] = float(thresholds[col])
            d["fraction_meeting"] = float(np.mean(np.nan_to_num(v, nan=-np.inf) >= thresholds[col]))
        out[col] = d
    return out
