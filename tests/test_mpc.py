"""Anti-jerk MPC: reduced model, QP formulations, backends, fallback, results (issue 6)."""

from __future__ import annotations

import importlib.util
import math

import numpy as np
import pytest

from throttlectl.strategies.controller_file import load_controller_dict
from throttlectl.errors import ControllerFileError
from throttlectl.strategies.mpc.casadi_backend import CasadiBackend
from throttlectl.strategies.mpc.controller import MPCController
from throttlectl.strategies.mpc.daqp_backend import DAQPBackend
from throttlectl.strategies.mpc.model import reduce_model
from throttlectl.strategies.mpc.osqp_backend import OSQPBackend
from throttlectl.strategies.mpc.problem import MPCSettings, SettingsError, make_problem
from throttlectl.strategies.mpc.solution import Solution, SolverError
from throttlectl.strategies.shapers import InputShaper, zv
from throttlectl.evaluation.scores import score
from throttlectl.sim.loop import simulate
from throttlectl.studies.case import Case
from throttlectl.studies.pipeline import run_case

TS = 0.01
FEEDFORWARD = ("lowpass_2hz", "butter2_1hz", "notch_auto", "zv_auto", "zvd_auto", "ei_auto",
               "rate_limit")
SETTINGS = MPCSettings(horizon=30, move_weight=1e-5, jerk_max_mps3=30.0,
                       shaft_torque_max_Nm=45.0)


@pytest.fixture(scope="module")
def model(ex31_1):
    return reduce_model(ex31_1, TS)


@pytest.fixture(scope="module")
def problem(model):
    return make_problem(model, SETTINGS)


# ---- reduced model -------------------------------------------------------------------------------
def test_reduced_model_keeps_first_mode_and_rigid_acceleration(ex31_1, model):
    """Kept poles = the plant's first mode and tire pole; the steady acceleration equals the
    rigid-body value R_e tau (u - d) / J_tot (Eq. 31.36), computed independently."""
    first = ex31_1.modes().first_mode.eigenvalue
    assert np.min(np.abs(model.eigenvalues - first)) < 1e-9 * abs(first)
    lever = ex31_1.spec.vehicle.rolling_radius * ex31_1.derived.wheel_ratio
    for u, d in ((40.0, 3.5), (-4.0, 5.0)):
        a = model.outputs(model.steady_state(u, d), u, d)[model.output_row("vehicle_accel_mps2")]
        assert a == pytest.approx(lever * (u - d) / ex31_1.total_inertia, rel=1e-9)


# ---- backends ------------------------------------------------------------------------------------
def _states(problem, model):
    """Parameters covering: cruise, tip-in and tip-out from rest, mid demand, shuffling states."""
    rng = np.random.default_rng(6)
    z_cruise = model.steady_state(3.5, 3.5)
    out = []
    for demand in (3.5, 40.0, -4.0, 20.0):
        out.append(problem.parameter(z_cruise, 3.5, demand, 3.5))
    for _ in range(8):
        u_prev = rng.uniform(-4, 40)
        z = model.steady_state(u_prev, 3.5) + rng.normal(size=model.n_states) * 0.02
        out.append(problem.parameter(z, u_prev, rng.choice([-4.0, 40.0, 15.0]), 3.5))
    return out


@pytest.fixture(scope="module")
def reference_moves(problem, model):
    daqp = DAQPBackend(problem)
    moves = []
    for p in _states(problem, model):
        sol = daqp.solve(p)
        assert sol.ok
        moves.append(p[model.n_states + 1] + sol.first_move)
    return np.array(moves)


