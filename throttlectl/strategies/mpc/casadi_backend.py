"""CasADi backend: the MPC problem written symbolically with ``casadi.Opti``.

Built from the :class:`~throttlectl.strategies.mpc.problem.MPCProblem` (model, settings, terminal weight),
*not* from its QP matrices, so the tests comparing it with the OSQP backend also check the
condensing algebra. Single shooting (the states are expressions of the inputs), so the QP is the
condensed one and suits qpOASES (active set, exact); ``"osqp"`` is accepted as the QP plugin too.
The problem is compiled once with ``Opti.to_function``, which costs ~1 ms less per call than
``opti.solve()`` (``/work/shared/notes/mpc_solvers.md``). The same construction with
``casadi.Opti()`` and ``ipopt``/``fatrop`` is the route to nonlinear MPC on the nonlinear plant.
"""

from __future__ import annotations

import math

import numpy as np

from throttlectl.errors import design_error
from throttlectl.strategies.mpc.osqp_backend import quiet_stdout
from throttlectl.strategies.mpc.problem import MPCProblem
from throttlectl.strategies.mpc.qp import fast_dependence, move_weights
from throttlectl.strategies.mpc.solution import BackendUnavailable, Solution

QP_PLUGINS = ("qpoases", "osqp")


class CasadiBackend:
    """MPC solved through CasADi's conic interface.

    Parameters
    ----------
    problem : MPCProblem
    plugin : {"qpoases", "osqp"}
        CasADi QP plugin.
    """

    name = "casadi"

    def __init__(self, problem: MPCProblem, plugin: str = "qpoases"):
        try:
            import casadi as ca
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise BackendUnavailable("the 'casadi' backend needs casadi (pip install casadi)") \
                from exc
        if plugin not in QP_PLUGINS:
            raise design_error("qp_plugin", f"expected one of {', '.join(QP_PLUGINS)}, got "
                                            f"{plugin!r}")
        if not ca.has_conic(plugin):
            raise BackendUnavailable(f"this casadi build has no {plugin!r} QP plugin")
        self.problem = problem
        self.plugin = plugin
        self.formulation = "condensed"
        with quiet_stdout():  # qpOASES prints its banner when the solver is instantiated
            self._function = _compile(problem, plugin, ca)
        self._ca = ca

    def reset(self) -> None:
        """Nothing to reset here: the compiled function is given no warm start (measured by
        ``benchmarks/mpc_speed.py``: a re-used controller solves as fast as a fresh one)."""

    def solve(self, p: np.ndarray, x0=None, y0=None) -> Solution:
        if not np.all(np.isfinite(p)):
            # CasADi's conic checks its bounds (NaN fails "LBA <= UBA") and, on that exception,
            # prints every input of the QP to the C-level stderr (~4 kB per call, 1.5 MB a run)
            # before raising: never call it with a non-finite parameter.
            return Solution(False, "non-finite QP parameter")
        try:
            with quiet_stdout():  # qpOASES prints its banner when its first QP is created
                moves, ok = self._function(p)
        except RuntimeError as exc:  # a failed solve with error_on_fail
            return Solution(False, f"casadi: {exc}")
        moves = np.asarray(moves, dtype=float).ravel()
        if not bool(float(ok)) or not np.all(np.isfinite(moves)):
            return Solution(False, f"{self.plugin}: not solved")
        return Solution(True, "optimal", moves, moves)


