"""Scheduling mode-based filters over gear and engine speed (issue 5, item 5)."""

from __future__ import annotations

import json

import pytest

from throttlectl.studies import fixed_vs_scheduled, scheduling
from throttlectl.errors import PlantFileError, SimulationError
from throttlectl.plant.driveline import build_plant
from throttlectl.plant.spec import load_plant_spec

RPMS = (1500.0, 2500.0, 3500.0)
P2P = "p2p_seat_accel_mps2"


@pytest.fixture(scope="module")
def spec():
    return load_plant_spec("genta_ex31_1")


@pytest.fixture(scope="module")
def mode_map(spec):
    return scheduling.first_mode_map(spec, None, RPMS)


def test_first_mode_map_matches_the_plant_and_rises_with_gear(spec, mode_map):
    assert mode_map.gears == (1, 2, 3, 4, 5) and mode_map.rpms == RPMS
    for (g, n), point in mode_map.points.items():
        first = build_plant(spec, gear=g, engine_speed_rpm=n).modes().first_mode
        assert point.natural_frequency_hz == first.natural_frequency_hz
        assert point.damped_frequency_hz == first.damped_frequency_hz
        assert point.damping_ratio == first.damping_ratio
    freq = mode_map.array("natural_frequency_hz")
    assert (freq[1:] > freq[:-1]).all()  # every speed: strictly rising with the gear
    # Engine speed mostly moves the damping (tire slip damping ~ 1/V): +2.5 % frequency at most,
    # damping up with speed in every gear.
    assert (freq.max(axis=1) / freq.min(axis=1) < 1.025).all()
    zeta = mode_map.array("damping_ratio")
    assert (zeta[:, 1:] > zeta[:, :-1]).all()
    # Gear 2 at 1500 rpm is Example 31.1's operating point.
    assert mode_map[(2, 1500.0)].natural_frequency_hz == pytest.approx(5.668, abs=1e-3)


def test_schedule_follows_the_mode_and_is_json(spec, mode_map, tmp_path):
    sched = scheduling.schedule(spec, "notch", None, RPMS, {"pole_damping": 0.8})
    for key, table in sched.entries.items():
        assert table == {"type": "notch", "parameters": {
            "frequency_hz": mode_map[key].natural_frequency_hz,
            "damping_ratio": mode_map[key].damping_ratio, "pole_damping": 0.8}}
    data = json.loads(json.dumps(sched.to_json(), allow_nan=False))
    assert data["plant_file_sha256"] == spec.file_hash and len(spec.file_hash) == 64
    assert data["tables"]["frequency_hz"][0][0] == mode_map[(1, 1500.0)].natural_frequency_hz
    assert len(data["entries"]) == 15 and data["versions"]["numpy"]
    # Look-up between grid speeds: linear in rpm, held outside.
    mid = sched.controller_at(3, 2000.0)["parameters"]
    lo, hi = (sched.controller(3, n)["parameters"] for n in (1500, 2500))
    assert mid["damping_ratio"] == pytest.approx(0.5 * (lo["damping_ratio"] + hi["damping_ratio"]))
    assert sched.controller_at(3, 900.0)["parameters"]["frequency_hz"] == lo["frequency_hz"]
    out = scheduling.save_schedule(sched, tmp_path / "s")
    assert {p.name for p in out.iterdir() if p.name != ".throttlectl-output"} == {"schedule.json", "first_mode_map.csv",
                                               "first_mode_map.png"}


def test_scheduled_notch_beats_the_fixed_one_in_first_gear(spec):
    # Fixed notch designed in gear 2 at 1500 rpm (5.67 Hz) against the scheduled one on gear 1's
    # 3.33 Hz mode. Measured on tip_in_tip_out (1 s hold, lag-and-delay actuator):
    # p2p 1.252 (fixed) vs 0.0445 (scheduled) m/s^2, ratio 28; unfiltered 1.996.
    res = fixed_vs_scheduled.fixed_vs_scheduled(spec, "notch", [1, 2], [1500.0], comfort=P2P)
    g1 = res.case(1, 1500.0)
    assert g1.scheduled[P2P] * 10.0 < g1.fixed[P2P]  # stated margin: a factor 10
    assert g1.ratio > 10.0
    assert g1.fixed[P2P] < g1.none[P2P]  # the off-tuned notch still helps a little
    assert g1.lost_cut > 0.5  # the fixed one forgoes over half of the unfiltered p2p
    # At the nominal point fixed and scheduled are the same filter.
    g2 = res.case(2, 1500.0)
    assert g2.fixed == g2.scheduled and g2.ratio == 1.0
    assert res.fixed_controller == res.schedule.controller(2, 1500.0)
    data = json.loads(json.dumps(res.to_json(), allow_nan=False))
    assert data["metadata"]["plant_file_sha256"] == spec.file_hash
    assert data["per_gear"]["1"]["worst_ratio"] == pytest.approx(g1.ratio)


