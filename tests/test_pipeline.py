"""The one study pipeline: Case -> run_case -> CaseResult, the passive run record and the separate
scoring step, every study routed through run_case, CSV headers over every row, and the report's
choice of a nonlinear plant."""

from __future__ import annotations

import ast
import csv
import dataclasses
import io
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from throttlectl.errors import SimulationError
from throttlectl.evaluation.scores import SCORE_KEYS, score
from throttlectl.io.bundled import bundled_dir
from throttlectl.io.tables import rows_to_csv, union_keys
from throttlectl.plant.driveline import build_plant
from throttlectl.plant.spec import load_plant_spec
from throttlectl.sim.loop import SimulationSettings, simulate
from throttlectl.sim.sensors import SensorSettings
from throttlectl.strategies.controller_file import load_controller
from throttlectl.studies import pipeline
from throttlectl.studies.case import Case

PACKAGE = Path(__file__).resolve().parent.parent / "throttlectl"
WALL_CLOCK = ("solve_median_ms", "solve_max_ms")  # solver timings differ between two runs


def by_hand(plant, gear, rpm, controller, manoeuvre, settings=None):
    """The wiring every caller did by hand before the pipeline: spec -> plant (nonlinear if the
    file says so) -> linear design plant -> first mode -> strategy -> simulate -> score."""
    spec = load_plant_spec(plant)
    linear = build_plant(spec, gear=gear, engine_speed_rpm=rpm)
    simulated = linear
    if spec.nonlinear:
        from throttlectl.plant.nonlinear import build_nonlinear_plant

        simulated = build_nonlinear_plant(spec, gear=gear, engine_speed_rpm=rpm)
    strategy = load_controller(controller, first_mode=linear.modes().first_mode, plant=linear)
    result = simulate(simulated, strategy, manoeuvre, settings)
    return result, score(result)


NOISY = SimulationSettings(sensors=SensorSettings(noise_std_radps=0.2, seed=3))
CASES = [
    ("genta_ex31_1", None, None, "notch_auto", "ex31_1", None),
    ("genta_ex31_1", 3, 2500.0, "zv_auto", "tip_in_tip_out", None),
    ("genta_ex31_1", None, None, "mpc", "ex31_1", None),
    ("genta_ex31_1", None, None, "lqg", "ex31_1", NOISY),
    ("genta_ex31_1_nonlinear", None, None, "notch_auto", "ex31_1", None),
    ("genta_ex31_2", None, None, "ei_auto", "tip_in", None),
]


@pytest.mark.parametrize("plant, gear, rpm, controller, manoeuvre, settings", CASES)
def test_run_case_reproduces_the_hand_wiring(plant, gear, rpm, controller, manoeuvre, settings):
    ref, ref_scores = by_hand(plant, gear, rpm, controller, manoeuvre, settings)
    res = pipeline.run_case(Case(plant, gear, rpm, controller, manoeuvre, settings))
    assert set(res.scores) == set(ref_scores) == set(SCORE_KEYS)
    for key, value in ref_scores.items():
        got = res.scores[key]
        if key == "response_time_s" and not res.health.healthy:
            value = math.nan  # the pipeline reports no response time for an unhealthy run
        assert (math.isnan(got) and math.isnan(value)) or got == pytest.approx(value, rel=1e-12,
                                                                                 abs=1e-15)
    np.testing.assert_array_equal(res.signals["engine_torque_Nm"], ref.signals["engine_torque_Nm"])
    np.testing.assert_array_equal(res.signals["seat_accel_mps2"],
                                  ref_scores.seat_signals["seat_accel_mps2"])
    assert {k: v for k, v in res.diagnostics.items() if k not in WALL_CLOCK} == \
        {k: v for k, v in ref.diagnostics.items() if k not in WALL_CLOCK}
    assert res.metadata["plant_model"] == ref.metadata["plant_model"]


