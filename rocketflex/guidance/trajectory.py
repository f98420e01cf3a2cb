"""Point-mass (3-DOF) nominal ascent in the launch plane.

Flat Earth, launch frame L: x_L up, y_L downrange. The vehicle is a point of mass m(t) (from the draining
timeline) with its body axis at the pitch angle theta(t) from the vertical toward downrange:

    m dv/dt = T(h) e_b - D_A e_b + N e_n - m g e_x,     T(h) = sum_burning (T_vac - p(h) A_exit)

with axial force D_A = q S C_A(M), normal force N = q S C_N_alpha(M) alpha (alpha = theta minus the
flight-path angle of the air-relative velocity, from the vertical), q = rho V^2 / 2.

Pitch program. ``gravity-turn``: vertical rise, then a linear kick to ``kick_angle_deg`` over
``kick_duration``; after the kick the attitude relaxes to the air-relative velocity direction,
d theta/dt = (gamma - theta)/tau with tau = 3 s, i.e. a zero-angle-of-attack gravity turn without a jump
in attitude. ``table``: theta(t) interpolated from the vehicle's table. The nominal trajectory ignores
wind (the 6-DOF simulation flies through it). The result tabulates altitude, speed, Mach, dynamic pressure,
axial acceleration (specific force along the body axis, (T - D_A)/m) and attitude against time.

Max q is defined once, here: :attr:`NominalTrajectory.max_q`, the sample of this no-wind ascent's table with the
largest dynamic pressure (``time_of_max_q`` is its time). Everything "at max q" (the default ``--time`` of
``linearize``, ``sweep``, ``flutter``, ``margins``; the report; the studies) is at that time. A model evaluated
there with the vehicle's wind profile (a trimmed operating point, a simulated flight) flies at a different
airspeed and so a different dynamic pressure: on the default vehicle 44.9 kPa at Mach 1.69 against the nominal
41.9 kPa at Mach 1.63: near 11 km the wind (33 m/s) blows mostly against the flight direction
(docs/conventions.md, "Max q").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from scipy.integrate import solve_ivp

from rocketflex.aero.atmosphere import us76
from rocketflex.aero.strips import reference_area, total_cn_alpha
from rocketflex.aero.tables import AxialForceTable
from rocketflex.errors import AnalysisError
from rocketflex.vehicle.mass import MassModel
from rocketflex.vehicle.schema import G0, Vehicle

RELAX_TIME = 3.0
#: bound on right-hand-side evaluations per second of flight (and at least MIN_EVALUATIONS per interval): the
#: ascents of the built-in vehicles and the vehicle-format example take 6 to 9.3 per second, a coast down to
#: ground impact 15 (measured); 200 is 13 times the most, so only a stalled integration (issue 16, item 5: an
#: unbounded chatter) reaches it, in seconds instead of never
EVALUATIONS_PER_SECOND = 200
MIN_EVALUATIONS = 2000


@dataclass(frozen=True)
class Environment:
    """Ambient state at an altitude, honouring the vehicle's no-atmosphere switch."""

    density: float
    pressure: float
    speed_of_sound: float


def environment(vehicle: Vehicle, altitude: float) -> Environment:
    if not vehicle.flight.atmosphere:
        return Environment(0.0, 0.0, 340.0)
    s = us76(altitude)
    return Environment(float(s.density), float(s.pressure), float(s.speed_of_sound))


def thrust_total(vehicle: Vehicle, t: float, pressure: float) -> float:
    """Sum of burning engines' thrust along their axes [N] at ambient pressure ``pressure`` [Pa]."""
    return sum(e.thrust(pressure) for e in vehicle.burning_engines(t))


@dataclass(frozen=True)
class MaxQ:
    """Maximum dynamic pressure of the nominal ascent (no wind): the table sample with the largest q.

    Attributes
    ----------
    time : float
        Time of flight [s].
    dynamic_pressure : float
        Dynamic pressure ``rho V^2 / 2`` [Pa].
    mach : float
        Mach number [-].
    altitude : float
        Altitude above sea level [m].
    speed : float
        Air-relative speed without wind (= inertial) [m/s].
    source : str
        ``"nominal ascent, no wind"`` (class constant).
    """

    time: float                   # s
    dynamic_pressure: float       # Pa
    mach: float
    altitude: float               # m
    speed: float                  # m/s, air-relative without wind (= inertial)

    source = "nominal ascent, no wind"


