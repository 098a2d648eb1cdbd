"""Embedded C99 for the feedback strategies: observer, active damping, LQG and the MPC.

``throttlectl design CONTROLLER --export --out DIR`` writes, for a feedback strategy, C that an
ECU can run: static memory only, float64 by default and float32 with ``THROTTLECTL_FLOAT32``
(``--precision float32``), a header documenting units, sample time, the torque path assumed, the
plant file's hash and the throttlectl version. The C reproduces the Python strategy's ``step``
exactly, its nonlinear parts included (projection on the torque range, rate limit and fast-path
authority; the MPC's fallbacks). Modules, one concept each:

* :mod:`.cwriter`: numbers, tables, helpers, atomic 0644 files;
* :mod:`.linear_c`: observer, request limits, active damping, LQG;
* :mod:`.assemble`: header and source of one strategy (the C API);
* :mod:`.mpc_maps`: the MPC's parameter map (from the observer state);
* :mod:`.mpc_c`: the MPC, with OSQP's generated solver on the backend's ``embedded_maps``;
* :mod:`.sil`: compiling an export and running it through ctypes (software in the loop).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from throttlectl.errors import ControllerFileError
from throttlectl.strategies.embedded.cwriter import (EXPORT_SOURCE, PRECISIONS, check_precision,
                                                     check_prefix, write_files)


def is_exportable(strategy: Any) -> bool:
    """Whether :func:`export_strategy` writes C for ``strategy``."""
    from throttlectl.strategies.feedback import ActiveDamping, LQGController
    from throttlectl.strategies.mpc.controller import MPCController

    return isinstance(strategy, (ActiveDamping, LQGController, MPCController))


def strategy_sources(strategy: Any, prefix: str, design=None,
                     precision: str = "float64") -> dict[str, str]:
    """``{file name: text}`` of the C export of a feedback strategy (the MPC's include OSQP's
    generated solver)."""
    from throttlectl.strategies.embedded.assemble import design_info, sources
    from throttlectl.strategies.embedded.linear_c import active_damping_c, lqg_c
    from throttlectl.strategies.feedback import ActiveDamping, LQGController
    from throttlectl.strategies.mpc.controller import MPCController

    check_prefix(prefix)
    check_precision(precision)
    if isinstance(strategy, MPCController):
        from throttlectl.strategies.embedded.mpc_c import mpc_sources

        return mpc_sources(strategy, prefix, design, precision)
    if isinstance(strategy, ActiveDamping):
        parts, what = active_damping_c(strategy, prefix), "active damping"
    elif isinstance(strategy, LQGController):
        parts, what = lqg_c(strategy, prefix), "LQG (steady Kalman filter + LQR)"
    else:
        raise ControllerFileError(EXPORT_SOURCE, "type", f"{type(strategy).__name__} has no C "
                                  "export (active damping, LQG and the MPC have)")
    info = design_info(strategy, design, precision)
    return sources(prefix, what, parts, info, precision, strategy.sample_time_s)


def export_strategy(strategy: Any, directory: str | Path, prefix: str, design=None,
                    precision: str = "float64") -> list[Path]:
    """Write the C export of ``strategy`` into ``directory`` (atomically, mode 0644); returns
    the paths written."""
    return write_files(directory, strategy_sources(strategy, prefix, design, precision))


__all__ = ["PRECISIONS", "export_strategy", "is_exportable", "strategy_sources"]
