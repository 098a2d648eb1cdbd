"""Speed and accuracy of the anti-jerk MPC backends at N = 30, Ts = 10 ms (issue 6 item 7, issue 12 item 3).

The bundled MPC (``controllers/mpc.toml``, only ``backend`` / ``formulation`` / ``qp_plugin``
changed) on two problems: ``ex31_1``, the book's plant ``genta_ex31_1`` (ideal torque step), and
``ex31_1_si``, ``genta_ex31_1_si`` (the QP augmented with the SI engine's torque path: delay
registers, manifold lag, spark fast path as a second input). Each runs the 8 s ``ex31_1``
manoeuvre (800 ECU steps) through :func:`throttlectl.studies.pipeline.run_case`.

Prints one JSON line. Per problem and backend, for a *fresh* controller and for one *re-used*
(reset by the next run, as a sweep would do), the backends interleaved run by run (A B A B) so
that the shared machine's load falls on all alike, the load average recorded at start and end:

* ``median_ms``, ``p99_ms``: per-step solve time of the first such run;
* ``p99_noise_free_ms``: the same closed loop (hence the same QPs) run ``--replays`` times, each
  step's minimum over the replays, then its p99: this machine's 4 ms scheduler quantum
  otherwise dominates any p99;
* ``max_first_move_error_Nm``: over every step's QP of every run, the largest difference of the
  backend's first move from daqp's on the same QP (the condensed QP solved exactly);
* ``solver_failures``, ``inaccurate`` (OSQP "solved inaccurate" statuses) over every run's steps,
  and for OSQP the first run's iteration counts ``iterations_p99`` / ``iterations_max``;
* ``median_vs_daqp``, ``p99_noise_free_vs_daqp``: ratios to daqp measured in the same run.

Plus ``control_optimal``: python-control's ``control.optimal`` (``solve_ocp``, SLSQP) on the
``ex31_1`` problem's reduced model, cost and hard limits, on ``--optimal-steps`` steps of the
daqp run (it is slow), its first move compared with daqp's.

Usage: ``python benchmarks/mpc_speed.py [--replays 5] [--optimal-steps 3] [--problems ex31_1,ex31_1_si]
[--backends osqp_condensed,...]``. Timings are wall-clock on a shared machine: compare within one run.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from throttlectl.io.bundled import bundled_dir  # noqa: E402
from throttlectl.io.tablereader import read_toml  # noqa: E402
from throttlectl.errors import ControllerFileError  # noqa: E402
from throttlectl.plant.driveline import load_plant  # noqa: E402
from throttlectl.strategies.controller_file import load_controller_dict  # noqa: E402
from throttlectl.strategies.mpc.daqp_backend import DAQPBackend  # noqa: E402
from throttlectl.strategies.mpc.osqp_backend import (  # noqa: E402
    CONDENSED_OPTIONS, SPARSE_OPTIONS, OSQPBackend, quiet_stdout)
from throttlectl.studies.case import Case  # noqa: E402
from throttlectl.studies.pipeline import run_case  # noqa: E402

PROBLEMS = {"ex31_1": "genta_ex31_1", "ex31_1_si": "genta_ex31_1_si"}
BACKENDS = {
    "daqp_condensed": dict(backend="daqp"),
    "osqp_condensed": dict(backend="osqp", formulation="condensed"),
    "osqp_sparse": dict(backend="osqp", formulation="sparse"),
    "casadi_qpoases": dict(backend="casadi", qp_plugin="qpoases"),
    "casadi_osqp": dict(backend="casadi", qp_plugin="osqp"),
    # levers, one at a time against the backend's defaults (not in the default list)
    "osqp_condensed_polished": dict(backend="osqp", osqp=dict(polishing=True)),
    "osqp_condensed_before": dict(backend="osqp", osqp=dict(
        eps_abs=1e-6, eps_rel=1e-6, rho=0.1, scaling=10, condition=False, polishing=True,
        dual_warm_start=False)),
    "osqp_condensed_no_dual_shift": dict(backend="osqp", osqp=dict(dual_warm_start=False)),
    "osqp_condensed_unconditioned": dict(backend="osqp", osqp=dict(condition=False)),
    "osqp_condensed_relative_eps": dict(backend="osqp", osqp=dict(eps_abs=1e-6, eps_rel=1e-6)),
}
DEFAULT_BACKENDS = ("daqp_condensed", "osqp_condensed", "osqp_sparse", "casadi_qpoases",
                    "casadi_osqp")


def record(backend) -> list:
    """Make ``backend`` keep each solve's parameter, solution and (OSQP) iteration count; the
    list it appends to is returned. The backend object itself stays (the controller warm
    starts OSQP only when its backend is an OSQPBackend)."""
    log: list[tuple[np.ndarray, object, int]] = []
    inner = backend.solve

    def solve(p, x0=None, y0=None):
        sol = inner(p, x0, y0)
        log.append((p.copy(), sol, getattr(backend, "last_iterations", 0)))
        return sol

    backend.solve = solve
    return log


def make_controller(plant, options):
    """The bundled MPC with the controller-file ``options``; an ``osqp`` entry (OSQPOptions
    fields) replaces the OSQP backend's options (variants not reachable from a file)."""
    options = dict(options)
    osqp_fields = options.pop("osqp", None)
    table = read_toml(bundled_dir("controllers") / "mpc.toml", ControllerFileError)
    table["parameters"].update(options)
    with quiet_stdout():  # qpOASES prints a banner per instance
        ctl = load_controller_dict(table, plant.modes().shuffle_mode, plant=plant,
                                   source="controllers/mpc.toml")
    if osqp_fields is not None:
        form = options.get("formulation", "condensed")
        base = SPARSE_OPTIONS if form == "sparse" else CONDENSED_OPTIONS
        ctl.backend = OSQPBackend(ctl.problem, form, dataclasses.replace(base, **osqp_fields))
    ctl.solve_log = record(ctl.backend)
    return ctl


