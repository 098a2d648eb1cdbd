"""Speed of ``throttlectl robustness`` (issue 11: 5 strategies x 64 samples in under 60 s on 2 cores).

Run on demand (not part of the test suite):

    python benchmarks/robustness_speed.py [--repeat 2] [--samples 64] [--executor local]
    python benchmarks/robustness_speed.py --study feedforward [--repeat 2] [--samples 1000]

``--study feedforward`` (issue 15: a 1000-sample feedforward robustness study of one strategy on
the linear plant under 10 s) times, each in a fresh interpreter, ::

    throttlectl robustness --controllers zv_auto --samples 1000 --linear --executor E --json

for ``E`` = ``serial`` and ``local``, and as the peer the same runs made one
:func:`~throttlectl.studies.robustness.run_sample` (one ``run_case``) at a time in this process,
interleaved (serial, local, peer, serial, ...: each ratio from runs made side by side), with
their CPU times and the 1-minute load average after each. The peer's time excludes imports and
process start; the command's includes them. ``--peer-tree DIR`` also times the command run from
another checkout (``PYTHONPATH=DIR``, e.g. the main branch before a change), serial and local,
in the same interleaved sequence.

Times, wall clock, the command as a user runs it (a fresh interpreter: imports, process pool,
designs, runs, summary)::

    throttlectl robustness --controllers none,notch_auto,zv_auto,active_damping,mpc --samples 64 --json

on the default plant and the default parameter set, and as the peer the same runs (the same
samples, 5 x 64 cases) made one :func:`~throttlectl.studies.pipeline.run_case` at a time,
serially, in this process, each case designing its strategy afresh in its own ``prepare`` (the
obvious loop a study would be without the executors and the design reuse). The peer is timed
after a warm-up case, so its imports are not counted. Prints one JSON line: every wall time [s]
and its best, the CPU time of each [s] (the command's with its workers': what the study costs
whatever else runs on the machine), and ``peer_over_cli_per_repeat`` (how many times longer the
serial loop took than the command run just before it). Other processes on the machine share the
cores: run it more than once (``--repeat``) and read the CPU times.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time

CONTROLLERS = "none,notch_auto,zv_auto,active_damping,mpc"


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def time_cli(samples: int, executor: str) -> tuple[float, float, dict]:
    """Wall time [s], CPU time of the command and its workers [s], and its JSON output."""
    cmd = [sys.executable, "-m", "throttlectl.cli.main", "robustness", "--controllers",
           CONTROLLERS, "--samples", str(samples), "--executor", executor, "--json"]
    cpu0, t0 = _children_cpu_s(), time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, check=True)
    return time.perf_counter() - t0, _children_cpu_s() - cpu0, json.loads(done.stdout)


def time_serial_peer(samples: int) -> tuple[float, float]:
    """Wall and CPU time [s] of the serial loop."""
    from throttlectl.plant.variation import with_parameters
    from throttlectl.studies.case import Case
    from throttlectl.studies.pipeline import plant_spec, run_case
    from throttlectl.studies.robustness import (DEFAULT_MANOEUVRE, latin_hypercube,
                                                parameter_ranges)
    from throttlectl.cli.commands import DEFAULT_PLANT

    nominal = plant_spec(DEFAULT_PLANT)
    ranges, _ = parameter_ranges(nominal)
    points = latin_hypercube(ranges, samples, seed=0)
    run_case(Case(nominal, strategy="mpc", manoeuvre=DEFAULT_MANOEUVRE))  # warm-up
    cpu0, t0 = time.process_time(), time.perf_counter()
    for values in points:
        varied = with_parameters(nominal, values)
        for c in CONTROLLERS.split(","):
            run_case(Case(varied, gear=varied.gear, engine_speed_rpm=varied.engine_speed_rpm,
                          strategy=c, manoeuvre=DEFAULT_MANOEUVRE, design_plant=nominal))
    return time.perf_counter() - t0, time.process_time() - cpu0


FEEDFORWARD_CONTROLLER = "zv_auto"


def time_feedforward(samples: int, executor: str, tree: str | None = None
                     ) -> tuple[float, float]:
    """Wall and CPU time [s] (with the workers') of the one-strategy linear study; ``tree``: a
    checkout of throttlectl to run it from instead (``PYTHONPATH``), e.g. the code before a
    change."""
    cmd = [sys.executable, "-m", "throttlectl.cli.main", "robustness", "--controllers",
           FEEDFORWARD_CONTROLLER, "--samples", str(samples), "--linear", "--executor",
           executor, "--json"]
    env = None if tree is None else {**os.environ, "PYTHONPATH": tree}
    cpu0, t0 = _children_cpu_s(), time.perf_counter()
    # cwd too: "python -m" puts the working directory first on the path
    subprocess.run(cmd, capture_output=True, text=True, check=True, env=env, cwd=tree)
    return time.perf_counter() - t0, _children_cpu_s() - cpu0


def time_feedforward_peer(samples: int) -> tuple[float, float]:
    """Wall and CPU time [s] of the same study's runs one
    :func:`~throttlectl.studies.robustness.run_sample` at a time (one ``run_case`` per sample,
    the nominal designs reused: the study before the batching), serially in this process."""
    from throttlectl.cli.commands import DEFAULT_PLANT
    from throttlectl.studies.pipeline import plant_spec
    from throttlectl.studies.robustness import (DEFAULT_MANOEUVRE, SampleJob, latin_hypercube,
                                                parameter_ranges, run_sample)

    nominal = plant_spec(DEFAULT_PLANT)
    ranges, _ = parameter_ranges(nominal, linear=True)
    jobs = [SampleJob(i, p, nominal, (FEEDFORWARD_CONTROLLER,), DEFAULT_MANOEUVRE, None, True)
            for i, p in enumerate(latin_hypercube(ranges, samples, seed=0))]
    run_sample(jobs[0])  # warm-up: imports and the first design are not counted
    cpu0, t0 = time.process_time(), time.perf_counter()
    for job in jobs:
        run_sample(job)
    return time.perf_counter() - t0, time.process_time() - cpu0


def feedforward(samples: int, repeat: int, peer_tree: str | None = None) -> None:
    """The CLI (serial, local), the one-case loop and, with ``peer_tree``, the CLI of that
    checkout (serial, local), interleaved; ratios per repeat."""
    runs = {"serial": [], "local": [], "one_case_loop": []}
    if peer_tree:
        runs.update({"peer_tree_serial": [], "peer_tree_local": []})
    for _ in range(repeat):
        for executor in runs:
            if executor == "one_case_loop":
                wall, cpu = time_feedforward_peer(samples)
            elif executor.startswith("peer_tree_"):
                wall, cpu = time_feedforward(samples, executor[len("peer_tree_"):], peer_tree)
            else:
                wall, cpu = time_feedforward(samples, executor)
            runs[executor].append({"wall_s": round(wall, 2), "cpu_s": round(cpu, 2),
                                   "load_average_1min": round(os.getloadavg()[0], 2)})
    ratios = [round(l["wall_s"] / s["wall_s"], 3) for s, l in zip(runs["serial"], runs["local"])]
    peer = [{"wall": round(p["wall_s"] / s["wall_s"], 2), "cpu": round(p["cpu_s"] / s["cpu_s"], 2)}
            for s, p in zip(runs["serial"], runs["one_case_loop"])]
    tree = {f"peer_tree_{e}_over_{e}": [round(p["wall_s"] / s["wall_s"], 2)
                                        for s, p in zip(runs[e], runs[f"peer_tree_{e}"])]
            for e in ("serial", "local") if peer_tree}
    print(json.dumps({"benchmark": "robustness_speed", "study": "feedforward",
                      "controller": FEEDFORWARD_CONTROLLER, "samples": samples, "linear": True,
                      "cpu_count": os.cpu_count(), "peer_tree": peer_tree, **runs,
                      "local_over_serial": ratios, "one_case_loop_over_serial": peer, **tree,
                      "target_s": 10.0}))


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--samples", type=int, default=None)
    parser.add_argument("--executor", default="local")
    parser.add_argument("--study", choices=("strategies", "feedforward"), default="strategies")
    parser.add_argument("--peer-tree", default=None,
                        help="feedforward: also time the command from this checkout (PYTHONPATH)")
    args = parser.parse_args()
    if args.study == "feedforward":
        feedforward(args.samples or 1000, args.repeat, args.peer_tree)
        return
    args.samples = args.samples or 64
    cli, cli_cpu, peer, peer_cpu, ratios = [], [], [], [], []
    out = None
    for _ in range(args.repeat):
        wall, cpu, out = time_cli(args.samples, args.executor)
        cli.append(round(wall, 2))
        cli_cpu.append(round(cpu, 2))
        p_wall, p_cpu = time_serial_peer(args.samples)
        peer.append(round(p_wall, 2))
        peer_cpu.append(round(p_cpu, 2))
        ratios.append(round(p_wall / wall, 2))  # the pair ran back to back: similar load
    print(json.dumps({
        "benchmark": "robustness_speed", "controllers": CONTROLLERS, "samples": args.samples,
        "runs": args.samples * len(CONTROLLERS.split(",")), "executor": args.executor,
        "cpu_count": os.cpu_count(), "load_average_1min": round(os.getloadavg()[0], 2),
        "cli_wall_s": cli, "cli_best_s": min(cli), "cli_cpu_s": cli_cpu,
        "serial_run_case_wall_s": peer, "serial_run_case_best_s": min(peer),
        "serial_run_case_cpu_s": peer_cpu, "peer_over_cli_per_repeat": ratios,
        "target_s": 60.0, "parameters": [p["parameter"] for p in out["parameters"]]}))


if __name__ == "__main__":
    main()
