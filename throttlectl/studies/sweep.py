"""Gear x engine speed x strategy sweeps, serial, on the local cores, or on a Dask cluster.

Every case is a :class:`~throttlectl.studies.case.Case` at its gear and speed, run through
:func:`throttlectl.studies.pipeline.run_case`: the plant is built at that point and the strategy
designed on it (``"auto"`` parameters follow the case's first mode: the sweep shows scheduled
designs). A case is a pure function of its inputs, so the three executors give identical numbers.
"""

from __future__ import annotations

import json
import logging
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from throttlectl.errors import SimulationError
from throttlectl.io.atomic import atomic_directory
from throttlectl.io.provenance import json_numbers, package_versions
from throttlectl.io.tables import rows_to_csv
from throttlectl.studies import pipeline
from throttlectl.studies.case import Case

DEFAULT_MANOEUVRE = "tip_in_tip_out"
EXECUTORS = ("serial", "local", "dask")


def sweep_row(case: Case) -> dict:
    """Run one case and return its row: operating point, controller, ``healthy``, the first
    mode it was designed on, every score, ``health`` (``"ok"`` or why the run is unhealthy, one
    line), ``torque_path_mismatch``, then the strategy's diagnostics (module-level so that
    workers can pickle it)."""
    return _row(case, pipeline.run_case(case))


def _row(case: Case, res) -> dict:
    design = res.design
    row = {"gear": case.gear, "engine_speed_rpm": case.engine_speed_rpm, "controller": res.name,
           "healthy": res.healthy,
           "first_mode_hz": _or_nan(design["first_mode_hz"]),
           "first_mode_damping_ratio": _or_nan(design["first_mode_damping_ratio"])}
    row.update(res.scores)
    row["health"] = res.health.summary() if res.health is not None else "ok"
    row["torque_path_mismatch"] = res.torque_path_mismatch
    row.update(res.diagnostics)
    return row


def sweep_point_rows(cases: Sequence[Case]) -> list[dict]:
    """The rows of the cases of one operating point, in order: one task of the executors.

    A task per operating point, not per case: the plant built at the point, its discretisation
    (ZOH maps) and its first mode are built once in the worker (the plant memo of
    :mod:`throttlectl.studies.pipeline`) and shared by every strategy of the point, and a
    worker receives one message per point. The cases run through
    :func:`~throttlectl.studies.pipeline.run_cases`: stepped together when every strategy of
    the point is feedforward (rows equal to :func:`sweep_row`'s to rounding, ~1e-12), else one
    by one (rows equal to :func:`sweep_row`'s bit for bit).
    """
    cases = list(cases)
    return [_row(c, res) for c, res in zip(cases, pipeline.run_cases(cases))]


def point_chunks(cases: Sequence[Case]) -> list[tuple[Case, ...]]:
    """The cases grouped by plant and operating point (gear, engine speed), in first-seen
    order, each group in case order."""
    groups: dict[tuple, list[Case]] = {}
    for case in cases:
        groups.setdefault((str(case.plant), case.gear, case.engine_speed_rpm), []).append(case)
    return [tuple(g) for g in groups.values()]


def _or_nan(value):
    return math.nan if value is None else value


@dataclass
class SweepResult:
    """Rows of a sweep (one per case, in case order) and its metadata."""

    rows: list[dict]
    metadata: dict = field(default_factory=dict)

    @property
    def unhealthy(self) -> list[dict]:
        """The rows of runs that failed a health check (their ``health`` says why)."""
        return [r for r in self.rows if not r.get("healthy", True)]

    def to_csv(self) -> str:
        """One line per case; the header is the union of every row's keys (a strategy's
        diagnostics are columns of their own), NaN as an empty cell."""
        return rows_to_csv(self.rows)

    def to_json(self) -> dict:
        """``{"rows": [...], "metadata": {...}}`` (nan -> null)."""
        return {"rows": [json_numbers(r) for r in self.rows], "metadata": self.metadata}

    def save(self, out_dir: str | Path, score: str = "residual_wd_rms_mps2") -> Path:
        """``sweep.csv``, ``sweep.json`` (metadata) and ``heatmap_<score>.png``, atomically."""
        from throttlectl.reporting.plots import plot_sweep_heatmaps

        with atomic_directory(out_dir) as tmp:
            (tmp / "sweep.csv").write_text(self.to_csv())
            (tmp / "sweep.json").write_text(json.dumps(self.metadata, indent=2) + "\n")
            plot_sweep_heatmaps(self.rows, score, tmp / f"heatmap_{score}.png")
            if score != "response_time_s":
                plot_sweep_heatmaps(self.rows, "response_time_s", tmp / "heatmap_response_time_s.png")
        return Path(out_dir)


