"""MPC diagnostics and fallback (issue 12, item 4).

* A hard-limit violation is counted on the QP's answer *before* the projection onto the limits
  (the count after it is 0 by construction), checked against a recount from the raw solutions.
* On a solver failure the command follows a ZV shaper on the design mode that has run on the
  demand all along, not the raw demand.
* Only the solver's own errors are caught: a programming error in a backend propagates.
"""

from __future__ import annotations

import numpy as np
import osqp
import pytest

from throttlectl.strategies.mpc.controller import MPCController
from throttlectl.strategies.mpc.osqp_backend import OSQPBackend, OSQPOptions
from throttlectl.strategies.mpc.problem import MPCSettings
from throttlectl.studies.case import Case
from throttlectl.studies.pipeline import run_case

TS = 0.01
SETTINGS = MPCSettings(horizon=30, move_weight=1e-5, jerk_max_mps3=30.0,
                       shaft_torque_max_Nm=45.0)
LOOSE = OSQPOptions(eps_abs=1e-3, eps_rel=1e-3, polishing=False)
"""OSQP's default tolerances without polishing: moves up to ~1 N m off while saturated
(/work/shared/notes/mpc_solvers.md), i.e. beyond the hard limits they saturate at."""


class Recorder:
    """Passes the solves through and keeps each step's parameter and solution."""

    def __init__(self, inner):
        self.inner, self.log = inner, []
        self.formulation = inner.formulation

    def solve(self, p, x0=None, y0=None):
        sol = self.inner.solve(p, x0, y0)
        self.log.append((p.copy(), sol))
        return sol


def test_violations_counted_before_projection(ex31_1):
    ctl = MPCController(ex31_1, SETTINGS, TS, backend="osqp")
    ctl.backend = rec = Recorder(OSQPBackend(ctl.problem, "condensed", LOOSE))
    res = run_case(Case(ex31_1, strategy=ctl))
    d = res.diagnostics
    # Recount from the raw first moves: u = u_ref + u~_0 against [M_f, M_max] and the rate limit
    # around the previous command u_prev = u_ref + u~_prev (the parameter's entries).
    n = ctl.model.n_states
    dr = SETTINGS.rate_max_Nm_per_s * TS
    tol = 1e-6
    excess = []
    for p, sol in rec.log:
        assert sol.ok
        u_ref = p[n + 1]
        u, u_prev = u_ref + sol.moves[0], u_ref + p[n]
        lo = max(SETTINGS.torque_min_Nm, u_prev - dr)
        hi = min(SETTINGS.torque_max_Nm, u_prev + dr)
        excess.append(max(lo - u, u - hi, 0.0))
    excess = np.array(excess)
    assert (excess > tol).sum() > 0, "the loose solver broke no limit: the test is void"
    assert d["constraint_violations"] == (excess > tol).sum()
    assert d["max_violation_Nm"] == pytest.approx(excess.max(), rel=1e-9)
    assert d["limit_projections"] == d["constraint_violations"]  # no fallback command here
    # ... and nothing beyond the limits reached the engine.
    cmd = res.result.signals["torque_command_Nm"][1::10]
    assert cmd.max() <= SETTINGS.torque_max_Nm + tol
    assert np.abs(np.diff(cmd)).max() <= dr + tol


def test_exact_solver_no_violation(ex31_1):
    ctl = MPCController(ex31_1, SETTINGS, TS, backend="daqp")
    d = run_case(Case(ex31_1, strategy=ctl)).diagnostics
    assert d["constraint_violations"] == 0 and d["max_violation_Nm"] == 0.0


def _raising_solve(*args, **kwargs):
    raise osqp.OSQPException(osqp.SolverError.OSQP_DATA_VALIDATION_ERROR)


def test_solver_error_falls_back_to_the_shaper(ex31_1, monkeypatch):
    """OSQP raising its own error at every step: every command is the fallback ZV shaper's,
    i.e. exactly what the ``zv_auto`` controller file commands on the same plant and mode."""
    ctl = MPCController(ex31_1, SETTINGS, TS, backend="osqp",
                        fallback_mode=ex31_1.modes().shuffle_mode)
    monkeypatch.setattr(osqp.OSQP, "solve", _raising_solve)  # every instance
    res = run_case(Case(ex31_1, strategy=ctl))
    d = res.diagnostics
    steps = len(ctl.solve_times_s)
    assert d["solver_failures"] == steps == d["fallback_shaper"]
    assert "osqp" in ctl.last_status
    zv = run_case(Case(ex31_1, strategy="zv_auto"))
    cmd, ref = (r.result.signals["torque_command_Nm"] for r in (res, zv))
    assert np.abs(ref - zv.result.signals["torque_demand_Nm"]).max() > 1.0  # not the demand
    np.testing.assert_allclose(cmd, ref, atol=1e-9)


def test_programming_error_surfaces(ex31_1, monkeypatch):
    ctl = MPCController(ex31_1, SETTINGS, TS, backend="osqp")

    def broken(*args, **kwargs):
        raise TypeError("a bug, not a solver failure")

    monkeypatch.setattr(osqp.OSQP, "solve", broken)
    with pytest.raises(TypeError, match="a bug"):
        run_case(Case(ex31_1, strategy=ctl))


def test_reset_controller_runs_as_a_fresh_one(ex31_1):
    """OSQP keeps its iterates and adapted rho between solves; ``reset`` must clear them, so a
    second run of the same controller repeats the first one solve by solve (same iteration
    counts, same commands; before the fix its median step took ~1500 iterations against 25)."""
    ctl = MPCController(ex31_1, SETTINGS, TS, backend="osqp")
    inner = ctl.backend.solve
    iterations = []

    def counting(p, x0=None, y0=None):
        sol = inner(p, x0, y0)
        iterations.append(ctl.backend.last_iterations)
        return sol

    ctl.backend.solve = counting
    runs = []
    for _ in range(2):
        iterations.clear()
        res = run_case(Case(ex31_1, strategy=ctl))
        runs.append((list(iterations), res.result.signals["torque_command_Nm"]))
    assert runs[0][0] == runs[1][0]
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
