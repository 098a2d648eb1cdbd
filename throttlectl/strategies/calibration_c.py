"""A scheduled filter as C99 look-up tables with their interpolation code, for the ECU.

The same maps as the DCM export (:func:`throttlectl.strategies.calibration_maps.schedule_maps`),
as ``static const`` tables of ``T`` (``double``, or ``float`` in float32), and one function::

    int <family>_schedule_lookup(int gear, T engine_speed_rpm, <family>_schedule_params *out);

It fills ``out`` with every parameter at ``gear`` interpolated linearly in engine speed and held
constant outside the axis, as :meth:`~throttlectl.studies.scheduling.Schedule.controller_at`
does (``y = y_j + (y_{j+1} - y_j) / (x_{j+1} - x_j) * (x - x_j)`` on ``x_j <= x < x_{j+1}``).
It returns 0, or -1 for a gear that is not scheduled and -2 for a non-finite speed (``out``
untouched).

Precision (``schedule --export --precision``, :mod:`throttlectl.strategies.c_precision`):
``float64`` tables and arithmetic in ``double``, numbers as the shortest text that reads back as
the same double (the schedule to 1e-9 in tests/test_dcm.py); ``float32`` everything in
``float``, within :func:`float32_tolerance` of the schedule.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from throttlectl.errors import OutputError
from throttlectl.strategies.c_precision import PrecisionError, precision, write_export
from throttlectl.strategies.calibration_maps import header, schedule_maps


def float32_tolerance(values: Sequence[float], rpm_axis: Sequence[float]) -> float:
    """Stated absolute tolerance of a float32 look-up of one map row ``values`` over
    ``rpm_axis`` [unit of the values]: ``u M (10 + 2 x_max / dx_min)``.

    ``u = 2^-24`` the float32 unit roundoff and ``M = max |y_j|``: the two table values rounded
    to float32 (u M each), their difference (2 u M), the division and the product of the
    interpolation (about 2 u |y_{j+1} - y_j| <= 4 u M) and the final addition (2 u M): 10 u M;
    and the query speed's own rounding to float32, ``u |x|``, times the slope
    ``|y_{j+1} - y_j| / dx <= 2 M / dx_min``. For the axis 1500, 2500, 3500 rpm: 17 u M, about
    1e-6 relative.
    """
    u = precision("float32").unit_roundoff
    m = max(abs(float(v)) for v in values)
    xs = sorted(float(x) for x in rpm_axis)
    spread = (max(abs(xs[0]), abs(xs[-1])) / min(b - a for a, b in zip(xs, xs[1:]))
              if len(xs) > 1 else 0.0)
    return u * m * (10.0 + 2.0 * spread)


def c_sources(sched, precision_name: str | None = None) -> tuple[str, str, str]:
    """``(prefix, header_text, source_text)`` of the look-up tables of ``sched``, in
    ``precision_name`` (``"float64"``, ``"float32"``; default
    :func:`~throttlectl.strategies.c_precision.precision`'s)."""
    prec = precision(precision_name)
    T = prec.c_type

    def num(v: float) -> str:
        try:
            return prec.literal(v, "calibration map value")
        except PrecisionError as exc:
            raise OutputError(f"{sched.family}_schedule", str(exc)) from None

    prefix = f"{sched.family}_schedule"
    up = prefix.upper()
    maps = schedule_maps(sched)
    params = [m.name[len(sched.family) + 1:] for m in maps]
    rpms, gears = maps[0].x, [int(g) for g in maps[0].y]
    comment = ["/*", *(f" * {h}" for h in header(sched)), " */", ""]
    h = [*comment, f"#ifndef {up}_H", f"#define {up}_H", "",
         f"#define {up}_N_GEARS {len(gears)}", f"#define {up}_N_RPM {len(rpms)}", "",
         f"/* Precision: {prec.name} ({T} tables and arithmetic). */", "",
         "typedef struct {",
         *(f"    {T} {p};  /* [{m.unit_w}] {m.long_name} */" for p, m in zip(params, maps)),
         f"}} {prefix}_params;", "",
         "/* Parameters at a scheduled gear, linear in engine speed [rpm], held outside the axis."
         "\n   Returns 0; -1: gear not scheduled, -2: non-finite speed (out untouched). */",
         f"int {prefix}_lookup(int gear, {T} engine_speed_rpm, {prefix}_params *out);", "",
         f"#endif /* {up}_H */", ""]

    def row(values):
        return "{" + ", ".join(num(v) for v in values) + "}"

    c = [*comment, "#include <math.h>", f'#include "{prefix}.h"', "",
         f"static const {T} rpm_axis[{up}_N_RPM] = {row(rpms)};",
         f"static const int gear_axis[{up}_N_GEARS] = {{{', '.join(map(str, gears))}}};", ""]
    for p, m in zip(params, maps):
        c.append(f"static const {T} {p}_map[{up}_N_GEARS][{up}_N_RPM] = {{")
        c += [f"    {row(r)}," for r in m.values]
        c += ["};", ""]
    c += [f"static {T} interp(const {T} *y, {T} x)", "{", "    int j;",
          "    if (x <= rpm_axis[0]) return y[0];",
          f"    if (x >= rpm_axis[{up}_N_RPM - 1]) return y[{up}_N_RPM - 1];",
          f"    for (j = 0; j < {up}_N_RPM - 2 && x >= rpm_axis[j + 1]; ++j) {{}}",
          "    return y[j] + (y[j + 1] - y[j]) / (rpm_axis[j + 1] - rpm_axis[j]) "
          "* (x - rpm_axis[j]);", "}", "",
          f"int {prefix}_lookup(int gear, {T} engine_speed_rpm, {prefix}_params *out)", "{",
          "    int g;", "    if (!isfinite(engine_speed_rpm)) return -2;",
          f"    for (g = 0; g < {up}_N_GEARS; ++g) {{",
          "        if (gear_axis[g] != gear) continue;",
          *(f"        out->{p} = interp({p}_map[g], engine_speed_rpm);" for p in params),
          "        return 0;", "    }", "    return -1;", "}", ""]
    return prefix, "\n".join(h), "\n".join(c)


def write_schedule_c(sched, folder: str | Path,
                     precision_name: str | None = None) -> tuple[Path, Path]:
    """Write ``<family>_schedule.h`` and ``.c`` into ``folder`` (atomically, mode 0644), in
    ``precision_name`` (default ``float64``)."""
    prefix, h, c = c_sources(sched, precision_name)
    paths = (Path(folder) / f"{prefix}.h", Path(folder) / f"{prefix}.c")
    for path, text in zip(paths, (h, c)):
        write_export(path, text)
    return paths


__all__ = ["c_sources", "float32_tolerance", "write_schedule_c"]