@pytest.mark.parametrize("call, error, message", [
    (lambda s: scheduling.first_mode_map(s, [], RPMS), SimulationError, r"gear list is empty"),
    (lambda s: scheduling.first_mode_map(s, [1, 7], RPMS), SimulationError,
     r"gear 7 is outside the gear table \(1\.\.5\)"),
    (lambda s: scheduling.schedule(s, "notch", [0], RPMS), SimulationError, r"gear 0 is outside"),
    (lambda s: scheduling.schedule(s, "notch", [1, 1], RPMS), SimulationError, r"listed twice"),
    (lambda s: scheduling.schedule(s, "notch", [1], []), SimulationError,
     r"engine speed list is empty"),
    (lambda s: scheduling.schedule(s, "notch", [1], [0.0]), SimulationError,
     r"engine speed 0\.0 rpm must be a number > 0"),
    (lambda s: scheduling.schedule(s, "lowpass1", [1], RPMS), SimulationError,
     r"cannot schedule family 'lowpass1' \(a low-pass has no mode-dependent parameter"),
    (lambda s: scheduling.schedule(s, "nocth", [1], RPMS), SimulationError,
     r"cannot schedule family 'nocth'"),
    (lambda s: scheduling.schedule(s, "zv", [1], RPMS, {"pole_damping": 0.5}), SimulationError,
     r"family 'zv': unknown option 'pole_damping'"),
    (lambda s: fixed_vs_scheduled.fixed_vs_scheduled(s, "notch", [1], RPMS, nominal=(9, 1500)),
     SimulationError, r"gear 9 is outside"),
    (lambda s: fixed_vs_scheduled.fixed_vs_scheduled(s, "notch", [1], [2500.0], manoeuvre="ex31_1"),
     SimulationError, r"tip-in lasts until 2000 rpm, not above the start speed 2500 rpm"),
])
def test_bad_scheduling_input(spec, call, error, message):
    with pytest.raises(error, match=message):
        call(spec)


def test_plant_without_gear_table_is_refused(spec):
    import dataclasses

    no_gears = dataclasses.replace(spec, gearbox_ratios=())
    with pytest.raises(PlantFileError, match="needs a \\[gears\\] table"):
        scheduling.first_mode_map(no_gears, None, RPMS)


# ---- CLI -------------------------------------------------------------------------------------
def _run(argv):
    from throttlectl.cli import tuning as cli_tuning
    from throttlectl.cli.main import _Parser

    parser = _Parser(prog="schedule")
    cli_tuning.add_schedule_arguments(parser)
    return cli_tuning.run_schedule(parser.parse_args(argv))


def test_cli_schedule(tmp_path, spec):
    out = tmp_path / "sched"
    data = _run(["genta_ex31_1", "--family", "zv", "--gears", "1,2", "--rpm", "1500,3000",
                 "--json", "--out", str(out)])
    assert data["schedule"]["plant_file_sha256"] == spec.file_hash
    assert [c["gear"] for c in data["cases"]] == [1, 1, 2, 2]
    assert {p.name for p in out.iterdir() if p.name != ".throttlectl-output"} == {
        "schedule.json", "first_mode_map.csv", "first_mode_map.png", "fixed_vs_scheduled.json",
        "fixed_vs_scheduled.csv", "fixed_vs_scheduled.png"}
    text = _run(["--gears", "1,2,3", "--rpm", "1500", "--no-compare"])
    assert text.startswith("Scheduled notch for genta_ex31_1_si (pole_damping = 0.7)")  # the default plant
    with pytest.raises(SimulationError, match="gear 6 is outside the gear table"):
        _run(["--gears", "1,6", "--no-compare"])
    with pytest.raises(SimulationError, match="--gears: 'x' is not a valid int"):
        _run(["--gears", "1,x"])
    with pytest.raises(SimulationError, match="--pole-damping applies to the notch"):
        _run(["--family", "zv", "--pole-damping", "0.5"])
