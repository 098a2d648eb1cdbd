"""A filter designed at one operating point against the scheduled one, at every point.

:func:`fixed_vs_scheduled` simulates every (gear, rpm) of a schedule with the filter designed at
a nominal point (fixed), with the scheduled one, and unfiltered, each as a
:class:`~throttlectl.studies.case.Case` run through :func:`throttlectl.studies.pipeline.run_case`
on the linear plant, and reports the comfort the fixed filter loses.

Every plant is built at ``(gear, n)``, so a simulation starts at ``n`` rpm. The default manoeuvre
is ``tip_in_tip_out`` with ``hold_s = 1.0`` (a timed tip-in): Example 31.1's tip-in ends at
2000 rpm and is meaningless from a higher start speed.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from throttlectl.errors import SimulationError
from throttlectl.evaluation.scores import format_score
from throttlectl.io.provenance import json_number, json_numbers
from throttlectl.studies import pipeline
from throttlectl.studies.case import Case
from throttlectl.studies.families import DEFAULT_COMFORT
from throttlectl.studies.modemap import check_gears, check_rpms, mode_point
from throttlectl.studies.scheduling import Schedule, design_table, save_schedule, schedule

DEFAULT_NOMINAL = (2, 1500.0)
REPORT_KEYS = ("residual_wd_rms_mps2", "p2p_seat_accel_mps2", "iso_wd_rms_mps2", "response_time_s")


def default_manoeuvre():
    """``tip_in_tip_out`` with a 1 s hold: a timed tip-in valid from any start speed."""
    from throttlectl.sim.manoeuvres import get_manoeuvre

    return get_manoeuvre("tip_in_tip_out", hold_s=1.0)


@dataclass(frozen=True)
class PointResult:
    """One (gear, rpm): scores of the unfiltered, fixed and scheduled runs.

    ``ratio`` = fixed / scheduled comfort (the factor the fixed filter loses; 1.0 if both are 0,
    inf if only the scheduled one is 0); ``excess`` = fixed - scheduled [m/s^2].
    """

    gear: int
    engine_speed_rpm: float
    natural_frequency_hz: float
    damping_ratio: float
    none: Mapping[str, float]
    fixed: Mapping[str, float]
    scheduled: Mapping[str, float]
    comfort_key: str

    @property
    def ratio(self) -> float:
        f, s = self.fixed[self.comfort_key], self.scheduled[self.comfort_key]
        if s == 0.0:
            return 1.0 if f == 0.0 else math.inf
        return f / s

    @property
    def excess(self) -> float:
        return self.fixed[self.comfort_key] - self.scheduled[self.comfort_key]

    def cut(self, run: str) -> float:
        """``1 - run / none`` on the comfort score: the fraction of the unfiltered value removed."""
        base = self.none[self.comfort_key]
        return 1.0 - getattr(self, run)[self.comfort_key] / base if base > 0 else math.nan

    @property
    def lost_cut(self) -> float:
        """Scheduled cut minus fixed cut: the share of the unfiltered comfort score the fixed
        filter fails to remove that the scheduled one removes (0.3 = 30 points)."""
        return self.cut("scheduled") - self.cut("fixed")

    def to_dict(self) -> dict:
        return {"gear": self.gear, "engine_speed_rpm": self.engine_speed_rpm,
                "natural_frequency_hz": self.natural_frequency_hz,
                "damping_ratio": self.damping_ratio,
                "none": json_numbers(self.none), "fixed": json_numbers(self.fixed),
                "scheduled": json_numbers(self.scheduled),
                "ratio_fixed_to_scheduled": json_number(self.ratio),
                "excess_fixed_minus_scheduled": json_number(self.excess),
                "cut_fixed": json_number(self.cut("fixed")),
                "cut_scheduled": json_number(self.cut("scheduled")),
                "lost_cut": json_number(self.lost_cut)}


@dataclass
class FixedVsScheduled:
    """Comfort of a fixed filter (designed at ``nominal``) against the scheduled one."""

    schedule: Schedule
    nominal: tuple[int, float]
    fixed_controller: dict
    comfort_key: str
    manoeuvre: str
    cases: list[PointResult]
    metadata: dict = field(default_factory=dict)

    def case(self, gear: int, rpm: float) -> PointResult:
        for c in self.cases:
            if c.gear == gear and c.engine_speed_rpm == float(rpm):
                return c
        raise KeyError((gear, rpm))

    def per_gear(self) -> dict[int, dict]:
        """Per gear over the engine speeds: the worst fixed/scheduled ratio, the worst excess
        [m/s^2] and the worst and mean lost cut (:attr:`PointResult.lost_cut`)."""
        out = {}
        for g in self.schedule.gears:
            cs = [c for c in self.cases if c.gear == g]
            lost = [c.lost_cut for c in cs if math.isfinite(c.lost_cut)]
            out[g] = {"worst_ratio": max(c.ratio for c in cs),
                      "worst_excess": max(c.excess for c in cs),
                      "worst_lost_cut": max(lost) if lost else math.nan,
                      "mean_lost_cut": sum(lost) / len(lost) if lost else math.nan}
        return out

    def to_json(self) -> dict:
        return {"family": self.schedule.family, "options": dict(self.schedule.options),
                "nominal": {"gear": self.nominal[0], "engine_speed_rpm": self.nominal[1]},
                "fixed_controller": self.fixed_controller, "comfort_key": self.comfort_key,
                "manoeuvre": self.manoeuvre,
                "cases": [c.to_dict() for c in self.cases],
                "per_gear": {str(g): {k: json_number(v) for k, v in d.items()}
                             for g, d in self.per_gear().items()},
                "schedule": self.schedule.to_json(), "metadata": self.metadata}

    def table(self) -> str:
        k = self.comfort_key
        lines = [f"{self.schedule.family}: fixed (designed in gear {self.nominal[0]} at "
                 f"{self.nominal[1]:g} rpm) vs scheduled, {self.manoeuvre}; {k} [m/s²]",
                 f"{'gear':>4} {'rpm':>6} {'f_n [Hz]':>8} {'none':>9} {'fixed':>9} "
                 f"{'scheduled':>9} {'fixed/sch':>9} {'lost cut':>8} {'t_fix [s]':>9} "
                 f"{'t_sch [s]':>9}"]
        for c in self.cases:
            ratio = "inf" if math.isinf(c.ratio) else f"{c.ratio:.3g}"
            lines.append(f"{c.gear:>4} {c.engine_speed_rpm:>6.0f} {c.natural_frequency_hz:>8.3f} "
                         f"{format_score(k, c.none[k]):>9} {format_score(k, c.fixed[k]):>9} "
                         f"{format_score(k, c.scheduled[k]):>9} "
                         f"{ratio:>9} {c.lost_cut:>8.1%} {c.fixed['response_time_s']:>9.4g} "
                         f"{c.scheduled['response_time_s']:>9.4g}")
        return "\n".join(lines)

    def to_csv(self) -> str:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        keys = REPORT_KEYS
        w.writerow(["gear", "engine_speed_rpm", "natural_frequency_hz", "damping_ratio",
                    *(f"{run}_{key}" for run in ("none", "fixed", "scheduled") for key in keys),
                    "ratio_fixed_to_scheduled", "lost_cut"])
        for c in self.cases:
            w.writerow([c.gear, f"{c.engine_speed_rpm:g}", f"{c.natural_frequency_hz:.10g}",
                        f"{c.damping_ratio:.10g}",
                        *(f"{getattr(c, run).get(key, math.nan):.10g}"
                          for run in ("none", "fixed", "scheduled") for key in keys),
                        f"{c.ratio:.10g}", f"{c.lost_cut:.10g}"])
        return buf.getvalue()

    def plot(self, path: str | Path) -> Path:
        """Grouped bars per gear (one panel per engine speed): none, fixed, scheduled."""
        from throttlectl.reporting.plots import plot_fixed_vs_scheduled

        return plot_fixed_vs_scheduled(self, path)

    def save(self, out_dir: str | Path, *, export: bool = False,
             precision: str = "float64") -> Path:
        """``schedule.json``, ``first_mode_map.csv``, ``first_mode_map.png``,
        ``fixed_vs_scheduled.json``/``.csv``/``.png`` (and with ``export`` the DCM maps),
        atomically."""
        return save_schedule(self.schedule, out_dir, self, export=export, precision=precision)


def _check_manoeuvre(manoeuvre, rpm: float):
    """The manoeuvre for a start speed; an error if its tip-in ends on a speed it starts above."""
    from throttlectl.sim.manoeuvres import with_start_rpm

    m = with_start_rpm(manoeuvre, rpm)
    for ph in m.phases:
        if ph.label == "tip_in" and ph.until_engine_rpm is not None \
                and ph.until_engine_rpm <= rpm:
            raise SimulationError(
                f"manoeuvre {m.name!r}: its tip-in lasts until {ph.until_engine_rpm:g} rpm, not "
                f"above the start speed {rpm:g} rpm; use a timed manoeuvre such as "
                "tip_in_tip_out")
    return m


def fixed_vs_scheduled(spec, family: str, gears: Iterable[int] | None = None,
                       rpms: Iterable[float] | None = None,
                       nominal: tuple[int, float] = DEFAULT_NOMINAL, manoeuvre=None,
                       settings=None, comfort: str = DEFAULT_COMFORT,
                       options: Mapping[str, Any] | None = None) -> FixedVsScheduled:
    """Simulate every (gear, rpm) with the filter designed at ``nominal`` and with the scheduled
    one (and unfiltered, for reference).

    Parameters
    ----------
    spec : PlantSpec, path or bundled name
    family : {"notch", "zv", "zvd", "ei"}
    nominal : (gear, rpm)
        Operating point the fixed filter is designed at.
    manoeuvre : str or Manoeuvre, optional
        Default :func:`default_manoeuvre` (timed tip-in/tip-out).
    comfort : str
        Score the ratio is taken on (reported with ``iso_wd_rms_mps2`` and ``response_time_s``).
    """
    from throttlectl.io.provenance import package_versions
    from throttlectl.sim.manoeuvres import get_manoeuvre

    spec = pipeline.plant_spec(spec)
    sched = schedule(spec, family, gears, rpms, options)
    try:
        g0, n0 = nominal
    except (TypeError, ValueError):
        raise SimulationError(f"nominal must be (gear, rpm), got {nominal!r}") from None
    check_gears(spec, [g0])
    (n0,) = check_rpms(spec, [n0])
    nominal_mode = mode_point(pipeline.plant_point(spec, g0, n0, linear=True).design, g0, n0)
    fixed_table = design_table(family, nominal_mode, sched.options)
    man = get_manoeuvre(manoeuvre if manoeuvre is not None else default_manoeuvre())
    mans = {n: _check_manoeuvre(man, n) for n in sched.rpms}

    cases = []
    for (g, n), table in sched.entries.items():
        mode = sched.modes[(g, n)]
        runs = {}
        for run, definition in (("none", {"type": "none"}), ("fixed", fixed_table),
                                ("scheduled", table)):
            case = Case(spec, g, n, definition, mans[n], settings, linear=True,
                        label=f"<{run} {family} gear {g} {n:g} rpm>")
            scores = pipeline.run_case(case).scores
            if comfort not in scores:
                raise SimulationError(f"unknown comfort score {comfort!r} (scores: "
                                      f"{', '.join(scores)})")
            runs[run] = {k: float(scores[k]) for k in dict.fromkeys((comfort, *REPORT_KEYS))}
        cases.append(PointResult(g, n, mode.natural_frequency_hz, mode.damping_ratio,
                                 runs["none"], runs["fixed"], runs["scheduled"], comfort))
    meta = {"plant": spec.name, "plant_file": spec.path, "plant_file_sha256": spec.file_hash,
            "manoeuvre_parameters": dict(man.parameters), "versions": package_versions()}
    return FixedVsScheduled(sched, (g0, n0), fixed_table, comfort, man.name, cases, meta)


__all__ = ["FixedVsScheduled", "PointResult", "default_manoeuvre", "fixed_vs_scheduled"]
