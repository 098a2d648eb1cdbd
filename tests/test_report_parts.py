"""The report's parts: the label table, series styles, the calibration table against the designs'
closed forms, the plant parameter table and its provenance marks."""

from __future__ import annotations

import math

import pytest

from throttlectl.evaluation.scores import SCORE_KEYS
from throttlectl.reporting import labels
from throttlectl.reporting.report_figures import MAX_SERIES, groups, series_styles


def test_every_score_has_a_human_label_with_its_unit():
    for key in SCORE_KEYS:
        assert key in labels.LABELS, key
        assert "_" not in labels.name_of(key)
    assert labels.label("residual_wd_rms_mps2") == "Residual vibration, tip-in (Wd r.m.s.) [m/s²]"
    assert labels.label("vdv_mps175") == "Vibration dose value (Wd) [m/s^1.75]"
    # outside the table: from the unit suffix, the project's one spelling
    assert labels.unit_of("clutch.stiffness_Nm_per_rad") == "N m/rad"
    assert labels.unit_of("vehicle.mass_kg") == "kg"
    assert labels.label("vehicle.mass_kg") == "Mass [kg]"


def test_series_styles_differ_in_colour_and_line_style_within_a_panel():
    styles = series_styles(MAX_SERIES)
    assert len({s["color"] for s in styles}) == MAX_SERIES
    assert len({str(s["linestyle"]) for s in styles}) == MAX_SERIES


@pytest.mark.parametrize("n", [1, 2, 6, 7, 13])
def test_groups_hold_at_most_six_with_the_reference_first(n):
    names = ["none"] + [f"s{i}" for i in range(n - 1)]
    out = groups(names)
    assert all(len(g) <= MAX_SERIES and g[0] == "none" for g in out)
    assert sorted({x for g in out for x in g}) == sorted(names)
    assert sum(len(g) - 1 for g in out) == n - 1  # every other strategy exactly once


def test_the_calibration_table_reads_the_designs():
    from throttlectl.reporting.calibration import calibration
    from throttlectl.studies.pipeline import design_strategy, plant_point

    point = plant_point("genta_ex31_1_si", linear=True)
    mode = point.design.modes().shuffle_mode
    notch = dict((p, v) for p, v, _u in calibration(design_strategy("notch_auto", point)))
    assert notch["notch frequency"] == pytest.approx(mode.natural_frequency_hz, rel=1e-9)
    assert notch["notch zero damping"] == pytest.approx(mode.damping_ratio, rel=1e-9)
    assert notch["pole damping (width)"] == pytest.approx(0.7, rel=1e-9)  # notch_auto.toml
    zv = {p: v for p, v, _u in calibration(design_strategy("zv_auto", point))}
    # ZV: impulses at 0 and half the damped period, gains 1/(1+K) and K/(1+K),
    # K = exp(-zeta pi / sqrt(1 - zeta^2)) (Singer & Seering)
    z, fn = zv["design damping"], zv["design frequency"]
    half_period_ms = 1e3 / (2 * fn * math.sqrt(1 - z * z))
    t = [float(x) for x in zv["impulse times"].split(",")]
    assert t[0] == 0.0 and t[1] == pytest.approx(half_period_ms, abs=0.01)
    k = math.exp(-z * math.pi / math.sqrt(1 - z * z))
    a = [float(x) for x in zv["impulse gains"].split(",")]
    assert a == pytest.approx([1 / (1 + k), k / (1 + k)], abs=1e-4)
    ad = calibration(design_strategy("active_damping", point))
    assert any(p.endswith("(auto)") for p, _v, _u in ad)  # the auto gain is said to be one
    for name in ("mpc", "lqg"):  # settings read as words, never as identifiers
        rows = calibration(design_strategy(name, point))
        assert rows and not [p for p, _v, _u in rows  # no unit suffix of an identifier
                             if any(w in p.split() for w in ("mps3", "mps2", "Nm", "per"))]
        assert dict((p, u) for p, _v, u in rows)["jerk limit (soft)"] == "m/s³"