@pytest.mark.parametrize("make, rel_tol", [
    (lambda pr: OSQPBackend(pr, "condensed"), 1e-4),
    (lambda pr: OSQPBackend(pr, "sparse"), 1e-4),
    (lambda pr: CasadiBackend(pr, "qpoases"), 1e-8),   # active set, exact
    # CasADi's osqp plugin: 6e-4 measured when it solved the unscaled symbolic problem
    # (Hessian condition ~4e6); 1.2e-9 on the compiled, scaled QP it now gets.
    (lambda pr: CasadiBackend(pr, "osqp"), 1e-3),
], ids=["osqp-condensed", "osqp-sparse", "casadi-qpoases", "casadi-osqp"])
def test_backends_agree_on_first_move(problem, model, reference_moves, make, rel_tol):
    """First torque move against daqp on the condensed QP; relative to max(|u|, 1 N m).
    Every backend solves the one compiled QP (the condensing is checked independently by
    tests/test_linear_mpc.py and tests/test_mpc_optimal.py)."""
    backend = make(problem)
    for p, ref in zip(_states(problem, model), reference_moves):
        sol = backend.solve(p)
        assert sol.ok, sol.status
        u = p[model.n_states + 1] + sol.first_move
        assert abs(u - ref) <= rel_tol * max(abs(ref), 1.0), (u, ref)


def test_soft_jerk_limit_holds_in_the_plan(problem, model):
    """Re-simulate the daqp plan of a tip-in with the model: predicted jerk within the limit
    wherever the plan has no slack (the slack is the last-but-one variable)."""
    p = problem.parameter(model.steady_state(3.5, 3.5), 3.5, 40.0, 3.5)
    sol = DAQPBackend(problem).solve(p)
    u_r = p[model.n_states + 1]
    z = p[:model.n_states].copy()
    ia = model.output_row("vehicle_accel_mps2")
    a_prev = model.C[ia] @ z + model.D[ia, 0] * p[model.n_states]
    worst = 0.0
    for du in sol.moves:
        z = model.A @ z + model.B[:, 0] * du
        a = model.C[ia] @ z + model.D[ia, 0] * du
        worst = max(worst, abs(a - a_prev) / TS)
        a_prev = a
    slack = sol.x[SETTINGS.horizon]
    assert worst <= SETTINGS.jerk_max_mps3 + slack + 1e-6
    assert u_r + sol.moves.max() <= SETTINGS.torque_max_Nm + 1e-9


# ---- closed loop ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def runs(ex31_1):
    return {name: run_case(Case(ex31_1, strategy=name))
            for name in ("none", *FEEDFORWARD, "mpc", "mpc_casadi")}


def test_backends_same_closed_loop(runs):
    a = runs["mpc"].signals["torque_command_Nm"]
    b = runs["mpc_casadi"].signals["torque_command_Nm"]
    assert np.max(np.abs(a - b)) <= 1e-3  # N m, OSQP polished vs qpOASES over 800 steps
    for key in ("p2p_seat_accel_mps2", "response_time_s"):
        assert runs["mpc"].scores[key] == pytest.approx(runs["mpc_casadi"].scores[key], rel=1e-3)


def test_results_ex31_1(runs, ex31_1):
    """Issue 6 item 6 on the linear plant: >= 90 % less peak-to-peak seat acceleration than
    ``none``, a response no slower than the fastest feedforward filter achieving that cut
    (measured here from the bundled files), and no hard-limit violation (counted by the
    controller and checked again on the command signal)."""
    none = runs["none"].scores
    good_ff = [runs[n].scores["response_time_s"] for n in FEEDFORWARD
               if runs[n].scores["p2p_seat_accel_mps2"] <= 0.1 * none["p2p_seat_accel_mps2"]]
    assert good_ff, "no feedforward filter reaches the 90 % cut: the comparison is void"
    best_ff = min(good_ff)
    mpc = runs["mpc"]
    s = mpc.scores
    assert s["p2p_seat_accel_mps2"] <= 0.1 * none["p2p_seat_accel_mps2"]
    assert s["response_time_s"] <= best_ff
    d = mpc.diagnostics
    assert d["constraint_violations"] == 0 and d["solver_failures"] == 0
    assert "solver_failures" not in s  # diagnostics are not scores
    cmd = mpc.signals["torque_command_Nm"][1::10]       # one value per ECU period
    spec = ex31_1.spec.engine
    assert cmd.min() >= spec.braking_torque - 1e-6 and cmd.max() <= spec.max_torque + 1e-6
    steps = np.diff(np.concatenate([[mpc.signals["torque_command_Nm"][0]], cmd]))
    assert np.max(np.abs(steps)) <= SETTINGS.rate_max_Nm_per_s * TS + 1e-6