def run(plant, ctl):
    """One closed loop; the per-step solve times [ms] and the recorded solves."""
    ctl.solve_log.clear()
    with quiet_stdout():
        run_case(Case(plant, strategy=ctl))
    return np.array(ctl.solve_times_s) * 1e3, list(ctl.solve_log)


def first_move_error(reference: DAQPBackend, log, pu: int) -> float:
    """Largest |u~_0 - u~_0(daqp)| [N m] over the recorded solves (failed solves skipped)."""
    worst = 0.0
    for p, sol, _ in log:
        if not sol.ok:
            continue
        ref = reference.solve(p)
        worst = max(worst, float(np.max(np.abs(np.asarray(sol.moves[:pu])
                                                - np.asarray(ref.moves[:pu])))))
    return worst


def summary(times: list[np.ndarray], logs: list, reference, pu: int) -> dict:
    first, log = times[0], logs[0]
    steps = min(t.size for t in times)
    best = np.min(np.vstack([t[:steps] for t in times]), axis=0)
    iters = np.array([it for _, _, it in log])
    statuses = [sol.status for lg in logs for _, sol, _ in lg]   # every run's steps
    out = {"median_ms": float(np.median(first)), "p99_ms": float(np.percentile(first, 99)),
           "p99_noise_free_ms": float(np.percentile(best, 99)),
           "median_noise_free_ms": float(np.median(best)),
           "max_first_move_error_Nm": max(first_move_error(reference, lg, pu) for lg in logs),
           "solver_failures": int(sum(not sol.ok for lg in logs for _, sol, _ in lg)),
           "inaccurate": int(sum("inaccurate" in s for s in statuses)), "steps": int(first.size)}
    if iters.any():
        out["iterations_median"] = float(np.median(iters))
        out["iterations_p99"] = float(np.percentile(iters, 99))
        out["iterations_max"] = int(iters.max())
    return out


def bench_problem(plant, names, replays: int, reference):
    """Every backend in ``names``, interleaved (A B A B ...) so that the machine's load falls
    on all alike: per replay, a *fresh* controller of each backend runs once, then each
    backend's *re-used* controller (run once before the first replay, reset by every run, as a
    sweep re-uses it) runs again. Returns the entries and the re-used controllers."""
    reused = {}
    for name in names:
        reused[name] = make_controller(plant, BACKENDS[name])
        run(plant, reused[name])
    times = {name: {"fresh": [], "reused": []} for name in names}
    logs = {name: {"fresh": [], "reused": []} for name in names}
    for _ in range(replays):
        for name in names:
            t, log = run(plant, make_controller(plant, BACKENDS[name]))
            times[name]["fresh"].append(t)
            logs[name]["fresh"].append(log)
            t, log = run(plant, reused[name])
            times[name]["reused"].append(t)
            logs[name]["reused"].append(log)
    entries = {}
    for name in names:
        ctl = reused[name]
        pu = ctl.model.n_inputs
        entry = {kind: summary(times[name][kind], logs[name][kind], reference, pu)
                 for kind in ("fresh", "reused")}
        if isinstance(ctl.backend, OSQPBackend):
            entry["qp_variables"] = int(ctl.backend.qp.n_variables)
            entry["qp_constraints"] = int(ctl.backend.qp.A.shape[0])
        entries[name] = entry
    if "daqp_condensed" in entries:   # ratios to the peer measured side by side
        peer = entries["daqp_condensed"]
        for entry in entries.values():
            for kind in ("fresh", "reused"):
                e, d = entry[kind], peer[kind]
                e["median_vs_daqp"] = e["median_ms"] / d["median_ms"]
                e["p99_noise_free_vs_daqp"] = e["p99_noise_free_ms"] / d["p99_noise_free_ms"]
    return entries, reused