def test_the_run_record_is_passive_and_diagnostics_are_not_scores(ex31_1, tmp_path):
    res = pipeline.run_case(Case(ex31_1, strategy="mpc"))
    assert not hasattr(res.result, "scores")
    assert "seat_accel_mps2" not in res.result.signals  # the scoring step's, not the run's
    assert {"solver_failures", "constraint_violations"} <= set(res.result.diagnostics)
    assert not set(res.diagnostics) & set(res.scores)
    assert tuple(res.scores) == SCORE_KEYS
    # scoring is a separate, repeatable step on the record
    again = score(res.result)
    assert dict(again) == pytest.approx(dict(res.scores), nan_ok=True)
    out = res.save(tmp_path / "run")
    saved = json.loads((out / "scores.json").read_text())
    assert set(saved) == {"scores", "scores_below_resolution", "health", "responses",
                          "diagnostics", "events", "metadata"}
    assert set(saved["scores"]) == set(SCORE_KEYS)
    assert saved["diagnostics"]["solver_failures"] == res.diagnostics["solver_failures"]
    assert saved["metadata"]["design"]["first_mode_hz"] == pytest.approx(
        ex31_1.modes().first_mode.damped_frequency_hz)
    header = (out / "timeseries.csv").read_text().splitlines()[0].split(",")
    assert header[0] == "t_s" and "seat_accel_mps2" in header and "vehicle_accel_mps2" in header
    # the bare record saves without scores
    raw = res.result.save(tmp_path / "raw", plots=False)
    assert set(json.loads((raw / "run.json").read_text())) == {"events", "diagnostics", "metadata"}


def test_score_off_gives_no_scores(ex31_1):
    res = pipeline.run_case(Case(ex31_1, settings=SimulationSettings(score=False)))
    assert len(res.scores) == 0 and "seat_accel_mps2" not in res.signals


def test_seed_overrides_the_sensor_seed(ex31_1):
    noisy = SimulationSettings(sensors=SensorSettings(noise_std_radps=0.3, seed=1))
    a = pipeline.run_case(Case(ex31_1, strategy="active_damping", settings=noisy, seed=7))
    b = pipeline.run_case(Case(ex31_1, strategy="active_damping", settings=dataclasses.replace(
        noisy, sensors=dataclasses.replace(noisy.sensors, seed=7))))
    c = pipeline.run_case(Case(ex31_1, strategy="active_damping", settings=noisy))
    np.testing.assert_array_equal(a.signals["torque_command_Nm"], b.signals["torque_command_Nm"])
    assert not np.array_equal(a.signals["torque_command_Nm"], c.signals["torque_command_Nm"])
    assert a.metadata["seed"] == 7


def test_plants_are_built_once_per_point_and_rebuilt_when_the_file_changes(tmp_path):
    pipeline.clear_memo()
    a = pipeline.plant_point("genta_ex31_1", 2, 1500.0)
    assert pipeline.plant_point("genta_ex31_1", 2, 1500.0) is a
    assert pipeline.plant_point("genta_ex31_1", 3, 1500.0) is not a
    # a linear file: the linear flag names the same plant
    assert pipeline.plant_point("genta_ex31_1", 2, 1500.0, linear=True) is a
    car = tmp_path / "car.toml"
    text = (bundled_dir("plants") / "genta_ex31_1.toml").read_text()
    car.write_text(text)
    before = pipeline.plant_point(car).first_mode.damped_frequency_hz
    car.write_text(text.replace('name = "genta_ex31_1"', 'name = "car"').replace(
        "stiffness_Nm_per_rad = 975", "stiffness_Nm_per_rad = 500"))
    after = pipeline.plant_point(car)
    assert after.spec.name == "car"
    assert after.first_mode.damped_frequency_hz < before  # a softer clutch: rebuilt, not memoised
    ref = build_plant(load_plant_spec(car)).modes().first_mode.damped_frequency_hz
    assert after.first_mode.damped_frequency_hz == ref


def test_a_memoised_nonlinear_plant_runs_identically_twice():
    case = Case("genta_ex31_1_nonlinear", strategy="zv_auto", manoeuvre="tip_in")
    first, second = pipeline.run_case(case), pipeline.run_case(case)
    assert pipeline.prepare(case).point.simulated is pipeline.prepare(case).point.simulated
    np.testing.assert_array_equal(first.states, second.states)
    assert first.result.metadata["plant_model"] == "NonlinearSimPlant"


def test_linear_forces_the_linear_plant_of_a_nonlinear_file():
    res = pipeline.run_case(Case("genta_ex31_1_nonlinear", linear=True))
    assert res.metadata["plant_model"] == "LinearSimPlant"


