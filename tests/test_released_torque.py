"""Issue 10, Done-when: no bundled strategy limit-cycles; with the pedal released the torque stays at
the braking torque within 1 N m after 1 s.

Every bundled strategy (``controllers/*.toml``, enumerated) on every bundled plant at its file's
operating point (gear 2, 1500 rpm; the nonlinear plant runs as its nonlinear truth plant), through
the study pipeline on ``tip_in_tip_out``: the run-health check ``released_torque``
(:func:`throttlectl.evaluation.health.check_released_torque`) must pass. Known failures are strict
xfails with the measured reason, so that a fix shows up as an XPASS to be turned into a pass.

Runtime: 72 runs, about 6 s on one core (the MPC on the nonlinear plant is the slowest, 0.7 s).
"""

from __future__ import annotations

import pytest

from throttlectl.evaluation.health import SETTLE_S, TORQUE_TOLERANCE_NM
from throttlectl.io.bundled import bundled_names
from throttlectl.studies.case import Case
from throttlectl.studies.pipeline import run_case

#: (plant, strategy) -> why it fails today (measured).
KNOWN_FAILURES: dict[tuple[str, str], str] = {
    # (genta_ex31_1_hev, active_damping) limit-cycled at 20 Hz with Kp = 10 and no lead over the
    # e-machine's 3 ms; the margin-based gain and the rounded-up lead fixed it (Kp = 7.29, h = 1:
    # GM 13.3 dB, Ms 1.51; controllers/README.md, "Active damping's gain").
}

CASES = [pytest.param(plant, strategy, id=f"{plant}-{strategy}",
                      marks=[pytest.mark.xfail(strict=True, reason=KNOWN_FAILURES[plant, strategy])]
                      if (plant, strategy) in KNOWN_FAILURES else [])
         for plant in bundled_names("plants") for strategy in bundled_names("controllers")]


def test_the_criterion_is_the_issues():
    assert SETTLE_S == 1.0 and TORQUE_TOLERANCE_NM == 1.0


@pytest.mark.parametrize("plant, strategy", CASES)
def test_released_pedal_gives_the_braking_torque(plant, strategy):
    res = run_case(Case(plant, strategy=strategy, manoeuvre="tip_in_tip_out"))
    check = next(c for c in res.health.checks if c.name == "released_torque")
    assert check.ok, check.detail
    # The run's released phase is really there and long: 1.7 s .. 4 s, checked from 2.7 s.
    assert res.events["tip_out"] == pytest.approx(1.7)
