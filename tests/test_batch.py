"""Batch simulation (issue 15, item 1): feedforward cases on one linear plant stepped together equal
the one-case loop to 1e-10."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from throttlectl.errors import SimulationError
from throttlectl.sim.batch import batchable, simulate_batch
from throttlectl.sim.loop import SimulationSettings, simulate
from throttlectl.studies import pipeline
from throttlectl.studies.case import Case
from throttlectl.studies.sweep import sweep, sweep_cases, sweep_row

FEEDFORWARD = ["none", "notch_auto", "zv_auto", "zvd_auto", "butter2_1hz", "lowpass_2hz"]
TOL = 1e-10


def designs(plant, gear, rpm, controllers, manoeuvre):
    return [pipeline.prepare(Case(plant, gear, rpm, c, manoeuvre)) for c in controllers]


def assert_same_run(one, batch):
    """Every signal and state of two runs equal to TOL relative to the signal's scale; the same
    events and metadata (the package versions aside)."""
    assert one.signals.keys() == batch.signals.keys()
    for key, a in one.signals.items():
        b = batch.signals[key]
        scale = max(1.0, float(np.max(np.abs(a))))
        assert np.max(np.abs(a - b)) <= TOL * scale, key
    scale = float(np.max(np.abs(one.states)))
    assert np.max(np.abs(one.states - batch.states)) <= TOL * scale
    assert one.events == batch.events
    assert json.dumps(one.metadata, default=str) == json.dumps(batch.metadata, default=str)


@pytest.mark.parametrize("plant,manoeuvre,gear,rpm", [
    ("genta_ex31_1_si", "tip_in_tip_out", 2, 1500.0),   # SI torque path: delay, lag, spark
    ("genta_ex31_1_si", "ex31_1", 3, 2200.0),           # releases on an engine-speed event
    ("genta_ex31_1", "ex31_1", 2, 1500.0),              # the book's ideal torque step
])
def test_batch_equals_the_one_case_loop(plant, manoeuvre, gear, rpm):
    prepared = designs(plant, gear, rpm, FEEDFORWARD, manoeuvre)
    linear = prepared[0].point.simulated
    # The one-case loop on copies of the same (never run) designs.
    one = [simulate(linear, copy.deepcopy(p.strategy), manoeuvre) for p in prepared]
    batch = simulate_batch(linear, [p.strategy for p in prepared], manoeuvre)
    assert len(batch) == len(FEEDFORWARD)
    for a, b in zip(one, batch):
        assert_same_run(a, b)
    # The runs differ from each other: the batch keeps the cases apart.
    assert not np.allclose(batch[0].signals["vehicle_accel_mps2"],
                           batch[2].signals["vehicle_accel_mps2"])


@pytest.mark.parametrize("road_load", ["constant", "none"])
def test_batch_with_other_road_loads_and_an_engine_speed_of_its_own(road_load):
    settings = SimulationSettings(road_load=road_load, engine_speed_rpm=1800.0)
    prepared = designs("genta_ex31_1_si", 2, 1500.0, ["none", "zv_auto"], "tip_in_tip_out")
    linear = prepared[0].point.simulated
    one = [simulate(linear, copy.deepcopy(p.strategy), "tip_in_tip_out", settings)
           for p in prepared]
    batch = simulate_batch(linear, [p.strategy for p in prepared], "tip_in_tip_out", settings)
    for a, b in zip(one, batch):
        assert_same_run(a, b)


def test_what_cannot_be_batched():
    prepared = designs("genta_ex31_1_si", 2, 1500.0, ["zv_auto", "lqg"], "tip_in_tip_out")
    linear = prepared[0].point.simulated
    assert batchable(linear, prepared[0].strategy) and batchable(linear, None)
    assert not batchable(linear, prepared[1].strategy)      # reads the sensors
    with pytest.raises(SimulationError, match="cannot be batched"):
        simulate_batch(linear, [p.strategy for p in prepared], "tip_in_tip_out")
    slow = copy.deepcopy(prepared[0].strategy)
    slow.sample_time_s = 0.02
    with pytest.raises(SimulationError, match="different ECU sample times"):
        simulate_batch(linear, [prepared[0].strategy, slow], "tip_in_tip_out")
    assert simulate_batch(linear, [], "tip_in_tip_out") == []


def test_run_cases_batches_feedforward_and_scores_as_run_case(monkeypatch):
    import throttlectl.sim.batch as batch_module

    batches = []
    real = batch_module.simulate_batch
    monkeypatch.setattr(batch_module, "simulate_batch",
                        lambda plant, strategies, *a: batches.append(len(strategies))
                        or real(plant, strategies, *a))
    cases = [Case("genta_ex31_1_si", 4, 2600.0, c, "tip_in_tip_out") for c in FEEDFORWARD]
    batched = pipeline.run_cases(cases)
    assert batches == [len(FEEDFORWARD)]
    alone = [pipeline.run_case(c) for c in cases]
    for a, b in zip(alone, batched):
        assert a.scores.keys() == b.scores.keys()
        for key, v in a.scores.items():
            assert b.scores[key] == pytest.approx(v, rel=TOL, abs=TOL, nan_ok=True), key
        assert a.health.summary() == b.health.summary() and a.design == b.design


def test_run_cases_with_a_feedback_strategy_runs_each_case_alone_bit_for_bit():
    cases = [Case("genta_ex31_1_si", 2, 1500.0, c, "tip_in_tip_out")
             for c in ("none", "active_damping")]
    many = pipeline.run_cases(cases)
    alone = [pipeline.run_case(c) for c in cases]
    assert [json.dumps(dict(r.scores)) for r in many] == [json.dumps(dict(r.scores))
                                                         for r in alone]


def test_a_feedforward_sweep_is_batched_and_equals_each_case_alone():
    controllers = ["none", "notch_auto", "zv_auto"]
    result = sweep("genta_ex31_1_si", controllers, [1, 3], [1800.0], executor="serial")
    expected = [sweep_row(c) for c in sweep_cases("genta_ex31_1_si", controllers, [1, 3],
                                                  [1800.0])]
    for got, want in zip(result.rows, expected):
        assert got.keys() == want.keys()
        for key, v in want.items():
            if isinstance(v, float):
                assert got[key] == pytest.approx(v, rel=TOL, abs=TOL, nan_ok=True), key
            else:
                assert got[key] == v, key