def sweep_cases(plant: str, controllers: Sequence[str], gears: Sequence[int],
                rpms: Sequence[float], manoeuvre: str = DEFAULT_MANOEUVRE,
                settings=None) -> list[Case]:
    """Every gear x speed x controller, validated before anything runs."""
    from throttlectl.plant.spec import load_plant_spec
    from throttlectl.sim.manoeuvres import get_manoeuvre

    if not controllers or not gears or not rpms:
        raise SimulationError("empty sweep: give at least one controller, one gear and one speed")
    get_manoeuvre(manoeuvre)
    path = str(load_plant_spec(plant).path)
    for g in gears:
        for n in rpms:
            pipeline.plant_point(path, g, n, linear=True)  # gear in table, speed > 0
    for c in controllers:  # every design at the first point (the linear plant designs use)
        pipeline.prepare(Case(path, gears[0], float(rpms[0]), c, manoeuvre, settings, linear=True))
    return [Case(path, g, float(n), c, manoeuvre, settings)
            for g in gears for n in rpms for c in controllers]


def sweep(plant: str, controllers: Sequence[str], gears: Sequence[int], rpms: Sequence[float],
          manoeuvre: str = DEFAULT_MANOEUVRE, executor: str = "local",
          progress: Callable[[int], None] | None = None, settings=None) -> SweepResult:
    """Run the sweep.

    Parameters
    ----------
    plant : str
        Plant file or bundled name (a file with ``[nonlinear]`` runs the truth plant).
    controllers, gears, rpms : sequences
    manoeuvre : str
        Default ``tip_in_tip_out`` (``ex31_1`` releases at 2000 rpm, so it does not suit every
        start speed).
    executor : str
        ``"serial"``, ``"local"`` (a process pool over the local cores, whose workers die with
        this process and stop at once on Ctrl-C or SIGTERM: :mod:`throttlectl.studies.workers`)
        or ``"dask"`` / ``"dask:ADDRESS"`` (a Dask distributed cluster; a ``LocalCluster``
        without address).
    progress : callable, optional
        Called with the number of cases finished since the last call.
    settings : SimulationSettings, optional
        The same for every case.
    """
    from throttlectl.plant.spec import load_plant_spec

    cases = sweep_cases(plant, controllers, gears, rpms, manoeuvre, settings)
    kind = executor.partition(":")[0]
    chunks = point_chunks(cases)
    size = len(controllers)  # every chunk: the controllers at one point
    tick = None if progress is None else (lambda n: progress(n * size))
    rows = [row for chunk in run_items(sweep_point_rows, chunks, executor, tick, chunksize=1)
            for row in chunk]
    spec = load_plant_spec(plant)
    meta = {"plant": spec.name, "plant_file": spec.path, "plant_file_sha256": spec.file_hash,
            "manoeuvre": manoeuvre, "controllers": list(controllers), "gears": list(gears),
            "engine_speeds_rpm": [float(n) for n in rpms], "executor": kind,
            "cases": len(cases), "versions": package_versions()}
    return SweepResult(rows, meta)


def run_items(function: Callable, items: Sequence, executor: str = "local",
              progress: Callable[[int], None] | None = None, workers: int | None = None,
              chunksize: int | None = None) -> list:
    """``[function(item) for item in items]`` on one of :data:`EXECUTORS`, in item order.

    The executors of :func:`sweep`, for any study whose unit of work is a module-level function
    of a picklable item (a :class:`Case`, or a sample of a robustness study).

    Parameters
    ----------
    function : callable
        Module-level (workers unpickle it).
    items : sequence
    executor : str
        ``"serial"``, ``"local"`` or ``"dask"`` / ``"dask:ADDRESS"`` (see :func:`sweep`).
    progress : callable, optional
        Called with the number of items finished since the last call.
    workers : int, optional
        Local processes (``local``) or workers of the local Dask cluster (``dask`` without an
        address); default the number of cores (at most 2 for Dask).
    chunksize : int, optional
        Items per task sent to a local process; default a quarter of an even share
        (``len(items) // (4 * workers)``, at least 1). Items that are chunks of work already
        (the sweep's operating points) go one per task, so that the two workers stay busy to
        the end.
    """
    kind, _, address = executor.partition(":")
    if kind not in EXECUTORS:
        raise SimulationError(f"unknown executor {executor!r} (serial, local, dask[:ADDRESS])")
    if workers is not None and workers < 1:
        raise SimulationError(f"workers must be >= 1, found {workers}")
    tick = progress or (lambda n: None)
    if kind == "serial":
        return _run_serial(function, items, tick)
    if kind == "local":
        return _run_local(function, items, tick, workers, chunksize)
    return _run_dask(function, items, address or None, tick, workers)


