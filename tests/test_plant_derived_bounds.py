"""Search bounds derived from the plant's design mode (issue 11 item 5): tune, pareto and report
work on every bundled plant and on plants with 5 % and 10 % first-mode damping.

The damped plants are files extending genta_ex31_1_si, written to a temporary folder; their
damping is found by root finding on the modal analysis (not hard-coded): the clutch damping
alone gives 5 % (it cannot give 10 %: the damping ratio peaks at 8.66 % near 29 N m s/rad,
where the clutch locks and the wheel shafts carry the mode), so the 10 % plant damps the clutch
and both wheel shafts in proportion to their stiffness (c = beta k).
"""

from __future__ import annotations

import math

import pytest
from networks import ex31_1_dict, to_toml
from scipy.optimize import brentq

from throttlectl.errors import SimulationError
from throttlectl.plant.driveline import build_plant, load_plant
from throttlectl.plant.spec import parse_plant
from throttlectl.studies import pareto, pipeline, tuning
from throttlectl.studies.families import FAMILIES, NOTCH_MAX_DEPTH, check_bounds

P2P = "p2p_seat_accel_mps2"
SHAFTS = ("clutch", "wheel_shaft_1", "wheel_shaft_2")


def _elements(clutch_Nms_per_rad: float = 0.0, beta_s: float = 0.0) -> list[dict]:
    elements = ex31_1_dict()["elements"]
    for e in elements:
        c = (clutch_Nms_per_rad if e["name"] == "clutch" else 0.0) + (
            beta_s * e["stiffness_Nm_per_rad"] if e["name"] in SHAFTS else 0.0)
        if c > 0:
            e["type"] = "spring_damper"
            e["damping_Nms_per_rad"] = float(c)
    return elements


def _zeta(**damping) -> float:
    data = ex31_1_dict()
    data["elements"] = _elements(**damping)
    return build_plant(parse_plant(data)).modes().shuffle_mode.damping_ratio


def write_damped_plant(folder, name: str, **damping):
    """A plant file extending genta_ex31_1_si whose [[elements]] add the given damping."""
    path = folder / f"{name}.toml"
    path.write_text(to_toml({"extends": "genta_ex31_1_si", "name": name,
                             "elements": _elements(**damping)}))
    return path


@pytest.fixture(scope="module")
def damped_plants(tmp_path_factory):
    folder = tmp_path_factory.mktemp("damped")
    clutch = brentq(lambda c: _zeta(clutch_Nms_per_rad=c) - 0.05, 0.01, 10.0, xtol=1e-6)
    beta = brentq(lambda b: _zeta(beta_s=b) - 0.10, 1e-6, 0.05, xtol=1e-9)
    return {0.05: write_damped_plant(folder, "damped_5pct", clutch_Nms_per_rad=clutch),
            0.10: write_damped_plant(folder, "damped_10pct", beta_s=beta)}


def test_the_damped_plants_have_the_stated_first_mode_damping(damped_plants):
    for zeta, path in damped_plants.items():
        modes = load_plant(path).modes()
        assert modes.shuffle_mode is modes.first_mode
        assert modes.shuffle_mode.damping_ratio == pytest.approx(zeta, abs=1e-6)


def test_book_plant_bounds_are_the_former_constants():
    """On Example 31.1 (5.67 Hz, zeta 0.047, 10 ms) the derived bounds are the constants the
    families had before: the book plant's tuning is unchanged."""
    mode = pipeline.plant_point("genta_ex31_1").first_mode
    got = {name: fam.bounds(mode) for name, fam in FAMILIES.items()}
    assert got == {"lowpass1": (0.2, 20.0), "butterworth": (0.2, 20.0), "notch": (0.05, 3.0),
                   "zv": (0.7, 1.3), "zvd": (0.7, 1.3), "ei": (0.7, 1.3), "ei_vtol": (0.01, 0.2)}


@pytest.mark.parametrize("plant", ["genta_ex31_1", "genta_ex31_2", "genta_fig31_9b"])
def test_notch_width_lies_above_the_mode_damping_on_every_plant(plant):
    mode = pipeline.plant_point(plant).first_mode
    lo, hi = FAMILIES["notch"].bounds(mode)
    assert lo >= mode.damping_ratio / NOTCH_MAX_DEPTH > mode.damping_ratio and hi > lo


