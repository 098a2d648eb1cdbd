"""Batch simulation over varied plants (sim.plant_batch) and the chunked robustness runs
(studies.robustness_batch), against the one-case path (studies.pipeline.run_case)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from throttlectl.errors import SimulationError
from throttlectl.plant.spec import load_plant_spec
from throttlectl.plant.variation import with_parameters
from throttlectl.sim.loop import SimulationSettings
from throttlectl.sim.plant_batch import simulate_varied, varied_batchable
from throttlectl.studies import robustness as rb
from throttlectl.studies.case import Case
from throttlectl.studies.pipeline import prepare, run_case
from throttlectl.studies.robustness_batch import chunks, run_samples

MANOEUVRE = rb.DEFAULT_MANOEUVRE


@pytest.fixture(scope="module")
def si():
    return load_plant_spec("genta_ex31_1_si")


@pytest.fixture(scope="module")
def book():
    return load_plant_spec("genta_ex31_1")


def _samples(spec, n, seed=0):
    """The default study's samples: clutch stiffness, mass, torque-path delay and lag, gear."""
    ranges, _ = rb.parameter_ranges(spec, linear=True)
    return rb.latin_hypercube(ranges, n, seed)


def _cases(spec, points, controller):
    out = []
    for values in points:
        varied = with_parameters(spec, values)
        out.append(Case(varied, gear=varied.gear, engine_speed_rpm=varied.engine_speed_rpm,
                        strategy=rb.nominal_design(spec, controller, varied.gear,
                                                   varied.engine_speed_rpm),
                        manoeuvre=MANOEUVRE, linear=True, design_plant=spec, label=controller))
    return out


def _assert_scores_close(a, b, rtol=1e-9):
    assert a.keys() == b.keys()
    for k, v in a.items():
        w = b[k]
        if isinstance(v, float) and math.isnan(v):
            assert isinstance(w, float) and math.isnan(w), k
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            assert w == pytest.approx(v, rel=rtol, abs=1e-300), k
        else:
            assert w == v, k


@pytest.mark.parametrize("controller", ["zv_auto", "notch_auto", "none"])
def test_varied_plants_equal_one_case_runs(si, controller):
    """20 samples varying the torque path (delay, lag), the gear, the clutch and the mass: the
    batch's states and signals equal run_case's to 1e-10, its scores to 1e-9 relative."""
    points = _samples(si, 20)
    assert {k for p in points for k in p} >= {"engine.torque_path.delay_crank_deg",
                                              "engine.torque_path.time_constant_s",
                                              "operating_point.gear"}
    cases = _cases(si, points, controller)
    one = [run_case(c) for c in cases]
    prepared = [prepare(c) for c in cases]
    assert len({id(p.strategy) for p in prepared}) <= 5   # one nominal design per gear, shared
    batch = simulate_varied([p.point.simulated for p in prepared], [p.strategy for p in prepared],
                            MANOEUVRE, SimulationSettings())
    delays = {(r.result.metadata["simulated_torque_path"]["delay_s"],
               r.result.metadata["simulated_torque_path"]["time_constant_s"]) for r in one}
    for r, b in zip(one, batch):
        x = r.result.states
        np.testing.assert_allclose(b.states, x, rtol=0, atol=1e-10 * np.abs(x).max())
        assert b.signals.keys() == r.result.signals.keys()
        for k, v in r.result.signals.items():
            np.testing.assert_allclose(b.signals[k], v, rtol=1e-10, atol=1e-10, err_msg=k)
        assert b.events == r.result.events
        assert b.metadata == r.result.metadata
    from throttlectl.studies.pipeline import _scored

    for p, r, b in zip(prepared, one, batch):
        _assert_scores_close(r.scores, _scored(p, SimulationSettings(), b).scores)
    assert len(delays) == 20  # the torque path really differs between the samples


