"""Floating-point precision of generated C code (``--precision float64|float32``), and the mode
of exported files.

One place that every C export reads (filters, :mod:`throttlectl.strategies.export`; calibration
maps, :mod:`throttlectl.strategies.calibration_c`; any later exporter): the C type, how a
number is written in it, and its unit roundoff, from which each exporter's stated tolerance is
derived.

* ``float64``: ``double``; numbers as the shortest text that reads back as the same double.
* ``float32``: ``float``; numbers rounded to the nearest float32 and written as the shortest
  text that reads back as that float32, with the ``f`` suffix, so that every constant and every
  operation of the generated code is single precision (``FLT_EVAL_METHOD == 0`` on the usual
  ECU FPUs and x86-64: no hidden double arithmetic). Unit roundoff ``u = 2^-24 ≈ 5.96e-8``
  (machine epsilon ``2^-23``).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

from throttlectl.errors import OutputError, ThrottlectlError

EXPORT_MODE = 0o644
"""Mode of every exported file: readable by the build and the team, whatever the umask."""


class PrecisionError(ThrottlectlError, ValueError):
    """An unknown precision, or a number that the precision cannot hold."""


@dataclass(frozen=True)
class CPrecision:
    """One precision of generated C code.

    Attributes
    ----------
    name : str
        ``"float64"`` or ``"float32"``.
    c_type : str
        ``"double"`` or ``"float"``.
    unit_roundoff : float
        Largest relative error of one rounding [-]: ``2^-53`` or ``2^-24``.
    suffix : str
        Suffix of a C floating constant of this type (``""`` or ``"f"``).
    """

    name: str
    c_type: str
    unit_roundoff: float
    suffix: str

    def round(self, x: float) -> float:
        """``x`` rounded to this precision (as a Python float)."""
        import numpy as np

        return float(np.float32(x)) if self.name == "float32" else float(x)

    def literal(self, x: float, what: str = "coefficient") -> str:
        """C constant of this type that reads back exactly as ``round(x)``.

        Raises
        ------
        PrecisionError
            ``x`` is not finite, or not finite in this precision (|x| > 3.4e38 in float32).
        """
        if not math.isfinite(x):
            raise PrecisionError(f"{what}: non-finite value {x!r}")
        if self.name == "float32":
            import numpy as np  # only here: the CLI's parser imports this module

            with np.errstate(over="ignore"):
                v = np.float32(x)
            if not np.isfinite(v):
                raise PrecisionError(f"{what}: {x!r} overflows float32 (|x| > 3.4e38)")
            text = np.format_float_scientific(v, unique=True, trim="-")  # shortest float32
            return text + "f"
        text = repr(float(x))  # shortest round-trip repr: exact in C's strtod as well
        return text if any(c in text for c in ".en") else text + ".0"


PRECISIONS: dict[str, CPrecision] = {
    "float64": CPrecision("float64", "double", 2.0 ** -53, ""),
    "float32": CPrecision("float32", "float", 2.0 ** -24, "f"),
}
"""The precisions the CLI's ``--precision`` offers."""

def precision(name: str | CPrecision | None = None) -> CPrecision:
    """The :class:`CPrecision` called ``name`` (None: ``float64``)."""
    if isinstance(name, CPrecision):
        return name
    name = "float64" if name is None else name
    try:
        return PRECISIONS[name]
    except (KeyError, TypeError):
        raise PrecisionError(f"unknown precision {name!r} (valid: "
                             f"{', '.join(PRECISIONS)})") from None


def write_export(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically with mode :data:`EXPORT_MODE` (0644)."""
    from throttlectl.io.atomic import atomic_write_text

    atomic_write_text(path, text)
    try:
        os.chmod(path, EXPORT_MODE)
    except OSError as exc:
        raise OutputError(str(path), f"cannot set its mode to 0644: {exc.strerror}") from None
    return Path(path)


__all__ = ["CPrecision", "EXPORT_MODE", "PRECISIONS", "PrecisionError", "precision",
           "write_export"]
