"""Gain scheduling of mode-based filters over gear and engine speed.

A notch or an input shaper designed at one operating point misses the first mode elsewhere (it
moves with gear and engine speed: :mod:`throttlectl.studies.modemap`); a scheduled filter is
redesigned at each point of a (gear x engine speed) grid.

* :func:`schedule` - the scheduled filter parameters per (gear, rpm), JSON-able with the plant
  file's SHA-256; :meth:`Schedule.controller_at` interpolates them in engine speed;
* :func:`throttlectl.studies.fixed_vs_scheduled.fixed_vs_scheduled` - what a filter designed at
  one nominal point loses against the scheduled one.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from throttlectl.errors import SimulationError
from throttlectl.studies.modemap import FirstModeMap, ModePoint, first_mode_map

SCHEDULABLE = ("notch", "zv", "zvd", "ei")
"""Families whose parameters come from the first mode (``controllers/README.md`` types)."""
OPTIONS = {"notch": {"pole_damping": 0.7}, "zv": {}, "zvd": {}, "ei": {"vtol": 0.05}}


def _check_family(family: str) -> str:
    if family not in SCHEDULABLE:
        hint = (" (a low-pass has no mode-dependent parameter to schedule)"
                if family in ("lowpass1", "butterworth") else "")
        raise SimulationError(f"cannot schedule family {family!r}{hint}; "
                              f"schedulable: {', '.join(SCHEDULABLE)}")
    return family


def _check_options(family: str, options: Mapping[str, Any] | None) -> dict:
    allowed = OPTIONS[family]
    options = dict(options or {})
    for key, value in options.items():
        if key not in allowed:
            raise SimulationError(f"family {family!r}: unknown option {key!r} "
                                  f"(allowed: {', '.join(allowed) or 'none'})")
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not math.isfinite(value) or value <= 0:
            raise SimulationError(f"family {family!r}: option {key} must be a number > 0, "
                                  f"got {value!r}")
    return {**allowed, **{k: float(v) for k, v in options.items()}}


def design_table(family: str, mode: ModePoint, options: Mapping[str, Any]) -> dict:
    """Controller definition of ``family`` designed on ``mode`` (every parameter a number)."""
    if not mode.oscillatory:
        raise SimulationError(f"gear {mode.gear}, {mode.engine_speed_rpm:g} rpm: no oscillatory "
                              f"first mode to design the {family} on")
    params = {"frequency_hz": mode.natural_frequency_hz, "damping_ratio": mode.damping_ratio,
              **options}
    return {"type": family, "parameters": params}


@dataclass
class Schedule:
    """Scheduled filter parameters per (gear, engine speed).

    Attributes
    ----------
    family : str
    options : dict
        Parameters held constant (``pole_damping`` of the notch, ``vtol`` of the EI shaper).
    modes : FirstModeMap
    entries : dict (gear, rpm) -> controller definition
    """

    family: str
    options: dict
    modes: FirstModeMap
    entries: dict[tuple[int, float], dict]

    @property
    def gears(self) -> tuple[int, ...]:
        return self.modes.gears

    @property
    def rpms(self) -> tuple[float, ...]:
        return self.modes.rpms

    def controller(self, gear: int, rpm: float) -> dict:
        """The definition at a grid point."""
        try:
            return self.entries[(gear, float(rpm))]
        except KeyError:
            raise SimulationError(f"({gear}, {rpm:g} rpm) is not a point of the schedule "
                                  f"(gears {list(self.gears)}, rpm {list(self.rpms)})") from None

    def controller_at(self, gear: int, rpm: float) -> dict:
        """The definition at any engine speed of a scheduled gear: frequency and damping
        interpolated linearly in engine speed, held constant outside the grid (as an ECU
        look-up table does)."""
        if gear not in self.gears:
            raise SimulationError(f"gear {gear!r} is not scheduled (gears {list(self.gears)})")
        if not (isinstance(rpm, (int, float)) and math.isfinite(rpm)):
            raise SimulationError(f"engine speed must be a finite number, got {rpm!r}")
        order = np.argsort(self.rpms)
        xs = np.asarray(self.rpms)[order]
        params = {}
        for key in ("frequency_hz", "damping_ratio"):
            ys = np.array([self.entries[(gear, self.rpms[k])]["parameters"][key] for k in order])
            params[key] = float(np.interp(rpm, xs, ys))
        return {"type": self.family, "parameters": {**params, **self.options}}

    def to_json(self) -> dict:
        from throttlectl.io.provenance import package_versions

        def grid(key):
            return [[self.entries[(g, n)]["parameters"][key] for n in self.rpms]
                    for g in self.gears]

        return {
            "plant": self.modes.plant, "plant_file_sha256": self.modes.plant_file_sha256,
            "family": self.family, "options": dict(self.options),
            "gears": list(self.gears), "engine_speeds_rpm": list(self.rpms),
            "tables": {"frequency_hz": grid("frequency_hz"),
                       "damping_ratio": grid("damping_ratio")},
            "entries": [{"gear": g, "engine_speed_rpm": n,
                         "first_mode": self.modes[(g, n)].to_dict(), "controller": c}
                        for (g, n), c in self.entries.items()],
            "versions": package_versions(),
        }

    def table(self) -> str:
        head = f"Scheduled {self.family} for {self.modes.plant}"
        if self.options:
            head += " (" + ", ".join(f"{k} = {v:g}" for k, v in self.options.items()) + ")"
        lines = [head, "frequency_hz / damping_ratio per gear (rows) and engine speed (columns)",
                 "gear  " + "  ".join(f"{n:>15.0f}" for n in self.rpms) + "   (rpm)"]
        for g in self.gears:
            cells = [f"{p['frequency_hz']:>7.3f} / {p['damping_ratio']:<5.3f}" for p in
                     (self.entries[(g, n)]["parameters"] for n in self.rpms)]
            lines.append(f"{g:>4}  " + "  ".join(cells))
        return "\n".join(lines)


def schedule(spec, family: str, gears: Iterable[int] | None = None,
             rpms: Iterable[float] | None = None,
             options: Mapping[str, Any] | None = None) -> Schedule:
    """Design ``family`` (notch, zv, zvd, ei) on the first mode at every gear x engine speed.

    The notch's centre and zero damping, or the shaper's design frequency and damping, follow
    the mode; ``options`` holds the constant parameters (``pole_damping``, default 0.7;
    ``vtol``, default 0.05).
    """
    family = _check_family(family)
    options = _check_options(family, options)
    modes = first_mode_map(spec, gears, rpms)
    entries = {key: design_table(family, m, options) for key, m in modes.points.items()}
    return Schedule(family, options, modes, entries)


def save_schedule(sched: Schedule, out_dir: str | Path,
                  comparison=None, *, export: bool = False, precision: str = "float64") -> Path:
    """Write the schedule (and optionally a
    :class:`~throttlectl.studies.fixed_vs_scheduled.FixedVsScheduled` comparison) atomically;
    ``export``: also the calibration maps, ``<family>_schedule.dcm``
    (:mod:`throttlectl.strategies.calibration_maps`), and their C look-up tables,
    ``<family>_schedule.h``/``.c`` (:mod:`throttlectl.strategies.calibration_c`) in
    ``precision`` (``"float64"`` or ``"float32"``)."""
    from throttlectl.io.atomic import atomic_directory
    from throttlectl.strategies.calibration_c import write_schedule_c
    from throttlectl.strategies.calibration_maps import write_schedule_dcm

    with atomic_directory(out_dir) as tmp:
        (tmp / "schedule.json").write_text(json.dumps(sched.to_json(), indent=2,
                                                      allow_nan=False) + "\n")
        (tmp / "first_mode_map.csv").write_text(sched.modes.to_csv())
        sched.modes.plot(tmp / "first_mode_map.png")
        if comparison is not None:
            (tmp / "fixed_vs_scheduled.json").write_text(json.dumps(
                comparison.to_json(), indent=2, allow_nan=False) + "\n")
            (tmp / "fixed_vs_scheduled.csv").write_text(comparison.to_csv())
            comparison.plot(tmp / "fixed_vs_scheduled.png")
        if export:
            write_schedule_dcm(sched, tmp)
            write_schedule_c(sched, tmp, precision)
    return Path(out_dir)


__all__ = ["SCHEDULABLE", "Schedule", "design_table", "first_mode_map", "save_schedule",
           "schedule"]
