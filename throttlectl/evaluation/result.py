"""The record of a simulation: time series with units in their names, events, metadata.

A :class:`SimulationResult` is passive: what the run did, nothing computed from it afterwards.
Scoring is a separate step (:func:`throttlectl.evaluation.scores.score`); a study's run of plant,
strategy and manoeuvre, with its scores, is a :class:`throttlectl.studies.case.CaseResult`.
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from throttlectl.io.atomic import atomic_directory
from throttlectl.io.provenance import json_numbers, package_versions

RAD_TO_RPM = 30.0 / math.pi


@dataclass
class SimulationResult:
    """One run: time, every named signal, the pedal events, the strategy's diagnostics and the
    metadata.

    Attributes
    ----------
    t_s : ndarray
        Output grid [s].
    signals : dict of str -> ndarray
        Time series on the output grid, the unit in each name (``engine_speed_rpm``,
        ``wheel_speed_rpm`` and ``vehicle_speed_rpm`` reduced to the engine shaft as in
        Fig. 31.10, ``vehicle_speed_mps``, ``vehicle_accel_mps2``, ``engine_torque_Nm``
        (reaching the plant: ``air_torque_Nm`` + ``fast_torque_Nm``, the air path's torque and
        the fast path's contribution, the spark's negative), ``torque_demand_Nm`` (driver),
        ``torque_command_Nm`` (strategy output, the air request), ``fast_command_Nm`` (the
        fast-path total requested, nan where neutral; only when the strategy used the fast
        path), ``pedal``, ``drag_torque_Nm``, and ``<element>_torque_Nm`` on each element's
        own shaft). The seat accelerations are the scoring step's
        (:attr:`throttlectl.evaluation.scores.Scores.seat_signals`).
    events : dict of str -> float
        Times of the ``tip_in`` and ``tip_out`` pedal events [s].
    metadata : dict
        Plant name and file SHA-256, gear, engine speed, strategy, manoeuvre,
        ``simulated_torque_path`` and ``design_torque_path`` (:meth:`TorquePath.to_dict
        <throttlectl.plant.torque_path.TorquePath.to_dict>`; the design's None for a model-free
        strategy), ``torque_path_mismatch`` (the two differ physically),
        ``ignored_fast_requests`` (fast requests on a torque path without a fast path),
        ``rigid_body_path`` (the settled vehicle acceleration per N m of engine torque and of
        road load, :class:`~throttlectl.evaluation.demand.RigidBodyPath`; None without a
        vehicle): what the scores measure the demanded acceleration with, ``first_mode_hz``
        (damped frequency of the linear plant's first mode, None if it has none: the period
        the p2p score spans), sensor seed, sample
        times, package versions.
    diagnostics : dict
        What the strategy reports about its own run (``diagnostics()``, if it has one): solver
        failures, fallbacks, limit projections, solve times, saturated steps. Not scores.
    states : ndarray
        Plant state on the output grid (one row per sample).
    """

    t_s: np.ndarray
    signals: dict[str, np.ndarray]
    events: dict[str, float]
    metadata: dict = field(default_factory=dict)
    diagnostics: dict = field(default_factory=dict)
    states: np.ndarray | None = field(default=None, repr=False)

    @classmethod
    def from_run(cls, *, sim_plant, plant, strategy, manoeuvre, settings, torque_path, states,
                 torque, air_torque, fast_torque, demand, command, fast_command,
                 ignored_fast_requests, pedal, events, output_step_s, ecu_step_s, substeps):
        n = len(states)
        t = np.arange(n) * output_step_s
        raw = sim_plant.signals(states, torque)

        def per_output(values):
            # ECU-rate values held over each period: sample i shows what acted over the step
            # ending at i; sample 0 the first.
            out = np.empty(n)
            out[0] = values[0]
            out[1:] = np.repeat(values, substeps)
            return out

        sig = {
            "engine_speed_rpm": raw["engine_speed_radps"] * RAD_TO_RPM,
            "wheel_speed_rpm": raw["wheel_speed_radps"] * RAD_TO_RPM,
        }
        if "vehicle_accel_mps2" in raw:
            sig["vehicle_speed_rpm"] = raw[f"{plant.vehicle_node}_speed_radps"] * RAD_TO_RPM
            sig["vehicle_speed_mps"] = raw["vehicle_speed_mps"]
            sig["vehicle_accel_mps2"] = raw["vehicle_accel_mps2"]
        sig["engine_torque_Nm"] = torque
        sig["air_torque_Nm"] = air_torque
        sig["fast_torque_Nm"] = fast_torque
        sig["torque_demand_Nm"] = per_output(demand)
        sig["torque_command_Nm"] = per_output(command)
        if not np.all(np.isnan(fast_command)):
            sig["fast_command_Nm"] = per_output(fast_command)
        sig["pedal"] = per_output(pedal)
        sig["drag_torque_Nm"] = raw["drag_torque_Nm"]
        for el in plant.elements:
            key = f"{el.name}_torque_Nm"
            if key in raw:
                sig[key] = raw[key]

        report = getattr(strategy, "diagnostics", None)
        diagnostics = dict(report()) if callable(report) else {}

        spec = getattr(plant, "spec", None)
        metadata = {
            "plant": getattr(sim_plant, "name", getattr(plant, "name", "")),
            "plant_file": getattr(spec, "path", None),
            "plant_file_sha256": getattr(sim_plant, "file_hash", getattr(spec, "file_hash", "")),
            "plant_model": type(sim_plant).__name__,
            "gear": getattr(plant, "gear", None),
            "engine_speed_rpm": float(states[0][sim_plant.engine_speed_index] * RAD_TO_RPM),
            "strategy": getattr(strategy, "name", type(strategy).__name__),
            "manoeuvre": manoeuvre.name,
            "manoeuvre_parameters": dict(manoeuvre.parameters),
            **torque_path_metadata(strategy, torque_path),
            "rigid_body_path": _rigid_body_record(plant),
            "first_mode_hz": _first_mode_hz(plant),
            "ignored_fast_requests": int(ignored_fast_requests),
            "sensors": asdict(settings.sensors),
            "seed": settings.sensors.seed,
            "road_load": settings.road_load,
            "ecu_step_s": ecu_step_s,
            "output_step_s": output_step_s,
            "versions": package_versions(),
        }
        return cls(t_s=t, signals=sig, events=dict(events), metadata=metadata,
                   diagnostics=diagnostics, states=states)

    # ---- output -------------------------------------------------------------------------
    def to_csv(self) -> str:
        """The time series as CSV text, ``t_s`` first."""
        return timeseries_csv(self.t_s, self.signals)

    def to_json(self) -> dict:
        """Events, diagnostics and metadata as a JSON-ready dict (nan -> null)."""
        return {"events": json_numbers(self.events), "diagnostics": json_numbers(self.diagnostics),
                "metadata": self.metadata}

    def save(self, out_dir: str | Path, plots: bool = True) -> Path:
        """Write ``timeseries.csv``, ``run.json`` and the plots into ``out_dir``, atomically.

        (A scored run, :meth:`throttlectl.studies.case.CaseResult.save`, writes ``scores.json``.)
        """
        out_dir = Path(out_dir)
        with atomic_directory(out_dir) as tmp:
            (tmp / "timeseries.csv").write_text(self.to_csv())
            (tmp / "run.json").write_text(json.dumps(self.to_json(), indent=2,
                                                     allow_nan=False) + "\n")
            if plots:
                from throttlectl.reporting.plots import plot_result

                plot_result(self, tmp / "simulation.png")
        return out_dir


def torque_path_metadata(strategy, simulated) -> dict:
    """``simulated_torque_path``, ``design_torque_path`` (the strategy's ``design_torque_path``
    attribute: a TorquePath, or None for a model-free strategy or one without it) and
    ``torque_path_mismatch`` (both given and physically different)."""
    design = getattr(strategy, "design_torque_path", None)
    mismatch = design is not None and not design.same_as(simulated)
    return {"simulated_torque_path": simulated.to_dict(),
            "design_torque_path": design.to_dict() if design is not None else None,
            "torque_path_mismatch": bool(mismatch)}


def _rigid_body_record(plant) -> dict | None:
    from throttlectl.evaluation.demand import rigid_body_path

    path = rigid_body_path(plant) if hasattr(plant, "control_oriented") else None
    return path.to_dict() if path is not None else None


def _first_mode_hz(plant) -> float | None:
    """Damped frequency [Hz] of the linear plant's first torsional mode (the shuffle the p2p
    score's window spans, :func:`throttlectl.evaluation.shape.first_oscillation_p2p`)."""
    modes = getattr(plant, "modes", None)
    first = modes().first_mode if callable(modes) else None
    return float(first.damped_frequency_hz) if first is not None else None


def timeseries_csv(t_s: np.ndarray, signals: dict[str, np.ndarray]) -> str:
    """Time series as CSV text: a ``t_s`` column, then one column per signal, in order."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["t_s", *signals])
    for row in zip(t_s, *signals.values()):
        writer.writerow([f"{v:.10g}" for v in row])
    return buf.getvalue()
