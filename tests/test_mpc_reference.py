"""The anti-jerk MPC as an instance: reference models and the controller's parameter map
(issue 12, item 1).

* The reference models' discrete step responses equal python-control's ZOH discretisation of the
  same transfer functions; their horizon preview equals stepping the model.
* ``MPCController.parameter_map()``: the matrices reproduce, at every step of a closed loop on
  the SI plant (two requests, fast path), the parameter ``MPCProblem.parameter`` computes from the
  observer state, and the reference state follows ``s+ = A_r s + B_r a_t``.
* A reference model at rest gives the step reference's plan.
* Controller-file errors name the field.
"""

from __future__ import annotations

import numpy as np
import pytest

control = pytest.importorskip("control")

from throttlectl.errors import ControllerFileError  # noqa: E402
from throttlectl.plant.driveline import load_plant  # noqa: E402
from throttlectl.strategies.controller_file import load_controller_dict  # noqa: E402
from throttlectl.strategies.mpc.controller import MPCController  # noqa: E402
from throttlectl.strategies.mpc.daqp_backend import DAQPBackend  # noqa: E402
from throttlectl.strategies.mpc.model import reduce_model  # noqa: E402
from throttlectl.strategies.mpc.problem import MPCSettings, make_problem  # noqa: E402
from throttlectl.strategies.mpc.reference import ReferenceModel  # noqa: E402
from throttlectl.studies.case import Case  # noqa: E402
from throttlectl.studies.pipeline import run_case  # noqa: E402

TS = 0.01
MODELS = [ReferenceModel("first_order", time_constant_s=0.08),
          ReferenceModel("second_order", natural_frequency_hz=3.0, damping_ratio=1.0),
          ReferenceModel("second_order", natural_frequency_hz=2.0, damping_ratio=0.6)]


def _transfer(rm: ReferenceModel):
    if rm.kind == "first_order":
        return control.tf([1.0], [rm.time_constant_s, 1.0])
    w = 2 * np.pi * rm.natural_frequency_hz
    return control.tf([w * w], [1.0, 2 * rm.damping_ratio * w, w * w])


@pytest.mark.parametrize("rm", MODELS, ids=lambda m: f"{m.kind}")
def test_reference_model_is_the_zoh_transfer_function(rm):
    A, B, C = rm.discrete(TS)
    k = np.arange(60)
    ref = control.step_response(control.c2d(_transfer(rm), TS, "zoh"), T=k * TS).outputs
    s, ours = np.zeros(rm.n_states), []
    for _ in k:
        ours.append(C @ s)
        s = A @ s + B * 1.0
    np.testing.assert_allclose(ours, np.ravel(ref), rtol=0, atol=1e-10)
    # preview from a non-rest state, the target held: the model stepped j = 1..N times
    Ps, Pa = rm.preview(TS, 25)
    s0 = np.arange(1, rm.n_states + 1) * 0.3
    s = s0.copy()
    for j in range(25):
        s = A @ s + B * 2.5
        assert Ps[j] @ s0 + Pa[j] * 2.5 == pytest.approx(C @ s, abs=1e-12)
    assert C @ rm.steady_state(2.5, TS) == pytest.approx(2.5, rel=1e-12)


@pytest.fixture(scope="module")
def si_plant():
    return load_plant("genta_ex31_1_si")


