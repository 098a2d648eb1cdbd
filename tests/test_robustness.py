"""Robustness studies: plant parameters by name (plant.variation), sampling, summary, CLI."""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pytest

from throttlectl.cli.main import main
from throttlectl.errors import PlantFileError
from throttlectl.plant.driveline import build_plant
from throttlectl.plant.spec import load_plant_spec
from throttlectl.plant.variation import (parameter_value, parse_range, variation_hash,
                                         with_parameters)
from throttlectl.studies import robustness as rb

PLANTS = Path(__file__).resolve().parents[1] / "plants"


@pytest.fixture(scope="module")
def si():
    return load_plant_spec("genta_ex31_1_si")


@pytest.fixture(scope="module")
def book():
    return load_plant_spec("genta_ex31_1")


# ---- names ----------------------------------------------------------------------------------
@pytest.mark.parametrize("name,value", [
    ("vehicle.mass_kg", 950.0),                       # a table
    ("engine.torque_path.delay_crank_deg", 360.0),    # a nested table, from the extending file
    ("engine.torque_path.time_constant_s", 0.060),
    ("engine.torque_path.spark.reserve_Nm", 6.0),
    ("tire.contact_half_length_m", 0.05),             # inherited from genta_ex31_1
    ("tire.magic_formula.K", 46.0),                   # an inline table
    ("operating_point.gear", 2),
    ("operating_point.engine_speed_rpm", 1500.0),
    ("clutch.stiffness_Nm_per_rad", 975.0),           # an element by name
    ("wheel_shaft_1.stiffness_Nm_per_rad", 7500.0),
    ("engine.inertia_kgm2", 0.125),                   # 'engine' is a table and a node: the node
    ("engine.max_torque_Nm", 40.0),                   # ... and here the table
    ("clutch.damping_Nms_per_rad", 0.0),              # left out of the file: the format's default
])
def test_parameter_value_by_name(si, name, value):
    got = parameter_value(si, name)
    assert got == value and type(got) is type(value)


@pytest.mark.parametrize("name,match", [
    ("clutch.stifness_Nm_per_rad", r"element 'clutch' has no 'stifness_Nm_per_rad'; did you mean "
                                   r"'clutch.stiffness_Nm_per_rad'"),
    ("clutc.stiffness_Nm_per_rad", r"no table, node or element 'clutc'.*did you mean "
                                   r"'clutch.stiffness_Nm_per_rad'"),
    ("vehicle.mass", r"the table 'vehicle' and the node 'vehicle' have no 'mass'; did you mean "
                     r"'vehicle.mass_kg'"),
    ("mass_kg", r"<table>.<key>.*did you mean 'vehicle.mass_kg'"),
    ("vehicle.free_wheel_inertias_kgm2", "not a number that can be varied"),
])
def test_unknown_parameter_names_the_file_and_the_parameter(si, name, match):
    with pytest.raises(PlantFileError, match=match) as info:
        with_parameters(si, {name: 1.0})
    assert info.value.source == si.path and info.value.field == name


@pytest.mark.parametrize("changes,match", [
    ({"vehicle.mass_kg": 1e9}, r"vehicle.mass_kg: = 1000000000.0: 1e\+09 is not a plausible "
                               r"value for a vehicle mass"),
    ({"operating_point.gear": 9}, r"operating_point.gear: = 9: gear 9 is outside the gear table"),
    ({"operating_point.gear": 2.5}, "operating_point.gear: takes whole numbers"),
    ({"clutch.stiffness_Nm_per_rad": math.nan}, "must be a finite number"),
])
def test_values_are_checked_as_in_the_file(si, changes, match):
    with pytest.raises(PlantFileError, match=match) as info:
        with_parameters(si, changes)
    assert str(info.value).startswith(si.path)


def test_ideal_torque_path_has_no_air_path_parameters(book):
    with pytest.raises(PlantFileError, match=r"engine.torque_path.delay_crank_deg: = 100.0: "
                                             r"model = \"ideal\" takes no air-path keys"):
        with_parameters(book, {"engine.torque_path.delay_crank_deg": 100.0})
    ranges, skipped = rb.parameter_ranges(book)
    assert [r.name for r in ranges] == ["clutch.stiffness_Nm_per_rad", "vehicle.mass_kg",
                                        "operating_point.gear"]
    assert [s["parameter"] for s in skipped] == ["engine.torque_path.delay_crank_deg",
                                                 "engine.torque_path.time_constant_s"]