def test_given_bounds_are_checked_against_the_mode():
    mode = pipeline.plant_point("genta_ex31_2").first_mode  # zeta 0.0809
    with pytest.raises(SimulationError, match=r"family 'notch': pole_damping bounds \(0\.05, 3\) "
                                              r"must lie above the damping ratio 0\.0808\d* of "
                                              r"the 5\.6\d* Hz design mode.*default here is "
                                              r"\(0\.0851"):
        check_bounds(FAMILIES["notch"], (0.05, 3.0), mode)
    assert check_bounds(FAMILIES["notch"], (0.09, 2.0), mode) == (0.09, 2.0)
    # A shaper's design frequency must stay below the Nyquist frequency of the ECU rate.
    with pytest.raises(SimulationError, match=r"frequency_scale bound 1\.3 puts the design "
                                              r"frequency 7\.3\d* Hz.*Nyquist frequency 6\.25 Hz"):
        check_bounds(FAMILIES["zv"], (0.7, 1.3), mode, {"sample_time_s": 0.08})
    lo, hi = FAMILIES["zv"].bounds(mode, {"sample_time_s": 0.08})
    assert lo == 0.7 and hi * mode.natural_frequency_hz == pytest.approx(0.9 * 6.25)
    with pytest.raises(SimulationError, match=r"design mode \(5\.6\d* Hz\) lies within 0\.7x "
                                              r"of the Nyquist frequency 4\.167 Hz"):
        FAMILIES["zv"].bounds(mode, {"sample_time_s": 0.12})


def test_tune_rejects_bounds_below_the_mode_damping(damped_plants):
    with pytest.raises(SimulationError, match="must lie above the damping ratio 0.1"):
        tuning.tune(damped_plants[0.10], "notch", P2P, max_response_time_s=0.3,
                    bounds=(0.05, 3.0), scan=3)


@pytest.mark.parametrize("zeta", [0.05, 0.10])
def test_tune_and_pareto_on_damped_plants(damped_plants, zeta):
    """With the former constant bound 0.05 the 10 % plant's notch was an error before any run;
    with bounds from the mode both plants tune and give a front."""
    path = damped_plants[zeta]
    mode_zeta = load_plant(path).modes().shuffle_mode.damping_ratio
    res = tuning.tune(path, "notch", P2P, max_response_time_s=0.3, scan=5)
    assert res.bounds[0] == pytest.approx(max(0.05, mode_zeta / NOTCH_MAX_DEPTH), rel=1e-12)
    assert res.bounds[0] <= res.value <= res.bounds[1]
    assert res.scores["response_time_s"] <= 0.3 and math.isfinite(res.scores[P2P])
    assert res.controller["parameters"]["damping_ratio"] == pytest.approx(zeta, abs=1e-6)
    front = pareto.pareto_front(path, ["notch", "zv"], P2P, points=4)
    for fam in front.families.values():
        assert fam.front and all(math.isfinite(p[1]) for p in fam.points)
    notch_widths = [p[2] for p in front.families["notch"].points]
    assert min(notch_widths) == pytest.approx(max(0.05, mode_zeta / NOTCH_MAX_DEPTH), rel=1e-12)


@pytest.mark.parametrize("plant", ["genta_ex31_2", "clutch_damping_1.5"])
def test_report_succeeds(tmp_path, plant):
    """Issue 11, done when: `report genta_ex31_2` and `report` on the default plant with
    damping_Nms_per_rad = 1.5 on the clutch succeed (the smallest options that still run the
    report's Pareto sweep of lowpass1, butterworth, notch and zv on the plant's mode; the full
    reports were checked by hand)."""
    from throttlectl.cli.main import main

    if plant == "clutch_damping_1.5":
        plant = str(write_damped_plant(tmp_path, "clutch_damping_1_5", clutch_Nms_per_rad=1.5))
    out = tmp_path / "report"
    assert main(["report", plant, "-o", str(out), "--controllers", "none,notch_auto",
                 "--sweep-rpm", "1500"]) == 0
    html = (out / "index.html").read_text()
    assert "Comfort versus response time" in html  # the section of the Pareto sweep