@dataclass(frozen=True)
class NominalTrajectory:
    """Tabulated nominal ascent; every array has the length of ``times``.

    Attributes
    ----------
    times : (n,) ndarray
        Time of flight [s], every ``dt`` to ``t_final``.
    altitude : (n,) ndarray
        Altitude above sea level [m] (launch altitude included).
    downrange : (n,) ndarray
        Downrange distance [m].
    speed : (n,) ndarray
        Air-relative speed (no wind) [m/s].
    velocity : (n, 2) ndarray
        Velocity in the launch frame ``(x_up, y_downrange)`` [m/s].
    mach : (n,) ndarray
        Mach number [-].
    dynamic_pressure : (n,) ndarray
        Dynamic pressure ``rho V^2 / 2`` [Pa].
    axial_accel : (n,) ndarray
        Specific force along the body axis ``(T - D_A) / m`` [m/s^2].
    pitch : (n,) ndarray
        Attitude: body axis from the vertical toward downrange [rad].
    flight_path : (n,) ndarray
        Flight-path angle: velocity from the vertical [rad].
    mass : (n,) ndarray
        Mass [kg].
    thrust : (n,) ndarray
        Total thrust of the burning engines [N].
    extras : dict
        Further named arrays (empty for :func:`nominal_trajectory`).
    """

    times: np.ndarray
    altitude: np.ndarray          # m
    downrange: np.ndarray         # m
    speed: np.ndarray             # m/s, air-relative (no wind)
    velocity: np.ndarray          # (n, 2) launch-frame (x_up, y_downrange) m/s
    mach: np.ndarray
    dynamic_pressure: np.ndarray  # Pa
    axial_accel: np.ndarray       # m/s^2, specific force along the body axis
    pitch: np.ndarray             # rad, body axis from vertical toward downrange
    flight_path: np.ndarray       # rad, velocity from vertical
    mass: np.ndarray              # kg
    thrust: np.ndarray            # N
    extras: dict = field(default_factory=dict)

    @cached_property
    def max_q(self) -> MaxQ:
        """Max q of this no-wind ascent (the module docstring says why a windy flight differs)."""
        i = int(np.argmax(self.dynamic_pressure))
        return MaxQ(float(self.times[i]), float(self.dynamic_pressure[i]), float(self.mach[i]),
                    float(self.altitude[i]), float(self.speed[i]))

    @property
    def time_of_max_q(self) -> float:
        """Time of :attr:`max_q` [s]."""
        return self.max_q.time

    def at(self, t: float) -> dict[str, float]:
        """Every tabulated quantity interpolated at time t.

        Parameters
        ----------
        t : float
            Time of flight [s] (clamped to the table's range).

        Returns
        -------
        dict of str to float
            ``altitude`` [m], ``downrange`` [m], ``speed`` [m/s], ``mach`` [-], ``dynamic_pressure`` [Pa],
            ``axial_accel`` [m/s^2], ``pitch`` [rad], ``flight_path`` [rad], ``mass`` [kg], ``thrust`` [N]
            (linear interpolation).
        """
        names = ("altitude", "downrange", "speed", "mach", "dynamic_pressure", "axial_accel", "pitch",
                 "flight_path", "mass", "thrust")
        return {n: float(np.interp(t, self.times, getattr(self, n))) for n in names}

    def pitch_rate(self, t: float) -> float:
        """Nominal pitch rate ``d pitch / dt`` at time ``t``.

        Parameters
        ----------
        t : float
            Time of flight [s].

        Returns
        -------
        float
            Pitch rate [rad/s] (finite differences of the table, interpolated linearly).
        """
        return float(np.interp(t, self.times, np.gradient(self.pitch, self.times)))

    def to_dataframe(self):
        """The table as a pandas DataFrame, one row per time.

        Returns
        -------
        pandas.DataFrame
            Columns ``time_s``, ``altitude_m``, ``downrange_m``, ``speed_mps``, ``mach``,
            ``dynamic_pressure_pa``, ``axial_accel_mps2``, ``pitch_deg``, ``flight_path_deg``, ``mass_kg``
            (units in the names).
        """
        import pandas as pd

        return pd.DataFrame({"time_s": self.times, "altitude_m": self.altitude, "downrange_m": self.downrange,
                             "speed_mps": self.speed, "mach": self.mach, "dynamic_pressure_pa": self.dynamic_pressure,
                             "axial_accel_mps2": self.axial_accel, "pitch_deg": np.degrees(self.pitch),
                             "flight_path_deg": np.degrees(self.flight_path), "mass_kg": self.mass})


