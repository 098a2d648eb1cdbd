"""What a controller-file builder receives, and the helpers it reads its ``[parameters]`` with.

A builder is called as ``builder(params, context, source) -> Strategy`` (the table of builders is
:data:`throttlectl.strategies.controller_file.BUILDERS`): ``params`` the file's ``[parameters]``
table, ``context`` a :class:`~throttlectl.strategies.design_context.DesignContext`, ``source`` the file name for error messages. Every
error is a :class:`~throttlectl.errors.ControllerFileError` naming the file and the
``parameters.<key>`` field; numbers are finite and, where :mod:`throttlectl.strategies.ranges`
has an entry, within its plausible range.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator, Mapping
from typing import Any

from throttlectl.errors import DESIGN_SOURCE, ControllerFileError, unknown_key_reason
from throttlectl.strategies.ranges import in_range, range_reason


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


__all__ = ["check_keys", "choice", "design_errors", "number"]
