"""The general linear-MPC layer (issue 12, items 1, 2 and 6).

* The documented textbook example (``examples/genta_ex31_1_mpc.py``, full Example 31.1 state
  space) runs 200 closed-loop steps on every backend through the public API; the first moves
  agree with daqp within 1e-3 N m, the hard limits hold, and the CSV holds the trajectories.
* Independent check: its unconstrained plan equals the least-squares closed form built here from
  python-control's simulation of the same discrete system (not from the QP's matrices).
* Soft constraints: the slack is zero whenever the hard problem is feasible (exact penalty),
  positive when it is not.
* Bad names are ControllerFileErrors naming the term.
"""

from __future__ import annotations

import csv
import importlib.util
import math
from pathlib import Path

import control
import numpy as np
import pytest

from throttlectl.errors import ControllerFileError
from throttlectl.strategies.mpc import (InputLimit, InputMoveLimit, LinearMPC, OutputLimit,
                                        PenaliseMove, Soft, TrackOutput, make_backend)

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "genta_ex31_1_mpc.py"


@pytest.fixture(scope="module")
def ex():
    spec = importlib.util.spec_from_file_location("genta_ex31_1_mpc", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def example_runs(ex):
    return ex.run_all()


@pytest.fixture(scope="module")
def system(ex):
    return ex.plant_system()


def test_example_is_the_stated_problem(ex, system):
    """16 states, exact ZOH at 10 ms (A_d = expm(A Ts)), y the vehicle node's acceleration, r the
    rigid driveline's acceleration at 36.5 N m from sample 10."""
    sys_d, j_tot = system
    plant_c = ex.load_plant("genta_ex31_1").state_space()
    assert sys_d.nstates == 16 and sys_d.dt == 0.01
    import scipy.linalg

    np.testing.assert_allclose(sys_d.A, scipy.linalg.expm(plant_c.A * 0.01), rtol=0, atol=1e-12)
    mpc = ex.textbook_mpc(sys_d)
    iy = mpc.output_row(ex.OUTPUT)
    iv = plant_c.state_labels.index("vehicle_speed_radps")
    np.testing.assert_allclose(mpc.matrices["C"][iy], plant_c.A[iv], rtol=1e-12)
    assert j_tot == pytest.approx(sum(ex.load_plant("genta_ex31_1").inertias), rel=1e-12)
    r = ex.reference(j_tot)
    assert r[9] == 0.0 and r[10] == pytest.approx(36.5 / j_tot)
    assert mpc.horizon == 30 and mpc.terminal == "none"


def test_example_backends_agree_with_daqp(ex, example_runs):
    r, runs = example_runs
    assert set(runs) == {"daqp", "osqp_condensed", "osqp_sparse", "casadi_qpoases",
                         "casadi_osqp"}
    ref = runs["daqp"]["u"]
    assert len(ref) == 200
    for label, run in runs.items():
        assert np.abs(run["u"] - ref).max() <= 1e-3, label       # N m
    # The limits bind (the test checks what it says) and hold on daqp's loop.
    assert ref.max() == pytest.approx(36.5, abs=1e-9) and ref.max() <= 36.5 + 1e-9
    moves = np.abs(np.diff(np.concatenate([[0.0], ref])))
    assert moves.max() == pytest.approx(4.0, abs=1e-9) and moves.max() <= 4.0 + 1e-9
    assert ref.min() >= -3.5 - 1e-9
    # The loop accelerates the car: the rigid-body acceleration at full torque is reached.
    y = runs["daqp"]["y"]
    assert abs(y[-1] - r[-1]) <= 0.02 * r[-1]


def test_example_writes_csv(ex, example_runs, tmp_path, monkeypatch):
    monkeypatch.setattr(ex, "run_all", lambda: example_runs)
    out = tmp_path / "traj.csv"
    assert ex.main([str(out)]) == 0
    with out.open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 200
    r, runs = example_runs
    for label, run in runs.items():
        np.testing.assert_allclose([float(x[f"u_{label}_Nm"]) for x in rows], run["u"])
        np.testing.assert_allclose([float(x[f"y_{label}_radps2"]) for x in rows], run["y"])


def _closed_form(sys_d, x0, u_prev, r, horizon, rho):
    """Unconstrained minimiser of ``sum_{k=1..N} (y_k - r)^2 + rho sum (u_k - u_{k-1})^2`` with
    ``y_k = C x_k + D u_{k-1}`` from python-control's simulation of the discrete system:
    ``y = y_free + Theta U``, then linear least squares."""
    iy = sys_d.output_labels.index("vehicle_accel_radps2")
    C, D = sys_d.C[iy], sys_d.D[iy, 0]
    t = np.arange(horizon + 1) * sys_d.dt

    def outputs(x_init, inputs):
        res = control.forced_response(sys_d, T=t, U=np.append(inputs, 0.0)[None, :],
                                      X0=x_init, return_x=True)
        x = np.asarray(res.states)
        return np.array([C @ x[:, k] + D * inputs[k - 1] for k in range(1, horizon + 1)])

    free = outputs(x0, np.zeros(horizon))
    theta = np.column_stack([outputs(np.zeros_like(x0), np.eye(horizon)[j])
                             for j in range(horizon)])
    Dm = np.eye(horizon) - np.eye(horizon, k=-1)
    e1 = np.zeros(horizon)
    e1[0] = u_prev
    lhs = np.vstack([theta, math.sqrt(rho) * Dm])
    rhs = np.concatenate([np.full(horizon, r) - free, math.sqrt(rho) * e1])
    return np.linalg.lstsq(lhs, rhs, rcond=None)[0]


@pytest.mark.parametrize("backend", ["daqp", "osqp", "casadi"])
def test_unconstrained_example_equals_least_squares(ex, system, example_runs, backend):
    """At states of the closed loop (the tip-in, while the limits bind on the constrained
    problem) the unconstrained example's plan is the least-squares closed form."""
    sys_d, _ = system
    r, runs = example_runs
    mpc = ex.textbook_mpc(sys_d, constrained=False)
    qp_backend = make_backend(mpc, backend, osqp_options=ex.OSQP_OPTIONS)
    for k in (10, 14, 40):
        x0, u_prev = runs["daqp"]["x"][k], runs["daqp"]["u"][k - 1]
        sol = qp_backend.solve(mpc.parameter(x0, [u_prev], references=[r[k]]))
        assert sol.ok
        plan = mpc.plan(sol.moves)[:, 0]
        ls = _closed_form(sys_d, x0, u_prev, r[k], ex.HORIZON, ex.MOVE_WEIGHT)
        tol = 1e-6 if backend == "daqp" else 1e-3
        np.testing.assert_allclose(plan, ls, rtol=0, atol=tol * max(1.0, np.abs(ls).max()))


# ---- soft constraints --------------------------------------------------------------------
def _bounded(sys_d, soft, upper, horizon=20):
    """The example's problem with the acceleration bounded above by ``upper`` [rad/s^2]."""
    limits = [InputLimit("engine_torque_Nm", -3.5, 36.5),
              InputMoveLimit("engine_torque_Nm", 400.0),
              OutputLimit("vehicle_accel_radps2", upper=upper, soft=soft)]
    return LinearMPC(sys_d, ["engine_torque_Nm"],
                     [TrackOutput("vehicle_accel_radps2", 1.0),
                      PenaliseMove("engine_torque_Nm", 1e-4)], limits, horizon)


def test_slack_zero_whenever_hard_feasible(system, example_runs):
    """Acceleration bounds below, near and above the loop's (43 rad/s^2 at full torque), at
    states along the unbounded example's loop: both outcomes occur, and among the feasible ones
    some where the bound binds in the plan (re-simulated with the model)."""
    sys_d, _ = system
    r, runs = example_runs
    feasible = infeasible = binding = 0
    for upper in (30.0, 44.0, 60.0):
        hard = make_backend(_bounded(sys_d, None, upper), "daqp")
        soft_mpc = _bounded(sys_d, Soft(quadratic=1.0, linear=1e6), upper)
        soft = make_backend(soft_mpc, "daqp")
        n_dec = soft_mpc.horizon * soft_mpc.n_inputs
        for k in range(5, 200, 5):
            x0, u_prev = runs["daqp"]["x"][k], runs["daqp"]["u"][k - 1]
            p = soft_mpc.parameter(x0, [u_prev], references=[r[k]])
            a, b = hard.solve(p), soft.solve(p)
            assert b.ok
            slack = b.x[n_dec]
            if a.ok:
                feasible += 1
                assert slack <= 1e-9
                np.testing.assert_allclose(b.moves, a.moves, rtol=0, atol=1e-6)
                M, iy = soft_mpc.matrices, soft_mpc.output_row("vehicle_accel_radps2")
                x, peak = x0.copy(), -math.inf
                for u in soft_mpc.plan(a.moves)[:, 0]:
                    x = M["A"] @ x + M["B"][:, 0] * u
                    peak = max(peak, M["C"][iy] @ x + M["D_u"][iy, 0] * u)
                assert peak <= upper + 1e-6
                binding += peak > upper - 1e-6
            else:
                infeasible += 1
                assert slack > 1e-6                # [rad/s^2]: the bound cannot be held
    assert feasible >= 5 and infeasible >= 5 and binding >= 3, (feasible, infeasible, binding)


# ---- bad input ---------------------------------------------------------------------------
@pytest.mark.parametrize("make, field", [
    (lambda s: LinearMPC(s, ["engine_torque_Nm"], [TrackOutput("clutch_torque_Nm", 1.0),
                                                   PenaliseMove("engine_torque_Nm", 1.0)]),
     "TrackOutput"),
    (lambda s: LinearMPC(s, ["engine_torque"], [PenaliseMove("engine_torque", 1.0)]), "inputs"),
    (lambda s: LinearMPC(s, ["engine_torque_Nm"], [TrackOutput("vehicle_accel_radps2", 1.0)]),
     "terms"),
    (lambda s: LinearMPC(s, ["engine_torque_Nm"], [PenaliseMove("engine_torque_Nm", 1.0)],
                         [InputLimit("drag", 0.0, 1.0)]), "InputLimit"),
    (lambda s: LinearMPC(s, ["engine_torque_Nm"], [PenaliseMove("engine_torque_Nm", 1.0)],
                         horizon=0), "horizon"),
    (lambda s: LinearMPC(s, ["engine_torque_Nm"], [PenaliseMove("engine_torque_Nm", 1.0)],
                         terminal="riccati"), "terminal"),   # the rigid-body pole at 1
])
def test_bad_problem_names_the_field(system, make, field):
    with pytest.raises(ControllerFileError) as err:
        make(system[0])
    assert err.value.field == field


def test_continuous_system_refused():
    sys_c = control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]], inputs=["u"], outputs=["y"])
    with pytest.raises(ControllerFileError) as err:
        LinearMPC(sys_c, ["u"], [PenaliseMove("u", 1.0)])
    assert err.value.field == "system"
