"""``--precision float64|float32``: the one option of every C export (``design --export``,
``schedule --export``, and any exporter added later), read by
:mod:`throttlectl.strategies.c_precision`."""

from __future__ import annotations

import argparse


def add_precision_argument(p: argparse.ArgumentParser) -> None:
    """``--precision float64|float32`` of every C export (:mod:`throttlectl.strategies.
    c_precision`): the same option for filters, calibration maps and any later exporter."""
    from throttlectl.strategies.c_precision import PRECISIONS

    p.add_argument("--precision", choices=list(PRECISIONS), default=None,
                   help="floating-point type of the exported C code: float64 (double, the "
                        "default) or float32 (float); needs --export")


def export_precision(args) -> str:
    """The ``--precision`` of ``args`` (default float64); an error without ``--export``."""
    from throttlectl.errors import SimulationError

    if args.precision is not None and not args.export:
        raise SimulationError("--precision applies to the exported C code: add --export")
    return args.precision or "float64"
