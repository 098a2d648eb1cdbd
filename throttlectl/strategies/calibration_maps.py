"""A scheduled filter as gear x engine-speed calibration maps (DCM), the ECU's deliverable.

Each parameter of a :class:`~throttlectl.studies.scheduling.Schedule` (the notch's
``frequency_hz``, ``damping_ratio`` and ``pole_damping``; a shaper's ``frequency_hz``,
``damping_ratio`` and, for the EI shaper, ``vtol``) becomes one map with engine speed [rpm] on
the X axis and the gear on the Y axis, holding the schedule's own numbers (nothing is
redesigned). Parameters held constant by the schedule are maps too: the ECU function reads
every parameter from a map of the same axes.
"""

from __future__ import annotations

from pathlib import Path

from throttlectl.io.dcm import DcmMap, write_dcm

#: Unit and description of every schedulable parameter (``controllers/README.md``).
PARAMETERS = {
    "frequency_hz": ("Hz", "design frequency (first mode natural frequency)"),
    "damping_ratio": ("-", "design damping ratio (first mode)"),
    "pole_damping": ("-", "notch pole damping zeta_p (width)"),
    "vtol": ("-", "EI shaper tolerable residual vibration"),
}


def map_name(family: str, parameter: str) -> str:
    """Name of the map of ``parameter``, e.g. ``notch_frequency_hz``."""
    return f"{family}_{parameter}"


def schedule_maps(sched) -> list[DcmMap]:
    """One :class:`~throttlectl.io.dcm.DcmMap` per parameter of ``sched``.

    Axes sorted increasing (calibration tools require it): X the engine speeds [rpm], Y the
    gears; ``values[j][i]`` is the parameter at gear ``y[j]`` and speed ``x[i]``, taken from
    ``sched.entries`` unchanged.
    """
    rpms, gears = sorted(sched.rpms), sorted(sched.gears)
    first = sched.entries[(gears[0], rpms[0])]["parameters"]
    maps = []
    for parameter in first:
        unit, text = PARAMETERS.get(parameter, ("-", parameter))
        values = tuple(tuple(float(sched.entries[(g, n)]["parameters"][parameter]) for n in rpms)
                       for g in gears)
        maps.append(DcmMap(map_name(sched.family, parameter),
                           f"scheduled {sched.family}: {text} over gear and engine speed",
                           tuple(float(n) for n in rpms), tuple(float(g) for g in gears),
                           values, unit_x="rpm", unit_y="gear", unit_w=unit))
    return maps


def header(sched) -> list[str]:
    """Comment lines naming what the maps come from (plant, its file hash, the tool's version)."""
    from throttlectl import __version__

    lines = [f"Scheduled {sched.family} calibration maps written by throttlectl {__version__}",
             f"plant: {sched.modes.plant}",
             f"plant file SHA-256: {sched.modes.plant_file_sha256}",
             "X axis: engine speed [rpm]; Y axis: gear; between speeds interpolate linearly, "
             "hold outside"]
    if sched.options:
        lines.append("constant: " + ", ".join(f"{k} = {v!r}" for k, v in sched.options.items()))
    return lines


def dcm_file_name(sched) -> str:
    return f"{sched.family}_schedule.dcm"


def write_schedule_dcm(sched, folder: str | Path) -> Path:
    """Write ``<family>_schedule.dcm`` into ``folder`` (atomically, mode 0644); its path."""
    return write_dcm(Path(folder) / dcm_file_name(sched), schedule_maps(sched), header(sched))


__all__ = ["PARAMETERS", "dcm_file_name", "header", "map_name", "schedule_maps",
           "write_schedule_dcm"]
