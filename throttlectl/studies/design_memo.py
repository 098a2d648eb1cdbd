"""The design memo of :mod:`throttlectl.studies.pipeline` (issue 15).

A sweep, a robustness study or a report designs the same strategy file on the same operating
point more than once (the sweep validates every design at its first point before the runs; a
study's samples share the nominal designs). The memo designs it once and hands every case a deep
copy of the design, which runs exactly as a fresh design would (tested bit for bit): a strategy
carries the state of its run, so the memoised template itself is never run.
"""

from __future__ import annotations

import copy
import hashlib
from collections import OrderedDict

from throttlectl.errors import ControllerFileError
from throttlectl.io.bundled import resolve_bundled

DESIGN_MEMO_SIZE = 64
"""Designs kept (least recently used first out)."""
_DESIGNS: OrderedDict[tuple, tuple] = OrderedDict()  # key -> (point, template or None)


def memoised_design(ref, point, build):
    """A copy of the strategy designed from controller file ``ref`` on ``point``, designed once
    per (operating point, controller file and its SHA-256) and copied (``copy.deepcopy``) for
    every case: a strategy carries the state of its run, the template is never run. A strategy
    that cannot be copied (the MPC holds its QP solver, a C extension) is designed afresh for
    each case. The point is the plant memo's (plant file and its SHA-256, gear, speed, linear
    flag), so plant, operating point, strategy file and the plant's torque path are all in the
    key; a file with a ``[design_torque_path]`` table (which may name another plant file) is
    designed afresh every time.

    Parameters
    ----------
    ref : str or Path
        Controller file or bundled name.
    point : PlantPoint
        The operating point designed on (:func:`throttlectl.studies.pipeline.plant_point`).
    build : callable
        ``build() -> strategy``: the design itself.
    """
    try:
        path = resolve_bundled(ref, "controllers", ControllerFileError)
        text = path.read_bytes()
    except (ControllerFileError, OSError):
        return build()                      # not a readable file: load_controller says why
    if b"design_torque_path" in text:
        return build()                      # may read another plant file: not in the key
    key = (id(point), str(ref), str(path.resolve()), hashlib.sha256(text).hexdigest())
    hit = _DESIGNS.get(key)
    if hit is not None and hit[0] is point:   # the entry holds the point: its id is not reused
        _DESIGNS.move_to_end(key)
        return build() if hit[1] is None else copy.deepcopy(hit[1])
    strategy = build()
    try:
        template = copy.deepcopy(strategy)
    except (TypeError, copy.Error, RecursionError):
        template = None                     # not copyable: designed afresh every time
    _DESIGNS[key] = (point, template)
    while len(_DESIGNS) > DESIGN_MEMO_SIZE:
        _DESIGNS.popitem(last=False)
    return strategy


def clear() -> None:
    """Forget every memoised design."""
    _DESIGNS.clear()