def test_the_parameter_table_has_units_and_the_notes_marks():
    from throttlectl.plant.spec import load_plant_spec
    from throttlectl.reporting.plant_table import parameter_rows

    rows = {r[0]: r for r in parameter_rows(load_plant_spec("genta_ex31_1_si"))}
    # inherited from genta_ex31_1.toml: its source, its marks
    assert rows["elements.clutch.stiffness_Nm_per_rad"][1:] == (
        "975", "N m/rad", "source of genta_ex31_1.toml")
    assert rows["vehicle.mass_kg"][1:3] == ("950", "kg")
    assert rows["vehicle.air_density_kgpm3"][3] == "back-computed (genta_ex31_1.toml comment)"
    assert rows["gears.gearbox_ratios"][3].startswith("assumed: gears 1, 3, 4, 5")
    assert rows["engine.torque_path.delay_crank_deg"][3] == "typical (genta_ex31_1_si.toml notes)"
    # ASSUMED four lines below the field's name, in the same bullet
    assert rows["engine.torque_path.time_constant_s"][3] == "assumed (genta_ex31_1_si.toml notes)"
    assert rows["engine.torque_path.spark.reserve_Nm"][3] == "assumed (genta_ex31_1_si.toml notes)"
    # the spark path's own bullet (no mark) wins over the air path's TYPICAL delay_crank_deg
    assert rows["engine.torque_path.spark.delay_crank_deg"][3] == "source"


PLANT_WITH_MARKS = '''
extends = "genta_ex31_1"
name = "marked"
source = "a test"
notes = """
Lead text, no bullet: speed_exponent = 1 ASSUMED here is prose, not a bullet.
- time_constant_s = 0.05 at reference_speed_rpm = 1500: manifold lag, with a plenum of half the
  displacement, ASSUMED.
- delay_crank_deg = 360: induction to power stroke, TYPICAL.
- spark path, [engine.torque_path.spark]:
  - delay_crank_deg = 180: one firing interval (720 / 4 deg).
  - reserve_Nm = 5: MEASURED on the bench,
    over ten tip-ins.
- max_retard_Nm = 9: an unscoped bullet, ESTIMATED (the spark table has no bullet for it).
"""

[engine.torque_path]
model = "air_path"
delay_crank_deg = 360.0
delay_s = 0.010               # ESTIMATED from the throttle's step response
time_constant_s = 0.050
reference_speed_rpm = 1500.0
speed_exponent = 1.0          # tau ~ 1/n (mean-value model)

[engine.torque_path.spark]
reserve_Nm = 5.0
max_retard_Nm = 9.0
delay_crank_deg = 180.0

[vehicle]
# the mass of a small car with two occupants,
# TYPICAL
mass_kg = 1000.0

# a blank line ends a comment block: this ASSUMED marks nothing

frontal_area_m2 = 1.8
'''


def test_each_parameter_reads_its_own_marks_from_a_written_plant_file(tmp_path):
    from throttlectl.plant.spec import load_plant_spec
    from throttlectl.reporting.plant_table import parameter_rows

    path = tmp_path / "marked.toml"
    path.write_text(PLANT_WITH_MARKS)
    rows = {r[0]: r[3] for r in parameter_rows(load_plant_spec(str(path)))}
    tp = "engine.torque_path"
    assert rows[f"{tp}.time_constant_s"] == "assumed (marked.toml notes)"  # continuation line
    assert rows[f"{tp}.reference_speed_rpm"] == "assumed (marked.toml notes)"  # same bullet
    assert rows[f"{tp}.delay_crank_deg"] == "typical (marked.toml notes)"
    assert rows[f"{tp}.spark.delay_crank_deg"] == "source"  # its scoped bullet has no mark
    assert rows[f"{tp}.spark.reserve_Nm"] == "measured (marked.toml notes)"
    assert rows[f"{tp}.spark.max_retard_Nm"] == "estimated (marked.toml notes)"
    assert rows[f"{tp}.delay_s"] == "estimated (marked.toml comment)"
    assert rows[f"{tp}.speed_exponent"] == "source"
    assert rows["vehicle.mass_kg"] == "typical (marked.toml comment)"  # the block above
    assert rows["vehicle.frontal_area_m2"] == "source"
    # inherited: the base's marks and source
    assert rows["vehicle.rolling_radius_m"] == "source of genta_ex31_1.toml"
    assert rows["tire.vertical_load_N"] == "back-computed (genta_ex31_1.toml comment)"