# ---- values reach the plant -----------------------------------------------------------------
def test_varied_plant_equals_the_hand_edited_file(book, tmp_path):
    text = (PLANTS / "genta_ex31_1.toml").read_text()
    edited = (text.replace("stiffness_Nm_per_rad = 975.0", "stiffness_Nm_per_rad = 1267.5")
              .replace("mass_kg = 950.0", "mass_kg = 1400.0")
              .replace("gear = 2\n", "gear = 4\n"))
    assert edited.count("1267.5") == 1 and "mass_kg = 1400.0" in edited and "gear = 4\n" in edited
    path = tmp_path / "edited.toml"
    path.write_text(edited)
    by_hand = build_plant(load_plant_spec(path))
    varied_spec = with_parameters(book, {"clutch.stiffness_Nm_per_rad": 1267.5,
                                         "vehicle.mass_kg": 1400.0, "operating_point.gear": 4})
    varied = build_plant(varied_spec)
    assert varied_spec.gear == 4 and isinstance(varied_spec.gear, int)
    for matrix in ("M", "C", "K"):
        np.testing.assert_allclose(getattr(varied, matrix), getattr(by_hand, matrix), rtol=1e-13,
                                   atol=0)
    assert varied.modes().first_mode.damped_frequency_hz == pytest.approx(
        by_hand.modes().first_mode.damped_frequency_hz, rel=1e-13)
    nominal = build_plant(book, gear=4).modes().first_mode.damped_frequency_hz
    stiffer = build_plant(with_parameters(book, {"clutch.stiffness_Nm_per_rad": 1267.5}),
                          gear=4).modes().first_mode.damped_frequency_hz
    # The clutch is the softest spring of the first mode: +30 % raises its frequency, by at most
    # sqrt(1.3) (the two-inertia estimate, where the clutch would be the only compliance).
    assert nominal < stiffer < nominal * math.sqrt(1.3) * (1 + 1e-9)


def test_a_damping_the_file_leaves_out_can_be_set(si):
    varied = with_parameters(si, {"clutch.damping_Nms_per_rad": 1.5})
    clutch = next(e for e in varied.elements if e.name == "clutch")
    assert (clutch.type, clutch.damping, clutch.stiffness) == ("spring_damper", 1.5, 975.0)
    assert (build_plant(varied).modes().first_mode.damping_ratio
            > build_plant(si).modes().first_mode.damping_ratio)
    back = with_parameters(varied, {"clutch.damping_Nms_per_rad": 0.0})
    assert next(e for e in back.elements if e.name == "clutch").type == "spring"


def test_file_hash_names_the_base_and_the_variation(si):
    changes = {"vehicle.mass_kg": 1200.0, "operating_point.gear": 3}
    a = with_parameters(si, changes)
    expected = hashlib.sha256((si.file_hash + "\n" + json.dumps(
        {"operating_point.gear": 3, "vehicle.mass_kg": 1200.0}, sort_keys=True,
        separators=(",", ":"))).encode()).hexdigest()
    assert a.file_hash == expected == variation_hash(si.file_hash, changes)
    assert with_parameters(si, dict(reversed(changes.items()))).file_hash == a.file_hash
    assert with_parameters(si, {"vehicle.mass_kg": 1200.1}).file_hash != a.file_hash
    assert a.file_hash != si.file_hash and a.path == si.path


# ---- ranges ---------------------------------------------------------------------------------
def test_relative_and_absolute_ranges(si):
    r = parse_range(si, "clutch.stiffness_Nm_per_rad=-30%:+30%")
    assert (r.low, r.high, r.nominal, r.integer) == (682.5, 1267.5, 975.0, False)
    d = parse_range(si, "engine.torque_path.delay_crank_deg=-40%:+40%")
    assert (d.low, d.high) == (216.0, 504.0)
    m = parse_range(si, "vehicle.mass_kg=950:1400")
    assert (m.low, m.high) == (950.0, 1400.0)
    g = parse_range(si, "operating_point.gear=1:5")
    assert (g.low, g.high, g.integer) == (1, 5, True)


@pytest.mark.parametrize("text,match", [
    ("vehicle.mass_kg=950", "must be NAME=LOW:HIGH"),
    ("vehicle.mass_kg=a:b", "must be NAME=LOW:HIGH"),
    ("vehicle.mass_kg=-10%:1400", "both bounds relative"),
    ("vehicle.mass_kg=1400:950", "the low bound must be below the high one"),
    ("vehicle.mass_kg=1e8:2e8", "not a plausible value"),
    ("operating_point.gear=1.2:1.8", "holds no whole number"),
    ("clutch.stifness_Nm_per_rad=-30%:+30%", "did you mean 'clutch.stiffness_Nm_per_rad'"),
])
def test_bad_ranges(si, text, match):
    with pytest.raises(PlantFileError, match=match):
        parse_range(si, text)


