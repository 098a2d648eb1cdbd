"""The one composition root: every study runs its cases through :func:`run_case`.

::

    Case.plant --load_plant_spec--> PlantSpec --build--> simulated plant (the nonlinear truth
        plant if the file has [nonlinear], unless Case.linear) and design plant (the linear one)
    design plant --modes--> first mode --load_controller--> strategy
    simulated plant + strategy + manoeuvre + settings --simulate--> SimulationResult
    SimulationResult --score--> Scores
    SimulationResult + Scores + manoeuvre events + torque range --health--> RunHealth
                                          ==> CaseResult(result, scores, diagnostics, health)

:func:`prepare` does everything before the run (a study prepares all its cases first, so that a
bad controller name fails before any work is done); :func:`run_case` runs a case or a prepared
one; :func:`run_cases` runs several, stepped together when they are feedforward cases of one
linear plant (:mod:`throttlectl.sim.batch`).

Built plants are memoised here, and only here, so that a sweep, a tuner or a comparison running
many cases at one operating point builds it once: a plant file is keyed by its path and SHA-256
(a file edited between two cases is read and rebuilt), a parsed spec by its identity, each with the
gear, engine speed and linear flag; at most :data:`MEMO_SIZE` entries are kept (least recently
used first out). Designs from controller files are memoised per operating point and file
(SHA-256) as templates that are never run: every case gets a deep copy, as it would a fresh design
(a strategy carries the state of its run); the MPC, which cannot be copied, is designed afresh.
"""

from __future__ import annotations

import hashlib
import math
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from throttlectl.errors import PlantFileError, SimulationError
from throttlectl.studies.case import Case, CaseResult, strategy_label

MEMO_SIZE = 32
"""Entries kept by the plant memo (operating points and parsed plant files)."""
_MEMO: OrderedDict[tuple, Any] = OrderedDict()  # PlantPoint per operating point, PlantSpec per file


@dataclass(frozen=True)
class PlantPoint:
    """A plant at one operating point, as cases use it.

    Attributes
    ----------
    spec : PlantSpec or None
        The plant file it was built from (None for a custom simulation plant without one).
    simulated : Plant or simulation plant
        What the run integrates: the linear plant or the nonlinear truth plant.
    design : Plant
        The linear plant strategies are designed on (``simulated`` itself when it is linear).
    first_mode : Mode or None
        The mode notches and shapers are designed on: the design plant's
        :attr:`~throttlectl.plant.modes.ModalAnalysis.shuffle_mode` (the oscillatory mode with the
        largest resonant peak in engine torque -> vehicle acceleration; on Example 31.1 the
        chapter's first mode).
    """

    spec: Any
    simulated: Any
    design: Any
    first_mode: Any


@dataclass(frozen=True)
class PreparedCase:
    """A case with its plants built and its strategy designed, ready to run once (the strategy
    keeps the state of its run)."""

    case: Case
    point: PlantPoint
    design: PlantPoint
    strategy: Any


def plant_point(plant, gear: int | None = None, engine_speed_rpm: float | None = None,
                linear: bool = False) -> PlantPoint:
    """The simulated and design plants of a plant reference at an operating point (memoised).

    Parameters
    ----------
    plant : str, Path, PlantSpec, Plant or simulation plant
        See :attr:`Case.plant`. A built plant is used as it is.
    gear, engine_speed_rpm : optional
        Operating point (default: the file's); only for a file or a spec.
    linear : bool
        The linear plant even if the file has a ``[nonlinear]`` table.
    """
    from throttlectl.plant.driveline import Plant
    from throttlectl.plant.spec import PlantSpec

    if isinstance(plant, (str, Path)):
        file_key, spec = _file_spec(plant)
        key = (*file_key, gear, engine_speed_rpm, bool(linear) or not spec.nonlinear)
        return _memoised(key, None, lambda: _build(spec, gear, engine_speed_rpm, linear))
    if isinstance(plant, PlantSpec):
        key = ("spec", id(plant), gear, engine_speed_rpm, bool(linear) or not plant.nonlinear)
        return _memoised(key, plant, lambda: _build(plant, gear, engine_speed_rpm, linear))
    design = plant if isinstance(plant, Plant) else getattr(plant, "plant", plant)
    _check_built_point(design, gear, engine_speed_rpm)
    simulated = design if linear and isinstance(design, Plant) else plant
    modes = getattr(design, "modes", None)
    return PlantPoint(getattr(design, "spec", None), simulated, design,
                      modes().shuffle_mode if callable(modes) else None)


