"""What a controller-file builder receives, and the helpers it reads its ``[parameters]`` with.

A builder is called as ``builder(params, context, source) -> Strategy`` (the table of builders is
:data:`throttlectl.strategies.controller_file.BUILDERS`): ``params`` the file's ``[parameters]``
table, ``context`` a :class:`DesignContext`, ``source`` the file name for error messages. Every
error is a :class:`~throttlectl.errors.ControllerFileError` naming the file and the
``parameters.<key>`` field; numbers are finite and, where :mod:`throttlectl.strategies.ranges`
has an entry, within its plausible range.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

from throttlectl.errors import DESIGN_SOURCE, ControllerFileError, unknown_key_reason
from throttlectl.strategies.filters.checks import DEFAULT_SAMPLE_TIME_S
from throttlectl.strategies.ranges import in_range, range_reason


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
        from throttlectl.strategies import design_path  # it reads its numbers with number()

        return design_path.parse_design_torque_path(self.design_torque_path, self.plant, source)


def check_keys(table: Mapping[str, Any], allowed: tuple[str, ...], source: str,
               prefix: str = "parameters") -> None:
    """Raise for the first key of ``table`` not in ``allowed``, with suggestions."""
    for key in table:
        if key not in allowed:
            raise ControllerFileError(source, f"{prefix}.{key}" if prefix else key,
                                      unknown_key_reason(key, allowed))


def number(params: Mapping[str, Any], key: str, source: str, default: float | None = None,
           *, positive: bool = True, plausible: str | None = None,
           allow_inf: bool = False, prefix: str = "parameters") -> float:
    """A finite float parameter (``> 0`` if ``positive``); missing -> ``default`` or error.

    ``plausible`` names the entry of :data:`throttlectl.strategies.ranges.RANGES` the value must
    lie in (the default is not checked: it is the package's own); ``allow_inf`` accepts ``inf``
    or ``"inf"`` (no limit) as well. ``prefix``: the table the key is in, for the error's field.
    """
    field = f"{prefix}.{key}"
    if key not in params:
        if default is None:
            what = "parameter" if prefix == "parameters" else "value"
            raise ControllerFileError(source, field, f"missing {what}")
        return default
    value = params[key]
    if allow_inf and value == "inf":
        return math.inf
    if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
        raise ControllerFileError(source, field, f"expected a number, got {value!r}")
    if positive and not value > 0.0:
        raise ControllerFileError(source, field, f"must be > 0, got {value!r}")
    if math.isinf(value) and allow_inf and value > 0:
        return math.inf
    if not math.isfinite(value):
        raise ControllerFileError(source, field, f"expected a finite number, got {value!r}")
    if plausible is not None and not in_range(value, plausible):
        raise ControllerFileError(source, field, range_reason(value, plausible))
    return float(value)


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


def choice(params: Mapping[str, Any], key: str, allowed: tuple[str, ...], source: str) -> str:
    """A string parameter from ``allowed``; missing -> ``allowed[0]``."""
    value = params.get(key, allowed[0])
    if value not in allowed:
        raise ControllerFileError(source, f"parameters.{key}",
                                  f"expected one of {', '.join(allowed)}, got {value!r}")
    return value


@contextlib.contextmanager
def design_errors(source: str, rename: Mapping[str, str] | None = None) -> Iterator[None]:
    """Re-raise design-function errors with the file name and the TOML parameter name."""
    try:
        yield
    except ControllerFileError as exc:
        if exc.source != DESIGN_SOURCE:
            raise
        key = (rename or {}).get(exc.field, exc.field)
        field = "sample_time_s" if key == "sample_time_s" else f"parameters.{key}"
        raise ControllerFileError(source, field, exc.reason) from None


__all__ = ["DesignContext", "check_keys", "choice", "design_errors", "mode_parameter", "number"]
