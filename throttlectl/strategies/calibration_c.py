"""A scheduled filter as C99 look-up tables with their interpolation code, for the ECU.

The same maps as the DCM export (:func:`throttlectl.strategies.calibration_maps.schedule_maps`),
as ``static const double`` tables, and one function::

    int <family>_schedule_lookup(int gear, double engine_speed_rpm, <family>_schedule_params *out);

It fills ``out`` with every parameter at ``gear`` interpolated linearly in engine speed and held
constant outside the axis, as :meth:`~throttlectl.studies.scheduling.Schedule.controller_at`
does (``y = y_j + (y_{j+1} - y_j) / (x_{j+1} - x_j) * (x - x_j)`` on ``x_j <= x < x_{j+1}``).
It returns 0, or -1 for a gear that is not scheduled and -2 for a non-finite speed (``out``
untouched). Numbers are written as the shortest text that reads back as the same double.
"""

from __future__ import annotations

import os
from pathlib import Path

from throttlectl.errors import OutputError
from throttlectl.strategies.calibration_maps import header, schedule_maps


def _c_double(v: float) -> str:
    text = repr(float(v))  # shortest round-trip text: exact in C's strtod as well
    return text if any(c in text for c in ".en") else text + ".0"


def c_sources(sched) -> tuple[str, str, str]:
    """``(prefix, header_text, source_text)`` of the look-up tables of ``sched``."""
    prefix = f"{sched.family}_schedule"
    up = prefix.upper()
    maps = schedule_maps(sched)
    params = [m.name[len(sched.family) + 1:] for m in maps]
    rpms, gears = maps[0].x, [int(g) for g in maps[0].y]
    comment = ["/*", *(f" * {h}" for h in header(sched)), " */", ""]
    h = [*comment, f"#ifndef {up}_H", f"#define {up}_H", "",
         f"#define {up}_N_GEARS {len(gears)}", f"#define {up}_N_RPM {len(rpms)}", "",
         "typedef struct {",
         *(f"    double {p};  /* [{m.unit_w}] {m.long_name} */" for p, m in zip(params, maps)),
         f"}} {prefix}_params;", "",
         "/* Parameters at a scheduled gear, linear in engine speed [rpm], held outside the axis."
         "\n   Returns 0; -1: gear not scheduled, -2: non-finite speed (out untouched). */",
         f"int {prefix}_lookup(int gear, double engine_speed_rpm, {prefix}_params *out);", "",
         f"#endif /* {up}_H */", ""]

    def row(values):
        return "{" + ", ".join(_c_double(v) for v in values) + "}"

    c = [*comment, "#include <math.h>", f'#include "{prefix}.h"', "",
         f"static const double rpm_axis[{up}_N_RPM] = {row(rpms)};",
         f"static const int gear_axis[{up}_N_GEARS] = {{{', '.join(map(str, gears))}}};", ""]
    for p, m in zip(params, maps):
        c.append(f"static const double {p}_map[{up}_N_GEARS][{up}_N_RPM] = {{")
        c += [f"    {row(r)}," for r in m.values]
        c += ["};", ""]
    c += ["static double interp(const double *y, double x)", "{", "    int j;",
          "    if (x <= rpm_axis[0]) return y[0];",
          f"    if (x >= rpm_axis[{up}_N_RPM - 1]) return y[{up}_N_RPM - 1];",
          f"    for (j = 0; j < {up}_N_RPM - 2 && x >= rpm_axis[j + 1]; ++j) {{}}",
          "    return y[j] + (y[j + 1] - y[j]) / (rpm_axis[j + 1] - rpm_axis[j]) "
          "* (x - rpm_axis[j]);", "}", "",
          f"int {prefix}_lookup(int gear, double engine_speed_rpm, {prefix}_params *out)", "{",
          "    int g;", "    if (!isfinite(engine_speed_rpm)) return -2;",
          f"    for (g = 0; g < {up}_N_GEARS; ++g) {{",
          "        if (gear_axis[g] != gear) continue;",
          *(f"        out->{p} = interp({p}_map[g], engine_speed_rpm);" for p in params),
          "        return 0;", "    }", "    return -1;", "}", ""]
    return prefix, "\n".join(h), "\n".join(c)


def write_schedule_c(sched, folder: str | Path) -> tuple[Path, Path]:
    """Write ``<family>_schedule.h`` and ``.c`` into ``folder`` (atomically, mode 0644)."""
    from throttlectl.io.atomic import atomic_write_text

    prefix, h, c = c_sources(sched)
    paths = (Path(folder) / f"{prefix}.h", Path(folder) / f"{prefix}.c")
    for path, text in zip(paths, (h, c)):
        atomic_write_text(path, text)
        try:
            os.chmod(path, 0o644)
        except OSError as exc:
            raise OutputError(str(path), f"cannot set its mode to 0644: {exc.strerror}") from None
    return paths


__all__ = ["c_sources", "write_schedule_c"]
