"""Robustness studies: designs made on the nominal plant, tested on varied ones.

A study varies named plant-file parameters (:mod:`throttlectl.plant.variation`) over ranges,
draws samples from them (a seeded Latin hypercube, :class:`scipy.stats.qmc.LatinHypercube`, or a
full grid), and runs every strategy on every sample through
:func:`throttlectl.studies.pipeline.run_case` (in chunks of samples, feedforward strategies
stepped together over a chunk's varied plants: :mod:`throttlectl.studies.robustness_batch`,
equal results): the plant simulated is the varied one, the plant
designed on (``Case.design_plant``) the nominal one at the sample's gear and engine speed, so an
``"auto"`` notch keeps the frequency of the car it was tuned on. Samples run on the executors of
:func:`throttlectl.studies.sweep.run_items` (serial, local processes, Dask).

Per strategy the study reports, over the samples:

* the median, the 95th percentile (``numpy.percentile``, linear interpolation) and the worst value
  of every numeric score the runs return (the scores' own keys, so new scores join by
  themselves); worst is the largest, as every score is a cost, except the frequency keys
  (``*_hz``: a property of the response, not a cost), which are left out, and any key in
  :data:`HIGHER_IS_BETTER` (worst: the smallest; its ``p95`` is then the 5th percentile);
  a score that is not a number on a run (e.g. no decay ratio without two peaks) is left out of
  that score's statistics;
* the share of unhealthy runs (:attr:`throttlectl.studies.case.CaseResult.healthy`);
* a sensitivity ranking of the parameters for the comfort score (default
  :data:`throttlectl.studies.families.DEFAULT_COMFORT`): Spearman's rank correlation ``rho``
  between each parameter and the score over the samples (``scipy.stats.spearmanr``; monotonic,
  not only linear, dependence; healthy and unhealthy runs alike), ranked by ``|rho|``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from throttlectl.errors import PlantFileError, SimulationError
from throttlectl.io.provenance import json_number, json_numbers, package_versions
from throttlectl.studies.robustness_batch import nominal_design
from throttlectl.studies.sampling import grid, latin_hypercube

__all__ = ["DEFAULT_MANOEUVRE", "DEFAULT_VARY", "HIGHER_IS_BETTER", "RobustnessResult",
           "SampleJob", "grid", "latin_hypercube", "nominal_design", "parameter_ranges",
           "robustness", "run_sample", "score_statistics", "sensitivity", "summarize"]

DEFAULT_MANOEUVRE = "tip_in_tip_out"
DEFAULT_VARY = ("clutch.stiffness_Nm_per_rad=-30%:+30%", "vehicle.mass_kg=950:1400",
                "engine.torque_path.delay_crank_deg=-40%:+40%",
                "engine.torque_path.time_constant_s=-40%:+40%", "operating_point.gear=1:5")
"""The default set of issue 11: clutch stiffness +-30 %, vehicle mass 950-1400 kg, torque-path
delay and lag +-40 %, gears 1 to 5 (clipped to the plant's gear table)."""
HIGHER_IS_BETTER: tuple[str, ...] = ()
"""Score keys that are not costs (worst = smallest). None of :mod:`throttlectl.evaluation.scores`
is one today; the frequency keys (``*_hz``) are no cost either way and are left out."""
SENSITIVITY_METHOD = "spearman"


# ---- parameters ---------------------------------------------------------------------------
def parameter_ranges(plant, vary: Sequence[str] | None = None, linear: bool = True):
    """The ranges of a study: ``vary`` (``NAME=LO:HI`` texts, :func:`~throttlectl.plant.
    variation.parse_range`), or the default set :data:`DEFAULT_VARY`.

    Returns
    -------
    ranges : list of ParameterRange
    skipped : list of dict
        Default parameters the plant does not have (``{"parameter", "reason"}``; e.g. the
        torque-path delay on an ideal torque path), or that the simulated plant does not see
        (:func:`unseen_reason`). A range given in ``vary`` is never skipped: a bad one is an
        error.
    linear : bool
        The runs simulate the linear plant (else the truth plant of a file with ``[nonlinear]``).
    """
    from throttlectl.plant.variation import parse_range, resolve

    spec = _spec(plant)
    if vary:
        ranges = [parse_range(spec, text) for text in vary]
        for r in ranges:
            reason = unseen_reason(spec, r.name, linear)
            if reason:
                raise PlantFileError(spec.path, r.name, reason)
        names = [r.name for r in ranges]
        if len(set(names)) != len(names):
            dup = next(n for n in names if names.count(n) > 1)
            raise PlantFileError(spec.path, dup, "varied twice: give one range per parameter")
        return ranges, []
    ranges, skipped = [], []
    for text in DEFAULT_VARY:
        name = text.partition("=")[0]
        if name == "operating_point.gear" and spec.gearbox_ratios:
            text = f"{name}=1:{min(5, len(spec.gearbox_ratios))}"
        try:
            resolve(spec, name)  # present in the file (a default is not varied by default)
            ranges.append(parse_range(spec, text))
        except PlantFileError as exc:
            skipped.append({"parameter": name, "reason": exc.reason})
            continue
        reason = unseen_reason(spec, name, linear)
        if reason:
            ranges.pop()
            skipped.append({"parameter": name, "reason": reason})
    return ranges, skipped


def unseen_reason(spec, name: str, linear: bool) -> str | None:
    """Why the simulated plant would not see a change of ``name``, or None.

    The truth plant (:mod:`throttlectl.plant.nonlinear`) replaces the stiffness of an element
    with a staged clutch damper in ``[nonlinear.elements.<name>]`` by the stages' own
    stiffnesses; the element's ``stiffness_Nm_per_rad`` then shapes only the linear plant.
    """
    element, _, key = name.rpartition(".")
    table = ((spec.nonlinear or {}).get("elements") or {}).get(element)
    if (not linear and key == "stiffness_Nm_per_rad" and isinstance(table, Mapping)
            and "drive_stiffness_Nm_per_rad" in table):
        return (f"the truth plant's {element!r} is the staged clutch damper of "
                f"[nonlinear.elements.{element}] (drive_/coast_stiffness_Nm_per_rad), so "
                f"{name} changes only the linear plant, which the runs do not simulate "
                "(use --linear, or vary the stages in the plant file)")
    return None


# ---- running --------------------------------------------------------------------------------
@dataclass(frozen=True)
class SampleJob:
    """One sample of a study: every strategy on the plant with ``values`` set (picklable, for
    the workers)."""

    index: int
    values: Mapping[str, Any]
    nominal: Any
    controllers: tuple[str, ...]
    manoeuvre: Any
    settings: Any = None
    linear: bool = False


def run_sample(job: SampleJob, reuse_designs: bool = True) -> list[dict]:
    """Run every strategy of a sample through :func:`~throttlectl.studies.pipeline.run_case`:
    simulated on the varied plant, designed on the nominal one at the sample's operating point
    (:func:`nominal_design`; ``reuse_designs=False`` designs afresh in the run's own
    ``prepare``).

    Returns one record per strategy: ``{"sample", "controller", "parameters", "scores",
    "healthy", "health"}`` (module-level so that workers can pickle it)."""
    from throttlectl.plant.variation import with_parameters
    from throttlectl.studies.case import Case
    from throttlectl.studies.pipeline import run_case

    varied = with_parameters(job.nominal, job.values)
    gear, rpm = varied.gear, varied.engine_speed_rpm
    out = []
    for controller in job.controllers:
        strategy = (nominal_design(job.nominal, controller, gear, rpm) if reuse_designs
                    else controller)
        res = run_case(Case(varied, gear=gear, engine_speed_rpm=rpm, strategy=strategy,
                            manoeuvre=job.manoeuvre, settings=job.settings, linear=job.linear,
                            design_plant=job.nominal, label=controller))
        out.append({"sample": job.index, "controller": controller,
                    "parameters": dict(job.values), "scores": dict(res.scores),
                    "healthy": res.healthy,
                    "health": res.health.summary() if res.health is not None else "ok"})
    return out


def robustness(plant, controllers: Sequence[str], vary: Sequence[str] | None = None, *,
               samples: int = 64, design: str = "lhs", seed: int = 0,
               manoeuvre: str = DEFAULT_MANOEUVRE, comfort: str | None = None,
               executor: str = "local", workers: int | None = None, settings=None,
               linear: bool = False,
               progress: Callable[[int], None] | None = None) -> RobustnessResult:
    """Run a robustness study (module docstring).

    Parameters
    ----------
    plant : str, Path or PlantSpec
        The nominal plant (a file with ``[nonlinear]`` simulates the truth plant unless
        ``linear``; designs use the linear plant either way).
    controllers : sequence of str
        Controller files or bundled names.
    vary : sequence of str, optional
        ``NAME=LO:HI`` ranges; default :data:`DEFAULT_VARY` (parameters the plant lacks skipped).
    samples : int
        Latin-hypercube points, or the budget of the grid (:func:`grid`).
    design : str
        ``"lhs"`` (seeded Latin hypercube) or ``"grid"``.
    seed : int
        Seed of the Latin hypercube (the study is reproducible from it).
    comfort : str, optional
        The score the sensitivity ranking is made for; default
        :data:`~throttlectl.studies.families.DEFAULT_COMFORT`.
    executor, workers
        See :func:`throttlectl.studies.sweep.run_items`.
    """
    from throttlectl.studies.families import DEFAULT_COMFORT
    from throttlectl.studies.pipeline import prepare
    from throttlectl.studies.case import Case
    from throttlectl.studies.robustness_batch import chunks, run_samples
    from throttlectl.studies.sweep import run_items
    from throttlectl.sim.manoeuvres import get_manoeuvre

    comfort = comfort or DEFAULT_COMFORT
    spec = _spec(plant)
    controllers = tuple(controllers)
    if not controllers:
        raise SimulationError("no controllers: give at least one (e.g. --controllers none,zv_auto)")
    if design not in ("lhs", "grid"):
        raise SimulationError(f"unknown sampling design {design!r} (lhs, grid)")
    get_manoeuvre(manoeuvre)
    ranges, skipped = parameter_ranges(spec, vary, linear=linear or not spec.nonlinear)
    points = latin_hypercube(ranges, samples, seed) if design == "lhs" else grid(ranges, samples)
    for c in controllers:  # a bad controller fails before any work is done
        prepare(Case(spec, strategy=c, manoeuvre=manoeuvre, settings=settings, linear=True,
                     label=c))
    jobs = [SampleJob(i, p, spec, controllers, manoeuvre, settings, linear)
            for i, p in enumerate(points)]
    # Chunks of samples, each run by robustness_batch.run_samples: feedforward strategies stepped
    # together over the chunk's samples, the others one run_case at a time; progress in samples.
    parts = chunks(jobs)
    sizes = iter([len(c) for c in parts])
    tick = (lambda n: progress(sum(next(sizes, 0) for _ in range(n)))) if progress else None
    runs = [r for batch in run_items(run_samples, parts, executor, tick, workers, chunksize=1)
            for r in batch]
    names = [r.name for r in ranges]
    results = [summarize(c, [r for r in runs if r["controller"] == c], names, comfort)
               for c in controllers]
    meta = {"plant": spec.name, "plant_file": spec.path, "plant_file_sha256": spec.file_hash,
            "manoeuvre": manoeuvre if isinstance(manoeuvre, str) else get_manoeuvre(manoeuvre).name,
            "controllers": list(controllers), "parameters": [r.to_dict() for r in ranges],
            "skipped_parameters": skipped, "design": design,
            "seed": seed if design == "lhs" else None, "samples": len(points),
            "comfort": comfort, "sensitivity_method": SENSITIVITY_METHOD,
            "executor": executor.partition(":")[0], "versions": package_versions()}
    return RobustnessResult(results, runs, meta)


def _spec(plant):
    from throttlectl.plant.spec import PlantSpec
    from throttlectl.studies.pipeline import plant_spec

    return plant if isinstance(plant, PlantSpec) else plant_spec(plant)


# ---- statistics -----------------------------------------------------------------------------
def score_statistics(values: Sequence[float], key: str) -> dict[str, float | None]:
    """``{"median", "p95", "worst"}`` of one score over runs (finite values only; None if no run
    has one). For a key in :data:`HIGHER_IS_BETTER` the bad tail is low: ``p95`` is the 5th
    percentile and ``worst`` the minimum."""
    v = np.asarray([x for x in values if _is_number(x) and math.isfinite(x)], dtype=float)
    if v.size == 0:
        return {"median": None, "p95": None, "worst": None}
    cost = key not in HIGHER_IS_BETTER
    return {"median": float(np.median(v)),
            "p95": float(np.percentile(v, 95 if cost else 5)),
            "worst": float(v.max() if cost else v.min())}


def sensitivity(runs: Sequence[dict], parameters: Sequence[str], comfort: str) -> list[dict]:
    """Spearman rank correlation of each parameter with the ``comfort`` score over ``runs``,
    ranked by ``|rho|`` (a parameter held constant, or fewer than 3 runs with a finite score,
    gives ``None`` and ranks last).

    Returns
    -------
    list of dict
        ``{"parameter", "spearman_rho", "p_value", "runs"}``, most influential first.
    """
    from scipy.stats import spearmanr

    y = np.array([_or_nan(r["scores"].get(comfort)) for r in runs], dtype=float)
    out = []
    for name in parameters:
        x = np.array([r["parameters"][name] for r in runs], dtype=float)
        ok = np.isfinite(x) & np.isfinite(y)
        rho = p = None
        if ok.sum() >= 3 and np.ptp(x[ok]) > 0 and np.ptp(y[ok]) > 0:
            stat = spearmanr(x[ok], y[ok])
            rho, p = float(stat.statistic), float(stat.pvalue)
        out.append({"parameter": name, "spearman_rho": rho, "p_value": p, "runs": int(ok.sum())})
    return sorted(out, key=lambda e: -abs(e["spearman_rho"]) if e["spearman_rho"] is not None
                  else math.inf)


def summarize(controller: str, runs: Sequence[dict], parameters: Sequence[str],
              comfort: str) -> dict:
    """One strategy's entry: ``{"controller", "scores": {key: {"median", "p95", "worst"}},
    "unhealthy_fraction", "sensitivity"}`` over its runs (module docstring)."""
    keys = list(dict.fromkeys(k for r in runs for k, v in r["scores"].items()
                              if _is_number(v) and not k.endswith("_hz")))
    return {"controller": controller,
            "scores": {k: score_statistics([r["scores"].get(k) for r in runs], k) for k in keys},
            "unhealthy_fraction": (sum(not r["healthy"] for r in runs) / len(runs)
                                   if runs else None),
            "sensitivity": sensitivity(runs, parameters, comfort)}


def _is_number(value) -> bool:
    return isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool)


