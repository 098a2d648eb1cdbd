"""Issue 10's acceptance: with the plant's own torque path every bundled feedback strategy at
least halves the shuffle of ``none`` after tip-in and after tip-out.

Run through the real pipeline (``run_case``: the design on the plant's torque path, the
simulator's actuator built from the same torque path), on ``genta_ex31_1_si`` (linear) and its
nonlinear variant ``genta_ex31_1_nonlinear``, gears 1-5 at 1500 and 2500 rpm, manoeuvre
``tip_in_tip_out``. The cells that miss on the nonlinear plant are listed with their measured
ratios (README, "Feedback on the engine's torque path") and are strict xfails, so that a change
that fixes or breaks them is noticed.
"""

from __future__ import annotations

import functools

import pytest

from throttlectl.studies.case import Case
from throttlectl.studies.pipeline import run_case

FEEDBACK = ("active_damping", "lqg", "mpc")
GEARS = (1, 2, 3, 4, 5)
SPEEDS = (1500.0, 2500.0)
P2P_IN, P2P_OUT = "p2p_seat_accel_mps2", "p2p_seat_accel_tip_out_mps2"

# (plant, gear, rpm, controller): why the cell misses (measured, see the README). The tip-out p2p
# is the largest swing against the step in the first shuffle period (issue 11); on the nonlinear
# plant that swing is the backlash closing on the coast side, which the feedback designs (made on
# the linear plant, acting through the 20 ms spark path) do not halve, and in gears 3-4 at
# 1500 rpm overshoot beyond none's. (Before issue 11 a backlash rattle read as none's first
# oscillation, 0.003 m/s^2, in gear 2 at 1500 rpm, and smaller "prominent extrema" hid the
# feedback designs' swings elsewhere.)
_NL = "genta_ex31_1_nonlinear"
KNOWN_MISSES = {
    (_NL, 2, 1500.0, "active_damping"): "tip-out 0.68 of none (0.176 vs 0.259 m/s^2)",
    (_NL, 2, 1500.0, "lqg"): "tip-out 0.63 of none (0.164 vs 0.259 m/s^2)",
    (_NL, 2, 1500.0, "mpc"): "tip-out 0.70 of none (0.181 vs 0.259 m/s^2)",
    (_NL, 3, 1500.0, "active_damping"): "tip-out 1.74 of none (0.135 vs 0.078 m/s^2)",
    (_NL, 3, 1500.0, "lqg"): "tip-out 1.65 of none (0.129 vs 0.078 m/s^2)",
    (_NL, 3, 1500.0, "mpc"): "tip-out 1.69 of none (0.132 vs 0.078 m/s^2)",
    (_NL, 4, 1500.0, "active_damping"):
        "tip-out 1.20 of none (0.107 vs 0.089 m/s^2); run health flags it",
    (_NL, 4, 1500.0, "lqg"): "tip-out 1.14 of none (0.101 vs 0.089 m/s^2)",
    (_NL, 4, 1500.0, "mpc"): "tip-out 1.15 of none (0.101 vs 0.089 m/s^2)",
    (_NL, 4, 2500.0, "active_damping"): "tip-out 0.70 of none (0.089 vs 0.128 m/s^2)",
    (_NL, 4, 2500.0, "lqg"): "tip-out 0.73 of none (0.094 vs 0.128 m/s^2)",
    (_NL, 4, 2500.0, "mpc"): "tip-out 0.75 of none (0.096 vs 0.128 m/s^2)",
    (_NL, 5, 1500.0, "active_damping"):
        "tip-out 0.88 of none (0.096 vs 0.108 m/s^2); run health flags it",
    (_NL, 5, 1500.0, "lqg"): "tip-out 0.67 of none (0.073 vs 0.108 m/s^2)",
    (_NL, 5, 1500.0, "mpc"): "tip-out 0.66 of none (0.072 vs 0.108 m/s^2); run health flags it",
    (_NL, 5, 2500.0, "active_damping"): "tip-out 0.63 of none (0.066 vs 0.104 m/s^2)",
    (_NL, 5, 2500.0, "lqg"): "tip-out 0.72 of none (0.074 vs 0.104 m/s^2)",
    (_NL, 5, 2500.0, "mpc"): "tip-out 0.70 of none (0.073 vs 0.104 m/s^2)",
}


@functools.lru_cache(maxsize=None)
def p2p(plant: str, gear: int, rpm: float, controller: str) -> tuple[float, float]:
    scores = run_case(Case(plant, gear, rpm, controller, "tip_in_tip_out")).scores
    return scores[P2P_IN], scores[P2P_OUT]


CELLS = [pytest.param(plant, gear, rpm, c, id=f"{plant}-g{gear}-{rpm:.0f}-{c}",
                      marks=([pytest.mark.xfail(strict=True, reason=KNOWN_MISSES[key])]
                             if (key := (plant, gear, rpm, c)) in KNOWN_MISSES else []))
         for plant in ("genta_ex31_1_si", "genta_ex31_1_nonlinear")
         for gear in GEARS for rpm in SPEEDS for c in FEEDBACK]


@pytest.mark.parametrize("plant, gear, rpm, controller", CELLS)
def test_feedback_halves_the_shuffle_of_none(plant, gear, rpm, controller):
    none_in, none_out = p2p(plant, gear, rpm, "none")
    got_in, got_out = p2p(plant, gear, rpm, controller)
    assert none_in > 0.05 and none_out > 0  # the manoeuvre does excite the mode
    assert got_in <= 0.5 * none_in, f"tip-in {got_in:.4f} vs none {none_in:.4f}"
    assert got_out <= 0.5 * none_out, f"tip-out {got_out:.4f} vs none {none_out:.4f}"


def test_the_designs_and_the_simulation_read_one_torque_path():
    res = run_case(Case("genta_ex31_1_si", 2, 1500.0, "mpc", "tip_in_tip_out"))
    meta = res.metadata
    assert meta["design_torque_path"] == meta["simulated_torque_path"]
    assert not meta["torque_path_mismatch"]
    assert meta["simulated_torque_path"]["fast"]["kind"] == "spark"
    # 360 deg crank at 1500 rpm is 40 ms, plus the 10 ms throttle of the plant file
    assert meta["simulated_torque_path"]["delay_s"] == pytest.approx(0.050, abs=1e-12)
