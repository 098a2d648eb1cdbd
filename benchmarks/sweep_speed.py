"""Speed of a sweep (issue 15: 360 cases, 6 strategies on the default plant: under 20 s wall on 2
cores with local processes, serial under 40 s).

The issue names 6 gears x 10 speeds, but the default plant has 5 gears: the same 360 cases are
5 gears x 12 speeds x 6 strategies.

Run on demand (not part of the test suite):

    python benchmarks/sweep_speed.py [--repeat 2] [--executors serial,local] [--profile]

Each run is a fresh interpreter (imports, process pool or Dask cluster, designs, runs, scores)
calling :func:`throttlectl.studies.sweep.sweep` with gears 1-5, engine speeds 1000-3750 rpm (12; in
5th gear above ~3800 rpm the cruise torque nears the engine's maximum) and the strategies none, notch_auto, zv_auto, active_damping, lqg, mpc on ``genta_ex31_1_si``,
manoeuvre ``tip_in_tip_out``. The executors are interleaved (serial, local, serial, local, ...)
so that each ratio compares runs made side by side on a shared machine. Prints one JSON line:
per executor every wall time of the sweep call [s], of the whole process [s], its CPU time with
its workers' [s], the 1-minute load average after it, the median ratio of each executor's sweep
wall time to serial's (and Dask's to local's) in the same repetition, and whether every executor's rows equal serial's bit for bit (SHA-256 of the rows'
``repr``). ``--profile`` adds the top functions of a cProfile of one serial sweep (cumulative).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import resource
import statistics
import subprocess
import sys
import time

PLANT = "genta_ex31_1_si"
CONTROLLERS = ("none", "notch_auto", "zv_auto", "active_damping", "lqg", "mpc")
GEARS = (1, 2, 3, 4, 5)
RPMS = tuple(float(n) for n in range(1000, 3751, 250))


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def rows_digest(rows) -> str:
    """SHA-256 of the rows' ``repr`` (floats as their shortest round-trip text: bit for bit),
    without the MPC's wall-clock solve times (``solve_*_ms``: measured, not computed)."""
    kept = [sorted((k, v) for k, v in r.items() if not k.endswith("_ms")) for r in rows]
    return hashlib.sha256(repr(kept).encode()).hexdigest()


def worker(executor: str, profile: bool) -> None:
    """One sweep in this process; prints ``{"sweep_wall_s", "cases", "rows_sha256"}``."""
    from throttlectl.studies.sweep import sweep

    prof = None
    if profile:
        import cProfile

        prof = cProfile.Profile()
        prof.enable()
    t0 = time.perf_counter()
    result = sweep(PLANT, CONTROLLERS, GEARS, RPMS, executor=executor)
    wall = time.perf_counter() - t0
    out = {"sweep_wall_s": wall, "cases": len(result.rows), "rows_sha256": rows_digest(result.rows)}
    if prof is not None:
        import io
        import pstats

        prof.disable()
        text = io.StringIO()
        pstats.Stats(prof, stream=text).sort_stats("cumulative").print_stats(30)
        out["profile"] = text.getvalue().splitlines()
    print(json.dumps(out))


def run(executor: str, profile: bool = False) -> dict:
    cmd = [sys.executable, __file__, "--worker", executor] + (["--profile"] if profile else [])
    cpu0, t0 = _children_cpu_s(), time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{done.stderr}")
    out = json.loads(done.stdout.strip().splitlines()[-1])
    out["process_wall_s"] = time.perf_counter() - t0
    out["cpu_s"] = _children_cpu_s() - cpu0
    out["load_average_1min"] = os.getloadavg()[0]
    return out


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--executors", default="serial,local")
    parser.add_argument("--profile", action="store_true")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        worker(args.worker, args.profile)
        return
    executors = args.executors.split(",")
    if "serial" not in executors:
        executors.insert(0, "serial")
    runs = {e: [] for e in executors}
    for _ in range(args.repeat):
        for e in executors:
            runs[e].append(run(e))
    out = {"benchmark": "sweep_speed", "plant": PLANT, "controllers": list(CONTROLLERS),
           "gears": list(GEARS), "engine_speeds_rpm": list(RPMS),
           "cases": runs["serial"][0]["cases"], "cpu_count": os.cpu_count()}
    digest = runs["serial"][0]["rows_sha256"]
    for e, rs in runs.items():
        out[e] = {"sweep_wall_s": [round(r["sweep_wall_s"], 2) for r in rs],
                  "process_wall_s": [round(r["process_wall_s"], 2) for r in rs],
                  "cpu_s": [round(r["cpu_s"], 2) for r in rs],
                  "load_average_1min": [round(r["load_average_1min"], 2) for r in rs],
                  "rows_equal_serial": all(r["rows_sha256"] == digest for r in rs)}
        if e != "serial":
            out[e]["wall_ratio_to_serial"] = round(statistics.median(
                r["sweep_wall_s"] / s["sweep_wall_s"] for r, s in zip(rs, runs["serial"])), 3)
    if "local" in runs and "dask" in runs:   # the Dask target: within 15 % of local
        out["dask"]["wall_ratio_to_local"] = round(statistics.median(
            d["sweep_wall_s"] / l["sweep_wall_s"] for d, l in zip(runs["dask"], runs["local"])), 3)
    if args.profile:
        out["serial_profile"] = run("serial", profile=True)["profile"]
    print(json.dumps(out))


if __name__ == "__main__":
    main()
