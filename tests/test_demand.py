"""The demanded acceleration and the response time measured against it (issue 16 item 4).

The rigid-body DC path is checked against Newton's law on the whole driveline and against the
settled acceleration of a long ideal torque step; the response time against a first-order rise
in closed form; and the issue's reproduction (a rate limiter of 1e-9 N m/s, which ranked first
in ``compare`` with p2p 0) through the CLI.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from throttlectl.evaluation import scores
from throttlectl.evaluation.shape import P2P_RESOLUTION_MPS2
from throttlectl.evaluation.demand import (MIN_DEMANDED_CHANGE_MPS2, event_responses,
                                           rigid_body_path)
from throttlectl.io.bundled import bundled_names
from throttlectl.plant.driveline import load_plant
from throttlectl.sim.loop import SimulationSettings, simulate
from throttlectl.sim.manoeuvres import tip_in

LINEAR_PLANTS = [n for n in bundled_names("plants") if n != "genta_ex31_1_nonlinear"]


@pytest.mark.parametrize("name", LINEAR_PLANTS)
@pytest.mark.parametrize("gear", [1, 3, 5])
def test_rigid_body_path_is_newtons_law_on_the_whole_driveline(name, gear):
    """a = R_e tau (M_e - M_r) / sum J* (internal springs and dampers cancel); to 1e-9."""
    plant = load_plant(name, gear=gear)
    path = rigid_body_path(plant)
    lever = plant.spec.vehicle.rolling_radius * plant.derived.wheel_ratio
    assert path.engine_mps2_per_Nm == pytest.approx(lever / plant.total_inertia, rel=1e-9)
    assert path.road_load_mps2_per_Nm == pytest.approx(-lever / plant.total_inertia, rel=1e-9)


@pytest.mark.parametrize("gear", [1, 2, 5])
def test_rigid_body_path_is_where_a_long_ideal_torque_step_settles(gear):
    """12 s after an ideal step to M_max (road load held constant: the model is LTI), the
    vehicle acceleration is the DC path's within 1e-3 (gear 1's 3.3 Hz shuffle and the slow tire
    pole have decayed to 7e-5 of it, measured)."""
    plant = load_plant("genta_ex31_1", gear=gear)
    res = simulate(plant, None, tip_in(duration_s=12.0), SimulationSettings(road_load="constant"))
    s = res.signals
    settled = float(np.mean(s["vehicle_accel_mps2"][-200:]))  # last 0.2 s
    predicted = rigid_body_path(plant).acceleration(s["engine_torque_Nm"][-1],
                                                    s["drag_torque_Nm"][-1])
    assert settled == pytest.approx(predicted, rel=1e-3)
    assert res.metadata["rigid_body_path"] == rigid_body_path(plant).to_dict()


def _first_order(tau_s=0.1, a_ss=2.0, t0=0.3, duration_s=3.0):
    t = np.arange(int(duration_s * 1000) + 1) / 1000.0
    return t, a_ss * (1 - np.exp(-np.clip(t - t0, 0, None) / tau_s))


@pytest.mark.parametrize("share, expected", [
    (1.0, math.log(10)),             # demanded = reached: tau ln 10
    (0.95, math.log(1 / (1 - 0.9 / 0.95))),  # 90 % of a larger demand: later
    (0.8, math.nan),                  # 90 % of the demand is 1.125 a_ss: never reached
])
def test_response_time_is_to_90_percent_of_the_demanded_change(share, expected):
    tau, a_ss = 0.1, 2.0
    t, a = _first_order(tau, a_ss)
    s = scores.score_manoeuvre(t, a, a, t_tip_in_s=0.3, demanded_mps2=a_ss / share)
    if math.isnan(expected):
        assert math.isnan(s["response_time_s"])  # never 0
    else:
        assert s["response_time_s"] == pytest.approx(tau * expected, abs=1e-3)


def test_no_response_time_when_nothing_is_demanded():
    t, a = _first_order(a_ss=0.5 * MIN_DEMANDED_CHANGE_MPS2)
    s = scores.score_manoeuvre(t, a, a, t_tip_in_s=0.3, demanded_mps2=0.5 * MIN_DEMANDED_CHANGE_MPS2)
    assert math.isnan(s["response_time_s"])


def test_the_scored_response_time_of_a_run_against_an_independent_computation(ex31_1):
    """``none`` on Example 31.1's ideal torque step: the demanded level from Newton's law with
    the plant's own quantities, the crossing found with numpy's interp on the low-passed seat
    acceleration, against the scores (to one output sample)."""
    from throttlectl.studies.case import Case
    from throttlectl.studies.pipeline import run_case

    res = run_case(Case(ex31_1, manoeuvre="tip_in_tip_out"))
    t, s = res.t_s, res.signals
    t_in = res.events["tip_in"]
    k = int(round(t_in / 0.001))
    lever = ex31_1.spec.vehicle.rolling_radius * ex31_1.derived.wheel_ratio
    demanded = lever / ex31_1.total_inertia * (40.0 - s["drag_torque_Nm"][k])
    lp = scores.lowpass_fig31(t, s["seat_accel_mps2"])
    before = lp[(t >= t_in - 0.1) & (t < t_in)].mean()
    target = before + 0.9 * (demanded - before)
    i = int(np.flatnonzero((t >= t_in) & (lp >= target))[0])
    t_cross = float(np.interp(target, lp[i - 1:i + 1], t[i - 1:i + 1]))
    assert res.scores["response_time_s"] == pytest.approx(t_cross - t_in, abs=1e-3)
    assert res.scores.responses["tip_in"].demanded_mps2 == pytest.approx(demanded, rel=1e-9)
    # The level reached (end of the tip-in, the shuffle not quite gone) is the demanded one
    # but for the road load's growth.
    reached = lp[(t >= 1.3) & (t < 1.7)].mean()
    assert reached == pytest.approx(demanded, rel=0.02)


def test_event_responses_of_a_run_that_does_nothing():
    t = np.arange(0, 4001) / 1000.0
    demand = np.where(t < 0.2, 3.0, np.where(t < 1.7, 40.0, -4.0))
    path = rigid_body_path(load_plant("genta_ex31_1"))
    out = event_responses(t, np.zeros_like(t), {"tip_in": 0.2, "tip_out": 1.7}, demand,
                          np.full_like(t, 3.0), path)
    assert set(out) == {"tip_in", "tip_out"}
    assert out["tip_in"].demanded_mps2 == pytest.approx(path.acceleration(40.0, 3.0))
    assert out["tip_in"].t_stop_s == pytest.approx(1.7)
    for r in out.values():
        assert math.isnan(r.response_time_s) and not r.delivered and r.reached_fraction == 0.0


SLOW = """type = "rate_limit"
description = "issue 16 item 4: so slow that the car never accelerates"
[parameters]
rising_rate_Nm_per_s = 1e-9
falling_rate_Nm_per_s = 1e-9
"""


def test_a_rate_limiter_of_1e_9_never_ranks_first_and_is_unhealthy(tmp_path, capsys):
    """Issue 16 item 4: before, it ranked first in ``compare`` with p2p 0 (the car never
    accelerates) and a response time measured to the level it never left."""
    from throttlectl.cli.main import main

    slow = tmp_path / "slow.toml"
    slow.write_text(SLOW)
    argv = ["compare", "--controllers", f"none,zv_auto,{slow}"]
    assert main([*argv, "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["results"]
    row = next(r for r in rows if r["controller"] == str(slow))
    # What fooled the ranking (0 then; now the resolution bound, never 0).
    assert row["p2p_seat_accel_mps2"] == pytest.approx(P2P_RESOLUTION_MPS2, abs=1e-12)
    assert rows[0]["controller"] != str(slow) and rows[0]["healthy"]
    assert row["rank"] == len(rows) and row["healthy"] is False
    assert any(p.startswith("delivers_demand") for p in row["health"]["problems"])
    assert row["response_time_s"] is None  # NaN, never 0
    assert main(argv) == 0
    text = capsys.readouterr().out
    line = next(ln for ln in text.splitlines() if str(slow) in ln and ln.lstrip()[:2].strip().isdigit())
    assert "✗" in line
    assert any(ln.startswith(f"✗ {slow}: ") and "delivers_demand" in ln for ln in text.splitlines())


def test_simulate_json_names_why_a_do_nothing_run_is_unhealthy(tmp_path, capsys):
    from throttlectl.cli.main import main

    slow = tmp_path / "slow.toml"
    slow.write_text(SLOW)
    assert main(["simulate", "--controller", str(slow), "--manoeuvre", "tip_in_tip_out",
                 "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    health = data["health"]
    assert health["healthy"] is False
    # the torque also stays at cruise with the pedal released
    assert [c["name"] for c in health["checks"] if not c["ok"]] == ["delivers_demand",
                                                                     "released_torque"]
    assert "covered 0 % of the demanded change" in health["problems"][0]
    assert data["scores"]["response_time_s"] is None
    assert data["responses"]["tip_in"]["demanded_mps2"] > 1.0
    assert main(["simulate", "--controller", str(slow), "--manoeuvre", "tip_in_tip_out"]) == 0
    assert "health: UNHEALTHY: delivers_demand" in capsys.readouterr().out


def test_an_unhealthy_run_has_no_response_time():
    """Issue 11 item 4: a limit cycle crosses the 90 % level by accident; the pipeline, which
    knows the health after scoring, reports no response time for it."""
    from throttlectl.studies.case import Case
    from throttlectl.studies.pipeline import run_case

    res = run_case(Case("genta_ex31_1_nonlinear", 4, 1500.0, "active_damping", "tip_in_tip_out"))
    assert not res.health.healthy
    assert "sustained_oscillation" in res.health.summary()
    assert math.isnan(res.scores["response_time_s"])
    # The scoring step alone (no health) measures a crossing, after the torque path's delay.
    measured = scores.score(res.result)["response_time_s"]
    assert math.isfinite(measured) and measured >= 0.02
