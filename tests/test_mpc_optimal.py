"""Independent check of the MPC's QP (issue 12, item 6): on a small instance the plan equals
python-control's ``control.optimal.solve_ocp`` (SLSQP on the same cost and hard limits, built
here from the reduced model alone, not from the QP matrices).

Instance: Example 31.1's reduced control model (ideal torque path), N = 6, hard torque range
and a 1000 N m/s rate limit (10 N m per 10 ms step), no soft limits, Riccati terminal cost; from
the cruise at 3.5 N m, a tip-in to 40 N m (the rate limit binds on the first three moves) and a
small step to 5 N m (no limit binds).
"""

from __future__ import annotations

import numpy as np
import pytest

control = pytest.importorskip("control")
opt = pytest.importorskip("control.optimal")
scipy_optimize = pytest.importorskip("scipy.optimize")

from throttlectl.strategies.mpc.daqp_backend import DAQPBackend  # noqa: E402
from throttlectl.strategies.mpc.model import reduce_model  # noqa: E402
from throttlectl.strategies.mpc.problem import MPCSettings, make_problem  # noqa: E402

TS = 0.01
SETTINGS = MPCSettings(horizon=6, move_weight=1e-5, rate_max_Nm_per_s=1000.0)


def control_optimal_plan(problem, p):
    """The plan ``u~_0..u~_{N-1}`` [N m] of ``control.optimal`` for parameter ``p``.

    State ``xi = (z~, u~_prev)``, input ``u~``: ``xi+ = [[A, 0], [0, 0]] xi + [B; 1] u~``; stage
    cost ``xi'Q xi + rho (u~ - u~_prev)^2`` (the constant ``xi_0'Q xi_0`` does not move the
    minimiser), terminal ``xi_N'P xi_N``; ``M_f - u_r <= u~ <= M_max - u_r`` and
    ``|u~ - u~_prev| <= r Ts``."""
    m, s = problem.model, problem.settings
    n = m.n_states
    A = np.zeros((n + 1, n + 1))
    A[:n, :n] = m.A
    B = np.vstack([m.B, [[1.0]]])
    sys_d = control.ss(A, B, np.eye(n + 1), 0, dt=TS)
    W = np.zeros((n + 2, n + 2))
    W[:n + 1, :n + 1] = problem.Q
    e = np.zeros(n + 2)
    e[n], e[n + 1] = -1.0, 1.0
    W += s.move_weight * np.outer(e, e)

    def stage(x, u):
        v = np.concatenate([x, np.atleast_1d(u)])
        return float(v @ W @ v)

    u_r, dr = p[n + 1], s.rate_max_Nm_per_s * TS
    constraints = [
        opt.input_range_constraint(sys_d, [s.torque_min_Nm - u_r], [s.torque_max_Nm - u_r]),
        (scipy_optimize.LinearConstraint, np.concatenate([np.zeros(n), [-1.0, 1.0]])[None, :],
         [-dr], [dr])]
    res = opt.solve_ocp(sys_d, np.arange(s.horizon + 1) * TS, p[:n + 1], stage, constraints,
                        terminal_cost=lambda x, u: float(x @ problem.P @ x),
                        initial_guess=np.full((1, s.horizon + 1), p[n]),
                        minimize_options={"ftol": 1e-14, "maxiter": 2000}, print_summary=False)
    assert res.success, res.message
    return res.inputs[0, :s.horizon]


@pytest.mark.parametrize("demand_Nm, binding", [(40.0, True), (5.0, False)])
def test_mpc_plan_equals_control_optimal(ex31_1, demand_Nm, binding):
    model = reduce_model(ex31_1, TS)
    problem = make_problem(model, SETTINGS)
    p = problem.parameter(model.steady_state(3.5, 3.5), 3.5, demand_Nm, 3.5)
    sol = DAQPBackend(problem).solve(p)
    assert sol.ok
    n = model.n_states
    moves = np.diff(np.concatenate([[p[n]], sol.moves]))
    dr = SETTINGS.rate_max_Nm_per_s * TS
    assert bool(np.any(np.abs(moves) > dr - 1e-9)) == binding  # the instance tests what it says
    np.testing.assert_allclose(sol.moves, control_optimal_plan(problem, p), atol=1e-3)
