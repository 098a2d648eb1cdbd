"""Tuning of filter parameters and Pareto fronts (issue 5, item 4)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from throttlectl.studies import families, pareto, tuning
from throttlectl.errors import SimulationError
from throttlectl.studies.case import Case
from throttlectl.studies.pipeline import run_case

P2P = "p2p_seat_accel_mps2"
RT = "response_time_s"


@pytest.fixture(scope="module")
def p2p_none(ex31_1):
    return run_case(Case(ex31_1)).scores[P2P]


@pytest.fixture(scope="module")
def lowpass_fine(ex31_1):
    """Brute force: 61 low-pass designs log-spaced over 0.5..5 Hz (the tuner's coarse scan has
    17 over 0.2..20 Hz: about 8 per decade against 61 here)."""
    fam = families.get_family("lowpass1")
    ev = families.DesignEvaluator(ex31_1, fam, "ex31_1", None, P2P, {})
    return [ev(x, "scan") for x in np.geomspace(0.5, 5.0, 61)]


def _best(points, objective, constraint, limit):
    feasible = [p for p in points if families.bad(p.scores[constraint]) <= limit]
    return min(feasible, key=lambda p: families.bad(p.scores[objective]))


def _simulate_table(plant, table):
    return run_case(Case(plant, strategy=table)).scores


def test_tuned_lowpass_meets_response_limit_and_beats_a_fine_scan(ex31_1, lowpass_fine):
    res = tuning.tune(ex31_1, "lowpass1", P2P, max_response_time_s=0.2)
    assert res.parameter == "cutoff_hz" and res.objective == P2P and res.constraint == RT
    assert res.response_time_s <= 0.2
    assert 0.2 <= res.value <= 20.0
    # The returned controller reproduces the returned scores.
    assert res.controller == {"type": "lowpass1", "parameters": {"cutoff_hz": res.value}}
    assert _simulate_table(ex31_1, res.controller)[P2P] == pytest.approx(res.comfort, rel=1e-12)
    # Optimal to the resolution of a scan seven times finer than the tuner's coarse one.
    fine = _best(lowpass_fine, P2P, RT, 0.2)
    assert res.comfort <= fine.scores[P2P] + 1e-12
    # p2p rises with the cutoff and the response time falls: the optimum is on the limit,
    # i.e. no feasible fine-scan design has a lower cutoff.
    assert res.value <= fine.parameter


def test_reverse_problem_lowpass_for_a_90_percent_cut_is_over_2x_slower(ex31_1, p2p_none,
                                                                         lowpass_fine):
    limit = 0.1 * p2p_none
    res = tuning.tune(ex31_1, "lowpass1", P2P, max_comfort=limit)
    assert res.objective == RT and res.constraint == P2P
    assert res.comfort <= limit
    fine = _best(lowpass_fine, RT, P2P, limit)
    assert res.response_time_s <= fine.scores[RT] + 1e-12
    # Issue 5 item 7: the auto notch cuts p2p by 90 % with t_resp <= 0.10 s; the low-pass tuned
    # to the same cut responds at least 2x slower (measured: 0.2725 s at 1.199 Hz vs 0.0724 s).
    notch = _simulate_table(ex31_1, {"type": "notch"})
    assert notch[P2P] <= limit and notch[RT] <= 0.10
    assert res.response_time_s >= 2.0 * notch[RT]


def test_shaper_frequency_scale_optimum_is_interior_and_near_the_mode(ex31_1):
    res = tuning.tune(ex31_1, "zv", P2P, max_response_time_s=0.2)
    assert res.response_time_s <= 0.2
    assert abs(res.value - 1.0) < 0.05  # measured 1.010
    scan = [p for p in res.points if p.stage == "scan"]
    assert res.comfort <= min(p.comfort for p in scan)
    assert any(p.stage == "refine" for p in res.points)
    first = ex31_1.modes().first_mode
    assert res.controller["parameters"]["frequency_hz"] == pytest.approx(
        res.value * first.natural_frequency_hz)


def test_iso_weighted_comfort_under_a_response_limit(ex31_1):
    res = tuning.tune(ex31_1, "notch", comfort="iso_wd_rms_mps2", max_response_time_s=0.1)
    assert res.comfort_key == "iso_wd_rms_mps2" and res.response_time_s <= 0.1
    # A wider notch is smoother and slower: the limit is active (within the root tolerance).
    assert res.response_time_s == pytest.approx(0.1, abs=2e-3)
    feasible = [p for p in res.points if p.response_time_s <= 0.1]
    assert res.comfort == min(p.comfort for p in feasible)


def test_infeasible_limits_name_the_best_achievable_value(ex31_1):
    with pytest.raises(SimulationError, match=r"response_time_s <= 0.01; the best achievable "
                                              r"is 0\.04\d* at pole_damping = 0\.05"):
        tuning.tune(ex31_1, "notch", max_response_time_s=0.01)
    with pytest.raises(SimulationError, match=r"p2p_seat_accel_mps2 <= 1e-06; the best "
                                              r"achievable is 0\.0\d+ at frequency_scale"):
        tuning.tune(ex31_1, "zv", P2P, max_comfort=1e-6)


@pytest.mark.parametrize("kwargs, message", [
    (dict(family="lowpass2"), r"unknown filter family 'lowpass2'; did you mean lowpass1"),
    (dict(family="lowpass1", comfort="comfy"), r"unknown comfort score 'comfy'"),
    (dict(family="lowpass1", limits={}), r"exactly one of"),
    (dict(family="lowpass1", limits=dict(max_comfort=0.1, max_response_time_s=0.2)),
     r"exactly one of"),
    (dict(family="lowpass1", limits=dict(max_comfort=-1.0)), r"max_comfort must be"),
    (dict(family="lowpass1", bounds=(2.0, 1.0)), r"cutoff_hz bounds must satisfy 0 < low < high"),
    (dict(family="notch", options={"order": 3}), r"family 'notch': unknown option 'order'"),
    (dict(family="lowpass1", scan=2), r"scan must be an integer >= 3"),
])
def test_bad_tuning_input(ex31_1, kwargs, message):
    kwargs = dict(kwargs)
    limits = kwargs.pop("limits", dict(max_response_time_s=0.2))
    with pytest.raises(SimulationError, match=message):
        tuning.tune(ex31_1, **kwargs, **limits)


def test_butterworth_order_option_reaches_the_design(ex31_1):
    res = tuning.tune(ex31_1, "butterworth", max_response_time_s=0.3, options={"order": 3},
                      scan=5)
    assert res.controller["parameters"]["order"] == 3 and res.response_time_s <= 0.3


# ---- Pareto ----------------------------------------------------------------------------------
def _dominates(q, p):
    return q[0] <= p[0] and q[1] <= p[1] and (q[0] < p[0] or q[1] < p[1])


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 10), st.floats(0, 10)), max_size=30))
def test_non_dominated_is_exactly_the_pareto_set(points):
    keep = set(pareto.non_dominated(points))
    for k, p in enumerate(points):
        dominated = any(_dominates(q, p) for q in points)
        duplicate_before = any(points[j] == p for j in range(k))
        assert (k in keep) == (not dominated and not duplicate_before)


def test_pareto_fronts_are_non_dominated_and_plotted(ex31_1, tmp_path):
    res = pareto.pareto_front(ex31_1, ["lowpass1", "notch", "zv"], P2P, points=9)
    for name, ff in res.families.items():
        assert len(ff.points) == 9 and ff.front
        pts = [(rt, c) for rt, c, _ in ff.points]
        for p in ff.front:
            assert p in ff.points
            assert not any(_dominates(q, p[:2]) for q in pts)
        for p in ff.points:
            if p not in ff.front and all(map(math.isfinite, p[:2])):
                assert any(_dominates(q[:2], p[:2]) or q[:2] == p[:2] for q in ff.front)
    # Low-pass: slower is smoother along the whole scan (every point is on its front or tied
    # at p2p = 0); the overall front mixes the notch and the ZV shaper.
    overall = res.overall
    assert {f for f, *_ in overall} >= {"notch", "zv"}
    for a in overall:
        assert not any(_dominates(b[1:3], a[1:3]) for b in overall)
    out = res.save(tmp_path / "pareto")
    assert {p.name for p in out.iterdir() if p.name != ".throttlectl-output"} == {"pareto.json", "pareto.csv", "pareto.png"}
    data = json.loads((out / "pareto.json").read_text())
    assert data["metadata"]["plant_file_sha256"] == ex31_1.spec.file_hash
    assert "numpy" in data["metadata"]["versions"]


def test_pareto_bad_input(ex31_1):
    with pytest.raises(SimulationError, match="no filter families"):
        pareto.pareto_front(ex31_1, [])
    with pytest.raises(SimulationError, match="unknown filter family 'nocth'; did you mean notch"):
        pareto.pareto_front(ex31_1, ["lowpass1", "nocth"])
    with pytest.raises(SimulationError, match="listed twice"):
        pareto.pareto_front(ex31_1, ["zv", "zv"])


# ---- CLI -------------------------------------------------------------------------------------
def _run(command, argv):
    from throttlectl.cli import tuning as cli_tuning
    from throttlectl.cli.main import _Parser

    parser = _Parser(prog=command)
    getattr(cli_tuning, f"add_{command}_arguments")(parser)
    return getattr(cli_tuning, f"run_{command}")(parser.parse_args(argv))


def test_cli_tune_json_and_out(tmp_path, ex31_1):
    out = tmp_path / "tuned"
    data = _run("tune", ["genta_ex31_1", "--family", "lowpass1", "--comfort", P2P,
                         "--max-comfort", "0.5",
                         "--scan", "9", "--json", "--out", str(out)])
    json.dumps(data, allow_nan=False)
    assert data["family"] == "lowpass1" and data["scores"][P2P] <= 0.5
    assert data["metadata"]["plant_file_sha256"] == ex31_1.spec.file_hash
    assert data["metadata"]["versions"]["throttlectl"]
    assert {p.name for p in out.iterdir() if p.name != ".throttlectl-output"} == {"tuning.json", "points.csv", "controller.toml",
                                               "tuning.png"}
    import tomllib

    table = tomllib.loads((out / "controller.toml").read_text())
    assert table["parameters"]["cutoff_hz"] == pytest.approx(data["value"], rel=1e-15)
    text = _run("tune", ["genta_ex31_1", "--family", "notch", "--max-response-time", "0.08", "--scan", "5"])
    assert text.startswith("notch: pole_damping = ")


def test_cli_tune_option_for_the_wrong_family():
    with pytest.raises(SimulationError, match="--order applies to the butterworth family"):
        _run("tune", ["--family", "notch", "--order", "3", "--max-comfort", "0.1"])
    with pytest.raises(SimulationError, match="--bounds: expected LO,HI"):
        _run("tune", ["--family", "notch", "--bounds", "1", "--max-comfort", "0.1"])


def test_cli_pareto(tmp_path):
    text = _run("pareto", ["--families", "lowpass1,zv", "--points", "4",
                           "--out", str(tmp_path / "p")])
    assert "lowpass1 (cutoff_hz)" in text and "zv (frequency_scale)" in text
    assert (tmp_path / "p" / "pareto.png").is_file()
    assert np.isfinite(json.loads((tmp_path / "p" / "pareto.json").read_text())
                       ["families"]["zv"]["front"][0]["comfort"])