def nominal_trajectory(vehicle: Vehicle, t_final: float | None = None, dt: float = 0.5,
                       mass_model: MassModel | None = None) -> NominalTrajectory:
    """Integrate the point-mass ascent and tabulate it every ``dt`` seconds.

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle (its engines, aero data, pitch program and flight switches).
    t_final : float, optional
        End of the ascent [s]; default :attr:`Vehicle.t_final`.
    dt : float
        Table interval [s] (``t_final`` is added when it is not a multiple).
    mass_model : MassModel, optional
        The vehicle's mass model, if already built.

    Returns
    -------
    NominalTrajectory
        The tabulated no-wind ascent (SI units, angles in rad).

    Raises
    ------
    AnalysisError
        If the vehicle never leaves the pad (under gravity), falls back below it (also: ``t_final`` past ground
        impact), or the integration fails or stalls.
    """
    mm = mass_model or MassModel(vehicle)
    t_final = t_final or vehicle.t_final
    prog = vehicle.flight.pitch_program
    ca = AxialForceTable(np.array(vehicle.aero.axial_mach), np.array(vehicle.aero.axial_ca))
    s_ref = reference_area(vehicle)
    cn_alpha = total_cn_alpha(vehicle)
    g = G0 if vehicle.flight.gravity else 0.0
    h0 = vehicle.flight.launch_altitude
    t_kick_end = prog.vertical_time + prog.kick_duration

    def forces(t, y, phase_t=None):
        # phase_t: a time inside the integration interval that decides which engines burn, so that the
        # solver's stages at an interval's end (a cutoff) still see the interval's own burning set
        x, r, vx, vy, theta = y
        env = environment(vehicle, h0 + x)
        v = math.hypot(vx, vy)
        gamma = math.atan2(vy, vx) if v > 1e-3 else 0.0
        q = 0.5 * env.density * v * v
        mach = v / env.speed_of_sound
        thrust = thrust_total(vehicle, t if phase_t is None else phase_t, env.pressure)
        axial = q * s_ref * float(ca.evaluate(mach))
        normal = q * s_ref * cn_alpha * _wrap(theta - gamma) if v > 1e-3 else 0.0
        return env, v, gamma, q, mach, thrust, axial, normal

    def rhs(t, y, phase_t):
        """Right-hand side on one interval between breaks; ``phase_t`` (its midpoint) selects the pitch-program
        phase and the burning engines, so the stages evaluated at the interval's ends use the interval's law."""
        x, r, vx, vy, theta = y
        env, v, gamma, q, mach, thrust, axial, normal = forces(t, y, phase_t)
        m = float(mm.mass(t))
        eb = (math.cos(theta), math.sin(theta))
        en = (-math.sin(theta), math.cos(theta))
        ax = ((thrust - axial) * eb[0] - normal * en[0]) / m - g
        ay = ((thrust - axial) * eb[1] - normal * en[1]) / m
        if x <= 0 and vx <= 0 and ax < 0:      # held on the pad until thrust exceeds weight (any time)
            ax, ay = 0.0, 0.0
        if prog.kind == "table":
            dtheta = 0.0
        elif phase_t < prog.vertical_time:
            dtheta = 0.0
        elif phase_t < t_kick_end:
            dtheta = math.radians(prog.kick_angle_deg) / prog.kick_duration
        else:
            dtheta = _wrap(gamma - theta) / RELAX_TIME
        return [vx, vy, ax, ay, dtheta]

    times = np.arange(0.0, t_final + 1e-9, dt)
    if times[-1] < t_final:
        times = np.append(times, t_final)
    breaks = sorted({0.0, t_final, prog.vertical_time, t_kick_end}
                    | {e.cutoff_time for e in vehicle.engines} | {e.ignition_time for e in vehicle.engines})
    breaks = [b for b in breaks if 0.0 <= b <= t_final]
    y = np.array([0.0, 0.0, 0.0, 0.0, _table_pitch(prog, 0.0)])
    rows = [y]
    for a, b in zip(breaks[:-1], breaks[1:], strict=True):
        grid = times[(times > a) & (times <= b)]
        if b - a <= 0 or grid.size == 0:
            continue
        budget = _Budget(max(MIN_EVALUATIONS, int(EVALUATIONS_PER_SECOND * (b - a))))
        try:
            sol = solve_ivp(budget.wrap(rhs), (a, b), y, t_eval=grid, rtol=1e-8, atol=1e-6, max_step=1.0,
                            args=(0.5 * (a + b),), events=_below_pad)
        except _Stalled as err:
            raise AnalysisError(f"the nominal ascent of '{vehicle.name}' stalled at t = {err.t:.3f} s: "
                                f"{budget.limit} evaluations on [{a:g}, {b:g}] s without reaching {b:g} s") from None
        if sol.status == 1:
            t_ground = float(sol.t_events[0][0])
            burn_end = vehicle.burn_end
            if burn_end is not None and t_ground > burn_end:
                raise AnalysisError(f"the nominal ascent of '{vehicle.name}' reaches the ground at t = "
                                    f"{t_ground:.1f} s, after its last engine cutoff at {burn_end:g} s: t_final = "
                                    f"{t_final:g} s is past ground impact (expected at most {t_ground:.1f} s)")
            raise AnalysisError(f"the nominal ascent of '{vehicle.name}' falls back below the launch pad at "
                                f"t = {t_ground:.1f} s: its thrust or pitch program cannot fly it")
        if not sol.success:
            raise AnalysisError(f"nominal ascent of '{vehicle.name}' failed on [{a:g}, {b:g}] s: {sol.message}")
        rows.extend(sol.y.T)
        y = sol.y[:, -1]
    states = np.array(rows)
    if vehicle.flight.gravity and not np.any(states[:, 0] > 0.0):
        # the pad hold kept it there throughout: no flight (rocketflex.vehicle.mass.check_lift_off refuses such a
        # vehicle file at load; this is the same verdict for one built in Python)
        raise AnalysisError(f"the nominal ascent of '{vehicle.name}' never leaves the launch pad in {t_final:g} s: "
                            "its thrust does not exceed its weight (expected a thrust-to-weight above 1 at an "
                            "ignition)")
    if prog.kind == "table":
        states[:, 4] = [_table_pitch(prog, t) for t in times]
    out = {k: [] for k in ("v", "gamma", "q", "mach", "thrust", "axial", "mass")}
    for t, yy in zip(times, states, strict=True):
        if prog.kind == "table":
            yy = yy.copy()
            yy[4] = _table_pitch(prog, t)
        _, v, gamma, q, mach, thrust, axial, _ = forces(t, yy)
        for k, val in zip(("v", "gamma", "q", "mach", "thrust", "axial"), (v, gamma, q, mach, thrust, axial),
                          strict=True):
            out[k].append(val)
        out["mass"].append(float(mm.mass(t)))
    mass = np.array(out["mass"])
    thrust = np.array(out["thrust"])
    return NominalTrajectory(
        times=times, altitude=h0 + states[:, 0], downrange=states[:, 1], speed=np.array(out["v"]),
        velocity=states[:, 2:4], mach=np.array(out["mach"]), dynamic_pressure=np.array(out["q"]),
        axial_accel=(thrust - np.array(out["axial"])) / mass, pitch=states[:, 4],
        flight_path=np.array(out["gamma"]), mass=mass, thrust=thrust)


