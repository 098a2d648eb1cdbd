"""Tuning a by-wire filter's parameter on a simulated manoeuvre.

One parameter is tuned per filter family (the others come from the plant's first mode; the
families and their default intervals are in :mod:`throttlectl.studies.families`). Any interval
can be given with ``bounds=``. Pareto fronts over the same families are in
:mod:`throttlectl.studies.pareto`.

:func:`tune` solves either

* ``min comfort  s.t. response_time_s <= max_response_time_s``, or
* ``min response_time_s  s.t. comfort <= max_comfort``,

with ``comfort`` a score key (``p2p_seat_accel_mps2`` or ``iso_wd_rms_mps2``, lower is better).

Method: a coarse scan over the bounds (``scan`` points, log-spaced for a cutoff or a width), then
a local refinement around the best feasible scan point. The scan is needed because the scores are
not convex in the parameter (``p2p_seat_accel_mps2`` of a Butterworth low-pass is 0.018, 0.016,
0.047, 0.10, 0.021 m/s^2 at 0.5, 0.7, 1, 1.5, 2 Hz on Example 31.1: the first-oscillation peak
picking jumps), so a local optimiser alone stalls in the first dip it meets. Around the best scan
point, a neighbour that violates the constraint means the constraint is active there: the boundary
is found by a root find (:func:`scipy.optimize.brentq`) of ``constraint - limit`` - for the
monotone trade-offs (low-pass cutoff, notch width) the optimum *is* that boundary, which a bounded
minimiser only approaches to its tolerance. The objective is then minimised over the remaining
feasible bracket with :func:`scipy.optimize.minimize_scalar` (bounded Brent), for interior optima
such as a shaper's frequency scale near 1. The answer is the best *evaluated* feasible point
(ties on the objective broken by the constraint value), so a non-monotone constraint inside the
bracket cannot return an infeasible design. If no scan point is feasible, the constraint's own
minimum is refined first; if it still exceeds the limit, :class:`SimulationError` states the best
achievable value and where.

The response time can jump: a low-pass's seat acceleration first crosses 90 % of its steady level
on the first overshoot while the cutoff is high enough, later on the slow rise below it (on
Example 31.1 ``response_time_s`` falls from 0.27 to 0.14 s between 1.2 and 1.4 Hz). The root
find then converges on the jump, which is the optimum of that problem. Only the neighbourhood of
the best scan point is refined: a dip narrower than the scan spacing elsewhere can be missed, so
the result is optimal to the scan's resolution (raise ``scan`` to look closer).

Non-finite scores (a response that never reaches 90 %) count as infinitely bad.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from throttlectl.errors import SimulationError
from throttlectl.io.provenance import json_number
from throttlectl.studies.families import (COMFORT_KEYS, DEFAULT_COMFORT, FAMILIES, RESPONSE_KEY,
                                          DesignEvaluator, Family, TuningPoint, bad,
                                          check_bounds, check_comfort, check_options, get_family)

__all__ = ["COMFORT_KEYS", "DEFAULT_COMFORT", "DEFAULT_SCAN", "DEFAULT_XTOL", "FAMILIES",
           "Family", "TuningPoint", "TuningResult", "controller_toml", "get_family", "tune"]

DEFAULT_SCAN = 17
DEFAULT_XTOL = 1e-3
"""Refinement tolerance in the scan coordinate: relative (0.1 %) for log-scanned parameters,
absolute for the frequency scale."""


@dataclass
class TuningResult:
    """The outcome of :func:`tune`.

    Attributes
    ----------
    family, parameter : str
        Family and the name of its tuned parameter.
    value : float
        Tuned value of the parameter.
    controller : dict
        The tuned controller definition (every parameter a number), ready for
        :func:`~throttlectl.strategies.controller_file.load_controller_dict` or a TOML file.
    scores : dict
        Every score of the tuned design's run.
    comfort_key : str
    objective, constraint : str
        Score keys minimised and limited.
    limit : float
    bounds : (float, float)
    points : list of TuningPoint
        Every design evaluated, in order.
    method : str
    metadata : dict
    """

    family: str
    parameter: str
    value: float
    controller: dict
    scores: dict
    comfort_key: str
    objective: str
    constraint: str
    limit: float
    bounds: tuple[float, float]
    points: list[TuningPoint]
    method: str
    metadata: dict = field(default_factory=dict)

    @property
    def comfort(self) -> float:
        return self.scores[self.comfort_key]

    @property
    def response_time_s(self) -> float:
        return self.scores[RESPONSE_KEY]

    def to_json(self) -> dict:
        return {
            "family": self.family, "parameter": self.parameter, "value": self.value,
            "controller": self.controller, "comfort_key": self.comfort_key,
            "objective": self.objective, "constraint": self.constraint, "limit": self.limit,
            "bounds": list(self.bounds), "scores": {k: json_number(v) for k, v in self.scores.items()},
            "method": self.method, "evaluations": len(self.points),
            "points": [p.to_dict() for p in self.points], "metadata": self.metadata,
        }

    def summary(self) -> str:
        unit = "" if self.parameter == "frequency_scale" else f" {FAMILIES[self.family].unit}"
        return (f"{self.family}: {self.parameter} = {self.value:.5g}{unit}  ->  "
                f"{self.comfort_key} = {self.comfort:.4g}, {RESPONSE_KEY} = "
                f"{self.response_time_s:.4g} s  (min {self.objective} s.t. {self.constraint} <= "
                f"{self.limit:g}; {len(self.points)} runs)")

    def save(self, out_dir: str | Path) -> Path:
        """``tuning.json``, ``points.csv``, ``controller.toml`` and ``tuning.png``, atomically."""
        from throttlectl.io.atomic import atomic_directory
        from throttlectl.reporting.plots import plot_tuning

        with atomic_directory(out_dir) as tmp:
            (tmp / "tuning.json").write_text(json.dumps(self.to_json(), indent=2,
                                                        allow_nan=False) + "\n")
            (tmp / "points.csv").write_text(_points_csv(self.points, self.parameter,
                                                        self.comfort_key))
            (tmp / "controller.toml").write_text(controller_toml(
                self.controller, f"tuned {self.family}: {self.summary()}"))
            plot_tuning(self, FAMILIES[self.family], tmp / "tuning.png")
        return Path(out_dir)


def tune(plant, family: str, comfort: str = DEFAULT_COMFORT, *,
         max_response_time_s: float | None = None, max_comfort: float | None = None,
         manoeuvre="ex31_1", settings=None, bounds: tuple[float, float] | None = None,
         options: Mapping[str, Any] | None = None, scan: int = DEFAULT_SCAN,
         xtol: float = DEFAULT_XTOL, gear: int | None = None,
         engine_speed_rpm: float | None = None, linear: bool = False) -> TuningResult:
    """Tune ``family``'s parameter on ``plant`` for a manoeuvre.

    Give exactly one of ``max_response_time_s`` (minimise ``comfort`` under a response-time
    limit) or ``max_comfort`` (minimise the response time under a comfort limit).

    Parameters
    ----------
    plant : str, Path, PlantSpec, Plant or simulation plant
        Simulated plant (see :attr:`throttlectl.studies.case.Case.plant`); designs use its
        linear plant.
    family : str
        See :data:`FAMILIES`.
    comfort : str
        Comfort score key (:data:`COMFORT_KEYS`).
    manoeuvre : str or Manoeuvre
    settings : SimulationSettings, optional
    bounds : (low, high), optional
        Search interval of the tuned parameter (default: the family's on this plant's design
        mode, :meth:`~throttlectl.studies.families.Family.bounds`; given bounds are checked
        against the mode).
    options : dict, optional
        Fixed options of the family (``order`` for ``butterworth``, ``vtol`` for ``ei``) and
        ``sample_time_s``.
    scan : int
        Points of the coarse scan (>= 3).
    xtol : float
        Refinement tolerance in the scan coordinate (relative for log-scanned parameters).
    gear, engine_speed_rpm, linear
        Operating point and plant model (see :class:`~throttlectl.studies.case.Case`).

    Raises
    ------
    SimulationError
        Unknown family or score, bad bounds/limits, or an infeasible limit (the message gives
        the best achievable value).
    """
    fam = get_family(family)
    comfort = check_comfort(comfort)
    options = check_options(fam, options)
    if (max_response_time_s is None) == (max_comfort is None):
        raise SimulationError("give exactly one of max_response_time_s and max_comfort")
    limit = max_response_time_s if max_comfort is None else max_comfort
    name = "max_response_time_s" if max_comfort is None else "max_comfort"
    if isinstance(limit, bool) or not isinstance(limit, (int, float)) or not math.isfinite(limit) \
            or limit < 0:
        raise SimulationError(f"{name} must be a finite number >= 0, got {limit!r}")
    if isinstance(scan, bool) or not isinstance(scan, int) or scan < 3:
        raise SimulationError(f"scan must be an integer >= 3, got {scan!r}")
    if not (isinstance(xtol, (int, float)) and xtol > 0):
        raise SimulationError(f"xtol must be > 0, got {xtol!r}")

    ev = DesignEvaluator(plant, fam, manoeuvre, settings, comfort, options, gear=gear,
                         engine_speed_rpm=engine_speed_rpm, linear=linear)
    # The default interval follows the design mode; given bounds are checked against it.
    lo_hi = check_bounds(fam, bounds, ev.first_mode, options)
    if max_comfort is None:
        objective, constraint = comfort, RESPONSE_KEY
    else:
        objective, constraint = RESPONSE_KEY, comfort

    def obj(p: TuningPoint) -> float:
        return bad(p.scores[objective])

    def con(p: TuningPoint) -> float:
        return bad(p.scores[constraint])

    best = _constrained_minimum(ev, lo_hi, scan, xtol, obj, con, float(limit), constraint, fam)
    return TuningResult(
        family=fam.name, parameter=fam.parameter, value=best.parameter,
        controller=ev.table(best.parameter), scores=dict(best.scores), comfort_key=comfort,
        objective=objective, constraint=constraint, limit=float(limit), bounds=lo_hi,
        points=list(ev.points),
        method=(f"scan of {scan} points ({'log' if fam.log else 'linear'}), then brentq on the "
                f"active {constraint} limit and bounded Brent (minimize_scalar) on {objective} "
                f"around the best feasible point, xtol {xtol:g}"),
        metadata=ev.metadata())


def _constrained_minimum(ev: DesignEvaluator, bounds, n_scan: int, xtol: float, obj, con,
                         limit: float, constraint: str, fam: Family) -> TuningPoint:
    from scipy.optimize import brentq, minimize_scalar

    us = [ev.to_u(x) for x in ev.grid(bounds, n_scan)]
    scan = [ev(ev.to_x(u), "scan") for u in us]

    def feasible(p):
        return con(p) <= limit

    def rank(p):
        return (obj(p), con(p))

    ok = [i for i, p in enumerate(scan) if feasible(p)]
    if not ok:
        # Refine the constraint's own minimum before declaring the limit infeasible.
        i = min(range(len(scan)), key=lambda k: con(scan[k]))
        a, b = us[max(i - 1, 0)], us[min(i + 1, len(us) - 1)]
        minimize_scalar(lambda u: con(ev(ev.to_x(u), "constraint-min")), bounds=(a, b),
                        method="bounded", options={"xatol": xtol})
        best_con = min(ev.points, key=con)
        if not feasible(best_con):
            value = con(best_con)
            shown = "never reached" if math.isinf(value) else f"{value:.4g}"
            raise SimulationError(
                f"{fam.name}: no {fam.parameter} in [{bounds[0]:g}, {bounds[1]:g}] gives "
                f"{constraint} <= {limit:g}; the best achievable is {shown} at "
                f"{fam.parameter} = {best_con.parameter:.4g}")
        ok = [i]  # refine around the scan point nearest the feasible one found
        start = best_con
    else:
        i = min(ok, key=lambda k: rank(scan[k]))
        start = scan[i]

    # Feasible bracket around the best point: up to each neighbour, or to the constraint's
    # boundary (root of con - limit) where the neighbour is infeasible.
    u0 = ev.to_u(start.parameter)
    ends = []
    for j in (i - 1, i + 1):
        if not 0 <= j < len(us):
            ends.append(u0)
            continue
        nb = scan[j]
        if feasible(nb):
            ends.append(us[j])
        elif con(start) >= limit:
            ends.append(u0)
        else:
            def h(u):
                c = con(ev(ev.to_x(u), "boundary"))
                return (c if math.isfinite(c) else 1e300) - limit

            ends.append(brentq(h, u0, us[j], xtol=xtol, rtol=4 * np.finfo(float).eps))
    a, b = min(ends), max(ends)
    if b - a > xtol:
        minimize_scalar(lambda u: obj(ev(ev.to_x(u), "refine")), bounds=(a, b), method="bounded",
                        options={"xatol": xtol})
    candidates = [p for p in ev.points if feasible(p)]
    return min(candidates, key=rank)


def _points_csv(points: Sequence[TuningPoint], parameter: str, comfort: str) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["order", "stage", parameter, comfort, RESPONSE_KEY])
    for k, p in enumerate(points):
        w.writerow([k, p.stage, f"{p.parameter:.10g}", f"{p.comfort:.10g}",
                    f"{p.response_time_s:.10g}"])
    return buf.getvalue()


def controller_toml(table: Mapping[str, Any], description: str = "") -> str:
    """A controller definition (flat parameters) as TOML text for ``controllers/*.toml``."""
    def value(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, int):
            return str(v)
        if isinstance(v, float):
            return repr(v)
        return json.dumps(str(v))

    lines = [f"type = {value(table['type'])}"]
    if description:
        lines.append(f"description = {value(description)}")
    if "sample_time_s" in table:
        lines.append(f"sample_time_s = {value(table['sample_time_s'])}")
    lines += ["", "[parameters]"]
    lines += [f"{k} = {value(v)}" for k, v in table.get("parameters", {}).items()]
    return "\n".join(lines) + "\n"