def _or_nan(value) -> float:
    return float(value) if _is_number(value) else math.nan


# ---- result ---------------------------------------------------------------------------------
@dataclass
class RobustnessResult:
    """A robustness study: per-strategy summaries, every run, and the study's provenance.

    Attributes
    ----------
    results : list of dict
        One per strategy, in the order given (:func:`summarize`).
    runs : list of dict
        Every run: ``sample``, ``controller``, ``parameters``, ``scores``, ``healthy``,
        ``health``.
    metadata : dict
        Plant, its file SHA-256, the parameters and their ranges, skipped parameters, sampling
        design and seed, manoeuvre, comfort score, package versions.
    """

    results: list[dict]
    runs: list[dict] = field(default_factory=list)
    metadata: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        """``{"results": [...], <metadata>}`` with nan as null."""
        return {"results": _clean(self.results), **_clean(self.metadata)}

    def rows(self) -> list[dict]:
        """One flat row per run: sample, controller, the parameters, healthy, health, scores."""
        return [{"sample": r["sample"], "controller": r["controller"], **r["parameters"],
                 "healthy": r["healthy"], "health": r["health"], **r["scores"]}
                for r in self.runs]

    def to_csv(self) -> str:
        from throttlectl.io.tables import rows_to_csv

        return rows_to_csv(self.rows())

    def save(self, out_dir: str | Path) -> Path:
        """``robustness.json`` (summary, provenance and every run), ``robustness.csv`` (every
        run) and ``robustness.png``, atomically."""
        from throttlectl.io.atomic import atomic_directory
        from throttlectl.reporting.robustness_plots import plot_robustness

        with atomic_directory(out_dir) as tmp:
            full = {**self.to_json(), "runs": [json_numbers({**r, "parameters": r["parameters"],
                                                             "scores": json_numbers(r["scores"])})
                                               for r in self.runs]}
            (tmp / "robustness.json").write_text(json.dumps(full, indent=2, allow_nan=False)
                                                 + "\n")
            (tmp / "robustness.csv").write_text(self.to_csv())
            plot_robustness(self, tmp / "robustness.png")
        return Path(out_dir)


def _clean(obj):
    if isinstance(obj, Mapping):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, (np.floating, np.integer)):
        obj = obj.item()
    return json_number(obj)