def plant_spec(plant):
    """The :class:`~throttlectl.plant.spec.PlantSpec` of a plant file or bundled name (memoised
    by path and SHA-256), or ``plant`` itself if it is one already."""
    from throttlectl.plant.spec import PlantSpec

    return plant if isinstance(plant, PlantSpec) else _file_spec(plant)[1]


def prepare(case: Case) -> PreparedCase:
    """Build the case's plants and design its strategy (everything before the run).

    Designs run with BLAS on one thread (:func:`throttlectl.sim.loop.single_threaded_blas`), as
    the run does: their matrices are small (a 14-state plant, a 30-step QP), and on the shared
    2-core machine a threaded BLAS made a sweep's designs, runs and scores 2.6 times slower
    (36 cases: 12.4 s against 4.8 s).
    """
    from throttlectl.sim.loop import single_threaded_blas

    with single_threaded_blas():
        return _prepare(case)


def _prepare(case: Case) -> PreparedCase:
    if not isinstance(case, Case):
        raise SimulationError(f"expected a Case, got {type(case).__name__}")
    point = plant_point(case.plant, case.gear, case.engine_speed_rpm, case.linear)
    design = point
    if case.design_plant is not None:
        ref = case.design_plant
        built = not isinstance(ref, (str, Path)) and not _is_spec(ref)
        design = (plant_point(ref, linear=True) if built else
                  plant_point(ref, case.gear, case.engine_speed_rpm, linear=True))
    label = strategy_label(case.strategy, case.label)
    return PreparedCase(case, point, design, design_strategy(case.strategy, design, label))


def run_case(case: Case | PreparedCase) -> CaseResult:
    """Run one case: :func:`prepare` (unless given prepared), simulate, score.

    Returns
    -------
    CaseResult
        The passive record of the run, its :class:`~throttlectl.evaluation.scores.Scores`
        (none if ``settings.score`` is off), the strategy's diagnostics and the run's
        :class:`~throttlectl.evaluation.health.RunHealth` (:func:`run_health_of`).

    Notes
    -----
    Health is known only after scoring (it reads each event's response), so the pipeline settles
    the one score that depends on it here: an unhealthy run has no ``response_time_s`` (NaN). A
    limit cycle or a run that never delivers the demand crosses the 90 % level by accident, and
    that crossing is not a response time; the other scores stay, so that tables still show how
    bad the run is. ``Scores.responses`` (each event's crossing) are kept as measured.
    """
    from throttlectl.sim.loop import single_threaded_blas

    with single_threaded_blas():  # designs, run and scores: see prepare
        return _run_case(case)


def _run_case(case: Case | PreparedCase) -> CaseResult:
    from throttlectl.sim.loop import simulate

    prepared = case if isinstance(case, PreparedCase) else _prepare(case)
    settings = case_settings(prepared.case)
    result = simulate(prepared.point.simulated, prepared.strategy, prepared.case.manoeuvre,
                      settings)
    return _scored(prepared, settings, result)