# ---- never crash ---------------------------------------------------------------------------------
class _Failing:
    """Wraps a backend; fails (or raises) on the given solve calls."""

    def __init__(self, inner, fail_calls, raise_calls=()):
        self.inner, self.fail, self.raise_ = inner, set(fail_calls), set(raise_calls)
        self.calls = 0
        self.formulation = "condensed"

    def solve(self, p, x0=None, y0=None):
        k = self.calls
        self.calls += 1
        if k in self.raise_:
            raise SolverError("solver exploded")
        if k in self.fail:
            return Solution(False, "injected failure")
        return self.inner.solve(p)


def test_fallback_shifted_plan_then_feedforward(ex31_1):
    settings = MPCSettings(horizon=3, move_weight=1e-5)
    ctl = MPCController(ex31_1, settings, backend="daqp")
    first_fail = 25                       # during the tip-in (starts at call 20)
    fails = range(first_fail, first_fail + 5)
    ctl.backend = _Failing(ctl.backend, fails, raise_calls={first_fail + 1})
    commands = []
    original_step = ctl.step

    def recording(demand, meas):
        plan = None if ctl.plan is None else ctl.plan.copy()
        u = original_step(demand, meas)
        commands.append((u, demand, plan))
        return u

    ctl.step = recording
    r = simulate(ex31_1, ctl)
    d = r.diagnostics
    assert d["solver_failures"] == 5
    assert d["fallback_shifted_plan"] == 2 and d["fallback_shaper"] == 3
    plan_before = commands[first_fail][2]
    assert commands[first_fail][0] == pytest.approx(plan_before[1])
    assert commands[first_fail + 1][0] == pytest.approx(plan_before[2])
    # then a ZV shaper on the shuffle mode that has run on the demand from the start (bumpless),
    # moved towards at the rate limit
    mode = ex31_1.modes().shuffle_mode
    shaper = InputShaper.from_shaper(zv(mode.natural_frequency_hz, mode.damping_ratio), TS)
    shaper.reset(r.signals["torque_demand_Nm"][0])
    shaped = [shaper.step(demand) for _, demand, _ in commands]
    dr = settings.rate_max_Nm_per_s * TS
    for k in range(first_fail + 2, first_fail + 5):
        prev = commands[k - 1][0]
        assert commands[k][0] == pytest.approx(min(prev + dr, max(prev - dr, shaped[k])))
    assert shaped[first_fail + 2] != pytest.approx(commands[first_fail + 2][1])  # not the demand
    assert d["constraint_violations"] == 0
    assert math.isfinite(score(r)["p2p_seat_accel_mps2"])


def test_non_solver_error_propagates(ex31_1):
    """Only the solver's own error (SolverError) is a failure to fall back on; anything else a
    backend raises is a bug and stops the run."""
    class Buggy(_Failing):
        def solve(self, p, x0=None, y0=None):
            if self.calls == 3:
                raise RuntimeError("a bug, not a solver failure")
            return super().solve(p, x0, y0)

    ctl = MPCController(ex31_1, MPCSettings(horizon=3, move_weight=1e-5), backend="daqp")
    ctl.backend = Buggy(ctl.backend, ())
    with pytest.raises(RuntimeError, match="a bug"):
        simulate(ex31_1, ctl)


# ---- bad input -----------------------------------------------------------------------------------
@pytest.mark.parametrize("params, field", [
    ({"horizon": 0}, "parameters.horizon"),
    ({"horizon": 2.5}, "parameters.horizon"),
    ({"move_weight": -1e-3}, "parameters.move_weight"),
    ({"oscillation_weight": -1.0}, "parameters.oscillation_weight"),
    ({"torque_min_Nm": 5.0, "torque_max_Nm": 0.0}, "parameters.torque_min_Nm"),
    ({"rate_max_Nm_per_s": 0.0}, "parameters.rate_max_Nm_per_s"),
    ({"jerk_max_mps3": -1.0}, "parameters.jerk_max_mps3"),
    ({"backend": "gurobi"}, "parameters.backend"),
    ({"backend": "casadi", "formulation": "sparse"}, "parameters.formulation"),
    ({"horizont": 30}, "parameters.horizont"),
])
def test_bad_input_names_file_and_field(ex31_1, params, field):
    with pytest.raises(ControllerFileError) as err:
        load_controller_dict({"type": "mpc", "parameters": params}, plant=ex31_1,
                             source="mpc.toml")
    assert err.value.source == "mpc.toml" and err.value.field == field


