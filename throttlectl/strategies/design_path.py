"""The torque path a model-based design assumes: the plant's own, or a deliberate mismatch.

By default every model-based strategy (active damping, LQG, MPC) is designed on the torque path
of the plant it is built for (:attr:`throttlectl.plant.driveline.Plant.torque_path`). A controller
file may ask for another one with a top-level table, in one of three forms::

    [design_torque_path]
    model = "ideal"                  # the chapter's ideal torque step

    [design_torque_path]
    plant = "genta_ex31_1_si"        # another plant file's torque path (path or bundled name),
                                     # evaluated at the design plant's operating point

    [design_torque_path]             # the evaluated values themselves
    delay_s = 0.05                   # air-path transport delay [s], >= 0 (any, not only whole samples)
    time_constant_s = 0.06           # manifold lag [s], >= 0
    [design_torque_path.spark]       # optional fast path: spark retard ...
    reserve_Nm = 6.0                 #   torque the air path holds above the request [N m]
    max_retard_Nm = 12.0             #   the most retard takes off the air torque [N m], >= reserve
    delay_s = 0.02                   #   [s]
    # [design_torque_path.emachine]  # ... or an e-machine: min_torque_Nm <= 0 < max_torque_Nm,
    #                                #   rate_Nm_per_s > 0 (or "inf"), delay_s >= 0

Errors name the file and the field (``design_torque_path.spark.reserve_Nm: ...``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from throttlectl.errors import ControllerFileError, ThrottlectlError
from throttlectl.plant.torque_path import FastPath, TorquePath
from throttlectl.strategies.parameters import check_keys, number
from throttlectl.strategies.ranges import in_range, range_reason

TABLE = "design_torque_path"
KEYS = ("model", "plant", "delay_s", "time_constant_s", "spark", "emachine")
SPARK_KEYS = ("reserve_Nm", "max_retard_Nm", "delay_s")
EMACHINE_KEYS = ("min_torque_Nm", "max_torque_Nm", "rate_Nm_per_s", "delay_s")
MODEL_BASED = ("active_damping", "lqg", "mpc")


def _check(table: Mapping[str, Any], allowed, source: str, prefix: str) -> None:
    if not isinstance(table, Mapping):
        raise ControllerFileError(source, prefix, "expected a table")
    check_keys(table, allowed, source, prefix)


def _value(table, key, source, prefix, default=None, *, allow_inf=False,
           plausible: str | None = None) -> float:
    """A finite number (or ``"inf"`` if ``allow_inf``) within ``RANGES[plausible]``."""
    return number(table, key, source, default, positive=False, plausible=plausible,
                  allow_inf=allow_inf, prefix=prefix)


def _non_negative(table, key, source, prefix, default=None, plausible: str | None = None) -> float:
    value = _value(table, key, source, prefix, default)
    if value < 0:
        raise ControllerFileError(source, f"{prefix}.{key}", f"must be >= 0, got {value:g}")
    if plausible is not None and key in table and not in_range(value, plausible):
        raise ControllerFileError(source, f"{prefix}.{key}", range_reason(value, plausible))
    return value


def parse_design_torque_path(table: Mapping[str, Any], plant, source: str) -> TorquePath:
    """The :class:`~throttlectl.plant.torque_path.TorquePath` a ``[design_torque_path]`` table
    asks for (see the module docstring); ``plant`` is the design plant (its operating point)."""
    _check(table, KEYS, source, TABLE)
    if not table:
        raise ControllerFileError(source, TABLE, 'empty: give model = "ideal", plant = "<plant '
                                                 'file>", or delay_s / time_constant_s')
    for form in ("model", "plant"):
        if form in table and len(table) > 1:
            other = next(k for k in table if k != form)
            raise ControllerFileError(source, f"{TABLE}.{other}",
                                      f"not allowed together with {form!r}")
    label = f"{Path(source).name} [{TABLE}]"
    if "model" in table:
        if table["model"] != "ideal":
            raise ControllerFileError(source, f"{TABLE}.model",
                                      f'expected "ideal", got {table["model"]!r} (another torque '
                                      'path: plant = "<plant file>" or the values)')
        return TorquePath.ideal(f"{label}: ideal")
    if "plant" in table:
        return _from_plant(table["plant"], plant, source)
    delay = _non_negative(table, "delay_s", source, TABLE, 0.0, "path_delay_s")
    tau = _non_negative(table, "time_constant_s", source, TABLE, 0.0, "path_time_constant_s")
    if "spark" in table and "emachine" in table:
        raise ControllerFileError(source, f"{TABLE}.emachine",
                                  "a torque path has one fast path: spark or emachine")
    fast = None
    if "spark" in table:
        prefix = f"{TABLE}.spark"
        spark = table["spark"]
        _check(spark, SPARK_KEYS, source, prefix)
        reserve = _non_negative(spark, "reserve_Nm", source, prefix, None, "fast_torque_Nm")
        retard = _non_negative(spark, "max_retard_Nm", source, prefix, None, "fast_torque_Nm")
        if retard <= 0 or retard < reserve:
            raise ControllerFileError(source, f"{prefix}.max_retard_Nm",
                                      f"must be > 0 and >= reserve_Nm = {reserve:g}, got "
                                      f"{retard:g}")
        fast = FastPath("spark", _non_negative(spark, "delay_s", source, prefix, 0.0,
                                               "path_delay_s"), -retard,
                        0.0, math.inf, reserve)
    elif "emachine" in table:
        prefix = f"{TABLE}.emachine"
        em = table["emachine"]
        _check(em, EMACHINE_KEYS, source, prefix)
        lo = _value(em, "min_torque_Nm", source, prefix, plausible="fast_torque_Nm")
        hi = _value(em, "max_torque_Nm", source, prefix, plausible="fast_torque_Nm")
        if lo > 0:
            raise ControllerFileError(source, f"{prefix}.min_torque_Nm",
                                      f"must be <= 0 (it is relative to the air torque), got {lo:g}")
        if hi <= lo or hi < 0:
            raise ControllerFileError(source, f"{prefix}.max_torque_Nm",
                                      f"must be >= 0 and above min_torque_Nm = {lo:g}, got {hi:g}")
        rate = _value(em, "rate_Nm_per_s", source, prefix, math.inf, allow_inf=True,
                      plausible="fast_rate_Nm_per_s")
        if not rate > 0:
            raise ControllerFileError(source, f"{prefix}.rate_Nm_per_s",
                                      f"must be > 0 (\"inf\": none), got {rate:g}")
        fast = FastPath("emachine", _non_negative(em, "delay_s", source, prefix, 0.0,
                                                  "path_delay_s"), lo, hi,
                        rate, 0.0)
    return TorquePath(delay, tau, fast, f"{label}: values")


def _from_plant(name: Any, plant, source: str) -> TorquePath:
    from throttlectl.plant.driveline import load_plant

    field = f"{TABLE}.plant"
    if not isinstance(name, str) or not name:
        raise ControllerFileError(source, field, f"expected a plant file or bundled name, got "
                                                 f"{name!r}")
    candidate = Path(source).parent / name
    target = str(candidate) if not Path(name).is_absolute() and candidate.is_file() else name
    rpm = plant.engine_speed_radps * 30.0 / math.pi if plant.engine_speed_radps else None
    try:
        other = load_plant(target, gear=plant.gear, engine_speed_rpm=rpm)
        path = other.torque_path
    except ThrottlectlError as exc:
        raise ControllerFileError(source, field, f"{name!r}: {exc}") from None
    return TorquePath(path.delay_s, path.time_constant_s, path.fast,
                      f"{path.source} ({Path(source).name} [{TABLE}])")


__all__ = ["MODEL_BASED", "TABLE", "parse_design_torque_path"]
