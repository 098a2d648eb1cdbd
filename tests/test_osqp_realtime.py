"""OSQP backend in real time (issue 12, item 3): accuracy and status, never time.

* The bundled anti-jerk MPC (``controllers/mpc.toml``, backend switched to osqp) on every bundled
  plant, in closed loop, for a fresh controller and for the same controller reset and run again:
  every step's first move within 1e-3 N m of daqp's on the same QP, every step "solved" (no
  "solved inaccurate", no failure).
* The conditioning keeps the minimiser; the dual shift map finds the builder's rows.
* :meth:`OSQPBackend.embedded_maps` reproduces ``solve``'s first move and solution to 1e-9.
"""

from __future__ import annotations

import numpy as np
import osqp
import pytest

from throttlectl.errors import ControllerFileError
from throttlectl.io.bundled import bundled_dir
from throttlectl.io.tablereader import read_toml
from throttlectl.plant.driveline import load_plant
from throttlectl.strategies.controller_file import load_controller_dict
from throttlectl.strategies.mpc.conditioning import (penalty_variables, row_shift_map,
                                                     scale_penalties)
from throttlectl.strategies.mpc.daqp_backend import DAQPBackend
from throttlectl.strategies.mpc.osqp_backend import OSQPBackend
from throttlectl.studies.case import Case
from throttlectl.studies.pipeline import run_case

PLANTS = sorted(p.stem for p in bundled_dir("plants").glob("*.toml"))
TOL_Nm = 1e-3


def bundled_mpc(plant, **params):
    table = read_toml(bundled_dir("controllers") / "mpc.toml", ControllerFileError)
    table["parameters"].update(params)
    return load_controller_dict(table, plant.modes().shuffle_mode, plant=plant,
                                source="controllers/mpc.toml")


def recorded(ctl):
    """Make the controller's backend keep each solve's parameter and solution."""
    log, inner = [], ctl.backend.solve

    def solve(p, x0=None, y0=None):
        sol = inner(p, x0, y0)
        log.append((p.copy(), sol))
        return sol

    ctl.backend.solve = solve
    return log


@pytest.mark.parametrize("plant_name", PLANTS)
def test_bundled_mpc_on_osqp_matches_daqp_fresh_and_reset(plant_name):
    plant = load_plant(plant_name)
    ctl = bundled_mpc(plant, backend="osqp")
    reference = DAQPBackend(ctl.problem)
    pu = ctl.model.n_inputs
    log = recorded(ctl)
    for run in ("fresh", "reset"):
        log.clear()
        run_case(Case(plant, strategy=ctl))   # run_case resets the controller
        assert len(log) > 100
        statuses = [sol.status for _, sol in log]
        assert statuses.count("solved") == len(log), (run, sorted(set(statuses)))
        worst = max(float(np.max(np.abs(np.asarray(sol.moves[:pu])
                                        - reference.solve(p).moves[:pu])))
                    for p, sol in log)
        assert worst <= TOL_Nm, (run, worst)


@pytest.fixture(scope="module", params=["genta_ex31_1", "genta_ex31_1_si"])
def controller(request):
    return bundled_mpc(load_plant(request.param), backend="osqp")


def _parameters(ctl, count=6, seed=3):
    """Tip-in, tip-out, cruise and perturbed states of the controller's problem."""
    pr, m = ctl.problem, ctl.model
    rng = np.random.default_rng(seed)
    out = []
    for k in range(count):
        u = [3.5, 40.0, 20.0][k % 3]
        demand = [40.0, -4.0, 20.0][k % 3]
        z = m.steady_state(u, 3.5)
        z = z + rng.normal(size=m.n_states) * 0.02 * (k >= 3)
        out.append(pr.parameter(z, u, demand, 3.5))
    return out


def test_scaled_penalties_keep_the_minimiser(controller):
    raw = controller.problem.qp("condensed")
    scaled = scale_penalties(raw)
    assert penalty_variables(raw).sum() == sum(controller.settings.soft)
    assert np.abs(scaled.q0).max() <= 0.2 + 1e-12 < np.abs(raw.q0).max()
    a, b = DAQPBackend(controller.problem), DAQPBackend(controller.problem)
    b.qp = scaled
    b.H, b.A = scaled.H.toarray(), scaled.A.toarray()[scaled.n_bounds:]
    for p in _parameters(controller):
        xa, xb = a.solve(p).x, b.solve(p).x
        np.testing.assert_allclose(xb, xa, rtol=0, atol=1e-7 * max(1.0, np.abs(xa).max()))


def test_row_shift_map_finds_every_time_indexed_row(controller):
    """Counted from the builder's layout: each time-indexed group of N rows (or N per input for
    the bounds) has N - 1 shifted pairs; the slacks' bound rows have none."""
    backend = controller.backend
    m, N, pu = controller.model, controller.settings.horizon, controller.model.n_inputs
    shift = row_shift_map(backend.qp, [(0, pu, N)])
    n_rows = backend.qp.A.shape[0]
    n_slack = sum(controller.settings.soft)
    groups = pu + 1 + 2 * n_slack          # input bounds, rate, soft rows (two sides each)
    fast_rows = n_rows - (N * pu + n_slack) - N * (1 + 2 * n_slack)
    expected = groups * (N - 1)
    if m.fast is not None:
        assert fast_rows > 0
        expected += fast_rows - 1          # one group of fast-path authority rows
    assert len(shift.dst) == expected
    assert len(set(shift.dst)) == len(shift.dst)


def test_embedded_maps_reproduce_solve(controller):
    backend = OSQPBackend(controller.problem, "condensed")
    maps = backend.embedded_maps()
    pu = controller.model.n_inputs
    assert maps.first_move_rows.shape == (pu, backend.qp.n_variables)
    for p in _parameters(controller):
        backend.reset()
        sol = backend.solve(p)
        assert sol.ok
        # A solver built from the maps alone, set up and updated as the backend does.
        solver = osqp.OSQP()
        solver.setup(maps.P, maps.q0, maps.A, maps.l0, maps.u0, **maps.settings)
        solver.update(q=maps.Q_p @ p + maps.q0, l=maps.L_p @ p + maps.l0,
                      u=maps.U_p @ p + maps.u0)
        res = solver.solve(raise_error=False)
        assert res.info.status == "solved"
        u0 = maps.first_move_rows @ res.x + maps.first_move_offset
        np.testing.assert_allclose(u0, sol.moves[:pu], rtol=0, atol=1e-9)
        np.testing.assert_allclose(maps.x_map @ res.x + maps.x_offset, sol.x, rtol=0,
                                   atol=1e-9)
        # ... and the command: u_ref from the parameter plus the first move.
        u_ref = p[maps.first_move_reference]
        np.testing.assert_allclose(u_ref + u0, u_ref + sol.moves[:pu], atol=1e-9)
