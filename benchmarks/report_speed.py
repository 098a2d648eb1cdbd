"""Speed of the main job, ``throttlectl report`` on the default plant (issue 14: under 30 s on 2 cores).

Run on demand (not part of the test suite):

    python benchmarks/report_speed.py [--repeat 2] [--executor local]

Times, wall clock, the command as a user runs it (a fresh interpreter: imports, process pools,
designs, runs, figures, page) with stderr not a terminal, so the report prints one line per
stage; reads the time of every stage from the ``report.json`` it writes. The peer is the same
command without the robustness section (``--robustness-samples 0``): ``full_over_peer`` says
what the robustness section costs on top of everything else (issue 14: it must not double the
report). Prints one JSON line: the wall times [s] and their best, the CPU time of each run with
its workers [s] (what the report costs whatever else runs on the machine), the stage times of the
best full run, and the ratio. Other processes share the cores: run it more than once and read
the CPU times.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def time_report(executor: str, extra: list[str]) -> tuple[float, float, dict, list[str]]:
    """Wall time [s], CPU time with workers [s], report.json, and the stage lines on stderr."""
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "rep")
        cmd = [sys.executable, "-m", "throttlectl.cli.main", "report", "-o", out,
               "--executor", executor, *extra]
        cpu0, t0 = _children_cpu_s(), time.perf_counter()
        done = subprocess.run(cmd, capture_output=True, text=True, check=True,
                              stdin=subprocess.DEVNULL)
        wall = time.perf_counter() - t0
        with open(os.path.join(out, "report.json")) as f:
            info = json.load(f)
    lines = [ln for ln in done.stderr.splitlines() if ln.startswith("report: [")]
    return wall, _children_cpu_s() - cpu0, info, lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--executor", default="local")
    args = parser.parse_args()
    full, peer, best = [], [], None
    for _ in range(args.repeat):
        wall, cpu, info, lines = time_report(args.executor, [])
        full.append((wall, cpu))
        if best is None or wall < best[0]:
            best = (wall, info["stage_times_s"], lines)
        peer.append(time_report(args.executor, ["--robustness-samples", "0"])[:2])
    print(json.dumps({
        "command": "throttlectl report (default plant, every bundled strategy)",
        "wall_s": [round(w, 2) for w, _ in full], "best_wall_s": round(min(w for w, _ in full), 2),
        "cpu_s": [round(c, 2) for _, c in full],
        "stage_times_s": best[1], "stage_lines_on_stderr": len(best[2]),
        "peer": "the same without the robustness section (--robustness-samples 0)",
        "peer_wall_s": [round(w, 2) for w, _ in peer], "peer_cpu_s": [round(c, 2) for _, c in peer],
        "full_over_peer": round(min(w for w, _ in full) / min(w for w, _ in peer), 3),
        "cores": os.cpu_count(), "load_average_1min": round(os.getloadavg()[0], 2),
    }))


if __name__ == "__main__":
    main()