def _run_serial(function, items, tick):
    rows = []
    for item in items:
        rows.append(function(item))
        tick(1)
    return rows


def _run_local(function, items, tick, workers=None, chunksize=None):
    from throttlectl.studies.workers import run_local

    workers = min(len(items), workers or os.cpu_count() or 1)
    if workers <= 1:
        return _run_serial(function, items, tick)
    # Workers die with this process and are terminated, not waited for, on an interrupt.
    if chunksize is None:
        chunksize = max(1, len(items) // (4 * workers))
    elif chunksize < 1:
        raise SimulationError(f"chunksize must be >= 1, found {chunksize}")
    return run_local(function, items, tick, workers, chunksize=chunksize)


#: How long a Dask cluster may have no worker at all before the sweep gives up [s].
DASK_NO_WORKER_TIMEOUT_S = 30.0


def _silence_dask_logs() -> None:
    # Tearing a cluster down under an interrupt makes distributed log the closed connections
    # (and asyncio the tasks left behind) with tracebacks; the user asked to stop, one line says
    # so.
    for name in ("distributed", "tornado", "asyncio"):
        logging.getLogger(name).setLevel(logging.CRITICAL + 1)


def _abandon_local_cluster(ours) -> None:
    """Interrupted: end the local cluster's worker processes now (its nannies would give each
    4 s to finish its case; they die with this process anyway), and keep distributed's exit hook
    from closing a cluster interrupted while it started (it asserts on the workers' state and
    prints a traceback after our one line)."""
    import atexit
    import multiprocessing

    _silence_dask_logs()
    for proc in set(multiprocessing.active_children()) - ours:
        proc.kill()
    try:
        from distributed.deploy.spec import close_clusters
    except ImportError:
        return
    atexit.unregister(close_clusters)


LOCAL_CLUSTER_CONFIG = {
    # Workers forked from this process start with its imports and memos (a spawned worker
    # imports numpy, scipy, python-control and the package afresh and re-builds the first
    # designs: 40 % more CPU per task measured on 12 sweep points), as the local executor's do.
    "distributed.worker.multiprocessing-method": "fork" if hasattr(os, "fork") else "spawn",
    # Dask's statistical profiler samples every worker thread's stack every 10 ms and takes the
    # GIL to do so; on 2 cores it made the same tasks ~1.2x slower than in local processes.
    "distributed.worker.profile.enabled": False,
}
"""Dask settings of the ``LocalCluster`` that ``--executor dask`` starts (an existing cluster at
``dask:ADDRESS`` keeps its own)."""


def _run_dask(function, cases, address, tick, workers=None):
    import multiprocessing

    try:
        import dask
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise SimulationError("the dask executor needs the optional extra: "
                              "pip install 'throttlectl[dask]'") from None
    cluster = None
    ours = set(multiprocessing.active_children())
    try:
        if address is None:
            try:
                with dask.config.set(LOCAL_CLUSTER_CONFIG):
                    cluster = LocalCluster(n_workers=workers or min(2, os.cpu_count() or 1),
                                           threads_per_worker=1, processes=True,
                                           dashboard_address=None)
            except BaseException:
                _abandon_local_cluster(ours)
                raise
            client = Client(cluster)
        else:
            try:
                client = Client(address, timeout="5s")
            except (OSError, TimeoutError) as exc:
                raise SimulationError(f"cannot reach the Dask scheduler at {address!r}: {exc}") from None
        futures = []
        try:
            futures = client.map(function, cases, pure=False)
            pending = as_completed(futures)
            done = 0
            workerless_since = None
            while done < len(futures):
                batch = pending.next_batch(block=False)
                done += len(batch)
                if batch:
                    tick(len(batch))
                else:
                    time.sleep(0.2)
                # A cluster whose workers have all died never finishes the work: say so.
                if batch or client.scheduler_info().get("workers"):
                    workerless_since = None
                elif workerless_since is None:
                    workerless_since = time.monotonic()
                elif time.monotonic() - workerless_since > DASK_NO_WORKER_TIMEOUT_S:
                    raise SimulationError(
                        f"the Dask cluster has had no worker for {DASK_NO_WORKER_TIMEOUT_S:g} s "
                        f"with {len(futures) - done} cases still to run; giving up")
            rows = client.gather(futures)
        except BaseException:
            if cluster is not None:
                _abandon_local_cluster(ours)
            else:
                _silence_dask_logs()
            if cluster is None and futures:
                client.cancel(futures)  # a remote cluster: stop the work queued for us
            raise
        finally:
            client.close()
    finally:
        if cluster is not None:
            cluster.close()
    return list(rows)