def test_a_deliberate_design_mismatch(ex31_1):
    stiff = dataclasses.replace(ex31_1.spec, elements=tuple(
        dataclasses.replace(e, stiffness=2 * e.stiffness) if e.name == "clutch" else e
        for e in ex31_1.spec.elements))
    res = pipeline.run_case(Case(stiff, strategy="notch_auto", design_plant=ex31_1))
    nominal = ex31_1.modes().first_mode.damped_frequency_hz
    simulated = build_plant(stiff).modes().first_mode.damped_frequency_hz
    assert res.design["first_mode_hz"] == nominal != pytest.approx(simulated, rel=1e-3)


@pytest.mark.parametrize("case, match", [
    (Case("genta_ex31_1", strategy=3.5), "a case's strategy must be"),
    (Case("genta_ex31_1", strategy="nosuch"), "nosuch"),
    (Case("genta_ex31_1", gear=9), "gear 9 is outside"),
])
def test_bad_cases(case, match):
    with pytest.raises(SimulationError if "strategy must" in match else ValueError, match=match):
        pipeline.run_case(case)


def test_a_built_plant_is_not_moved_to_another_operating_point(ex31_1):
    with pytest.raises(SimulationError, match="already built in gear 2"):
        pipeline.run_case(Case(ex31_1, gear=3))


# ---- every study goes through run_case ----------------------------------------------------------
@pytest.fixture
def counted(monkeypatch):
    calls = []
    real = pipeline.run_case

    def counting(case):
        calls.append(case)
        return real(case)

    real_many = pipeline.run_cases

    def counting_many(cases):  # several cases: each through run_case, or stepped together
        cases, before = list(cases), len(calls)
        results = real_many(cases)
        if len(calls) == before:  # a batch (sim.batch): its cases count as run
            calls.extend(cases)
        return results

    monkeypatch.setattr(pipeline, "run_case", counting)
    monkeypatch.setattr(pipeline, "run_cases", counting_many)
    return calls


def test_compare_runs_each_strategy_through_run_case(counted):
    from throttlectl.studies.compare import compare

    comparison = compare("genta_ex31_1", ["none", "notch_auto", "zv_auto"], "ex31_1")
    assert len(counted) == 3 and comparison.names == ["none", "notch_auto", "zv_auto"]


def test_sweep_runs_each_case_through_run_case(counted):
    from throttlectl.studies.sweep import sweep

    result = sweep("genta_ex31_1", ["none", "zv_auto"], [1, 2], [1500.0], executor="serial")
    assert len(counted) == len(result.rows) == 4
    assert {(c.gear, c.strategy) for c in counted} == {(g, s) for g in (1, 2)
                                                       for s in ("none", "zv_auto")}


def test_tune_pareto_and_schedule_run_through_run_case(counted, ex31_1):
    from throttlectl.studies.fixed_vs_scheduled import fixed_vs_scheduled
    from throttlectl.studies.pareto import pareto_front
    from throttlectl.studies.tuning import tune

    res = tune(ex31_1, "notch", max_response_time_s=0.2, scan=5)
    assert len(counted) == len(res.points) >= 5
    counted.clear()
    pareto_front(ex31_1, ["lowpass1", "zv"], points=4)
    assert len(counted) == 8
    counted.clear()
    fixed_vs_scheduled("genta_ex31_1", "notch", [1, 2], [1500.0])
    assert len(counted) == 6  # none, fixed, scheduled at each point


def test_the_cli_simulate_goes_through_run_case(counted, capsys):
    from throttlectl.cli.main import main

    assert main(["simulate", "--controller", "zv_auto", "--json"]) == 0
    assert len(counted) == 1 and counted[0].strategy == "zv_auto"
    assert "diagnostics" in json.loads(capsys.readouterr().out)


# The composition root is the only place that wires a strategy to a plant and runs it.
WIRING = {"simulate", "load_controller", "load_controller_dict"}
ALLOWED = {"studies/pipeline.py", "sim/loop.py", "strategies/controller_file.py"}


def _calls(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Call):
            f = node.func
            names.add(f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute)
                      else "")
    return names


def test_nothing_but_the_pipeline_wires_and_runs_a_case():
    offenders = {str(p.relative_to(PACKAGE)): sorted(_calls(p) & WIRING)
                 for p in PACKAGE.rglob("*.py")
                 if str(p.relative_to(PACKAGE)) not in ALLOWED and _calls(p) & WIRING}
    assert offenders == {}