@pytest.mark.parametrize("rm", [ReferenceModel(), MODELS[1]], ids=["step", "second_order"])
def test_parameter_map_reproduces_the_parameter(si_plant, rm):
    settings = MPCSettings(horizon=10, move_weight=1e-5, jerk_max_mps3=30.0)
    ctl = MPCController(si_plant, settings, TS, backend="daqp", reference_model=rm)
    assert ctl.uses_fast_path
    log = []
    inner_solve, inner_correct, inner_step = ctl.backend.solve, ctl.observer.correct, ctl.step

    def correct(meas):
        x = inner_correct(meas)
        log[-1]["x"] = x.copy()
        return x

    def solve(p, *a):
        log[-1]["p"] = p.copy()
        return inner_solve(p, *a)

    def step(demand, meas):
        log.append({"demand": float(demand), "u_prev": np.atleast_1d(ctl.u_prev).copy(),
                    "s": ctl.reference_state.copy()})
        return inner_step(demand, meas)

    ctl.observer.correct, ctl.backend.solve, ctl.step = correct, solve, step
    res = run_case(Case(si_plant, strategy=ctl))
    assert res.diagnostics["solver_failures"] == 0
    pr, m = ctl.problem, ctl.model
    A_r, B_r, _ = rm.discrete(TS)
    for k, e in enumerate(log):
        x = e["x"]
        p = pr.parameter(m.projection @ x[:-1], e["u_prev"], e["demand"], float(x[-1]), e["s"])
        np.testing.assert_allclose(e["p"], p, rtol=1e-12, atol=1e-9)
        if k + 1 < len(log) and rm.n_states:
            u_ref = pr.reference(e["demand"], 0.0)[1]
            a_t = pr.target_acceleration(u_ref, float(x[-1]))
            np.testing.assert_allclose(log[k + 1]["s"], A_r @ e["s"] + B_r * a_t, rtol=1e-12,
                                       atol=1e-12)
    pm = ctl.parameter_map()
    assert pm.M_x.shape == (pr.n_parameters, m.projection.shape[1] + 1)
    assert pm.M_s.shape == (pr.n_parameters, rm.n_states)


def test_reference_at_rest_plans_as_the_step(ex31_1):
    """With the reference model at rest at the target, its preview is the target itself: the
    same plan as the step reference (and the reference model changes the plan otherwise)."""
    model = reduce_model(ex31_1, TS)
    settings = MPCSettings(horizon=30, move_weight=1e-5, jerk_max_mps3=30.0)
    step, smooth = make_problem(model, settings), make_problem(model, settings, MODELS[1])
    z0 = model.steady_state(3.5, 3.5)
    a = DAQPBackend(step).solve(step.parameter(z0, 3.5, 40.0, 3.5))
    b = DAQPBackend(smooth).solve(smooth.parameter(z0, 3.5, 40.0, 3.5))
    np.testing.assert_allclose(b.moves, a.moves, rtol=0, atol=1e-8)
    s_rest = MODELS[1].steady_state(smooth.target_acceleration([3.5], 3.5), TS)
    c = DAQPBackend(smooth).solve(smooth.parameter(z0, 3.5, 40.0, 3.5, s_rest))
    assert np.abs(c.moves - a.moves).max() > 1.0         # N m: a slower plan


def test_smooth_reference_cuts_si_vibration(si_plant):
    """The measured trade-off the controllers README reports (genta_ex31_1_si, ex31_1): a 3 Hz
    critically damped reference cuts the tip-in p2p and residual vibration of the step-reference
    MPC, and responds more slowly."""
    runs = {}
    for name, extra in (("step", {}), ("second_order", {"reference_model": "second_order",
                                                        "reference_frequency_hz": 3.0})):
        ctl = load_controller_dict({"type": "mpc", "parameters": {
            "move_weight": 1e-5, "jerk_max_mps3": 30.0, "shaft_torque_max_Nm": 45.0, **extra}},
            plant=si_plant, first_mode=si_plant.modes().first_mode)
        runs[name] = run_case(Case(si_plant, strategy=ctl)).scores
    a, b = runs["step"], runs["second_order"]
    assert b["p2p_seat_accel_mps2"] < 0.5 * a["p2p_seat_accel_mps2"]
    assert b["response_time_s"] > a["response_time_s"]


@pytest.mark.parametrize("params, field", [
    ({"reference_model": "jerk"}, "parameters.reference_model"),
    ({"reference_model": "first_order", "reference_frequency_hz": 2.0},
     "parameters.reference_frequency_hz"),
    ({"reference_time_constant_s": 0.1}, "parameters.reference_time_constant_s"),
    ({"reference_model": "second_order", "reference_frequency_hz": 500.0},
     "parameters.reference_frequency_hz"),
    ({"reference_model": "second_order", "reference_damping_ratio": -1.0},
     "parameters.reference_damping_ratio"),
])
def test_reference_errors_name_the_field(ex31_1, params, field):
    with pytest.raises(ControllerFileError) as err:
        load_controller_dict({"type": "mpc", "parameters": params}, plant=ex31_1,
                             source="mine.toml")
    assert err.value.source == "mine.toml" and err.value.field == field
