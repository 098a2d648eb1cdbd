"""Export of a discrete by-wire filter for the ECU: JSON description and C99 source.

Both exports describe the same structure as :class:`throttlectl.strategies.filters.LinearFilter`: a
sparse FIR delay line ``sum_i g_i z^-d_i`` followed by second-order sections in direct form
II transposed. Files are written atomically (temporary file in the same folder, then
``os.replace``) so that a build never picks up half a file, with mode 0644.

C precision (:mod:`throttlectl.strategies.c_precision`, ``design --export --precision``):

* ``float64`` (default): ``double`` throughout, coefficients as the shortest text that reads
  back as the same double: the C code reproduces the Python filter to rounding (1e-12 of the
  output scale in tests/test_export.py).
* ``float32``: ``float`` throughout (state, coefficients, constants, arithmetic). The filter
  stays a cascade of second-order sections: a section's poles move under coefficient rounding
  by an amount set by that section alone, whereas the coefficients of one high-order
  polynomial (direct form) have root sensitivities that grow with the clustering of all the
  poles near z = 1 (a 4th-order 1 Hz Butterworth at 100 Hz has them within 0.07 of it). The
  stated tolerance (:func:`float32_tolerance`) is derived from the float32 unit roundoff and
  each section's conditioning.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from throttlectl.errors import ControllerFileError
from throttlectl.strategies.c_precision import PrecisionError, precision, write_export

EXPORT_SOURCE = "<export>"
FORMAT_NAME = "throttlectl-discrete-filter"
FORMAT_VERSION = 1


def _check_linear(flt: Any) -> None:
    if not all(hasattr(flt, a) for a in ("sos", "fir_delays", "fir_gains", "sample_time_s")):
        raise ControllerFileError(EXPORT_SOURCE, "filter", f"{type(flt).__name__} is not a "
                                  "linear filter (LinearFilter, InputShaper or a cascade)")


def _write(path: str | Path, text: str) -> Path:
    return write_export(path, text)  # atomic, mode 0644


def filter_to_dict(flt: Any, design: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """JSON-ready description of a discrete filter.

    Parameters
    ----------
    flt : LinearFilter or InputShaper
        The filter (cascades are LinearFilters).
    design : mapping, optional
        What the filter was designed for, passed through verbatim: e.g. plant name and hash,
        operating point (gear, engine speed), first-mode frequency [Hz] and damping [-].
    """
    _check_linear(flt)
    design = dict(design or {})
    try:
        json.dumps(design, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ControllerFileError(EXPORT_SOURCE, "design", f"not JSON-serialisable: {exc}") \
            from None
    return {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "name": flt.name,
        "sample_time_s": flt.sample_time_s,
        "structure": "fir then second-order sections (direct form II transposed)",
        "fir": {"delays_samples": list(flt.fir_delays), "gains": list(flt.fir_gains)},
        "sections": [list(s) for s in flt.sos],
        "section_layout": ["b0", "b1", "b2", "a0", "a1", "a2"],
        "dc_gain": flt.dc_gain(),
        "design": design,
    }


def export_json(flt: Any, path: str | Path, design: Mapping[str, Any] | None = None) -> Path:
    """Write :func:`filter_to_dict` as indented JSON to ``path`` (atomically)."""
    text = json.dumps(filter_to_dict(flt, design), indent=2, allow_nan=False) + "\n"
    return _write(path, text)


def _c_double(x: float) -> str:
    if not math.isfinite(x):
        raise ControllerFileError(EXPORT_SOURCE, "coefficients", f"non-finite value {x!r}")
    text = repr(float(x))  # shortest round-trip repr: exact in C's strtod as well
    return text if any(c in text for c in ".en") else text + ".0"


def section_conditioning(flt: Any) -> list[float]:
    """Conditioning of each second-order section, ``(1 + |a1| + |a2|) / |1 + a1 + a2|`` [-]
    (``a0 = 1``).

    The relative change of a section's DC gain ``(b0 + b1 + b2) / (1 + a1 + a2)`` when its
    denominator coefficients are perturbed by relative errors of at most ``e`` is at most
    ``e`` times this number; the same factor bounds how much a rounding error inside the
    section's recursion grows at low frequency, where a by-wire torque signal has its energy.
    ``1 + a1 + a2 = |1 - p|^2`` for a pole pair ``p``: large for poles near ``z = 1``, i.e. for
    corner frequencies far below the sample rate.
    """
    _check_linear(flt)
    return [(1.0 + abs(a1) + abs(a2)) / abs(1.0 + a1 + a2) for _b0, _b1, _b2, _a0, a1, a2
            in flt.sos]


FLOAT32_ROUNDINGS = 9
"""Roundings of one step of a DF2T section (5 multiplications, 4 additions): the count of
float32 errors of at most ``u`` each that a sample adds to a section, before the recursion
amplifies them (:func:`section_conditioning`)."""


def float32_tolerance(flt: Any) -> float:
    """Stated relative tolerance [-] of the float32 C export against the Python filter:
    ``|y_C - y_Python| <= tol * max|y|`` over a record.

    ``tol = 9 u (1 + n_taps + sum_i kappa_i)``: ``u = 2^-24`` the float32 unit roundoff, 9 the
    roundings of a section step (:data:`FLOAT32_ROUNDINGS`), 1 for the input's own rounding to
    float32, ``n_taps`` the FIR taps (one multiply-add each; the gains sum to 1, so the FIR does
    not amplify), ``kappa_i`` each section's :func:`section_conditioning` (its recursion's
    amplification of an error; errors of successive sections add). For the Example 31.1 notch
    at 100 Hz (kappa 31) this is 1.7e-5; for a 4th-order 1 Hz Butterworth (kappa 1014 and 1013)
    1.1e-3, the price of corners 100x below the sample rate. Measured on the filters of
    tests/test_export.py over 6000 samples of a random walk: 2 % to 20 % of the tolerance.
    """
    u = precision("float32").unit_roundoff
    taps = 0 if _fir_is_trivial(flt) else len(flt.fir_delays)
    return FLOAT32_ROUNDINGS * u * (1 + taps + sum(section_conditioning(flt)))


def _fir_is_trivial(flt: Any) -> bool:
    return tuple(flt.fir_delays) == (0,) and tuple(flt.fir_gains) == (1.0,)


def c_sources(flt: Any, prefix: str, design: Mapping[str, Any] | None = None,
              precision_name: str | None = None) -> tuple[str, str]:
    """Return ``(header, source)`` C99 text for ``flt`` with identifiers ``prefix_*``.

    API: ``prefix_state`` (struct with the section states and the FIR ring buffer),
    ``void prefix_init(prefix_state *s, T u0)`` (steady state for a constant input
    ``u0``, as :meth:`LinearFilter.reset`) and ``T prefix_step(prefix_state *s, T u)``, with
    ``T`` ``double`` or ``float`` (``precision_name``: ``"float64"``, ``"float32"``; default
    :func:`~throttlectl.strategies.c_precision.precision`'s).
    """
    _check_linear(flt)
    prec = precision(precision_name)
    T, sfx = prec.c_type, prec.suffix

    def num(x: float) -> str:
        try:
            return prec.literal(x)
        except PrecisionError as exc:
            raise ControllerFileError(EXPORT_SOURCE, "coefficients", str(exc).split(": ", 1)[1]) \
                from None

    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]{0,40}", prefix):
        raise ControllerFileError(EXPORT_SOURCE, "prefix", f"not a C identifier: {prefix!r}")
    info = filter_to_dict(flt, design)  # validates design
    up = prefix.upper()
    n_sec = len(flt.sos)
    fir = not _fir_is_trivial(flt)
    ring = max(flt.fir_delays) + 1
    members = []
    if n_sec:
        members.append(f"    {T} z[{up}_N_SECTIONS][2]; /* DF2T states per section */")
    if fir:
        members.append(f"    {T} fir[{up}_FIR_RING]; /* input history, ring buffer */")
        members.append("    int fir_pos; /* index of the newest input */")
    if not members:
        members.append("    int unused; /* pass-through: no state (C99 needs a member) */")
    design_comment = json.dumps(info["design"], sort_keys=True).replace("*/", "* /")
    header = "\n".join([
        f"/* {prefix}: discrete by-wire torque filter '{flt.name}', generated by throttlectl.",
        f" * Designed for: {design_comment}",
        " * Structure: sparse FIR, then second-order sections (direct form II transposed).",
        f" * Precision: {prec.name} ({T} state, coefficients and arithmetic). */",
        f"#ifndef {up}_H", f"#define {up}_H", "",
        f"#define {up}_SAMPLE_TIME_S {_c_double(flt.sample_time_s)}",
        f"#define {up}_N_SECTIONS {n_sec}",
        f"#define {up}_FIR_TAPS {len(flt.fir_delays) if fir else 0}",
        f"#define {up}_FIR_RING {ring if fir else 0}", "",
        "typedef struct {", *members, f"}} {prefix}_state;", "",
        "/* Steady state for the constant input u0 [N m]. */",
        f"void {prefix}_init({prefix}_state *s, {T} u0);",
        "/* One sample: torque demand u [N m] -> torque command [N m]. */",
        f"{T} {prefix}_step({prefix}_state *s, {T} u);", "",
        f"#endif /* {up}_H */", "",
    ])
    body = [f'#include "{prefix}.h"', ""]
    if n_sec:
        rows = ",\n".join("    {" + ", ".join(num(c) for c in (b0, b1, b2, a1, a2)) + "}"
                          for b0, b1, b2, _, a1, a2 in flt.sos)
        body += ["/* b0, b1, b2, a1, a2 (a0 = 1) */",
                 f"static const {T} SOS[{up}_N_SECTIONS][5] = {{\n{rows}\n}};", ""]
    if fir:
        body += [f"static const int FIR_DELAY[{up}_FIR_TAPS] = "
                 f"{{{', '.join(str(d) for d in flt.fir_delays)}}};",
                 f"static const {T} FIR_GAIN[{up}_FIR_TAPS] = "
                 f"{{{', '.join(num(g) for g in flt.fir_gains)}}};", ""]
    init = [f"void {prefix}_init({prefix}_state *s, {T} u0)", "{", f"    {T} x = u0;"]
    step = [f"{T} {prefix}_step({prefix}_state *s, {T} u)", "{", f"    {T} x = u;"]
    if n_sec:
        init.append("    int i;")
        step += ["    int i;", f"    {T} y;"]
    if fir:
        init += ["    int k;", f"    {T} g = 0.0{sfx};",
                 f"    for (k = 0; k < {up}_FIR_RING; ++k) s->fir[k] = u0;",
                 "    s->fir_pos = 0;",
                 f"    for (k = 0; k < {up}_FIR_TAPS; ++k) g += FIR_GAIN[k];",
                 "    x = g * u0;"]
        step += ["    int k;",
                 f"    s->fir_pos = (s->fir_pos + 1 == {up}_FIR_RING) ? 0 : s->fir_pos + 1;",
                 "    s->fir[s->fir_pos] = u;",
                 f"    x = 0.0{sfx};",
                 f"    for (k = 0; k < {up}_FIR_TAPS; ++k) {{",
                 "        int j = s->fir_pos - FIR_DELAY[k];",
                 f"        x += FIR_GAIN[k] * s->fir[j < 0 ? j + {up}_FIR_RING : j];",
                 "    }"]
    if n_sec:
        init += [f"    for (i = 0; i < {up}_N_SECTIONS; ++i) {{",
                 f"        const {T} *c = SOS[i];",
                 f"        {T} y = x * (c[0] + c[1] + c[2]) / (1.0{sfx} + c[3] + c[4]);",
                 "        s->z[i][1] = c[2] * x - c[4] * y;",
                 "        s->z[i][0] = c[1] * x - c[3] * y + s->z[i][1];",
                 "        x = y;", "    }"]
        step += [f"    for (i = 0; i < {up}_N_SECTIONS; ++i) {{",
                 f"        const {T} *c = SOS[i];",
                 "        y = c[0] * x + s->z[i][0];",
                 "        s->z[i][0] = c[1] * x - c[3] * y + s->z[i][1];",
                 "        s->z[i][1] = c[2] * x - c[4] * y;",
                 "        x = y;", "    }"]
    if not fir and not n_sec:
        init.append("    s->unused = 0;")
        step.append("    (void)s;")
    init += ["    (void)x;", "}", ""]
    step += ["    return x;", "}", ""]
    return header, "\n".join(body + init + step)


def export_c(flt: Any, directory: str | Path, prefix: str,
             design: Mapping[str, Any] | None = None,
             precision_name: str | None = None) -> tuple[Path, Path]:
    """Write ``prefix.h`` and ``prefix.c`` into ``directory`` (atomically, mode 0644); returns
    their paths. ``precision_name``: ``"float64"`` (default) or ``"float32"`` (:func:`c_sources`)."""
    header, source = c_sources(flt, prefix, design, precision_name)
    directory = Path(directory)
    return (_write(directory / f"{prefix}.h", header),
            _write(directory / f"{prefix}.c", source))
