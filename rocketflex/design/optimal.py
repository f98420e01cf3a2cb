r"""Optimal gimbal programs for a pitch manoeuvre on the coupled model (``casadi.Opti`` + IPOPT).

Problem. From the state x0 at time t0 (by default the trimmed operating point), turn the vehicle's pitch attitude
by ``delta_theta`` relative to its free drift in ``duration`` seconds, with the pitch rate back to its initial
value and the command back at its initial value at the end:

    theta(t0 + T) - theta(t0) = omega_z(t0) T + delta_theta,      omega_z(t0 + T) = omega_z(t0),

where theta is the rotation about z_b of the attitude relative to x0's attitude (docs/conventions.md: a positive
``delta_cmd.pitch`` gives a positive moment about +z_b). The decision variable is the pitch command
``delta_cmd.pitch`` (input 0), piecewise linear on N equal intervals of length h = T/N (continuous, so that it
is replayed exactly by :func:`rocketflex.analysis.simulate.simulate` as a CasADi Function of t); the yaw and roll
commands stay at their values in x0's inputs. It minimises the time average

    J = 1/T int_t0^t0+T [ w_s mean_i ((sigma_i - sigma_i0)/s_ref)^2 + w_m mean_k ((M_k - M_k0)/M_ref)^2
                          + w_r (d delta_cmd/dt / r_ref)^2 + w_c ((delta_cmd - u0)/c_ref)^2 ] dt

over the increments of the pitch-plane slosh displacements sigma_i (``slosh.*.y``) and of the pitch-plane bending
moments M_k (``load.Mz.*`` at the model's output stations) from their values at x0, with a small command-rate
penalty (``w_c`` = 0 by default: the command-energy term serves the closed-form check), subject to

    |delta_cmd| <= gimbal_limit,  |delta.<engine>.pitch| <= gimbal_limit,  |delta_dot.*| <= gimbal_rate_limit,
    |wn/(2 zeta) (target - delta)| <= actuator rate limit       (the actuator stays in its linear range),
    |slosh.*| <= slosh_bound,  |load.Mz.*| <= moment_bound      (optional),

at every node and collocation point.

Transcription: direct collocation, Radau IIA of degree d (default 5, order 2d - 1) on every interval. The
coupled model is a semi-explicit index-1 DAE, dx/dt = xdot(t, x, a, u), 0 = R(t, x, a, u), with the
accelerations a algebraic (as in the simulation); states and accelerations at every collocation point are
decision variables, the kinematics are the collocation equations and the residual R = M(x) a - f is an equality
constraint at every point (exact: no mass-matrix inverse anywhere). The vehicle data p(t) are evaluated
numerically at the (fixed) collocation times and enter the model's SX Functions ``xdot_p``, ``residual_p``.
Variables are scaled (x = x_ref(t) + S z, with x_ref the linear drift from x0), the collocation rows by the
state scales and the residual rows by diag(M) times the acceleration scales.

Why linear range: the actuator's demanded rate wn/(2 zeta) (target - delta) is clipped at the rate limit in the
model (``fmin``/``fmax``): keeping it inside the limit keeps the problem smooth and the replay exact.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from rocketflex.casadi_tools import time_interpolant
from rocketflex.eom import layout as lay
from rocketflex.eom.model import CoupledModel, mixing
from rocketflex.errors import RocketflexError, VehicleError

SUCCESS_STATUSES = ("Solve_Succeeded",)


@dataclass
class ManoeuvreSolution:
    """Result of :func:`pitch_manoeuvre`: the solver's report and the optimal trajectory at the nodes.

    Attributes
    ----------
    success : bool
        IPOPT reported ``Solve_Succeeded``.
    return_status : str
        IPOPT's return status.
    iterations : int
        IPOPT's iteration count.
    constraint_violation : float
        IPOPT's final primal infeasibility (scaled problem, dimensionless).
    bound_violation : float
        Largest violation of the physical bounds over every node and collocation point, each relative to its
        bound (0 when all hold) [-].
    objective : float
        The time-averaged objective ``J`` at the solution (dimensionless: every term is normalised).
    terminal_error : tuple of float
        (attitude error [rad], pitch-rate error [rad/s]) of the last node against the target.
    delta_theta : float
        The attitude change asked [rad].
    duration : float
        Manoeuvre time T [s].
    t0 : float
        Start time [s].
    times : (N + 1,) ndarray
        The nodes ``t0 + k h`` (k = 0..N) [s].
    states, accelerations : ndarray
        The full state and accelerations at the nodes (one row per node).
    command : (N + 1,) ndarray
        ``delta_cmd.pitch`` at the nodes (linear in between) [rad].
    inputs0 : ndarray
        The inputs at the start ``u0`` (the yaw and roll commands stay there) [rad].
    point_times, point_states : ndarray
        Every node and collocation point [s] and the state there (for the bound checks).
    theta : (N + 1,) ndarray
        Attitude about z_b relative to x0's, at the nodes [rad].
    slosh : ndarray
        Pitch-plane slosh displacements (nodes x slosh masses) [m].
    moment : ndarray
        Pitch-plane bending moments (nodes x output stations) [N m].
    state_names, slosh_names, moment_names : tuple of str
        Names of the columns of ``states``, ``slosh`` and ``moment``.
    peaks : dict
        The largest |slosh| [m], |bending moment| [N m], |gimbal| [rad] and |command rate| [rad/s] over all
        points (increments from x0 for slosh and moment under ``*_increment``), and ``pitch_authority_rad_s2``.
    solve_time_s : float
        Wall-clock time of the solve [s].
    """

    success: bool
    return_status: str
    iterations: int
    constraint_violation: float
    bound_violation: float
    objective: float
    terminal_error: tuple[float, float]
    delta_theta: float
    duration: float
    t0: float
    times: np.ndarray
    states: np.ndarray
    accelerations: np.ndarray
    command: np.ndarray
    inputs0: np.ndarray
    point_times: np.ndarray
    point_states: np.ndarray
    theta: np.ndarray
    slosh: np.ndarray
    moment: np.ndarray
    state_names: tuple[str, ...]
    slosh_names: tuple[str, ...]
    moment_names: tuple[str, ...]
    peaks: dict = field(default_factory=dict)
    solve_time_s: float = 0.0
    _warm: dict = field(default_factory=dict, repr=False)

    def message(self) -> str:
        """One line: what was asked, what IPOPT said.

        Returns
        -------
        str
            Manoeuvre [deg, s], IPOPT status, iterations and the constraint and bound violations.
        """
        return (f"pitch manoeuvre of {np.degrees(self.delta_theta):.3g} deg in {self.duration:.3g} s at "
                f"t = {self.t0:.3g} s: IPOPT {self.return_status} after {self.iterations} iterations "
                f"(constraint violation {self.constraint_violation:.2e}, bound violation {self.bound_violation:.2e})")

    def command_function(self) -> ca.Function:
        """The optimal inputs as a CasADi Function u(t): pass it as ``inputs=`` to ``simulate``.

        The pitch command is linear between the nodes, the other inputs are held
        (:func:`~rocketflex.analysis.simulate.simulate`).

        Returns
        -------
        casadi.Function
            ``optimal_inputs(t [s]) -> u`` (commands [rad]).
        """
        t = ca.MX.sym("t")
        cmd = time_interpolant("delta_cmd_pitch", self.times, self.command)
        u = ca.vertcat(cmd(t), ca.DM(self.inputs0[1:]))
        return ca.Function("optimal_inputs", [t], [u], ["t"], ["u"])

    def replay(self, model: CoupledModel, *, rtol: float = 1e-9, atol: float = 1e-10):
        """Simulate ``model`` from the solution's first state with its command (output grid = the nodes).

        Parameters
        ----------
        model : CoupledModel
            The model the solution was computed on.
        rtol, atol : float
            IDAS tolerances.

        Returns
        -------
        SimulationResult
            The nonlinear replay from ``t0`` to ``t0 + duration``.
        """
        from rocketflex.analysis.simulate import simulate

        h = self.duration / (len(self.times) - 1)
        return simulate(model, self.t0 + self.duration, t0=self.t0, dt=h, x0=self.states[0],
                        inputs=self.command_function(), rtol=rtol, atol=atol)

    def summary(self) -> dict:
        """The key numbers, JSON-ready (the ``optimal_manoeuvre`` study writes them).

        Returns
        -------
        dict
            ``success``, ``return_status``, ``iterations``, ``constraint_violation``, ``bound_violation``,
            ``objective``, ``delta_theta_deg`` [deg], ``duration_s`` [s], ``t0_s`` [s], ``solve_time_s`` [s],
            ``terminal_attitude_error_rad`` [rad], ``terminal_rate_error_rad_s`` [rad/s] and :attr:`peaks`.
        """
        return {"success": self.success, "return_status": self.return_status, "iterations": self.iterations,
                "constraint_violation": self.constraint_violation, "bound_violation": self.bound_violation,
                "objective": self.objective, "delta_theta_deg": float(np.degrees(self.delta_theta)),
                "duration_s": self.duration, "t0_s": self.t0, "solve_time_s": self.solve_time_s,
                "terminal_attitude_error_rad": self.terminal_error[0],
                "terminal_rate_error_rad_s": self.terminal_error[1], **self.peaks}


def pitch_manoeuvre(model: CoupledModel, delta_theta: float, duration: float, *, t0: float | None = None,
                    x0: np.ndarray | None = None, u0: np.ndarray | None = None, n_intervals: int = 16,
                    degree: int = 5, gimbal_limit: float | None = None, gimbal_rate_limit: float | None = None,
                    slosh_bound: float | None = None, moment_bound: float | None = None,
                    slosh_weight: float = 1.0, moment_weight: float = 1.0, rate_weight: float = 1.0,
                    command_weight: float = 0.0, slosh_scale: float = 0.05, moment_scale: float | None = None,
                    free_end_commands: bool = False, warm_start: ManoeuvreSolution | None = None,
                    max_iter: int = 500, tol: float = 1e-6, expand: bool = True,
                    raise_on_failure: bool = False, ipopt_options: dict | None = None) -> ManoeuvreSolution:
    """Optimal ``delta_cmd.pitch`` program for a pitch manoeuvre (see the module docstring for the problem).

    Parameters
    ----------
    model : CoupledModel
        The equations of motion.
    delta_theta : float
        Attitude change [rad] relative to the free drift.
    duration : float
        Manoeuvre time T [s].
    t0 : float, optional
        Start time [s] (default: max q of the trajectory).
    x0 : ndarray, optional
        Start state (default: the trimmed operating point at t0).
    u0 : ndarray, optional
        Start inputs (default: the trim inputs, else zero) [rad].
    n_intervals : int
        Collocation intervals N.
    degree : int
        Radau degree d.
    gimbal_limit : float, optional
        Gimbal angle bound [rad]; default the actuators' angle limit (the smallest).
    gimbal_rate_limit : float, optional
        Gimbal rate bound [rad/s]; default the actuators' rate limit (the smallest).
    slosh_bound : float, optional
        Bound on |slosh.*| at every point [m].
    moment_bound : float, optional
        Bound on |load.Mz.*| at every point [N m].
    slosh_weight, moment_weight, rate_weight, command_weight : float
        Objective weights ``w_s``, ``w_m``, ``w_r``, ``w_c`` [-] (module docstring).
    slosh_scale : float
        Slosh normalisation ``s_ref`` of the objective [m].
    moment_scale : float, optional
        Moment normalisation ``M_ref`` [N m]; default the moment of the lateral thrust at 1 deg of gimbal over a
        quarter of the vehicle's length.
    free_end_commands : bool
        Let the command start and end anywhere (default: at u0's, so that the actuator starts without a step,
        which the collocation would resolve poorly, and the vehicle ends in its initial equilibrium of moments).
    warm_start : ManoeuvreSolution, optional
        A previous solution (same N and d) whose trajectory, command and multipliers start IPOPT.
    max_iter : int
        IPOPT iteration limit.
    tol : float
        IPOPT convergence tolerance (scaled problem).
    expand : bool
        Expand the NLP to SX before IPOPT (default). False keeps the MX graph of the mapped SX Functions: less
        construction with the exact Hessian (default vehicle, N = 4, d = 3: 5 s instead of 12 s) but slower
        evaluations (8x); worth it only for very large grids with an exact Hessian.
    raise_on_failure : bool
        Raise a one-line :class:`~rocketflex.errors.RocketflexError` instead of returning a solution with
        ``success = False``.
    ipopt_options : dict, optional
        IPOPT options, over the defaults (METIS ordering for MUMPS, tol, print level); for large models
        ``{"hessian_approximation": "limited-memory"}`` (docs/optimal-control.md, "Cost").

    Returns
    -------
    ManoeuvreSolution
        The solver's report and the optimal command [rad] and trajectory at the nodes.
    """
    _check_inputs(model, delta_theta, duration, n_intervals, degree)
    L = model.layout
    nx, na, nu = model.n_x, model.n_a, model.n_u
    nc = len(L.coords)
    gimballed = [e for e in model.vehicle.engines if e.gimballed]
    if x0 is None or t0 is None:
        from rocketflex.analysis.linearize import operating_point

        t0 = float(model.trajectory.time_of_max_q) if t0 is None else float(t0)
        if x0 is None:
            op = operating_point(model, t0)
            x0, u0 = op.x, op.u if u0 is None else u0
    t0 = float(t0)
    x0 = np.asarray(x0, dtype=float).ravel()
    if x0.shape != (nx,):
        raise VehicleError("x0", f"{x0.shape[0]} values", f"{nx} states of the model")
    u0 = np.zeros(nu) if u0 is None else np.asarray(u0, dtype=float).ravel()
    act = [e.actuator for e in gimballed]
    lim = float(gimbal_limit) if gimbal_limit is not None else min(np.radians(a.angle_limit_deg) for a in act)
    act_rate = min(np.radians(a.rate_limit_deg_s) for a in act)
    rate_lim = float(gimbal_rate_limit) if gimbal_rate_limit is not None else act_rate
    for name, val in (("gimbal_limit", lim), ("gimbal_rate_limit", rate_lim), ("slosh_scale", slosh_scale)):
        if not (np.isfinite(val) and val > 0):
            raise VehicleError(name, val, "a positive number")
    T, N, d = float(duration), int(n_intervals), int(degree)
    h = T / N

    # ---------------------------------------------------------------- grid: nodes and Radau points
    tau = np.array(ca.collocation_points(d, "radau"))
    tau_all = np.concatenate([[0.0], tau])
    C, B = _collocation_matrices(tau_all)
    n_pts = N * d + 1                                   # point 0 = t0, then d points per interval (last = node)
    frac = np.concatenate([[0.0], (np.arange(N)[:, None] + tau[None, :]).ravel()])      # (t - t0)/h
    t_pts = t0 + h * frac
    node_cols = np.arange(N + 1) * d
    P = np.column_stack([model.parameters_at(float(t)) for t in t_pts])
    # piecewise-linear command: value at point = interpolation of the node values
    W = np.zeros((N + 1, n_pts))
    W[0, 0] = 1.0
    for k in range(N):
        for j in range(d):
            W[k, 1 + k * d + j] = 1 - tau[j]
            W[k + 1, 1 + k * d + j] = tau[j]
    # derivative at the collocation points of the Lagrange polynomial of each interval
    D = np.zeros((n_pts, N * d))
    for k in range(N):
        for j in range(d):
            for r in range(d + 1):
                D[k * d + r, k * d + j] = C[r, j + 1] / h
    quad = np.zeros(n_pts)                              # quadrature weights of int dt over the Radau points
    for k in range(N):
        quad[1 + k * d:1 + (k + 1) * d] = B[1:] * h

    # ---------------------------------------------------------------- model at x0 and scales
    mm = model.mass_matrix(t0, x0, u0, P[:, 0])
    M0 = np.array(mm[0])
    a0 = np.linalg.solve(M0, np.array(mm[1]).ravel())
    xd0 = np.array(model.xdot_p(t0, x0, a0, u0, P[:, 0])).ravel()
    b_est = _pitch_authority(model, t0, x0, u0, P[:, 0])
    x_ref = x0[:, None] + xd0[:, None] * (t_pts - t0)[None, :]
    a_ref = np.tile(a0[:, None], (1, n_pts))
    sx, sa = _scales(model, T, delta_theta, lim, rate_lim, slosh_scale, a0)
    row_r = np.maximum(np.abs(np.diag(M0)), 1e-9 * np.max(np.abs(np.diag(M0)))) * sa
    c_ref = lim
    ms = moment_scale if moment_scale is not None else _moment_scale(model, t0)

    # ---------------------------------------------------------------- the NLP
    opti = ca.Opti()
    Z = opti.variable(nx, n_pts - 1)
    Za = opti.variable(na, n_pts)
    # the command starts and ends at u0's (no step for the actuator to follow at the start, the vehicle left in
    # its initial equilibrium at the end) unless free_end_commands
    zu_free = opti.variable(1, N + 1 if free_end_commands else N - 1)
    Zu = zu_free if free_end_commands else ca.horzcat(ca.DM.zeros(1, 1), zu_free, ca.DM.zeros(1, 1))
    X = ca.horzcat(ca.DM(x0), ca.DM(x_ref[:, 1:]) + ca.DM(sx) * Z)   # scaled deviations (x0 fixed)
    A = ca.DM(a_ref) + ca.DM(sa) * Za
    cmd_nodes = u0[0] + c_ref * Zu
    cmd_pts = ca.mtimes(cmd_nodes, ca.DM(W))
    U = ca.vertcat(cmd_pts, ca.repmat(ca.DM(u0[1:]), 1, n_pts))
    Tm = ca.DM(t_pts).T
    res = model.residual_p.map(n_pts)(Tm, X, A, U, ca.DM(P))
    opti.subject_to(ca.vec(res / ca.DM(row_r)) == 0)
    cols = slice(1, n_pts)
    xdot = model.xdot_p.map(n_pts - 1)(Tm[:, cols], X[:, cols], A[:, cols], U[:, cols], ca.DM(P[:, 1:]))
    dz = ca.mtimes(Z_full := ca.horzcat(ca.DM.zeros(nx, 1), Z), ca.DM(D))      # d(deviation)/dt, scaled
    coll = dz - (xdot - ca.DM(xd0)) / ca.DM(sx)
    opti.subject_to(ca.vec(coll * T) == 0)
    del Z_full

    # terminal conditions: attitude about z_b relative to x0, and the pitch rate back to its initial value
    q0 = x0[3:7]
    qT = X[3:7, -1]
    rel = _quat_rel(q0, qT)
    theta_T = 2 * ca.atan2(rel[3], rel[0])
    om0 = x0[nc + 5]
    theta_target = om0 * T + delta_theta
    ang_scale = max(abs(delta_theta), 1e-3)
    opti.subject_to((theta_T - theta_target) / ang_scale == 0)
    opti.subject_to((X[nc + 5, -1] - om0) * T / ang_scale == 0)

    # bounds at every point
    opti.subject_to(opti.bounded(-lim, cmd_nodes, lim))
    i_dp = [L.sl_delta.start + 2 * k for k in range(len(gimballed))]
    i_dd = [nc + 6 + L.n_modes + L.n_slosh + i for i in range(L.n_gimbal)]
    opti.subject_to(opti.bounded(-lim / sx[i_dp[0]], ca.vec(Z[i_dp, :] + ca.DM(x_ref[i_dp, 1:] / sx[i_dp, None])),
                                 lim / sx[i_dp[0]]))
    opti.subject_to(opti.bounded(-rate_lim / sx[i_dd[0]],
                                 ca.vec(Z[i_dd, :] + ca.DM(x_ref[i_dd, 1:] / sx[i_dd, None])), rate_lim / sx[i_dd[0]]))
    mix = mixing(model.vehicle)
    lin = []
    for k, e in enumerate(gimballed):
        wn = 2 * np.pi * e.actuator.frequency_hz
        gain = wn / (2 * e.actuator.damping)
        rate_e = np.radians(e.actuator.rate_limit_deg_s)
        targets = ca.mtimes(ca.DM(mix[e.name]), U[0:3, :])
        for dd in range(2):
            idx = L.sl_delta.start + 2 * k + dd
            lin.append(gain * (targets[dd, :] - X[idx, :]) / rate_e)
    lin = ca.vec(ca.horzcat(*lin))
    opti.subject_to(opti.bounded(-1, lin, 1))
    i_sl = list(range(L.sl_slosh.start, L.sl_slosh.stop))
    if slosh_bound is not None and i_sl:
        opti.subject_to(opti.bounded(-1, ca.vec(X[i_sl, 1:]) / slosh_bound, 1))

    # objective
    slosh_y = L.states.pick(quantity="slosh", axis="y")
    mz_idx = lay.pick(lay.model_output_records(model), quantity="load.Mz")
    moment_fn = model.output_subset(mz_idx)
    mom = moment_fn.map(n_pts)(Tm, X, A, U, ca.DM(P)) if mz_idx else ca.DM.zeros(0, n_pts)
    mom0 = np.array(moment_fn(t0, x0, a0, u0, P[:, 0])).ravel() if mz_idx else np.zeros(0)
    if moment_bound is not None and mz_idx:
        opti.subject_to(opti.bounded(-1, ca.vec(mom) / moment_bound, 1))
    integrand = ca.DM.zeros(1, n_pts)
    if slosh_y and slosh_weight:
        ds = (X[slosh_y, :] - ca.DM(x0[slosh_y])) / slosh_scale
        integrand += slosh_weight * ca.sum1(ds**2) / len(slosh_y)
    if mz_idx and moment_weight:
        dm = (mom - ca.DM(mom0)) / ms
        integrand += moment_weight * ca.sum1(dm**2) / len(mz_idx)
    if command_weight:
        integrand += command_weight * ((cmd_pts - u0[0]) / c_ref) ** 2
    J = ca.mtimes(integrand, ca.DM(quad)) / T
    if rate_weight:
        rate = (cmd_nodes[1:] - cmd_nodes[:-1]) / h / rate_lim
        J += rate_weight * ca.sum2(rate**2) * h / T
    opti.minimize(J)

    # ---------------------------------------------------------------- initial guess
    if warm_start is not None and warm_start._warm.get("shape") == (nx, na, N, d):
        w = warm_start._warm
        xg = w["X"]
        # the warm start's attitude history rotated to this problem's start and stretched in rate
        opti.set_initial(Z, (xg[:, 1:] - x_ref[:, 1:]) / sx[:, None])
        opti.set_initial(Za, (w["A"] - a_ref) / sa[:, None])
        opti.set_initial(zu_free, (w["U"] if free_end_commands else w["U"][1:-1]) / c_ref - u0[0] / c_ref)
        if w.get("lam_g") is not None and w["lam_g"].shape[0] == opti.ng:
            opti.set_initial(opti.lam_g, w["lam_g"])
            warm = {"warm_start_init_point": "yes", "warm_start_bound_push": 1e-6, "warm_start_mult_bound_push": 1e-6,
                    "mu_init": 1e-4}
        else:
            warm = {}
    else:
        xg, ag, ug = _default_guess(model, x_ref, a_ref, t_pts, W, t0, T, delta_theta, b_est, u0[0], lim)
        opti.set_initial(Z, (xg[:, 1:] - x_ref[:, 1:]) / sx[:, None])
        opti.set_initial(Za, (ag - a_ref) / sa[:, None])
        opti.set_initial(zu_free, ((ug if free_end_commands else ug[1:-1]) - u0[0]) / c_ref)
        warm = {}
    # METIS ordering for MUMPS: with its default (automatic) choice the KKT factorisations of these banded
    # collocation systems were inaccurate and slow (4x the iterations on the test model, minutes per iteration
    # on the default vehicle)
    opts = {"print_level": 0, "max_iter": int(max_iter), "tol": tol, "constr_viol_tol": 1e-8,
            "mumps_pivot_order": 5, "sb": "yes", **warm, **(ipopt_options or {})}
    opti.solver("ipopt", {"print_time": False, "error_on_fail": False, "expand": bool(expand)}, opts)
    t_start = time.perf_counter()
    try:
        sol = opti.solve_limited()
        val = sol.value
        stats = opti.stats()
    except RuntimeError as err:            # a failure IPOPT reports by an exception: keep its status
        val = opti.debug.value
        try:
            stats = opti.stats()
        except RuntimeError:
            stats = {"return_status": f"error: {str(err).strip().splitlines()[-1][:120]}"}
    elapsed = time.perf_counter() - t_start
    status = str(stats.get("return_status", "unknown"))
    iters = int(stats.get("iter_count", -1))
    inf_pr = stats.get("iterations", {}).get("inf_pr", [np.nan])
    viol = float(inf_pr[-1]) if len(inf_pr) else float("nan")

    Xv = np.array(val(X)).reshape(nx, n_pts)
    Av = np.array(val(A)).reshape(na, n_pts)
    Uv = np.array(val(cmd_nodes)).ravel()
    Mv = np.array(val(mom)).reshape(len(mz_idx), n_pts) if mz_idx else np.zeros((0, n_pts))
    lam_g = np.array(val(opti.lam_g)).ravel() if status in SUCCESS_STATUSES else None
    # physical checks at every point
    U_pts = Uv @ W
    theta_pts = np.array([2 * np.arctan2(*_quat_rel_np(q0, Xv[3:7, i])[[3, 0]]) for i in range(n_pts)])
    lin_v = []
    for k, e in enumerate(gimballed):
        gain = 2 * np.pi * e.actuator.frequency_hz / (2 * e.actuator.damping)
        tgt = mix[e.name] @ np.vstack([U_pts, np.tile(u0[1:3, None], (1, n_pts))])
        for dd in range(2):
            lin_v.append(gain * (tgt[dd] - Xv[L.sl_delta.start + 2 * k + dd]) / np.radians(e.actuator.rate_limit_deg_s))
    checks = [np.max(np.abs(Uv)) / lim - 1, np.max(np.abs(Xv[i_dp])) / lim - 1,
              np.max(np.abs(Xv[i_dd])) / rate_lim - 1, np.max(np.abs(np.array(lin_v))) - 1]
    if slosh_bound is not None and i_sl:
        checks.append(np.max(np.abs(Xv[i_sl])) / slosh_bound - 1)
    if moment_bound is not None and mz_idx:
        checks.append(np.max(np.abs(Mv)) / moment_bound - 1)
    bound_violation = float(max(0.0, *checks))
    term = (float(theta_pts[-1] - theta_target), float(Xv[nc + 5, -1] - om0))
    cmd_rate = np.diff(Uv) / h
    peaks = {
        "max_slosh_m": float(np.max(np.abs(Xv[slosh_y]))) if slosh_y else 0.0,
        "max_slosh_increment_m": float(np.max(np.abs(Xv[slosh_y] - x0[slosh_y, None]))) if slosh_y else 0.0,
        "max_bending_moment_nm": float(np.max(np.abs(Mv))) if mz_idx else 0.0,
        "max_bending_moment_increment_nm": float(np.max(np.abs(Mv - mom0[:, None]))) if mz_idx else 0.0,
        "max_gimbal_rad": float(np.max(np.abs(Xv[i_dp]))),
        "max_command_rad": float(np.max(np.abs(Uv))),
        "max_command_rate_rad_s": float(np.max(np.abs(cmd_rate))) if len(cmd_rate) else 0.0,
        "pitch_authority_rad_s2": float(b_est),
    }
    result = ManoeuvreSolution(
        success=status in SUCCESS_STATUSES, return_status=status, iterations=iters, constraint_violation=viol,
        bound_violation=bound_violation, objective=float(val(J)), terminal_error=term,
        delta_theta=float(delta_theta), duration=T, t0=t0, times=t_pts[node_cols], states=Xv[:, node_cols].T,
        accelerations=Av[:, node_cols].T, command=Uv, inputs0=u0.copy(), point_times=t_pts, point_states=Xv.T,
        theta=theta_pts[node_cols], slosh=Xv[slosh_y][:, node_cols].T, moment=Mv[:, node_cols].T,
        state_names=L.states.names, slosh_names=tuple(L.states.names[i] for i in slosh_y),
        moment_names=tuple(model.output_names[i] for i in mz_idx), peaks=peaks, solve_time_s=elapsed,
        _warm={"shape": (nx, na, N, d), "X": Xv, "A": Av, "U": Uv, "lam_g": lam_g})
    if raise_on_failure and not result.success:
        raise RocketflexError(result.message())
    return result


def duration_sweep(model: CoupledModel, delta_theta: float, durations, **kwargs) -> list[ManoeuvreSolution]:
    """:func:`pitch_manoeuvre` for each duration in turn, each warm-started from the previous success.

    A trade of peak slosh and bending moment against manoeuvre time. The first duration starts from the default
    (or the ``warm_start`` given); a warm start that fails is retried from the default start.

    Parameters
    ----------
    model : CoupledModel
        The equations of motion.
    delta_theta : float
        Attitude change [rad] relative to the free drift.
    durations : iterable of float
        Manoeuvre times T [s], solved in this order.
    **kwargs : dict, optional
        Further arguments of :func:`pitch_manoeuvre` (``warm_start`` starts the first solve).

    Returns
    -------
    list of ManoeuvreSolution
        One solution per duration, in order (``success`` False where IPOPT failed).
    """
    out: list[ManoeuvreSolution] = []
    prev = kwargs.pop("warm_start", None)
    for T in durations:
        sol = pitch_manoeuvre(model, delta_theta, float(T), warm_start=prev, **kwargs)
        if not sol.success and prev is not None:          # warm start from a far problem: retry cold
            sol = pitch_manoeuvre(model, delta_theta, float(T), **kwargs)
        out.append(sol)
        prev = sol if sol.success else prev
    return out


# ------------------------------------------------------------------------------------------------ helpers
def _check_inputs(model, delta_theta, duration, n_intervals, degree):
    if not any(e.gimballed for e in model.vehicle.engines):
        raise VehicleError("engines", model.vehicle.name, "a vehicle with a gimballed engine")
    if not (isinstance(delta_theta, (int, float)) and np.isfinite(delta_theta)):
        raise VehicleError("delta_theta", delta_theta, "a finite attitude change [rad]")
    if not (isinstance(duration, (int, float)) and np.isfinite(duration) and duration > 0):
        raise VehicleError("duration", duration, "a positive manoeuvre time [s]")
    if not (isinstance(n_intervals, (int, np.integer)) and n_intervals >= 2):
        raise VehicleError("n_intervals", n_intervals, "an integer >= 2")
    if not (isinstance(degree, (int, np.integer)) and 1 <= degree <= 9):
        raise VehicleError("degree", degree, "an integer from 1 to 9")


def _collocation_matrices(tau_all: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """C[r, j] = dl_r/dtau at tau_j (Lagrange basis on tau_all) and B[j] = int_0^1 l_j dtau."""
    n = len(tau_all)
    C = np.zeros((n, n))
    B = np.zeros(n)
    for r in range(n):
        coeff = np.array([1.0])
        for s in range(n):
            if s != r:
                coeff = np.convolve(coeff, [1.0, -tau_all[s]]) / (tau_all[r] - tau_all[s])
        poly = np.poly1d(coeff)
        der = np.polyder(poly)
        for j in range(n):
            C[r, j] = der(tau_all[j])
        B[r] = np.polyint(poly)(1.0)
    return C, B


def _quat_rel(q0: np.ndarray, q):
    """conj(q0) (x) q (the attitude relative to x0's)."""
    a0, a1, a2, a3 = q0[0], -q0[1], -q0[2], -q0[3]
    b0, b1, b2, b3 = q[0], q[1], q[2], q[3]
    return ca.vertcat(a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3, a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
                      a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1, a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0)


def _quat_rel_np(q0, q) -> np.ndarray:
    return _quat_mul_np(np.array([q0[0], -q0[1], -q0[2], -q0[3]]), q)


def _pitch_authority(model, t, x, u, p) -> float:
    """d(omega_z dot)/d(delta_cmd.pitch), gimbals settled at the command (central difference of a = M^-1 f)."""
    L = model.layout
    nc = len(L.coords)
    n_g = len(L.gimbals)
    eps = 1e-4
    acc = []
    for s in (1.0, -1.0):
        xs = x.copy()
        xs[[L.sl_delta.start + 2 * k for k in range(n_g)]] += s * eps
        us = u.copy()
        us[0] += s * eps
        out = model.mass_matrix(t, xs, us, p)
        acc.append(np.linalg.solve(np.array(out[0]), np.array(out[1]).ravel()))
    return float((acc[0][5] - acc[1][5]) / (2 * eps)) if nc else 0.0


def _scales(model, T, delta_theta, lim, rate_lim, slosh_scale, a0):
    """Scales of the state deviations from the linear drift and of the accelerations (rough magnitudes)."""
    L = model.layout
    w = max(abs(delta_theta), 1e-3) / T                      # typical rate of the manoeuvre
    sx = np.ones(len(L.states))
    for block, scale in (("r_L", max(1.0, 10.0 * T**2)), ("q", max(abs(delta_theta), 1e-3)), ("eta", 1e-2),
                         ("slosh", slosh_scale), ("delta", lim), ("v_b", max(1.0, 10.0 * T)), ("omega_b", 2 * w),
                         ("eta_dot", 1e-1), ("slosh_dot", slosh_scale * 4.0), ("delta_dot", rate_lim)):
        sx[L.block(block)] = scale
    sa = np.abs(sx[L.block("v_b").start:]) * 4.0 / T       # the accelerations, in the order of the speeds
    sa[L.sl("eta_dot")] = 10.0
    sa[L.sl("slosh_dot")] = slosh_scale * 20.0
    sa[L.sl("delta_dot")] = rate_lim * 50.0
    return sx, sa


def _moment_scale(model, t) -> float:
    """Moment of the lateral thrust component at 1 deg of gimbal over a quarter of the vehicle's length [N m]."""
    thrust = sum(e.thrust_vac for e in model.vehicle.burning_engines(t))
    return max(thrust, 1.0) * np.sin(np.radians(1.0)) * model.vehicle.length / 4


def _default_guess(model, x_ref, a_ref, t_pts, W, t0, T, delta_theta, b, c0, lim):
    """The rigid double integrator's minimum-energy solution: theta = dtheta (3 s^2 - 2 s^3), command
    c0 + theta''/b clipped to the gimbal limit, gimbals at the command."""
    L = model.layout
    nc = len(L.coords)
    s = (t_pts - t0) / T
    theta = delta_theta * (3 * s**2 - 2 * s**3)
    acc = delta_theta * (6 - 12 * s) / T**2
    xg, ag = x_ref.copy(), a_ref.copy()
    for i in range(len(t_pts)):
        rot = np.array([np.cos(theta[i] / 2), 0.0, 0.0, np.sin(theta[i] / 2)])
        xg[3:7, i] = _quat_mul_np(x_ref[3:7, i], rot)
    xg[nc + 5] += delta_theta * (6 * s - 6 * s**2) / T
    ag[5] += acc
    nodes = W.shape[0]
    s_nodes = np.linspace(0.0, 1.0, nodes)
    ug = c0 + (np.clip(delta_theta * (6 - 12 * s_nodes) / T**2 / b, -0.5 * lim, 0.5 * lim) if b else 0.0 * s_nodes)
    u_pts = ug @ W
    for k in range(len(L.gimbals)):
        xg[L.sl_delta.start + 2 * k] = x_ref[L.sl_delta.start + 2 * k] + (u_pts - c0)
    return xg, ag, ug


def _quat_mul_np(a, b) -> np.ndarray:
    a0, a1, a2, a3 = a
    b0, b1, b2, b3 = b
    return np.array([a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3, a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
                     a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1, a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0])