def _compile(problem: MPCProblem, plugin: str, ca):
    """``casadi.qpsol`` on the problem written out in symbols; bounds are constants, the
    parameter enters the expressions."""
    m, s = problem.model, problem.settings
    N, n, pu = s.horizon, m.n_states, m.n_inputs
    ts = m.sample_time_s
    ia, it = m.accel_row, m.shaft_row
    par = ca.SX.sym("p", problem.n_parameters)
    z0, u_prev, u_r, d = par[:n], par[n:n + pu], par[n + pu:n + 2 * pu], par[n + 2 * pu]
    U = ca.SX.sym("u", N * pu)
    soft_j, soft_t = s.soft
    eps_j = ca.SX.sym("eps_jerk") if soft_j else 0
    eps_t = ca.SX.sym("eps_torque") if soft_t else 0
    A, B = ca.DM(m.A), ca.DM(m.B)
    Q, P = ca.DM(problem.Q), ca.DM(problem.P)
    rho = move_weights(m, s)
    bounds = problem.input_bounds
    rates = problem.input_rates
    # Steady motion of the reference (its shaft torque for the absolute torque limit, its fast
    # contribution for the authority).
    Minv = np.linalg.inv(np.eye(n) - m.A)
    z_r = ca.mtimes(ca.DM(Minv @ m.B), u_r) + ca.DM(Minv @ m.E) * d
    tau_r = ca.dot(ca.DM(m.C[it]), z_r) + ca.dot(ca.DM(m.D[it]), u_r) + m.F[it] * d

    def out(z, u_held, row):
        return ca.dot(ca.DM(m.C[row]), z) + ca.dot(ca.DM(m.D[row]), u_held)

    g, lbg, ubg = [], [], []

    def constrain(expr, lo, hi):
        g.append(expr)
        lbg.append(lo)
        ubg.append(hi)

    fast_ks = set(fast_dependence(m, N))
    cost = 0
    z = z0
    a_prev = out(z0, u_prev, ia)
    c_r = ca.dot(ca.DM(m.fast_row), z_r) if m.fast is not None else 0
    c_prev = ca.dot(ca.DM(m.fast_row), z0) + c_r if m.fast is not None else 0
    prev = u_prev
    for k in range(N):
        u = U[k * pu:(k + 1) * pu]
        move = u - prev
        for j in range(pu):
            cost += rho[j] * move[j]**2
            constrain(u[j] + u_r[j], bounds[j, 0], bounds[j, 1])   # absolute request
            if math.isfinite(rates[j]):
                constrain(move[j], -rates[j] * ts, rates[j] * ts)
        z = ca.mtimes(A, z) + ca.mtimes(B, u)
        xi = ca.vertcat(z, u)
        cost += ca.bilin(P if k == N - 1 else Q, xi, xi)
        if soft_j:
            a = out(z, u, ia)
            constrain(a - a_prev - ts * eps_j, -math.inf, ts * s.jerk_max_mps3)
            constrain(a - a_prev + ts * eps_j, -ts * s.jerk_max_mps3, math.inf)
            a_prev = a
        if soft_t:
            tau = out(z, u, it) + tau_r
            constrain(tau - eps_t, -math.inf, s.shaft_torque_max_Nm)
            constrain(tau + eps_t, -s.shaft_torque_max_Nm, math.inf)
        if m.fast is not None:
            c = ca.dot(ca.DM(m.fast_row), z) + c_r
            if k + 1 in fast_ks:
                constrain(c, m.fast.lower_Nm, m.fast.upper_Nm)
                if math.isfinite(m.fast.rate_Nm_per_s):
                    r = m.fast.rate_Nm_per_s * ts
                    constrain(c - c_prev, -r, r)
            c_prev = c
        prev = u
    slacks = [e for e, active in ((eps_j, soft_j), (eps_t, soft_t)) if active]
    for eps in slacks:
        cost += s.slack_weight * eps**2 + s.slack_linear_weight * eps
    x = ca.vertcat(U, *slacks)
    opts = {"error_on_fail": False, "print_time": False}
    if plugin == "qpoases":
        opts.update(printLevel="none", sparse=False)
    else:
        opts["osqp"] = {"verbose": False, "eps_abs": 1e-7, "eps_rel": 1e-7, "polishing": True,
                        "max_iter": 8000}
    solver = ca.qpsol("throttlectl_mpc", plugin, {"x": x, "p": par, "f": cost,
                                                   "g": ca.vertcat(*g)}, opts)
    lbx = np.concatenate([np.full(N * pu, -np.inf), np.zeros(len(slacks))])
    bounds = dict(lbx=lbx, ubx=np.full(x.numel(), np.inf), lbg=np.array(lbg, dtype=float),
                  ubg=np.array(ubg, dtype=float))
    return _Compiled(solver, bounds, N * pu)


class _Compiled:
    """The qpsol function with its constant bounds; returns ``(moves, success)``."""

    def __init__(self, solver, bounds, horizon):
        self.solver = solver
        self.bounds = bounds
        self.horizon = horizon

    def __call__(self, p):
        sol = self.solver(p=p, **self.bounds)
        ok = bool(self.solver.stats().get("success", False))
        return np.asarray(sol["x"]).ravel()[: self.horizon], ok
