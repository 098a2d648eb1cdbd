"""Exception classes of throttlectl.

Every error raised for bad user input subclasses :class:`ThrottlectlError` and a built-in
(``ValueError`` mostly), so callers can catch either. Messages name the file, the field and
what is wrong, so that the CLI can print them as one line.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable
from pathlib import Path


class ThrottlectlError(Exception):
    """Base class of every error throttlectl raises on purpose."""


class InputFileError(ThrottlectlError, ValueError):
    """A plant or controller file, or one of its fields, is invalid.

    Parameters
    ----------
    source : str or Path or None
        The file the bad value came from (or a description such as ``"<dict>"``).
    field : str
        Dotted path of the offending field, e.g. ``"elements[2].stiffness_Nm_per_rad"``.
    reason : str
        What is wrong and, where possible, what was expected.
    """

    def __init__(self, source: str | Path | None, field: str, reason: str):
        self.source = str(source) if source is not None else "<input>"
        self.field = field
        self.reason = reason
        where = f"{self.source}: {field}" if field else self.source
        super().__init__(f"{where}: {reason}")


class PlantFileError(InputFileError):
    """A plant file is invalid."""


class ControllerFileError(InputFileError):
    """A controller or filter definition is invalid."""


class LogFileError(InputFileError):
    """A measured log (CSV or MDF4) or its channel map is unusable: ``field`` names the channel
    (``channels.engine_speed`` in a map, or the log's own channel name) and ``reason`` what is
    wrong with it."""


DESIGN_SOURCE = "<filter design>"
"""``source`` of the :class:`ControllerFileError` raised by design functions called directly
(filters, shapers, observer, MPC settings): they know the parameter, not the file. The
controller-file loader replaces it with the file name and the ``parameters.<key>`` field."""


def design_error(field: str, reason: str) -> ControllerFileError:
    """A :class:`ControllerFileError` from a design function (source :data:`DESIGN_SOURCE`)."""
    return ControllerFileError(DESIGN_SOURCE, field, reason)


class SimulationError(ThrottlectlError, ValueError):
    """A simulation was set up with inconsistent options (unknown manoeuvre, bad sample time...)."""


class OutputError(ThrottlectlError, OSError):
    """An output path cannot be written, or replacing it would lose a user's files."""

    def __init__(self, target: str, reason: str):
        self.target = target
        self.reason = reason
        super().__init__(f"output {target!r}: {reason}")

    def __str__(self) -> str:
        return f"output {self.target!r}: {self.reason}"


def unknown_key_reason(key: str, allowed: Iterable[str]) -> str:
    """Return the message for an unknown key, with the closest allowed names as suggestions."""
    allowed = sorted(allowed)
    close = difflib.get_close_matches(key, allowed, n=3, cutoff=0.5)
    hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
    return f"unknown key {key!r}{hint} (allowed: {', '.join(allowed)})"
