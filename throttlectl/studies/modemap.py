"""The first torsional mode over a (gear x engine speed) grid.

The first mode moves with the operating point: the gear changes the reduced vehicle and wheel
inertias (its frequency rises from gear 1 to gear 5), the engine speed changes the vehicle speed
and so the tire slip damping ``c_p = b F_z R_e^2 / V`` (Eq. 31.40), which mostly moves the mode's
damping. :func:`first_mode_map` computes it at every point of a grid (the plants are built by
:func:`throttlectl.studies.pipeline.plant_point`); :mod:`throttlectl.studies.scheduling` designs
filters on it.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from throttlectl.errors import PlantFileError, SimulationError
from throttlectl.io.provenance import json_number
from throttlectl.studies import pipeline


# ---------------------------------------------------------------------------------------------
# Input checks
# ---------------------------------------------------------------------------------------------
def check_gears(spec, gears: Iterable[int] | None) -> tuple[int, ...]:
    """The gears to use (all of the table if None), each checked against the gear table."""
    n = len(spec.gearbox_ratios)
    if n == 0:
        raise PlantFileError(spec.path, "gears", "scheduling over gears needs a [gears] table "
                                                 "with gearbox_ratios")
    if gears is None:
        return tuple(range(1, n + 1))
    gears = tuple(gears)
    if not gears:
        raise SimulationError(f"{spec.name}: the gear list is empty (the table has gears 1..{n})")
    for g in gears:
        if isinstance(g, bool) or not isinstance(g, (int, np.integer)) or not 1 <= g <= n:
            raise SimulationError(f"{spec.name}: gear {g!r} is outside the gear table (1..{n})")
    if len(set(gears)) != len(gears):
        raise SimulationError(f"{spec.name}: a gear is listed twice: {list(gears)}")
    return tuple(int(g) for g in gears)


def check_rpms(spec, rpms: Iterable[float] | None) -> tuple[float, ...]:
    """Engine speeds [rpm]: non-empty, finite, > 0, distinct; None: the file's operating speed."""
    if rpms is None:
        if spec.engine_speed_rpm is None:
            raise SimulationError(f"{spec.name}: give the engine speeds (the file has none)")
        return (float(spec.engine_speed_rpm),)
    rpms = tuple(rpms)
    if not rpms:
        raise SimulationError(f"{spec.name}: the engine speed list is empty")
    for n in rpms:
        if isinstance(n, bool) or not isinstance(n, (int, float, np.number)) \
                or not math.isfinite(n) or n <= 0:
            raise SimulationError(f"{spec.name}: engine speed {n!r} rpm must be a number > 0")
    if len(set(rpms)) != len(rpms):
        raise SimulationError(f"{spec.name}: an engine speed is listed twice: {list(rpms)}")
    return tuple(float(n) for n in rpms)


# ---------------------------------------------------------------------------------------------
# First-mode map
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ModePoint:
    """The first mode at one operating point (NaN if the plant has no oscillatory mode)."""

    gear: int
    engine_speed_rpm: float
    natural_frequency_hz: float
    damped_frequency_hz: float
    damping_ratio: float

    @property
    def oscillatory(self) -> bool:
        return math.isfinite(self.natural_frequency_hz)

    def to_dict(self) -> dict:
        return {"gear": self.gear, "engine_speed_rpm": self.engine_speed_rpm,
                **{k: json_number(getattr(self, k)) for k in
                   ("natural_frequency_hz", "damped_frequency_hz", "damping_ratio")}}


def mode_point(plant, gear: int, rpm: float) -> ModePoint:
    first = plant.modes().shuffle_mode  # the mode designs are made on (largest step amplitude)
    if first is None:
        return ModePoint(gear, rpm, math.nan, math.nan, math.nan)
    return ModePoint(gear, rpm, float(first.natural_frequency_hz),
                     float(first.damped_frequency_hz), float(first.damping_ratio))


@dataclass
class FirstModeMap:
    """The first mode over a (gear x engine speed) grid.

    Attributes
    ----------
    plant, plant_file_sha256 : str
    gears : tuple of int
    rpms : tuple of float
    points : dict (gear, rpm) -> ModePoint
    """

    plant: str
    plant_file_sha256: str
    gears: tuple[int, ...]
    rpms: tuple[float, ...]
    points: dict[tuple[int, float], ModePoint]

    def __getitem__(self, key: tuple[int, float]) -> ModePoint:
        return self.points[key]

    def array(self, attr: str = "natural_frequency_hz") -> np.ndarray:
        """``attr`` as an array ``[gear index, rpm index]``."""
        return np.array([[getattr(self.points[(g, n)], attr) for n in self.rpms]
                         for g in self.gears])

    def to_json(self) -> dict:
        from throttlectl.io.provenance import package_versions

        return {"plant": self.plant, "plant_file_sha256": self.plant_file_sha256,
                "gears": list(self.gears), "engine_speeds_rpm": list(self.rpms),
                "points": [p.to_dict() for p in self.points.values()],
                "versions": package_versions()}

    def to_csv(self) -> str:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["gear", "engine_speed_rpm", "natural_frequency_hz", "damped_frequency_hz",
                    "damping_ratio"])
        for p in self.points.values():
            w.writerow([p.gear, f"{p.engine_speed_rpm:g}", f"{p.natural_frequency_hz:.10g}",
                        f"{p.damped_frequency_hz:.10g}", f"{p.damping_ratio:.10g}"])
        return buf.getvalue()

    def table(self) -> str:
        lines = [f"First mode of {self.plant}: natural frequency [Hz] / damping ratio [-]",
                 "gear  " + "  ".join(f"{n:>15.0f}" for n in self.rpms) + "   (rpm)"]
        for g in self.gears:
            cells = []
            for n in self.rpms:
                p = self.points[(g, n)]
                cells.append(f"{'no mode':>15}" if not p.oscillatory else
                             f"{p.natural_frequency_hz:>7.3f} / {p.damping_ratio:<5.3f}")
            lines.append(f"{g:>4}  " + "  ".join(cells))
        return "\n".join(lines)

    def plot(self, path: str | Path) -> Path:
        """First-mode natural frequency and damping against engine speed, one line per gear."""
        from throttlectl.reporting.plots import plot_first_mode_map

        return plot_first_mode_map(self, path)

def first_mode_map(spec, gears: Iterable[int] | None = None,
                   rpms: Iterable[float] | None = None) -> FirstModeMap:
    """First mode of ``spec`` (PlantSpec, path or bundled name) at every gear x engine speed.

    ``gears`` None: every gear of the table; ``rpms`` None: the file's operating speed.
    """
    spec = pipeline.plant_spec(spec)
    gears, rpms = check_gears(spec, gears), check_rpms(spec, rpms)
    points = {(g, n): mode_point(pipeline.plant_point(spec, g, n, linear=True).design, g, n)
              for g in gears for n in rpms}
    return FirstModeMap(spec.name, spec.file_hash, gears, rpms, points)


__all__ = ["FirstModeMap", "ModePoint", "check_gears", "check_rpms", "first_mode_map",
           "mode_point"]