def run_cases(cases) -> list[CaseResult]:
    """Run several cases, in order: :func:`run_case` of each, or one batch.

    When every case simulates the same linear plant (one operating point of one file) with the
    same manoeuvre and settings, and every strategy is feedforward (the pass-through, a filter or
    a shaper: :func:`throttlectl.sim.batch.batchable`), the runs are stepped together by
    :func:`throttlectl.sim.batch.simulate_batch` (the plant states of all cases in one matrix
    product per ECU period) and each is scored as :func:`run_case` scores it; the results equal
    the one-case path to rounding (~1e-12 relative). Otherwise each case runs alone, and the
    results are :func:`run_case`'s bit for bit.
    """
    from throttlectl.sim.batch import batchable, simulate_batch
    from throttlectl.sim.loop import single_threaded_blas

    cases = list(cases)
    with single_threaded_blas():
        prepared = [c if isinstance(c, PreparedCase) else _prepare(c) for c in cases]
        if len(prepared) < 2 or not _one_batch(prepared, batchable):
            return [run_case(p) for p in prepared]
        first = prepared[0]
        settings = case_settings(first.case)
        results = simulate_batch(first.point.simulated, [p.strategy for p in prepared],
                                 first.case.manoeuvre, settings)
        return [_scored(p, settings, r) for p, r in zip(prepared, results)]


def _one_batch(prepared, batchable) -> bool:
    first = prepared[0]
    plant, manoeuvre = first.point.simulated, first.case.manoeuvre
    settings = case_settings(first.case)
    return all(p.point.simulated is plant and p.case.manoeuvre == manoeuvre
               and case_settings(p.case) == settings and batchable(plant, p.strategy)
               for p in prepared)


def _scored(prepared: PreparedCase, settings, result) -> CaseResult:
    """The case result of a run: scores, health (module docstring of :func:`run_case`)."""
    from throttlectl.evaluation.scores import Scores, score

    scores = (score(result, getattr(settings, "seat", None)) if getattr(settings, "score", True)
              else Scores())
    health = run_health_of(result, scores, prepared.case.manoeuvre, prepared.point)
    if not health.healthy and "response_time_s" in scores:
        scores = scores.with_values(response_time_s=math.nan)
    return CaseResult(prepared.case, result, scores, dict(result.diagnostics),
                      design_record(prepared.design), prepared.strategy, health)


def run_health_of(result, scores, manoeuvre, point: PlantPoint):
    """The health of a run (:func:`throttlectl.evaluation.health.run_health`): its signals, the
    manoeuvre's labelled phases as the events expected (and the engine speeds they wait for),
    the engine's torque range of the plant, and each event's demanded acceleration and response
    from the scoring step."""
    from throttlectl.evaluation.health import run_health
    from throttlectl.sim.loop import torque_limits
    from throttlectl.sim.manoeuvres import get_manoeuvre

    m = get_manoeuvre(manoeuvre)
    expected = list(dict.fromkeys(ph.label for ph in m.phases if ph.label))
    # The event labelled on phase i starts when phase i-1 ends: on its engine speed, if it has one.
    waits = {ph.label: prev.until_engine_rpm for prev, ph in zip(m.phases, m.phases[1:])
             if ph.label and prev.until_engine_rpm is not None and prev.duration_s is None}
    limits = torque_limits(point.design)
    s = result.signals
    return run_health(result.t_s, pedal=s["pedal"], demand_Nm=s["torque_demand_Nm"],
                      torque_Nm=s["engine_torque_Nm"], accel_mps2=s.get("vehicle_accel_mps2"),
                      engine_speed_rpm=s["engine_speed_rpm"], events=result.events,
                      expected_events=expected, braking_torque_Nm=limits.braking,
                      max_torque_Nm=limits.maximum, signals=s, manoeuvre=m.name,
                      responses=list(scores.responses.values()), waits_rpm=waits)


def design_strategy(strategy, point: PlantPoint, label: str | None = None):
    """The strategy of a case designed on ``point`` (its design plant and first mode).

    ``strategy``: a controller file or bundled name, a parsed definition (``label`` names it in
    errors), an already built strategy (returned as it is) or None (``"none"``).
    """
    from throttlectl.strategies.controller_file import load_controller, load_controller_dict

    if strategy is None:
        strategy = "none"
    if isinstance(strategy, (str, Path)):
        from throttlectl.studies.design_memo import memoised_design

        return memoised_design(strategy, point, lambda: load_controller(
            strategy, first_mode=point.first_mode, plant=point.design))
    if isinstance(strategy, Mapping):
        return load_controller_dict(strategy, point.first_mode, plant=point.design,
                                    source=label or "<dict>")
    if callable(getattr(strategy, "step", None)) and callable(getattr(strategy, "reset", None)):
        return strategy
    raise SimulationError(f"a case's strategy must be a controller file or name, a controller "
                          f"definition or a strategy object, got {type(strategy).__name__}")


