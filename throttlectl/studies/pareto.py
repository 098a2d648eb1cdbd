"""Pareto fronts of comfort versus response time, one per filter family.

Each family (:mod:`throttlectl.studies.families`) is scanned over its parameter interval, every
design run as a case through :func:`throttlectl.studies.pipeline.run_case`; the non-dominated
designs (both coordinates minimised) form the family's front, and those of all families the
overall front.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from throttlectl.errors import SimulationError
from throttlectl.io.provenance import json_number
from throttlectl.studies.families import (DEFAULT_COMFORT, FAMILIES, RESPONSE_KEY, DesignEvaluator,
                                          check_bounds, check_comfort, check_options, get_family)


@dataclass
class FamilyFront:
    """Scan of one family: every point ``(response_time_s, comfort, parameter)`` and the
    non-dominated subset (both coordinates minimised; non-finite points excluded)."""

    family: str
    parameter: str
    points: list[tuple[float, float, float]]
    front: list[tuple[float, float, float]]
    controllers: list[dict] = field(default_factory=list)

    def to_json(self) -> dict:
        def row(p):
            return {"response_time_s": json_number(p[0]), "comfort": json_number(p[1]),
                    self.parameter: p[2]}

        return {"family": self.family, "parameter": self.parameter,
                "points": [row(p) for p in self.points], "front": [row(p) for p in self.front]}


@dataclass
class ParetoResult:
    """Per-family Pareto fronts of comfort versus response time, plus the overall front."""

    comfort_key: str
    families: dict[str, FamilyFront]
    metadata: dict = field(default_factory=dict)

    @property
    def overall(self) -> list[tuple[str, float, float, float]]:
        """Non-dominated points over all families: ``(family, response_time_s, comfort, value)``."""
        allpts = [(f, *p) for f, ff in self.families.items() for p in ff.points]
        keep = non_dominated([(p[1], p[2]) for p in allpts])
        return sorted((allpts[k] for k in keep), key=lambda p: (p[1], p[2]))

    def to_json(self) -> dict:
        return {"comfort_key": self.comfort_key,
                "families": {k: v.to_json() for k, v in self.families.items()},
                "overall_front": [{"family": f, "response_time_s": rt, "comfort": c,
                                   "parameter": FAMILIES[f].parameter, "value": x}
                                  for f, rt, c, x in self.overall],
                "metadata": self.metadata}

    def table(self) -> str:
        lines = [f"Pareto fronts: {self.comfort_key} vs {RESPONSE_KEY} "
                 f"(* = on the overall front)"]
        overall = {(f, x) for f, _, _, x in self.overall}
        for name, ff in self.families.items():
            lines.append(f"{name} ({ff.parameter}): {len(ff.front)} of {len(ff.points)} "
                         "points non-dominated")
            for rt, c, x in ff.front:
                star = "*" if (name, x) in overall else " "
                lines.append(f"  {star} {ff.parameter} = {x:<9.4g} t_resp = {rt:7.4f} s   "
                             f"{self.comfort_key} = {c:.4g}")
        return "\n".join(lines)

    def plot(self, path: str | Path) -> Path:
        """Every design and the per-family fronts, comfort against response time."""
        from throttlectl.reporting.plots import plot_tradeoff

        points = {n: [(rt, c) for rt, c, _ in ff.points if math.isfinite(rt) and math.isfinite(c)]
                  for n, ff in self.families.items()}
        fronts = {n: [(rt, c) for rt, c, _ in ff.front] for n, ff in self.families.items()}
        return plot_tradeoff(points, path, self.comfort_key, fronts=fronts)

    def save(self, out_dir: str | Path) -> Path:
        """``pareto.json``, ``pareto.csv`` (every point) and ``pareto.png``, atomically."""
        from throttlectl.io.atomic import atomic_directory

        with atomic_directory(out_dir) as tmp:
            (tmp / "pareto.json").write_text(json.dumps(self.to_json(), indent=2,
                                                        allow_nan=False) + "\n")
            buf = io.StringIO()
            w = csv.writer(buf, lineterminator="\n")
            w.writerow(["family", "parameter", "value", RESPONSE_KEY, self.comfort_key,
                        "non_dominated"])
            for name, ff in self.families.items():
                front = set(ff.front)
                for p in ff.points:
                    w.writerow([name, ff.parameter, f"{p[2]:.10g}", f"{p[0]:.10g}",
                                f"{p[1]:.10g}", int(p in front)])
            (tmp / "pareto.csv").write_text(buf.getvalue())
            self.plot(tmp / "pareto.png")
        return Path(out_dir)


def non_dominated(points: Sequence[tuple[float, float]]) -> list[int]:
    """Indices of the points no other point dominates (both coordinates minimised).

    ``q`` dominates ``p`` if it is no worse in both and better in one. Points with a non-finite
    coordinate are never kept; of exact duplicates the first is kept.
    """
    idx = [k for k, p in enumerate(points) if math.isfinite(p[0]) and math.isfinite(p[1])]
    idx.sort(key=lambda k: (points[k][0], points[k][1], k))
    keep, best = [], math.inf
    for k in idx:
        if points[k][1] < best:
            keep.append(k)
            best = points[k][1]
    return sorted(keep)


def pareto_front(plant, families: Iterable[str], comfort: str = DEFAULT_COMFORT, *,
                 points: int = 15, manoeuvre="ex31_1", settings=None,
                 bounds: Mapping[str, tuple[float, float]] | None = None,
                 options: Mapping[str, Mapping[str, Any]] | None = None,
                 gear: int | None = None, engine_speed_rpm: float | None = None,
                 linear: bool = False) -> ParetoResult:
    """Scan each family over its bounds (``points`` designs; default: derived from the plant's
    design mode, :meth:`~throttlectl.studies.families.Family.bounds`) and keep the
    non-dominated ones.

    ``plant``, ``gear``, ``engine_speed_rpm`` and ``linear`` as in
    :class:`~throttlectl.studies.case.Case`; ``bounds`` and ``options`` are per family
    (``{"butterworth": {"order": 4}}``).
    """
    families = list(families)
    comfort = check_comfort(comfort)
    if not families:
        raise SimulationError("no filter families given for the Pareto front")
    if len(set(families)) != len(families):
        raise SimulationError(f"a family is listed twice: {', '.join(families)}")
    if isinstance(points, bool) or not isinstance(points, int) or points < 2:
        raise SimulationError(f"points must be an integer >= 2, got {points!r}")
    fams = [get_family(f) for f in families]
    bounds, options = dict(bounds or {}), dict(options or {})
    for key in (*bounds, *options):
        if key not in families:
            raise SimulationError(f"bounds/options given for {key!r}, which is not among the "
                                  f"families ({', '.join(families)})")
    checked = []
    for f in fams:
        opts = check_options(f, options.get(f.name))
        ev = DesignEvaluator(plant, f, manoeuvre, settings, comfort, opts, gear=gear,
                             engine_speed_rpm=engine_speed_rpm, linear=linear)
        # Each family's interval follows the design mode (given bounds are checked against it),
        # all before the first run.
        checked.append((f, check_bounds(f, bounds.get(f.name), ev.first_mode, opts), ev))
    out: dict[str, FamilyFront] = {}
    meta: dict = {}
    for fam, lo_hi, ev in checked:
        pts = [ev(x, "scan") for x in ev.grid(lo_hi, points)]
        triples = [(p.response_time_s, p.comfort, p.parameter) for p in pts]
        keep = non_dominated([(t[0], t[1]) for t in triples])
        out[fam.name] = FamilyFront(fam.name, fam.parameter, triples,
                                    [triples[k] for k in keep],
                                    [ev.table(p.parameter) for p in pts])
        meta = meta or ev.metadata()
    return ParetoResult(comfort, out, meta)
