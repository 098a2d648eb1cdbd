"""The samples of a robustness study run in chunks: feedforward strategies batched over samples.

A feedforward strategy (the pass-through, a filter, an input shaper) is designed once per
operating point on the NOMINAL plant and is open loop, so the samples of a study differ only in
the plant they drive (driveline, vehicle, gear, torque path). :func:`run_samples` runs a chunk of
samples: every case is prepared by :func:`throttlectl.studies.pipeline.prepare` as
:func:`throttlectl.studies.robustness.run_sample` prepares it (the varied plant simulated, the
nominal design from :func:`nominal_design`, kept here so that the study imports this
module and not the reverse), then per strategy
the cases that :func:`throttlectl.sim.plant_batch.varied_batchable` accepts are stepped
together by :func:`throttlectl.sim.plant_batch.simulate_varied`, and each is scored as
:func:`~throttlectl.studies.pipeline.run_case` scores it. Strategies that read the sensors
(active damping, LQG, MPC) and runs on the nonlinear truth plant go through ``run_case`` one at a
time. The records are :func:`~throttlectl.studies.robustness.run_sample`'s, in its order (sample,
then strategy), with equal numbers (tested).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

BATCH_SAMPLES = 40
"""Samples per chunk: big enough that a batched step pays off (the per-period Python overhead is
shared by the chunk), small enough to keep a chunk's records at some 30 MB and to give two local
processes 25 chunks of a 1000-sample study."""


#: Nominal designs kept per process (see :func:`nominal_design`).
DESIGN_MEMO_SIZE = 64
_DESIGNS: dict[tuple, Any] = {}


def nominal_design(nominal, controller: str, gear, engine_speed_rpm):
    """The strategy ``controller`` designed on the nominal plant at an operating point, through
    :func:`throttlectl.studies.pipeline.prepare` (the design plant of ``Case.design_plant``).

    Every sample at the same gear and speed gets the same design, so it is made once per process
    and handed to :func:`~throttlectl.studies.pipeline.run_case` as a built strategy; the runs
    are sequential within a process and ``simulate`` resets the strategy at the start of each, so
    a reused design gives the numbers of a fresh one (tested). Keyed by the SHA-256 of the
    nominal plant file and of the controller file, so an edited file is designed afresh.
    """
    from throttlectl.studies.case import Case
    from throttlectl.studies.pipeline import prepare

    key = (nominal.path, nominal.file_hash, controller, _controller_digest(controller), gear,
           engine_speed_rpm)
    if key not in _DESIGNS:
        if len(_DESIGNS) >= DESIGN_MEMO_SIZE:
            _DESIGNS.pop(next(iter(_DESIGNS)))
        _DESIGNS[key] = prepare(Case(nominal, gear=gear, engine_speed_rpm=engine_speed_rpm,
                                     strategy=controller, linear=True, label=controller)).strategy
    return _DESIGNS[key]


def _controller_digest(controller) -> str:
    import hashlib

    from throttlectl.errors import ControllerFileError
    from throttlectl.io.bundled import resolve_bundled

    try:
        return hashlib.sha256(resolve_bundled(controller, "controllers", ControllerFileError)
                              .read_bytes()).hexdigest()
    except (ControllerFileError, OSError):
        return ""  # not a file (validated by prepare, which reports it)


def chunks(jobs: Sequence, size: int = BATCH_SAMPLES) -> list[tuple]:
    """``jobs`` cut into consecutive tuples of at most ``size``."""
    return [tuple(jobs[i:i + size]) for i in range(0, len(jobs), size)]


def run_samples(jobs: Sequence) -> list[dict]:
    """Run a chunk of :class:`~throttlectl.studies.robustness.SampleJob` (module docstring).

    Returns
    -------
    list of dict
        The records of ``[run_sample(j) for j in jobs]``, flattened, in that order.
    """
    from throttlectl.plant.variation import with_parameters
    from throttlectl.sim.loop import single_threaded_blas
    from throttlectl.sim.plant_batch import simulate_varied, varied_batchable
    from throttlectl.studies.case import Case
    from throttlectl.studies.pipeline import _prepare, _run_case, _scored, case_settings

    records: dict[tuple[int, str], dict] = {}
    with single_threaded_blas():
        prepared = []
        for job in jobs:
            varied = with_parameters(job.nominal, job.values)
            gear, rpm = varied.gear, varied.engine_speed_rpm
            for controller in job.controllers:
                case = Case(varied, gear=gear, engine_speed_rpm=rpm,
                            strategy=nominal_design(job.nominal, controller, gear, rpm),
                            manoeuvre=job.manoeuvre, settings=job.settings, linear=job.linear,
                            design_plant=job.nominal, label=controller)
                prepared.append((job, controller, _prepare(case)))
        batch, alone = [], []   # batch: [((controller, manoeuvre, settings), members)]
        for job, controller, p in prepared:
            settings = case_settings(p.case)
            if not varied_batchable(p.point.simulated, p.strategy, p.case.manoeuvre, settings):
                alone.append((job, controller, _run_case(p)))
                continue
            key = (controller, p.case.manoeuvre, settings)   # compared, not hashed
            group = next((g for k, g in batch if k == key), None)
            if group is None:
                batch.append((key, group := []))
            group.append((job, p))
        for (controller, manoeuvre, settings), members in batch:
            results = simulate_varied([p.point.simulated for _, p in members],
                                      [p.strategy for _, p in members], manoeuvre, settings)
            for (job, p), result in zip(members, results):
                alone.append((job, controller, _scored(p, settings, result)))
    for job, controller, res in alone:
        records[(job.index, controller)] = {
            "sample": job.index, "controller": controller, "parameters": dict(job.values),
            "scores": dict(res.scores), "healthy": res.healthy,
            "health": res.health.summary() if res.health is not None else "ok"}
    return [records[(job.index, c)] for job in jobs for c in job.controllers]
