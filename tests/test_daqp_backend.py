"""The daqp backend keeps one workspace per run (H and A factorised once, vectors updated).

Checked against daqp's one-shot ``daqp.solve`` of the same QPs (an independent set-up of every
QP), and a controller reset and run again against a fresh one (bit for bit: the workspace and
its active-set warm start must not outlive a run)."""

from __future__ import annotations

import numpy as np
import pytest

daqp = pytest.importorskip("daqp")

from throttlectl.studies.case import Case  # noqa: E402
from throttlectl.studies.pipeline import prepare, run_case  # noqa: E402

CASE = Case("genta_ex31_1_si", 3, 2000, "mpc", linear=True)


def _recorded_run():
    prepared = prepare(CASE)
    backend = prepared.strategy.backend
    assert backend.name == "daqp"  # the bundled mpc file
    parameters, moves, solve = [], [], backend.solve

    def recording(p, *args, **kwargs):
        sol = solve(p, *args, **kwargs)
        parameters.append(np.array(p))
        moves.append(np.array(sol.x))
        return sol

    backend.solve = recording
    result = run_case(prepared)
    return prepared, backend, parameters, moves, result


def test_kept_workspace_solves_as_daqp_one_shot():
    _prepared, backend, parameters, moves, _result = _recorded_run()
    qp = backend.qp
    worst = 0.0
    for p, x in zip(parameters, moves):
        q, l, u = qp.vectors(p)
        x_ref, _, flag, _ = daqp.solve(backend.H, q, backend.A, np.clip(u, -1e30, 1e30),
                                       np.clip(l, -1e30, 1e30))
        assert flag == 1
        worst = max(worst, float(np.max(np.abs(qp.unscale(np.asarray(x_ref)) - x))))
    # daqp's own primal tolerance (1e-6 in its units) bounds the difference of two active-set
    # paths to the same strictly convex QP's solution; in N m the worst was 9e-7 when measured
    assert len(parameters) > 100 and worst < 1e-5


def test_reset_controller_repeats_a_fresh_one_bit_for_bit():
    first = run_case(prepare(CASE))
    prepared = prepare(CASE)
    run_case(prepared)                       # a whole run, then the same controller again
    again = run_case(prepared)
    for key in ("torque_command_Nm", "engine_torque_Nm"):
        assert np.array_equal(first.result.signals[key], again.result.signals[key]), key


def test_reset_forgets_the_active_set():
    """After a reset the first solve takes the iterations of a fresh backend's; without one it
    would start from the last QP's active set (the control below shows the difference)."""
    prepared, backend, parameters, _moves, _result = _recorded_run()
    backend.solve = type(backend).solve.__get__(backend)  # no recording
    # the QP with the most active constraints from a cold start: the tip-in
    counts = []
    for p in parameters:
        backend.reset()
        backend.solve(p)
        counts.append(backend.last_iterations)
    k = int(np.argmax(counts))
    last = parameters[-1]
    backend.reset()
    backend.solve(parameters[k])          # leaves the tip-in's active set in the workspace
    backend.solve(last)
    backend.solve(parameters[k])
    warm = backend.last_iterations
    backend.reset()
    backend.solve(parameters[k])
    assert backend.last_iterations == counts[k] > 0
    backend.reset()
    backend.solve(last)                    # control: warm from another active set
    backend.solve(parameters[k])
    assert warm == backend.last_iterations  # a kept workspace does carry its state over
    assert backend.last_iterations != counts[k]  # measured: 71 warm against 51 cold