# ---- sampling -------------------------------------------------------------------------------
def test_latin_hypercube_is_seeded_and_hits_every_stratum_once(si):
    ranges, _ = rb.parameter_ranges(si)
    n = 20
    a, b = rb.latin_hypercube(ranges, n, seed=7), rb.latin_hypercube(ranges, n, seed=7)
    assert a == b and rb.latin_hypercube(ranges, n, seed=8) != a
    for r in ranges:
        values = np.array([p[r.name] for p in a])
        if r.integer:  # 5 gears, 20 points: each gear in 4 strata, so exactly 4 times
            assert all(type(p[r.name]) is int for p in a)
            assert sorted(np.bincount(values)[1:]) == [4] * 5
        else:
            strata = np.floor((values - r.low) / (r.high - r.low) * n).astype(int)
            assert sorted(strata) == list(range(n))


def test_grid(si):
    ranges = [parse_range(si, "vehicle.mass_kg=950:1400"),
              parse_range(si, "operating_point.gear=1:5")]
    points = rb.grid(ranges, 9)
    assert len(points) == 9
    assert sorted({p["vehicle.mass_kg"] for p in points}) == [950.0, 1175.0, 1400.0]
    assert sorted({p["operating_point.gear"] for p in points}) == [1, 3, 5]


# ---- statistics -----------------------------------------------------------------------------
def _ranks(x):
    return np.argsort(np.argsort(x)).astype(float)


def test_summary_statistics_against_numpy():
    rng = np.random.default_rng(3)
    x1, x2 = rng.uniform(0, 1, 40), rng.uniform(0, 1, 40)
    cost = x1 ** 3 + 0.05 * x2 + 1.0
    runs = [{"sample": i, "controller": "c", "parameters": {"a": x1[i], "b": x2[i]},
             "scores": {"cost": cost[i], "decay_ratio": math.nan if i % 4 == 0 else x2[i],
                        "tip_in_frequency_hz": 5.0},
             "healthy": i % 5 != 0, "health": "ok"} for i in range(40)]
    s = rb.summarize("c", runs, ["a", "b"], "cost")
    assert set(s) == {"controller", "scores", "unhealthy_fraction", "sensitivity"}
    assert set(s["scores"]) == {"cost", "decay_ratio"}  # the frequency key is left out
    assert s["scores"]["cost"] == pytest.approx(
        {"median": np.median(cost), "p95": np.percentile(cost, 95), "worst": cost.max()},
        rel=1e-15)
    finite = x2[np.arange(40) % 4 != 0]
    assert s["scores"]["decay_ratio"] == pytest.approx(
        {"median": np.median(finite), "p95": np.percentile(finite, 95), "worst": finite.max()})
    assert s["unhealthy_fraction"] == pytest.approx(8 / 40)
    sens = s["sensitivity"]
    assert [e["parameter"] for e in sens] == ["a", "b"]
    for e, x in zip(sens, (x1, x2)):  # Spearman rho = Pearson r of the ranks (no ties)
        assert e["spearman_rho"] == pytest.approx(np.corrcoef(_ranks(x), _ranks(cost))[0, 1],
                                                  abs=1e-12)
        assert e["runs"] == 40


def test_constant_parameter_has_no_rho():
    runs = [{"parameters": {"a": 1.0}, "scores": {"c": float(i)}} for i in range(5)]
    assert rb.sensitivity(runs, ["a"], "c")[0]["spearman_rho"] is None


# ---- running --------------------------------------------------------------------------------
def test_reused_nominal_design_gives_the_numbers_of_a_fresh_one(si, monkeypatch):
    from throttlectl.studies import robustness_batch

    monkeypatch.setattr(robustness_batch, "_DESIGNS", {})
    jobs = [rb.SampleJob(i, {"clutch.stiffness_Nm_per_rad": k, "vehicle.mass_kg": m}, si,
                         ("active_damping", "mpc"), "tip_in_tip_out")
            for i, (k, m) in enumerate([(700.0, 1300.0), (1200.0, 1000.0)])]
    fresh = [r for j in jobs for r in rb.run_sample(j, reuse_designs=False)]
    reused = [r for j in jobs for r in rb.run_sample(j)]  # the second runs the first's designs
    assert len(robustness_batch._DESIGNS) == 2
    for a, b in zip(fresh, reused):
        assert a["healthy"] == b["healthy"]
        np.testing.assert_array_equal(list(a["scores"].values()), list(b["scores"].values()))


def test_design_is_made_on_the_nominal_plant():
    from throttlectl.studies.case import Case
    from throttlectl.studies.pipeline import run_case

    nominal = load_plant_spec("genta_ex31_1")
    varied = with_parameters(nominal, {"clutch.stiffness_Nm_per_rad": 682.5})
    res = run_case(Case(varied, gear=3, strategy=rb.nominal_design(nominal, "notch_auto", 3, None),
                        design_plant=nominal, label="notch_auto"))
    f_nominal = build_plant(nominal, gear=3).modes().first_mode.damped_frequency_hz
    assert res.design["first_mode_hz"] == pytest.approx(f_nominal, rel=1e-12)
    assert res.design["gear"] == 3
    assert res.design["plant_file_sha256"] == nominal.file_hash


