"""Issue 11, Done-when: no score that tune, pareto or schedule use is an artefact of a floor.

The notch's pole damping is swept finely (200 values, 0.05 .. 3) on ``genta_ex31_1`` (the book's
ideal torque step), one :class:`~throttlectl.studies.case.Case` per value, and every comfort key
the tuner accepts (:data:`~throttlectl.studies.families.COMFORT_KEYS`) and the response time are
checked on the timed manoeuvre ``tip_in_tip_out`` and on ``ex31_1`` (the tuner's default):

* never exactly 0, always finite (a p2p below resolution is the resolution bound, not 0);
* the residual, ISO and response scores change by at most 8 % between neighbours: the grid steps
  the pole damping by a factor 60^(1/199) = 1.021, so 8 % allows a local log-log slope of 3.9
  (measured: residuals at most 5.1 % per step, a slope of 2.5, where the time-aligned residual is
  smallest (0.01 m/s^2) and a small absolute change is a large relative one; ISO 0.9 %,
  response time 2.7 %);
* continuity, checked by refinement (on ``tip_in_tip_out``): the largest step of every score,
  absolute and relative, is refined eightfold, and the largest sub-step must be at most half the step. A continuous
  score's steps shrink roughly eightfold (half allows for curvature); a jump of height J leaves
  a sub-step of J however fine the grid. The p2p falls steeply, but continuously, to its
  resolution near critical damping of the shaped response (a 30 % step between neighbours at
  0.0044 m/s^2), which a relative bound cannot tell from a jump, refinement can. Before this
  change p2p jumped from 0.00166 to 0 between neighbours at the 1e-3 prominence floor, and a
  first-oscillation window between level crossings jumped from 0.066 to 0.015 (seat back).

``ex31_1`` releases the pedal when the engine reaches 3000 rpm, a time the loop detects on its
sample grid: the tip-out moves by whole samples as the design changes, and the tip-out scores
(and MTVV) step by up to about 1 % there (measured: 0.016 on a tip-out p2p of 1.48 m/s^2, 0.0004 on
a tip-out residual of 0.044). That is the manoeuvre's discreteness, not a score's, so refinement
is checked on the timed manoeuvre only; the neighbour bound holds on both.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from throttlectl.studies.case import Case
from throttlectl.studies.families import COMFORT_KEYS, RESPONSE_KEY
from throttlectl.studies.pipeline import plant_point, run_case

PLANT, TIMED, RELEASE = "genta_ex31_1", "tip_in_tip_out", "ex31_1"
KEYS = (*COMFORT_KEYS, RESPONSE_KEY)
GRID = np.geomspace(0.05, 3.0, 200)
NEIGHBOUR_REL = 0.08
REFINE, SHRINK = 8, 0.5


@functools.lru_cache(maxsize=None)
def _scores(pole_damping: float, manoeuvre: str = TIMED) -> dict:
    mode = plant_point(PLANT).first_mode
    table = {"type": "notch", "parameters": {"frequency_hz": mode.natural_frequency_hz,
                                             "damping_ratio": mode.damping_ratio,
                                             "pole_damping": pole_damping}}
    return dict(run_case(Case(PLANT, strategy=table, manoeuvre=manoeuvre)).scores)


def _sweep(manoeuvre):
    return np.array([[_scores(float(z), manoeuvre)[k] for k in KEYS] for z in GRID])


@pytest.fixture(scope="module")
def sweep():
    return _sweep(TIMED)


@pytest.fixture(scope="module")
def release_sweep():
    return _sweep(RELEASE)


def test_no_score_is_zero_or_undefined(sweep, release_sweep):
    for data in (sweep, release_sweep):
        assert np.all(np.isfinite(data))
        zeros = {KEYS[j] for j in np.flatnonzero(np.any(data == 0.0, axis=0))}
        assert not zeros


@pytest.mark.parametrize("key", [k for k in KEYS if not k.startswith("p2p")])
def test_smooth_scores_change_little_between_neighbours(sweep, release_sweep, key):
    for name, data in ((TIMED, sweep), (RELEASE, release_sweep)):
        v = data[:, KEYS.index(key)]
        rel = np.abs(np.diff(v)) / np.maximum(np.abs(v[1:]), np.abs(v[:-1]))
        i = int(np.argmax(rel))
        assert rel[i] <= NEIGHBOUR_REL, (f"{name} {key}: {v[i]:.5g} -> {v[i + 1]:.5g} at "
                                         f"{GRID[i]:.4f}")


@pytest.mark.parametrize("key", KEYS)
def test_largest_steps_shrink_under_refinement(sweep, key):
    v = sweep[:, KEYS.index(key)]
    step = np.abs(np.diff(v))
    rel = step / np.maximum(np.abs(v[1:]), np.abs(v[:-1]))
    for i in {int(np.argmax(step)), int(np.argmax(rel))}:
        fine = np.geomspace(GRID[i], GRID[i + 1], REFINE + 1)
        values = np.array([_scores(float(z))[key] for z in fine])
        values[0], values[-1] = v[i], v[i + 1]
        sub = np.max(np.abs(np.diff(values)))
        assert sub <= SHRINK * step[i], (f"{key}: step {v[i]:.5g} -> {v[i + 1]:.5g} at "
                                         f"{GRID[i]:.4f} keeps a sub-step of {sub:.3g}")


def test_the_default_objective_has_an_interior_optimum(sweep):
    # The residual trades shuffle (narrow notch) against lag (wide notch): its minimum over the
    # pole damping lies inside the range, where p2p alone would push to the widest notch.
    v = sweep[:, KEYS.index("residual_wd_rms_mps2")]
    i = int(np.argmin(v))
    assert 10 < i < len(GRID) - 10
    assert v[i] <= 0.8 * min(v[0], v[-1])
