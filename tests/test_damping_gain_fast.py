"""The fast auto-gain search of active damping (issue 15) against the reference search.

The reference: every candidate gain evaluated by :func:`throttlectl.evaluation.margins.
strategy_margins` (python-control frequency responses, ``stability_margins`` on a smoothed FRD,
``disk_margins``), the search as it was before the shared resolvent. The fast search must choose
the same gain and lead on every bundled feedback plant at operating points across the gear range,
with the bundled targets and with stricter ones that make the bisection run, and report margins
equal to the reference ones within stated tolerances (python-control refines the crossings on a
spline of the grid, the fast search on the exact response: ~1e-4 dB / deg and ~1e-6 relative
in the crossover frequencies at worst).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import throttlectl.strategies.active_damping_file as adf
from throttlectl.evaluation.margins import frequency_grid, strategy_margins
from throttlectl.strategies import damping_gain
from throttlectl.strategies.damping_gain import CandidateLoops
from throttlectl.studies.pipeline import design_strategy, plant_point

STRICT = {"gain_margin_min_db": 10.0, "phase_margin_min_deg": 60.0, "peak_sensitivity_max": 1.6}


def _design(monkeypatch, fast: bool, plant, gear, rpm, extra=None):
    original = damping_gain.margin_gain
    monkeypatch.setattr(adf, "margin_gain", lambda *a, **k: original(*a, fast=fast, **k))
    params = {"kp_Nms_per_rad": "auto", "cutoff_hz": 20.0, **(extra or {})}
    point = plant_point(plant, gear, rpm, linear=True)
    strategy = design_strategy({"type": "active_damping", "parameters": params}, point)
    monkeypatch.setattr(adf, "margin_gain", original)
    return strategy


CASES = [("genta_ex31_1_si", 1, 1000.0, None), ("genta_ex31_1_si", 3, 2500.0, STRICT),
         ("genta_ex31_1_si", 5, 3750.0, None), ("genta_ex31_1_si", 1, 3000.0, STRICT),
         ("genta_ex31_1", 2, 2000.0, STRICT), ("genta_ex31_1_hev", 1, 1000.0, STRICT),
         ("genta_ex31_1_hev", 4, 3000.0, None)]


@pytest.mark.parametrize("plant,gear,rpm,extra", CASES)
def test_the_fast_search_chooses_the_reference_gain(monkeypatch, plant, gear, rpm, extra):
    ref = _design(monkeypatch, False, plant, gear, rpm, extra)
    fast = _design(monkeypatch, True, plant, gear, rpm, extra)
    assert (fast.kp, fast.prediction_steps, fast.name) == (ref.kp, ref.prediction_steps,
                                                           ref.name)
    a, b = ref.design_margins, fast.design_margins
    assert a.closed_loop_stable == b.closed_loop_stable
    assert a.spectral_radius == b.spectral_radius               # the same eigenvalues
    for key, tol in (("gain_margin_db", 1e-3), ("phase_margin_deg", 1e-3),
                     ("phase_crossover_hz", 1e-5 * a.phase_crossover_hz),
                     ("gain_crossover_hz", 1e-5 * a.gain_crossover_hz),
                     ("delay_margin_s", 1e-8), ("peak_sensitivity", 1e-8),
                     ("peak_sensitivity_hz", 0.0)):
        x, y = getattr(a, key), getattr(b, key)
        assert (x == y) if not math.isfinite(x) else abs(x - y) <= tol, (key, x, y)
    for key in a.disk_margin:
        assert b.disk_margin[key] == pytest.approx(a.disk_margin[key], rel=1e-7, abs=1e-9)


def test_the_bisection_runs_on_the_strict_cases(monkeypatch):
    # Not only kp_max: the strict targets lower the gain, so the search compares candidates.
    s = _design(monkeypatch, True, "genta_ex31_1_si", 3, 2500.0, STRICT)
    assert s.kp < 10.0


def test_the_shared_resolvent_gives_each_candidates_frequency_response():
    """Woodbury from one resolvent == python-control's response of each candidate's loop."""
    from throttlectl.evaluation.margins import loop_transfer, plant_loop_model
    from throttlectl.strategies.feedback import ActiveDamping

    point = plant_point("genta_ex31_1", linear=True)

    def build(kp):
        return ActiveDamping(kp, 0.02, sample_time_s=0.01)

    omega = frequency_grid(0.01, damping_gain.SEARCH_FREQUENCIES)
    loops = CandidateLoops(build, 10.0, point.design, None, omega)
    G = plant_loop_model(point.design, 0.01)
    for kp in (10.0, 6.0, 0.5):
        resp, _ = loops.response(build(kp))
        L = loop_transfer(G, build(kp).linear_controller())
        ref = L(np.exp(1j * omega * 0.01)).ravel()
        assert np.max(np.abs(resp - ref) / np.abs(ref)) < 1e-9
    m = loops.margins(build(6.0))
    r = strategy_margins(build(6.0), point.design, None, omega)
    # An unstable loop whose phase crossover is the 57 Hz mode aliased to 43.6 Hz, a sharp peak:
    # python-control's spline of the grid is 9e-4 dB off there (the exact |L| at both
    # crossovers says so), well inside the decision band.
    assert not m.closed_loop_stable
    assert m.gain_margin_db == pytest.approx(r.gain_margin_db, abs=2e-3)
    assert m.phase_margin_deg == pytest.approx(r.phase_margin_deg, abs=2e-3)
    assert damping_gain.DECISION_BAND["gain_margin_db"] > 10 * abs(m.gain_margin_db
                                                                  - r.gain_margin_db)
    assert m.peak_sensitivity == pytest.approx(r.peak_sensitivity, rel=1e-9)