def test_lower_layers_never_import_studies_or_cli():
    lower = ("plant", "sim", "strategies", "evaluation", "io")
    offenders = []
    for layer in lower:
        for p in (PACKAGE / layer).rglob("*.py"):
            for node in ast.walk(ast.parse(p.read_text())):
                mods = ([node.module or ""] if isinstance(node, ast.ImportFrom) else
                        [a.name for a in node.names] if isinstance(node, ast.Import) else [])
                offenders += [(str(p.relative_to(PACKAGE)), m) for m in mods
                              if m.startswith(("throttlectl.studies", "throttlectl.cli"))]
    assert offenders == []


# ---- CSV: one header over every row --------------------------------------------------------------
def test_union_header_in_first_seen_order():
    rows = [{"a": 1, "b": 2.0}, {"a": 3, "c": "x", "b": math.nan}, {"d": 4}]
    assert union_keys(rows) == ["a", "b", "c", "d"]
    parsed = list(csv.DictReader(io.StringIO(rows_to_csv(rows))))
    assert parsed == [{"a": "1", "b": "2.0", "c": "", "d": ""},
                      {"a": "3", "b": "", "c": "x", "d": ""},
                      {"a": "", "b": "", "c": "", "d": "4"}]


def _csv(path):
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        return reader.fieldnames, list(reader)


def test_compare_out_with_a_filter_and_an_mpc(tmp_path, capsys):
    """``compare --controllers zv_auto,mpc --out x`` crashed after all the work (the CSV header
    came from the first row, a filter's, which has no solver diagnostics)."""
    from throttlectl.cli.main import main

    out = tmp_path / "x"
    assert main(["compare", "--controllers", "zv_auto,mpc", "--out", str(out)]) == 0
    header, rows = _csv(out / "comparison.csv")
    assert header[:2] == ["controller", "rank"] and {"solver_failures", *SCORE_KEYS} <= set(header)
    by_name = {r["controller"]: r for r in rows}
    assert by_name["zv_auto"]["solver_failures"] == "" and by_name["mpc"]["solver_failures"] == "0"
    data = json.loads((out / "comparison.json").read_text())
    assert all("solver_failures" not in r for r in data["results"])  # not among the scores
    assert [r["diagnostics"].get("solver_failures") for r in data["results"]
            if r["controller"] == "mpc"] == [0]


def test_sweep_with_none_then_mpc(tmp_path, capsys):
    """``sweep --controllers none,mpc`` crashed writing its CSV, for the same reason."""
    from throttlectl.cli.main import main

    out = tmp_path / "sw"
    assert main(["sweep", "--controllers", "none,mpc", "--gears", "2", "--rpm", "1500",
                 "--executor", "serial", "-o", str(out), "--json"]) == 0
    header, rows = _csv(out / "sweep.csv")
    assert header[:3] == ["gear", "engine_speed_rpm", "controller"]
    assert header.index("response_time_s") < header.index("solver_failures")
    assert [r["controller"] for r in rows] == ["none", "mpc"]
    assert rows[0]["solver_failures"] == "" and rows[1]["solver_failures"] != ""
    json.loads(capsys.readouterr().out)  # --json: standard JSON (no NaN)


# ---- the report's nonlinear plant ------------------------------------------------------------
def test_the_bundled_plant_by_name_gets_its_bundled_nonlinear_variant():
    from throttlectl.reporting.report import nonlinear_variant

    truth, why = nonlinear_variant(load_plant_spec("genta_ex31_1_si"))
    assert truth.name == "genta_ex31_1_nonlinear" and truth.nonlinear
    assert "genta_ex31_1_si (given by name)" in why
    # the ideal-torque-path book plant is not the nonlinear file's base: no variant, and why
    none, why = nonlinear_variant(load_plant_spec("genta_ex31_1"))
    assert none is None and "plus a [nonlinear] table" in why
    own, why = nonlinear_variant(load_plant_spec("genta_ex31_1_nonlinear"))
    assert own.name == "genta_ex31_1_nonlinear" and "own [nonlinear]" in why