def case_settings(case: Case):
    """The simulation settings of a case: ``case.settings`` (default ``SimulationSettings()``)
    with ``case.seed``, if given, as the sensor-noise seed."""
    from throttlectl.sim.loop import SimulationSettings

    settings = case.settings if case.settings is not None else SimulationSettings()
    if case.seed is not None:
        settings = replace(settings, sensors=replace(settings.sensors, seed=case.seed))
    return settings


def design_record(point: PlantPoint) -> dict:
    """What a strategy was designed on: plant, its file hash, operating point and first mode."""
    design, first = point.design, point.first_mode
    omega = getattr(design, "engine_speed_radps", None)
    return {"plant": getattr(design, "name", ""),
            "plant_file_sha256": getattr(point.spec, "file_hash", ""),
            "gear": getattr(design, "gear", None),
            "engine_speed_rpm": None if omega is None else omega * 30 / math.pi,
            "first_mode_hz": first.damped_frequency_hz if first else None,
            "first_mode_damping_ratio": first.damping_ratio if first else None}


def clear_memo() -> None:
    """Forget every memoised plant and design."""
    from throttlectl.studies import design_memo

    _MEMO.clear()
    design_memo.clear()


# ---- internals ------------------------------------------------------------------------------
def _is_spec(ref) -> bool:
    from throttlectl.plant.spec import PlantSpec

    return isinstance(ref, PlantSpec)


def _file_spec(plant) -> tuple[tuple, object]:
    from throttlectl.io.bundled import resolve_bundled
    from throttlectl.plant.spec import load_plant_spec

    path = resolve_bundled(plant, "plants", PlantFileError)
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    # The reference as given is part of the key: the spec records it as its path.
    key = ("file", str(plant), str(path.resolve()), digest)
    return key, _memoised(key, None, lambda: load_plant_spec(plant))


def _build(spec, gear, engine_speed_rpm, linear: bool) -> PlantPoint:
    from throttlectl.plant.driveline import build_plant

    if spec.nonlinear and not linear:
        from throttlectl.plant.nonlinear import build_nonlinear_plant

        simulated = build_nonlinear_plant(spec, gear=gear, engine_speed_rpm=engine_speed_rpm)
        design = simulated.plant
    else:
        simulated = design = build_plant(spec, gear=gear, engine_speed_rpm=engine_speed_rpm)
    # The design mode is the one that dominates the torque -> acceleration transfer (largest
    # resonant peak), not merely the lowest in frequency.
    return PlantPoint(spec, simulated, design, design.modes().shuffle_mode)


def _memoised(key: tuple, owner, build):
    hit = _MEMO.get(key)
    # A spec is keyed by identity: the entry holds it, so its id cannot be reused meanwhile.
    if hit is not None and (owner is None or hit.spec is owner):
        _MEMO.move_to_end(key)
        return hit
    point = build()
    _MEMO[key] = point
    while len(_MEMO) > MEMO_SIZE:
        _MEMO.popitem(last=False)
    return point


def _check_built_point(plant, gear, engine_speed_rpm) -> None:
    name = getattr(plant, "name", "plant")
    if gear is not None and gear != getattr(plant, "gear", None):
        raise SimulationError(f"{name}: gear {gear} given for a plant already built in gear "
                              f"{getattr(plant, 'gear', None)}; give the plant file or spec to "
                              "build it at another operating point")
    if engine_speed_rpm is not None:
        omega = getattr(plant, "engine_speed_radps", None)
        rpm = None if omega is None else omega * 30 / math.pi
        if rpm is None or not math.isclose(rpm, engine_speed_rpm, rel_tol=1e-9):
            raise SimulationError(f"{name}: {engine_speed_rpm:g} rpm given for a plant already "
                                  f"built at {rpm!r} rpm; give the plant file or spec to build it "
                                  "at another operating point")