def control_optimal(problem, params, reference_moves):
    """First move of python-control's optimal-control MPC on the reduced model (hard limits,
    same quadratic cost with the Riccati terminal cost; the soft limits are left out)."""
    import control
    import control.optimal as opt
    import scipy.optimize

    m, s = problem.model, problem.settings
    n = m.n_states
    # State xi = (z~, u~_prev), input u~_k: xi+ = [[A,0],[0,0]] xi + [B;1] u~.
    A = np.zeros((n + 1, n + 1))
    A[:n, :n] = m.A
    B = np.vstack([m.B, [[1.0]]])
    sys_d = control.ss(A, B, np.eye(n + 1), 0, dt=m.sample_time_s)
    rho = s.move_weight
    # Stage cost xi'Q xi + rho (u~ - u~_prev)^2 = [xi;u]' W [xi;u].
    W = np.zeros((n + 2, n + 2))
    W[:n + 1, :n + 1] = problem.Q
    e = np.zeros(n + 2)
    e[n], e[n + 1] = -1.0, 1.0
    W += rho * np.outer(e, e)

    def stage(x, u):
        v = np.concatenate([x, np.atleast_1d(u)])
        return float(v @ W @ v)

    def terminal(x, u):
        return float(x @ problem.P @ x)

    timepts = np.arange(s.horizon + 1) * m.sample_time_s
    out, times, ok = [], [], 0
    dr = s.rate_max_Nm_per_s * m.sample_time_s
    for p, ref in zip(params, reference_moves):
        u_r = p[n + 1]
        xi0 = p[:n + 1]
        cons = [opt.input_range_constraint(sys_d, [s.torque_min_Nm - u_r], [s.torque_max_Nm - u_r]),
                # the rate limit on u~_k - u~_{k-1}: linear in (xi, u)
                (scipy.optimize.LinearConstraint,
                 np.concatenate([np.zeros(n), [-1.0], [1.0]])[None, :], [-dr], [dr])]
        t0 = time.perf_counter()
        res = opt.solve_ocp(sys_d, timepts, xi0, stage, cons, terminal_cost=terminal,
                            initial_guess=np.full((1, s.horizon + 1), xi0[-1]), print_summary=False)
        times.append(time.perf_counter() - t0)
        ok += bool(res.success)
        out.append(abs(float(res.inputs[0, 0]) - ref))
    return {"median_ms": float(np.median(times) * 1e3), "p99_ms": float(np.max(times) * 1e3),
            "steps": len(times), "converged": ok, "max_first_move_error_Nm": float(max(out)),
            "note": "SLSQP through control.optimal.solve_ocp, hard limits only (the bundled "
                    "soft jerk and shaft-torque limits are left out, so the comparison is loose "
                    "where they act), on steps of the daqp closed loop"}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--replays", type=int, default=5)
    ap.add_argument("--optimal-steps", type=int, default=3)
    ap.add_argument("--problems", default=",".join(PROBLEMS))
    ap.add_argument("--backends", default=",".join(DEFAULT_BACKENDS),
                    help=f"comma-separated, of {', '.join(BACKENDS)}")
    args = ap.parse_args(argv)
    report = {"controller": "controllers/mpc.toml", "horizon": 30, "ts_s": 0.01,
              "manoeuvre": "ex31_1 (8 s, 800 ECU steps)", "replays": args.replays,
              "problems": {}}
    report["load_average_start"] = list(os.getloadavg())
    names = args.backends.split(",")
    for problem in args.problems.split(","):
        plant = load_plant(PROBLEMS[problem])
        ref_ctl = make_controller(plant, BACKENDS["daqp_condensed"])
        reference = DAQPBackend(ref_ctl.problem)
        entries = {"plant": PROBLEMS[problem], "qp_inputs": ref_ctl.model.n_inputs,
                   "model_states": ref_ctl.model.n_states}
        entries["solvers"], ctls = bench_problem(plant, names, args.replays, reference)
        if problem == "ex31_1" and args.optimal_steps > 0:
            # control.optimal on the tip-in (limits active) and at cruise, on daqp's QPs.
            run(plant, ref_ctl)
            daqp_log = ref_ctl.solve_log
            picks = [20, 21, 60][: args.optimal_steps]
            params = [daqp_log[k][0] for k in picks]
            moves = [float(daqp_log[k][1].moves[0]) for k in picks]
            entries["solvers"]["control_optimal"] = control_optimal(ref_ctl.problem, params, moves)
        report["problems"][problem] = entries
    report["load_average_end"] = list(os.getloadavg())
    print(json.dumps(report, allow_nan=False))


if __name__ == "__main__":
    main()
