"""What a controller-file builder may need besides its parameters: the design context.

Builders are called as ``builder(params, context, source)``
(:mod:`throttlectl.strategies.parameters` has the helpers that read ``params``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from throttlectl.errors import ControllerFileError
from throttlectl.strategies import design_path
from throttlectl.strategies.filters.checks import DEFAULT_SAMPLE_TIME_S
from throttlectl.strategies.parameters import number


@dataclass(frozen=True)
class DesignContext:
    """What a builder may need besides its parameters.

    Attributes
    ----------
    first_mode : object or None
        The plant's first torsional mode with float attributes ``natural_frequency_hz``
        [Hz], ``damped_frequency_hz`` [Hz] and ``damping_ratio`` [-]; needed for "auto".
    sample_time_s : float
        ECU sample time [s].
    plant : Any
        The plant model, for model-based (feedback) designs; may be None.
    design_torque_path : Mapping or None
        The file's ``[design_torque_path]`` table, if any (see :meth:`torque_path`).
    """

    first_mode: Any = None
    sample_time_s: float = DEFAULT_SAMPLE_TIME_S
    plant: Any = None
    design_torque_path: Any = None

    def torque_path(self, source: str):
        """The torque path a model-based design assumes: the file's ``[design_torque_path]``
        if it has one, else the plant's own
        (:attr:`~throttlectl.plant.driveline.Plant.torque_path`)."""
        if self.plant is None:
            raise ControllerFileError(source, "type", "a model-based strategy needs the plant "
                                                      "(load_controller(..., plant=plant))")
        if self.design_torque_path is None:
            return self.plant.torque_path
        return design_path.parse_design_torque_path(self.design_torque_path, self.plant, source)


def _mode_attr(context: DesignContext, key: str, attr: str, source: str) -> float:
    mode = context.first_mode
    field = f"parameters.{key}"
    if mode is None:
        raise ControllerFileError(source, field, "'auto' needs the plant's first mode, "
                                                 "but none was given")
    f_n, f_d, zeta = (getattr(mode, a, None) for a in
                      ("natural_frequency_hz", "damped_frequency_hz", "damping_ratio"))
    finite = all(isinstance(v, (int, float)) and math.isfinite(v) for v in (f_n, f_d, zeta))
    if not finite or f_n <= 0.0 or f_d <= 0.0 or not 0.0 <= zeta < 1.0:
        raise ControllerFileError(source, field, "'auto': the plant's first mode is not "
                                  f"oscillatory (f_n = {f_n!r} Hz, f_d = {f_d!r} Hz, "
                                  f"zeta = {zeta!r})")
    return float(getattr(mode, attr))


def mode_parameter(params: Mapping[str, Any], key: str, attr: str, context: DesignContext,
                   source: str, *, positive: bool = True, plausible: str | None = None) -> float:
    """A number, or ``"auto"`` (the default) taken from ``context.first_mode.<attr>``."""
    value = params.get(key, "auto")
    if value == "auto":
        return _mode_attr(context, key, attr, source)
    if isinstance(value, str):
        raise ControllerFileError(source, f"parameters.{key}",
                                  f"expected a number or \"auto\", got {value!r}")
    return number(params, key, source, positive=positive, plausible=plausible)


__all__ = ["DesignContext", "mode_parameter"]
