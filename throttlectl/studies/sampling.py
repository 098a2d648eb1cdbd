"""Sampling designs over parameter ranges: a seeded Latin hypercube or a full grid.

The samples of a robustness study (:mod:`throttlectl.studies.robustness`) over
:class:`~throttlectl.plant.variation.ParameterRange` objects: each sample is a dict
``{parameter name: value}``, integers (``operating_point.gear``) kept integer.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from throttlectl.errors import SimulationError


def latin_hypercube(ranges, samples: int, seed: int = 0) -> list[dict[str, Any]]:
    """``samples`` points of a seeded Latin hypercube over ``ranges``.

    Each continuous parameter has exactly one point in each of ``samples`` equal strata of its
    range (``LatinHypercube(d, seed=seed)``, scrambled: a random point inside its stratum). An
    integer parameter of ``m`` values takes ``lo + floor(u m)`` for the hypercube's ``u`` in
    [0, 1): each whole number equally likely, the strata kept as far as ``samples`` and ``m``
    allow.
    """
    from scipy.stats import qmc

    _check_samples(samples, ranges)
    u = qmc.LatinHypercube(d=len(ranges), seed=seed).random(samples)
    return [{r.name: _from_unit(r, u[i, j]) for j, r in enumerate(ranges)}
            for i in range(samples)]


def grid(ranges, samples: int) -> list[dict[str, Any]]:
    """A full grid: ``k = max(2, floor(samples ** (1 / d)))`` evenly spaced levels per parameter
    (an integer parameter: those levels rounded, repeats dropped, so at most its ``m`` values),
    every combination once; so at most ``samples`` points unless ``2 ** d`` exceeds it."""
    import itertools

    _check_samples(samples, ranges)
    k = max(2, int(math.floor(samples ** (1.0 / len(ranges)) + 1e-9)))
    levels = []
    for r in ranges:
        values = np.linspace(r.low, r.high, k)
        if r.integer:
            levels.append(sorted({int(round(v)) for v in values}))
        else:
            levels.append([float(v) for v in values])
    return [dict(zip((r.name for r in ranges), combo)) for combo in itertools.product(*levels)]


def _from_unit(r, u: float):
    if r.integer:
        count = int(r.high) - int(r.low) + 1
        return int(r.low) + min(int(math.floor(u * count)), count - 1)
    return float(r.low + u * (r.high - r.low))


def _check_samples(samples, ranges) -> None:
    if not ranges:
        raise SimulationError("nothing to vary: give at least one --vary NAME=LO:HI")
    if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise SimulationError(f"samples must be a whole number >= 1, found {samples!r}")
