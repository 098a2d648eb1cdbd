"""A study's unit of work: a :class:`Case` (what to run) and its :class:`CaseResult`.

A case names a plant at an operating point, a strategy, a manoeuvre and the simulation
settings; :func:`throttlectl.studies.pipeline.run_case` is the one function that runs it.
Every study (``simulate``, ``compare``, ``sweep``, ``report``, ``tune``, ``pareto``,
``schedule``) is a set of cases.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from throttlectl.evaluation.health import RunHealth
from throttlectl.evaluation.result import SimulationResult, timeseries_csv
from throttlectl.evaluation.scores import Scores
from throttlectl.io.atomic import atomic_directory
from throttlectl.io.provenance import json_numbers


@dataclass(frozen=True)
class Case:
    """One run to make.

    Attributes
    ----------
    plant : str, Path, PlantSpec, Plant or simulation plant
        A plant file or bundled plant name (``"genta_ex31_1"``), a parsed
        :class:`~throttlectl.plant.spec.PlantSpec`, or an already built plant (a
        :class:`~throttlectl.plant.driveline.Plant`, or the nonlinear truth plant), used as it is.
    gear : int, optional
        Gear engaged; default the file's operating point. Only with a file or a spec.
    engine_speed_rpm : float, optional
        Operating engine speed [rpm]; default the file's. Only with a file or a spec.
    strategy : str, Path, dict, strategy object or None
        A controller file or bundled name (``"notch_auto"``), a parsed controller definition
        (same schema as the file, e.g. from a tuner), or an already built strategy (``reset``,
        ``step``, ``sample_time_s``), used as it is. None: ``"none"`` (the pass-through).
    manoeuvre : str or Manoeuvre
        See :mod:`throttlectl.sim.manoeuvres`.
    settings : SimulationSettings, optional
        Passed to :func:`throttlectl.sim.loop.simulate` as given (its ``seat`` and ``score`` also
        steer the scoring step); default ``SimulationSettings()``.
    linear : bool
        Simulate the linear plant even when the plant file has a ``[nonlinear]`` table (the
        nonlinear truth plant otherwise).
    seed : int, optional
        Sensor-noise seed; overrides ``settings.sensors.seed``.
    design_plant : same kinds as ``plant``, optional
        The plant strategies are designed on, for a deliberate mismatch (design on the nominal
        plant, simulate a perturbed one); default the linear plant of ``plant`` itself. A file or
        spec is built at the case's gear and engine speed.
    label : str, optional
        The strategy's name in tables and the source named in the errors of a definition given
        as a dict; default the file or bundled name, else the strategy's own name.
    """

    plant: Any
    gear: int | None = None
    engine_speed_rpm: float | None = None
    strategy: Any = "none"
    manoeuvre: Any = "ex31_1"
    settings: Any = None
    linear: bool = False
    seed: int | None = None
    design_plant: Any = None
    label: str | None = None


@dataclass(eq=False)
class CaseResult:
    """A case that ran: the record of the run, its scores and the strategy's diagnostics.

    Attributes
    ----------
    case : Case
    result : SimulationResult
        The passive record (signals, events, metadata).
    scores : Scores
        Comfort scores (a mapping ``key -> value``, keys
        :data:`~throttlectl.evaluation.scores.SCORE_KEYS`) and the seat accelerations.
    diagnostics : dict
        The strategy's report on its run (solver failures, fallbacks, solve times, saturated
        steps); empty for a strategy without one. Never among the scores.
    design : dict
        What the strategy was designed on: plant name and file SHA-256, gear, engine speed
        [rpm], first-mode damped frequency [Hz] and damping ratio (None without a mode).
    strategy : object
        The strategy that ran (its state is the run's final state).
    health : RunHealth or None
        Whether the run is fit to be ranked (:mod:`throttlectl.evaluation.health`: finite,
        every pedal event happened, the demand delivered, the torque at the braking torque with
        the pedal released, no sustained oscillation), computed by the pipeline from the run's
        signals, the manoeuvre's labelled events and the engine's torque range.
    """

    case: Case
    result: SimulationResult
    scores: Scores
    diagnostics: dict = field(default_factory=dict)
    design: dict = field(default_factory=dict)
    strategy: Any = field(default=None, repr=False)
    health: RunHealth | None = None

    @property
    def healthy(self) -> bool:
        """True unless a health check failed (a run without health checks counts as healthy)."""
        return self.health is None or self.health.healthy

    @property
    def torque_path_mismatch(self) -> bool:
        """Designed on one torque path, simulated on another (see the result's metadata)."""
        return bool(self.result.metadata.get("torque_path_mismatch", False))

    @property
    def name(self) -> str:
        """The strategy's name in tables (:func:`strategy_label`, else the run's strategy name)."""
        return (strategy_label(self.case.strategy, self.case.label)
                or self.result.metadata.get("strategy", ""))

    @property
    def t_s(self) -> np.ndarray:
        return self.result.t_s

    @property
    def signals(self) -> dict[str, np.ndarray]:
        """The run's signals followed by the seat accelerations of the scoring step."""
        return {**self.result.signals, **self.scores.seat_signals}

    @property
    def events(self) -> dict[str, float]:
        return self.result.events

    @property
    def metadata(self) -> dict:
        """The run's metadata plus ``design`` (see :attr:`design`)."""
        return {**self.result.metadata, "design": self.design}

    @property
    def states(self) -> np.ndarray | None:
        return self.result.states

    # ---- output -------------------------------------------------------------------------
    def to_csv(self) -> str:
        """Every signal (seat accelerations included) as CSV text, ``t_s`` first."""
        return timeseries_csv(self.t_s, self.signals)

    def to_json(self) -> dict:
        """``scores``, ``scores_below_resolution`` (the p2p keys whose value is the resolution
        bound, i.e. "< 0.001": :attr:`Scores.below_resolution`), ``health`` (``{"healthy",
        "problems", "checks"}``), ``responses`` (each event's demanded acceleration and response),
        ``diagnostics``, ``events`` and ``metadata`` (nan -> null)."""
        return {"scores": json_numbers(self.scores),
                "scores_below_resolution": list(self.scores.below_resolution),
                "health": self.health.to_dict() if self.health is not None else None,
                "responses": {k: r.to_dict() for k, r in self.scores.responses.items()},
                "diagnostics": json_numbers(self.diagnostics),
                "events": json_numbers(self.events), "metadata": self.metadata}

    def save(self, out_dir: str | Path, plots: bool = True) -> Path:
        """``timeseries.csv``, ``scores.json`` (:meth:`to_json`), ``simulation.png``, atomically."""
        from throttlectl.reporting.plots import plot_result

        with atomic_directory(out_dir) as tmp:
            (tmp / "timeseries.csv").write_text(self.to_csv())
            (tmp / "scores.json").write_text(json.dumps(self.to_json(), indent=2,
                                                        allow_nan=False) + "\n")
            if plots:
                plot_result(self, tmp / "simulation.png")
        return Path(out_dir)


def strategy_label(strategy: Any, label: str | None = None) -> str | None:
    """The name a case's strategy goes by: ``label``, else a file or bundled name as given."""
    if label is not None:
        return label
    if strategy is None:
        return "none"
    if isinstance(strategy, (str, Path)):
        return str(strategy)
    if isinstance(strategy, Mapping):
        return None
    return getattr(strategy, "name", None)