def test_backend_not_installed(ex31_1, monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "daqp" else real(name, *a))
    with pytest.raises(ControllerFileError, match="not installed") as err:
        load_controller_dict({"type": "mpc", "parameters": {"backend": "daqp"}}, plant=ex31_1,
                             source="mpc.toml")
    assert err.value.field == "parameters.backend"


def test_settings_error_names_field():
    with pytest.raises(SettingsError) as err:
        MPCSettings(horizon=-3)
    assert err.value.field == "horizon"


# ---- two inputs: the spark fast path ---------------------------------------------------------
@pytest.fixture(scope="module")
def fast_problem():
    """The MPC of the SI plant at 2500 rpm (fractional delays, spark authority rows), with a
    soft jerk and shaft-torque limit."""
    from throttlectl.plant.driveline import load_plant
    from torque_loop import SI_PATH, with_torque_path

    plant = with_torque_path(load_plant("genta_ex31_1", engine_speed_rpm=2500.0), SI_PATH)
    m = reduce_model(plant, TS)
    return make_problem(m, SETTINGS)


def _fast_states(problem):
    """Cruise, tip-in, tip-out and random perturbed states (the torque-path states included)."""
    m = problem.model
    rng = np.random.default_rng(11)
    z0 = m.steady_state(3.5, 3.5)
    out = [problem.parameter(z0, 3.5, d, 3.5) for d in (40.0, -4.0, 20.0)]
    for _ in range(6):
        u = rng.uniform(-4, 40)
        z = m.steady_state(u, 3.5) + rng.normal(size=m.n_states) * 0.02
        out.append(problem.parameter(z, [u, u + rng.uniform(-3, 3)], rng.choice([-4.0, 40.0]),
                                     3.5))
    return out


@pytest.mark.parametrize("make, rel_tol", [
    (lambda pr: OSQPBackend(pr, "condensed"), 1e-3),
    (lambda pr: OSQPBackend(pr, "sparse"), 1e-3),
    (lambda pr: CasadiBackend(pr, "qpoases"), 1e-7),
], ids=["osqp-condensed", "osqp-sparse", "casadi-qpoases"])
def test_fast_path_backends_agree(fast_problem, make, rel_tol):
    """Both requests of the first move against daqp on the two-input QP (authority rows
    included)."""
    ref = DAQPBackend(fast_problem)
    backend = make(fast_problem)
    pu = fast_problem.n_inputs
    for p in _fast_states(fast_problem):
        a, b = ref.solve(p), backend.solve(p)
        assert a.ok and b.ok, (a.status, b.status)
        np.testing.assert_allclose(b.moves[:pu], a.moves[:pu], rtol=0,
                                   atol=rel_tol * max(np.abs(a.moves[:pu]).max(), 1.0))


def test_fast_path_plan_keeps_authority(fast_problem):
    """Re-simulate daqp's plan of a tip-in with the model: the spark contribution within
    [reserve - max_retard, reserve] = [-6, 6] N m at every sample the plan can change, the air
    request within the engine's range and rate."""
    m = fast_problem.model
    p = fast_problem.parameter(m.steady_state(3.5, 3.5), 3.5, 40.0, 3.5)
    sol = DAQPBackend(fast_problem).solve(p)
    pu, n = fast_problem.n_inputs, m.n_states
    u_r = p[n + pu]
    moves = sol.moves.reshape(-1, pu)
    z = p[:n].copy()
    h = m.fast_check_steps
    for k, du in enumerate(moves, start=1):
        z = m.A @ z + m.B @ du
        if k >= h:
            c = m.fast_row @ z
            assert -6.0 - 1e-7 <= c <= 6.0 + 1e-7
    air = u_r + moves[:, 0]
    assert air.max() <= 40.0 + 1e-9 and air.min() >= -4.0 - 1e-9
    steps = np.diff(np.concatenate([[3.5], air]))
    assert np.abs(steps).max() <= SETTINGS.rate_max_Nm_per_s * TS + 1e-7