def test_a_users_plant_sharing_a_bundled_name_gets_no_bundled_nonlinear_plant(tmp_path):
    """Issue 16 item 6: a user's ``genta_ex31_1.toml`` (a different car with the bundled name
    and stem) was reported with the bundled ``genta_ex31_1_nonlinear`` as "the same strategies on
    the nonlinear plant"."""
    from throttlectl.reporting.report import build_report, nonlinear_variant

    mine = tmp_path / "genta_ex31_1.toml"
    mine.write_text((bundled_dir("plants") / "genta_ex31_1.toml").read_text().replace(
        "stiffness_Nm_per_rad = 975", "stiffness_Nm_per_rad = 600"))
    spec = load_plant_spec(mine)
    assert spec.name == "genta_ex31_1"
    truth, why = nonlinear_variant(spec)
    assert truth is None and "not this file" in why
    # even an unchanged copy is the user's file, not the bundled plant given by name
    copy = tmp_path / "copy" / "genta_ex31_1.toml"
    copy.parent.mkdir()
    shutil.copy(bundled_dir("plants") / "genta_ex31_1.toml", copy)
    assert nonlinear_variant(load_plant_spec(copy))[0] is None
    out = build_report(str(mine), tmp_path / "rep", strategies=["none", "zv_auto"],
                       sweep_rpm=[1500.0], executor="serial")
    page = (out / "index.html").read_text()
    assert "nonlinear plant" not in page.split("No nonlinear section")[0].lower()
    assert "The same strategies on the nonlinear plant" not in page
    assert "No nonlinear section" in page and "not this file" in page


def test_a_users_file_with_its_own_nonlinear_table_is_its_own_truth(tmp_path):
    from throttlectl.reporting.report import nonlinear_variant

    mine = tmp_path / "car.toml"
    shutil.copy(bundled_dir("plants") / "genta_ex31_1_nonlinear.toml", mine)
    truth, why = nonlinear_variant(load_plant_spec(mine))
    assert Path(truth.path) == mine and "own [nonlinear]" in why


def test_a_bundled_variant_that_is_not_the_same_plant_is_refused(tmp_path, monkeypatch):
    from throttlectl.io import bundled
    from throttlectl.reporting import report

    plants = tmp_path / "plants"
    plants.mkdir()
    shutil.copy(bundled_dir("plants") / "genta_ex31_1.toml", plants / "base.toml")
    text = (bundled_dir("plants") / "genta_ex31_1_nonlinear.toml").read_text()
    nonlinear_tables = text[text.index("\n[nonlinear"):]
    same = 'extends = "base"\nname = "base_nonlinear"\nsource = "test"\n' + nonlinear_tables
    monkeypatch.setattr(bundled, "bundled_dir", lambda kind: tmp_path / kind)
    monkeypatch.setattr(report, "bundled_names",
                        lambda kind: sorted(p.stem for p in (tmp_path / kind).glob("*.toml")))
    (plants / "base_nonlinear.toml").write_text(same)
    truth, why = report.nonlinear_variant(load_plant_spec("base"))
    assert truth.name == "base_nonlinear" and "given by name" in why
    heavier = same.replace('source = "test"\n', 'source = "test"\n[vehicle]\nmass_kg = 1200.0\n')
    (plants / "base_nonlinear.toml").write_text(heavier)
    assert load_plant_spec("base_nonlinear").vehicle.mass == 1200.0
    truth, why = report.nonlinear_variant(load_plant_spec("base"))
    assert truth is None and "no bundled plant is the bundled base plus a [nonlinear]" in why


@pytest.mark.parametrize("controller", ["none", "notch_auto", "active_damping", "mpc"])
def test_an_engine_node_of_another_name_runs_every_kind_of_strategy(tmp_path, controller):
    # Signals are found by role: an engine node named "flywheel" gives the bundled plant's run
    # exactly (it crashed with KeyError 'engine_speed_radps' before).
    text = (bundled_dir("plants") / "genta_ex31_1.toml").read_text()
    renamed = (text.replace('name = "engine"\nrole = "engine"', 'name = "flywheel"\nrole = "engine"')
               .replace('nodes = ["engine", "gearbox"]', 'nodes = ["flywheel", "gearbox"]')
               .replace('name = "genta_ex31_1"', 'name = "flywheel_car"'))
    assert renamed.count('"flywheel"') == 2
    path = tmp_path / "flywheel_car.toml"
    path.write_text(renamed)
    got = pipeline.run_case(Case(str(path), strategy=controller)).scores
    ref = pipeline.run_case(Case("genta_ex31_1", strategy=controller)).scores
    for key in ("p2p_seat_accel_mps2", "residual_wd_rms_mps2", "response_time_s"):
        assert got[key] == pytest.approx(ref[key], rel=1e-9), key