def test_ideal_torque_path_and_constant_road_load(book):
    """The book's ideal torque step (no torque path) and the exactly-LTI road load."""
    settings = SimulationSettings(road_load="constant")
    points = rb.latin_hypercube(rb.parameter_ranges(book, ["vehicle.mass_kg=950:1400",
                                                           "operating_point.gear=1:5"])[0], 6, 1)
    cases = [replace(c, settings=settings) for c in _cases(book, points, "zv_auto")]
    one = [run_case(c) for c in cases]
    prepared = [prepare(c) for c in cases]
    batch = simulate_varied([p.point.simulated for p in prepared],
                            [p.strategy for p in prepared], MANOEUVRE, settings)
    for r, b in zip(one, batch):
        np.testing.assert_allclose(b.states, r.result.states, rtol=0,
                                   atol=1e-10 * np.abs(r.result.states).max())
        np.testing.assert_array_equal(b.signals["engine_torque_Nm"],
                                      r.result.signals["engine_torque_Nm"])


def test_emachine_fast_path_stays_neutral():
    """The hybrid's e-machine (finite rate) is idle under an air-only strategy."""
    hev = load_plant_spec("genta_ex31_1_hev")
    points = rb.latin_hypercube(rb.parameter_ranges(hev, ["vehicle.mass_kg=950:1400",
                                                          "operating_point.gear=1:3"])[0], 4, 2)
    cases = _cases(hev, points, "zv_auto")
    one = [run_case(c) for c in cases]
    prepared = [prepare(c) for c in cases]
    assert all(p.point.simulated.torque_path.fast.kind == "emachine" for p in prepared)
    batch = simulate_varied([p.point.simulated for p in prepared],
                            [p.strategy for p in prepared], MANOEUVRE)
    for r, b in zip(one, batch):
        for k, v in r.result.signals.items():
            np.testing.assert_allclose(b.signals[k], v, rtol=1e-10, atol=1e-10, err_msg=k)


def test_what_cannot_be_batched(si):
    plant = prepare(Case(si, strategy="none")).point.simulated
    feedback = prepare(Case(si, strategy="active_damping")).strategy
    shaper = prepare(Case(si, strategy="zv_auto")).strategy
    rate = prepare(Case(si, strategy="rate_limit")).strategy
    assert varied_batchable(plant, shaper, MANOEUVRE)
    assert varied_batchable(plant, None, MANOEUVRE)
    assert not varied_batchable(plant, feedback, MANOEUVRE)   # reads the sensors
    assert not varied_batchable(plant, rate, MANOEUVRE)       # not an LTI filter
    assert not varied_batchable(plant, shaper, "ex31_1")      # released on an engine speed
    with pytest.raises(SimulationError, match="cannot be batched"):
        simulate_varied([plant], [feedback], MANOEUVRE)


def test_chunked_records_equal_run_sample(si):
    """run_samples = run_sample per sample, in order; the feedback strategy runs alone."""
    points = _samples(si, 12, seed=3)
    jobs = [rb.SampleJob(i, p, si, ("none", "zv_auto", "active_damping"), MANOEUVRE, None, True)
            for i, p in enumerate(points)]
    one = [r for j in jobs for r in rb.run_sample(j)]
    chunked = [r for c in chunks(jobs, 5) for r in run_samples(c)]
    assert [len(c) for c in chunks(jobs, 5)] == [5, 5, 2]
    assert len(one) == len(chunked) == 36
    for a, b in zip(one, chunked):
        assert {k: a[k] for k in ("sample", "controller", "parameters", "healthy", "health")} \
            == {k: b[k] for k in ("sample", "controller", "parameters", "healthy", "health")}
        _assert_scores_close(a["scores"], b["scores"])


def test_study_rows_unchanged(si, monkeypatch):
    """robustness() through the chunks gives the rows of the one-sample-at-a-time study."""
    import throttlectl.studies.robustness_batch as rbb

    kw = dict(samples=8, seed=4, executor="serial", linear=True)
    batched = rb.robustness(si, ["zv_auto", "none"], **kw)
    monkeypatch.setattr(rbb, "run_samples",
                        lambda jobs: [r for j in jobs for r in rb.run_sample(j)])
    one = rb.robustness(si, ["zv_auto", "none"], **kw)
    assert len(batched.rows()) == 16
    for a, b in zip(one.rows(), batched.rows()):
        _assert_scores_close(a, b)
    for ra, rb_ in zip(one.results, batched.results):
        for key, stats in ra["scores"].items():
            for s, v in stats.items():
                w = rb_["scores"][key][s]
                assert (v is None and w is None) or w == pytest.approx(v, rel=1e-9), (key, s)
