"""Loop margins of several strategies on one plant at one operating point: the record that
``throttlectl margins`` prints and saves.

Each strategy is designed exactly as the simulations design it
(:func:`~throttlectl.studies.pipeline.plant_point` on the linear plant,
:func:`~throttlectl.studies.pipeline.design_strategy`) and analysed on the same plant with its own
torque path (:func:`throttlectl.evaluation.margins.strategy_margins`).
"""

from __future__ import annotations

import math
from dataclasses import asdict

FIELDS = ("gain_margin_db", "phase_crossover_hz", "phase_margin_deg", "gain_crossover_hz",
          "delay_margin_s", "peak_sensitivity", "peak_sensitivity_hz", "spectral_radius")


def loop_analysis(plant, controllers, gear: int | None = None,
                  engine_speed_rpm: float | None = None,
                  designed: dict | None = None) -> tuple[dict, object, list]:
    """Margins of every controller (file or bundled name) designed on ``plant``.

    ``designed`` (optional): ``{controller: strategy}`` already designed on this same plant
    point (the linear plant at ``gear`` and ``engine_speed_rpm``, as
    :func:`~throttlectl.studies.pipeline.design_strategy` designs them), reused instead of
    designing them again (the report analyses the strategies its comparison built).

    Returns
    -------
    record : dict
        JSON-ready (non-finite numbers as None, each explained in the row's ``note``):
        ``plant``, ``plant_file_sha256``, ``gear``, ``engine_speed_rpm``, ``torque_path``,
        ``versions`` and ``results``, one row per controller with ``controller``, ``strategy``,
        ``feedback``, the margins (:class:`~throttlectl.evaluation.margins.LoopMargins`),
        ``closed_loop_stable`` and ``note``.
    point : PlantPoint
        The plant the strategies were designed on and analysed with.
    strategies : list of (name, strategy)
    """
    from throttlectl.evaluation.margins import strategy_margins
    from throttlectl.io.provenance import package_versions
    from throttlectl.studies.pipeline import design_record, design_strategy, plant_point

    point = plant_point(plant, gear, engine_speed_rpm, linear=True)
    designed = designed or {}
    strategies = [(c, designed[c] if c in designed else design_strategy(c, point))
                  for c in controllers]  # fail before analysing
    rows = []
    for name, strategy in strategies:
        m = strategy_margins(strategy, point.design)
        rows.append(_row(name, strategy, m))
    record = design_record(point)
    return {"plant": record["plant"], "plant_file_sha256": record["plant_file_sha256"],
            "gear": record["gear"], "engine_speed_rpm": record["engine_speed_rpm"],
            "torque_path": point.design.torque_path.to_dict(),
            "loop_broken_at": "engine-torque input (the request that drives the plant's torque)",
            "versions": package_versions(), "results": rows}, point, strategies


def _row(name: str, strategy, m) -> dict:
    data = asdict(m)
    notes = [m.note] if m.note else []
    row = {"controller": name, "strategy": getattr(strategy, "name", name),
           "feedback": m.feedback}
    for key in FIELDS:
        row[key] = _finite(data[key], key, notes, m.feedback)
    row["disk_margin"] = {k: _finite(v, f"disk_margin.{k}", notes, m.feedback)
                          for k, v in m.disk_margin.items()}
    row["closed_loop_stable"] = m.closed_loop_stable
    row["note"] = "; ".join(notes)
    return row


def _finite(value, key: str, notes: list, feedback: bool):
    if isinstance(value, float) and not math.isfinite(value):
        if feedback:
            why = {"gain_margin_db": "the phase never crosses -180 deg",
                   "phase_margin_deg": "|L| never crosses 1",
                   "delay_margin_s": "|L| never crosses 1",
                   "phase_crossover_hz": "no phase crossover",
                   "gain_crossover_hz": "no gain crossover"}.get(key.split(".")[-1], "")
            notes.append(f"{key}: {value}" + (f" ({why})" if why else ""))
        return None
    return value
