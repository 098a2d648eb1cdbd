"""Step time of the exported C (float64, gcc -O2) against the Python strategy, same run.

For each strategy (bundled ``active_damping``, ``lqg``, and ``mpc`` with ``backend = "osqp"``) on
``genta_ex31_1_si``: the Python strategy runs the ``tip_in_tip_out`` closed loop through
:func:`throttlectl.studies.pipeline.run_case` with the compiled C in lock step
(:class:`~throttlectl.strategies.embedded.sil.LockStep`), which records every sample's inputs.
Those inputs are then replayed ``--replays`` times, alternating Python and C (A B A B), each
sample timed with ``perf_counter_ns``; per sample the minimum over the replays is kept ("noise
free": this machine's scheduler quantum otherwise dominates a tail), then its median and p99.

The C is called through ctypes: ``ctypes_call_us`` (a call of an empty C function, the shim's
``sizeof``, measured the same way) is part of every C figure; ``c_step_median_us`` subtracts it.
For the MPC also the ADMM iterations per step of the Python backend and of the C (read from its
counters in the lock-step run): equal on every step when the C follows the Python solver.
Prints one JSON line with the load (``os.getloadavg``, at the start and the end) beside the
figures; compare within one run (the ratio ``python_over_c``), the machine is shared.

Usage: ``python benchmarks/embedded_speed.py [--replays 5] [--strategies active_damping,lqg,mpc]``.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import sys
import tempfile
import time
import tomllib

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from throttlectl.strategies.embedded import export_strategy  # noqa: E402
from throttlectl.strategies.embedded.sil import (CompiledStrategy, LockStep,  # noqa: E402
                                                 compile_export)
from throttlectl.studies.case import Case  # noqa: E402
from throttlectl.studies.pipeline import design_record, prepare, run_case  # noqa: E402

PLANT = "genta_ex31_1_si"
ROOT = os.path.join(os.path.dirname(__file__), "..")


def definition(name: str):
    if name != "mpc":
        return name
    with open(os.path.join(ROOT, "controllers", "mpc.toml"), "rb") as fh:
        d = tomllib.load(fh)
    d["parameters"]["backend"] = "osqp"
    return d


class Recorder(LockStep):
    """LockStep that keeps every sample's inputs (and, for the MPC, the ADMM iterations of the
    Python backend and of the C, per step)."""

    def __init__(self, compiled, reference, iterations=False):
        super().__init__(compiled, reference)
        self._count = iterations

    def reset(self, demand_Nm, measurement):
        super().reset(demand_Nm, measurement)
        self.inputs = [(float(demand_Nm), dict(measurement))]
        self.iterations = []

    def step(self, demand_Nm, measurement):
        self.inputs.append((float(demand_Nm), dict(measurement)))
        got = super().step(demand_Nm, measurement)
        if self._count:
            self.iterations.append((int(self.reference.backend.last_iterations),
                                    int(self.compiled.counters()["last_iterations"])))
        return got


def stats(per_sample_ns: np.ndarray) -> dict:
    best = per_sample_ns.min(axis=0) / 1e3
    return {"median_us": float(np.median(best)), "p99_us": float(np.percentile(best, 99))}


def bench(name: str, replays: int, work: str) -> dict:
    label = "mpc" if name == "mpc" else None
    prepared = prepare(Case(PLANT, strategy=definition(name), label=label))
    out = os.path.join(work, name)
    export_strategy(prepared.strategy, out, "thr", design_record(prepared.design))
    lib = compile_export(out, "thr", out=os.path.join(work, f"{name}_build"))
    py = prepare(Case(PLANT, strategy=definition(name), label=label)).strategy
    n = 2 if py.uses_fast_path else 1
    c = CompiledStrategy(lib, "thr", n, py.sample_time_s)
    rec = Recorder(c, py, iterations=name == "mpc")
    run_case(Case(PLANT, strategy=rec, manoeuvre="tip_in_tip_out"))
    (d0, m0), steps = rec.inputs[0], rec.inputs[1:]
    raw = [(d, m["engine_speed_radps"], m["wheel_speed_radps"]) for d, m in steps]
    t_py = np.zeros((replays, len(steps)))
    t_c = np.zeros((replays, len(steps)))
    t_call = np.zeros((replays, len(steps)))
    size = getattr(c._lib, "thr_sil_state_size")
    size.restype = ctypes.c_size_t
    clock = time.perf_counter_ns
    for r in range(replays):                       # A B A B: Python, C, Python, C...
        py.reset(d0, m0)
        for k, (d, m) in enumerate(steps):
            t0 = clock()
            py.step(d, m)
            t_py[r, k] = clock() - t0
        c.reset(d0, m0)
        for k, (d, e, w) in enumerate(raw):
            t0 = clock()
            c.raw_step(d, e, w)
            t_c[r, k] = clock() - t0
        for k in range(len(steps)):
            t0 = clock()
            size()
            t_call[r, k] = clock() - t0
    sp, sc, call = stats(t_py), stats(t_c), stats(t_call)
    extra = {}
    if rec.iterations:
        it = np.array(rec.iterations)
        extra = {"admm_iterations_median": float(np.median(it[:, 0])),
                 "admm_iterations_p99": float(np.percentile(it[:, 0], 99)),
                 "admm_iterations_max": int(it[:, 0].max()),
                 "steps_with_different_iterations": int(np.sum(it[:, 0] != it[:, 1]))}
    return {**extra, "python_step": sp, "c_step_via_ctypes": sc, "ctypes_call_us": call["median_us"],
            "c_step_median_us": sc["median_us"] - call["median_us"],
            "python_over_c": sp["median_us"] / max(sc["median_us"] - call["median_us"], 1e-3),
            "max_command_difference_Nm": float(np.max(rec.differences_Nm)),
            "samples": len(steps)}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--replays", type=int, default=5)
    ap.add_argument("--strategies", default="active_damping,lqg,mpc")
    args = ap.parse_args(argv)
    load_start = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="throttlectl-embedded-bench-") as work:
        results = {name: bench(name, args.replays, work)
                   for name in args.strategies.split(",") if name}
    print(json.dumps({"plant": PLANT, "manoeuvre": "tip_in_tip_out", "replays": args.replays,
                      "cpus": os.cpu_count(), "load_avg_1min_start": load_start,
                      "load_avg_1min_end": os.getloadavg()[0], "results": results}))


if __name__ == "__main__":
    main()