def test_local_executor_gives_the_serial_numbers(book):
    kw = dict(vary=["vehicle.mass_kg=950:1400", "operating_point.gear=1:5"], samples=4, seed=2)
    serial = rb.robustness(book, ["none"], executor="serial", **kw)
    local = rb.robustness(book, ["none"], executor="local", workers=2, **kw)
    assert serial.to_json()["results"] == local.to_json()["results"]
    assert serial.rows() == local.rows()


# ---- command line ---------------------------------------------------------------------------
def test_cli_json_shape_and_outputs(capsys, tmp_path):
    out_dir = tmp_path / "rob"
    code = main(["robustness", "--controllers", "none,zv_auto", "--samples", "4", "--json",
                 "--executor", "serial", "-o", str(out_dir)])
    out, _ = capsys.readouterr()
    assert code == 0
    data = json.loads(out)
    assert [r["controller"] for r in data["results"]] == ["none", "zv_auto"]
    for r in data["results"]:
        assert set(r) == {"controller", "scores", "unhealthy_fraction", "sensitivity"}
        assert "p2p_seat_accel_mps2" in r["scores"]
        assert not any(k.endswith("_hz") for k in r["scores"])
        assert all(set(v) == {"median", "p95", "worst"} for v in r["scores"].values())
        assert {e["parameter"] for e in r["sensitivity"]} == {
            p["parameter"] for p in data["parameters"]}
        assert 0.0 <= r["unhealthy_fraction"] <= 1.0
    assert data["plant_file_sha256"] == load_plant_spec("genta_ex31_1_si").file_hash
    assert data["seed"] == 0 and data["samples"] == 4 and "numpy" in data["versions"]
    assert len(data["parameters"]) == 5 and data["skipped_parameters"] == []
    files = sorted(p.name for p in out_dir.iterdir() if not p.name.startswith("."))
    assert files == ["robustness.csv", "robustness.json", "robustness.png"]
    lines = (out_dir / "robustness.csv").read_text().splitlines()
    assert len(lines) == 1 + 4 * 2 and "clutch.stiffness_Nm_per_rad" in lines[0]
    saved = json.loads((out_dir / "robustness.json").read_text())
    assert saved["results"] == data["results"] and len(saved["runs"]) == 8


def test_cli_reports_skipped_parameters(capsys):
    code = main(["robustness", "genta_ex31_1", "--controllers", "none", "--samples", "2",
                 "--executor", "serial"])
    out, _ = capsys.readouterr()
    assert code == 0
    assert "skipped engine.torque_path.delay_crank_deg" in out
    assert "varied operating_point.gear: 1 to 5" in out


@pytest.mark.parametrize("argv,match", [
    (["--vary", "clutch.stifness_Nm_per_rad=-30%:+30%"], "did you mean"),
    (["--vary", "vehicle.mass_kg=lots"], "must be NAME=LOW:HIGH"),
    (["--vary", "vehicle.mass_kg=950:1400", "--vary", "vehicle.mass_kg=900:1000"], "varied twice"),
    (["--controllers", "none,nosuch"], "nosuch"),
    (["--samples", "0"], "--samples must be >= 1"),
    (["--executor", "cloud"], "unknown executor"),
])
def test_cli_bad_input_one_line_exit_2(capsys, tmp_path, argv, match):
    out_dir = tmp_path / "rob"
    args = ["robustness", "--executor", "serial", "--samples", "2"] + argv
    if "--controllers" not in argv:
        args += ["--controllers", "none"]
    code = main(args + ["-o", str(out_dir)])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and match in err
    assert not out_dir.exists()


def test_stiffness_the_truth_plant_replaces_is_not_varied_silently():
    nonlinear = load_plant_spec("genta_ex31_1_nonlinear")
    ranges, skipped = rb.parameter_ranges(nonlinear, linear=False)
    assert "clutch.stiffness_Nm_per_rad" not in [r.name for r in ranges]
    assert skipped[0]["parameter"] == "clutch.stiffness_Nm_per_rad"
    assert "[nonlinear.elements.clutch]" in skipped[0]["reason"]
    with pytest.raises(PlantFileError, match="changes only the linear plant"):
        rb.parameter_ranges(nonlinear, ["clutch.stiffness_Nm_per_rad=-30%:+30%"], linear=False)
    ranges, _ = rb.parameter_ranges(nonlinear, ["clutch.stiffness_Nm_per_rad=-30%:+30%"])
    assert ranges[0].name == "clutch.stiffness_Nm_per_rad"  # the linear plant sees it