class _Stalled(Exception):
    def __init__(self, t: float):
        self.t = t


class _Budget:
    """Counts a right-hand side's evaluations and raises :class:`_Stalled` past ``limit``."""

    def __init__(self, limit: int):
        self.limit = limit
        self.count = 0

    def wrap(self, f):
        def counted(t, y, *args):
            self.count += 1
            if self.count > self.limit:
                raise _Stalled(t)
            return f(t, y, *args)
        return counted


def _wrap(angle: float) -> float:
    """``angle`` wrapped to [-pi, pi): the difference of two directions. ``gamma = atan2(vy, vx)`` jumps by 2 pi
    when a falling vehicle's velocity passes the downward vertical (vy changes sign with vx < 0); unwrapped,
    alpha and the attitude relaxation jumped with it and the solver chattered there with ever smaller steps,
    never reaching t_final (issue 16, item 5)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def _below_pad(t, y, phase_t) -> float:
    """Event: 1 m below the launch pad (the pad hold keeps a vehicle that cannot lift off at 0)."""
    return y[0] + 1.0


_below_pad.terminal = True
_below_pad.direction = -1


def _table_pitch(prog, t: float) -> float:
    if prog.kind != "table":
        return 0.0
    return math.radians(float(np.interp(t, prog.time, prog.pitch_deg)))
