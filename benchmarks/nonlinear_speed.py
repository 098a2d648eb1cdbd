"""Speed of the nonlinear truth plant: a 10 s ``ex31_1`` run on ``genta_ex31_1_nonlinear``.

Issue 15 (item 4) asks for at least 200x real time and at least 5x faster than scipy's
``solve_ivp`` LSODA on the same right-hand side at rtol 1e-6, measured in the same run. Measured
side by side, interleaved (A B C A B C ...), after one warm-up run of each:

- ``compiled``: a full ``simulate`` call (pedal program, ECU loop at 10 ms, the plant's SI torque
  path, 1 ms output grid, RK4 at 0.125 ms, all named signals) with the compiled plant;
- ``interpreted``: the same with ``backend="interpreted"`` (CasADi's virtual machine);
- ``lsoda``: ``scipy.integrate.solve_ivp(method="LSODA", rtol=1e-6)`` of the plant alone over
  the same 10 s, driven by the engine torque the compiled run recorded (held per output step),
  on the same right-hand side compiled to C (the fastest form it can be given: one ~0.1 us call
  per evaluation behind the Python callback), states on the 1 ms grid. No controller loop, no
  signals: the comparison favours LSODA.

The first build (C generation + compilation, paid once per plant and setting, then cached on
disk) is measured separately in a fresh temporary cache folder. Prints one JSON line and, with
``--table``, a readable summary; every wall time has its CPU time beside it and the load average
is recorded before and after (the machine may be shared).

    python benchmarks/nonlinear_speed.py [--runs N] [--table]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import tempfile
import time

DURATION_S = 10.0


def _timed(fn):
    t0, c0 = time.perf_counter(), time.thread_time()
    out = fn()
    return out, time.perf_counter() - t0, time.thread_time() - c0


def _lsoda_replay(plant, reference, rtol: float):
    """solve_ivp LSODA of ``plant``'s compiled right-hand side driven by the torque of
    ``reference`` (held over each output step); returns (states on the grid, evaluations)."""
    import numpy as np
    import scipy.integrate

    from throttlectl.plant.nonlinear import compiled, rk4

    n = plant.n_states
    lib = compiled.compile_functions([plant.model.rhs], "the right-hand side")
    rhs = lib.functions["rhs"] if lib else plant.model.rhs
    call = rk4.BufferedCall(rhs, [(n,), (2,), (1,)], [(n,)])
    x, u, p = call.args
    p[0] = plant._internal_drag
    u[1] = plant.drag_torque(reference.states[0])
    torque = reference.signals["engine_torque_Nm"]
    dt = reference.metadata["output_step_s"]
    out = call.results[0]
    count = [0]

    def f(t, y):
        # Output step i spans (t_{i-1}, t_i] with torque[i] (left limits, as the simulator).
        i = min(max(1, math.ceil(t / dt - 1e-9)), len(torque) - 1)
        x[:] = y
        u[0] = torque[i]
        call()
        count[0] += 1
        return out.copy()

    grid = np.arange(len(torque)) * dt
    sol = scipy.integrate.solve_ivp(f, (0.0, grid[-1]), reference.states[0], method="LSODA",
                                    rtol=rtol, atol=1e-9, t_eval=grid)
    if not sol.success:
        raise RuntimeError(f"LSODA failed: {sol.message}")
    return sol.y.T, count[0]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=7)
    parser.add_argument("--plant", default="genta_ex31_1_nonlinear")
    parser.add_argument("--rtol", type=float, default=1e-6)
    parser.add_argument("--table", action="store_true", help="also print a readable summary")
    args = parser.parse_args()
    # One core: keep BLAS from spreading the small matrix products over threads.
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    load_before = os.getloadavg()

    import numpy as np

    from throttlectl.plant.nonlinear import compiled, load_nonlinear_plant
    from throttlectl.sim.loop import simulate
    from throttlectl.sim.manoeuvres import ex31_1

    manoeuvre = ex31_1(duration_s=DURATION_S)
    with tempfile.TemporaryDirectory() as cache:
        os.environ[compiled.CACHE_ENV] = cache          # a first build, not a cached one
        fast, build_s, _ = _timed(lambda: load_nonlinear_plant(args.plant))
        _, prepare_s, _ = _timed(lambda: fast.prepare(0.001, 10))
        if fast.backend_used != "compiled":
            raise SystemExit("no compiled plant (see the notice above): nothing to measure")
        compile_s = fast.library.build_s
        compiled._loaded.clear()                         # the next prepare finds it on disk
        again = load_nonlinear_plant(args.plant)
        _, cached_prepare_s, _ = _timed(lambda: again.prepare(0.001, 10))
        assert not again.library.built
        slow = load_nonlinear_plant(args.plant, backend="interpreted")

        runs = {"compiled": lambda: simulate(fast, manoeuvre=manoeuvre),
                "interpreted": lambda: simulate(slow, manoeuvre=manoeuvre)}
        reference = runs["compiled"]()
        runs["lsoda"] = lambda: _lsoda_replay(fast, reference, args.rtol)
        results = {k: fn() for k, fn in runs.items()}      # warm-up (and the LSODA build)
        wall = {k: [] for k in runs}
        cpu = {k: [] for k in runs}
        for _ in range(args.runs):
            for k, fn in runs.items():
                _, w, c = _timed(fn)
                wall[k].append(w)
                cpu[k].append(c)
    load_after = os.getloadavg()

    interp = results["interpreted"]
    same = float(np.abs(interp.states - reference.states).max()
                 / np.abs(interp.states).max())
    lsoda_states, evaluations = results["lsoda"]
    e = fast.engine_speed_index
    lsoda_error_radps = float(np.abs(lsoda_states[:, e] - reference.states[:, e]).max())
    ratio = {k: statistics.median(w / c for w, c in zip(wall[k], wall["compiled"]))
             for k in ("interpreted", "lsoda")}
    med = {k: statistics.median(v) for k, v in wall.items()}
    row = {
        "benchmark": "nonlinear_ex31_1_10s", "plant": args.plant, "simulated_s": DURATION_S,
        "output_step_s": 0.001, "ecu_step_s": 0.01,
        "rk4_steps_per_output_step": fast.internal_steps(0.001),
        "rhs_evaluations_rk4": 4 * fast.internal_steps(0.001) * round(DURATION_S / 0.001),
        "load_average_before": [round(v, 2) for v in load_before],
        "load_average_after": [round(v, 2) for v in load_after],
        "build_plant_s": round(build_s, 4),
        "first_prepare_s": round(prepare_s, 3), "first_build_compile_s": round(compile_s, 3),
        "cached_prepare_s": round(cached_prepare_s, 4),
        **{f"{k}_median_s": round(v, 4) for k, v in med.items()},
        **{f"{k}_best_s": round(min(v), 4) for k, v in wall.items()},
        **{f"{k}_cpu_median_s": round(statistics.median(v), 4) for k, v in cpu.items()},
        "real_time_factor_median": round(DURATION_S / med["compiled"], 1),
        "real_time_factor_best": round(DURATION_S / min(wall["compiled"]), 1),
        "real_time_factor_cpu": round(DURATION_S / statistics.median(cpu["compiled"]), 1),
        "interpreted_over_compiled": round(ratio["interpreted"], 2),
        "lsoda_over_compiled": round(ratio["lsoda"], 2),
        "lsoda_rtol": args.rtol, "lsoda_rhs_evaluations": evaluations,
        "lsoda_max_engine_speed_error_radps": lsoda_error_radps,
        "compiled_vs_interpreted_max_rel": same,
    }
    print(json.dumps(row))
    if args.table:
        print(f"load average {load_before[0]:.2f} -> {load_after[0]:.2f}; {args.runs} runs each, "
              "interleaved")
        for k in runs:
            print(f"  {k:12s} median {med[k] * 1e3:7.1f} ms wall, "
                  f"{statistics.median(cpu[k]) * 1e3:7.1f} ms CPU")
        print(f"  compiled: {row['real_time_factor_median']}x real time (median wall), "
              f"{row['real_time_factor_cpu']}x by CPU time; interpreted / compiled "
              f"{row['interpreted_over_compiled']}x, "
              f"LSODA / compiled {row['lsoda_over_compiled']}x "
              f"({evaluations} evaluations, engine speed within {lsoda_error_radps:.2g} rad/s)")
        print(f"  first build {prepare_s:.2f} s (compiler {compile_s:.2f} s), cached "
              f"{cached_prepare_s * 1e3:.0f} ms; compiled = interpreted to {same:.1g}")


if __name__ == "__main__":
    main()
