"""``throttlectl fit``: grey-box fitting of plant-file parameters to a log (issue 13 item 4).

Done-when: on the bundled synthetic log (the nonlinear truth plant with the clutch stiffness
k_f +25 % and the clutch damper's friction doubled, noise, quantisation, delays;
``tools/make_synthetic_log.py``) the fit recovers the stiffness within 3 % and the damping
within 20 %, ``check`` on the fitted plant gives the first-mode frequency within 1 % of the
log's, and the MDF4 and CSV forms give the same fit to 1e-9.
"""

from __future__ import annotations

import json
import re
import math
from pathlib import Path

import numpy as np
import pytest

from throttlectl.cli.main import main
from throttlectl.errors import PlantFileError
from throttlectl.plant.spec import load_plant_spec
from throttlectl.plant.variation import parameter_value, with_parameters
from throttlectl.studies.grey_box import noise_level

ROOT = Path(__file__).resolve().parent.parent
LOGS = ROOT / "logs"
PLANT = "genta_ex31_1_nonlinear"
STIFFNESS = "clutch.stiffness_Nm_per_rad+nonlinear.elements.clutch.drive_stiffness_Nm_per_rad[1]"
FRICTION = "nonlinear.elements.clutch.friction_torque_Nm"


def _json(capsys, argv):
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_fit_recovers_the_synthetic_logs_clutch(tmp_path, capsys):
    """The Done-when: stiffness within 3 %, damping (the damper's friction) within 20 %, and the
    fitted plant's shuffle within 1 % of the log's by ``check``."""
    nominal = load_plant_spec(PLANT)
    k_true = 1.25 * parameter_value(nominal, "clutch.stiffness_Nm_per_rad")
    friction_true = 2.0 * parameter_value(nominal, FRICTION)
    assert "friction_torque_Nm x2" in (LOGS / "synthetic_ex31_1.csv").read_text()[:2000]
    out = tmp_path / "fit"
    record = _json(capsys, ["fit", PLANT, "synthetic_ex31_1", "--params",
                            f"{STIFFNESS},{FRICTION}", "-o", str(out), "--json"])
    (k, friction) = record["parameters"]
    assert (k["name"], friction["name"]) == (STIFFNESS, FRICTION)
    assert k["initial"] == 975.0 and friction["initial"] == 2.0
    assert k["fitted"] == pytest.approx(k_true, rel=0.03)
    assert friction["fitted"] == pytest.approx(friction_true, rel=0.20)
    for p in (k, friction):  # a finite, small uncertainty, and both identifiable
        assert 0 < p["std_error"] < 0.1 * p["fitted"] and p["identifiable"]
    assert record["warnings"] == []
    assert record["residual_rms"] < record["residual_rms_initial"]
    assert 0.8 < record["residual_rms"] < 1.5  # normalised: about the noise
    corr = np.array(record["correlation"])
    np.testing.assert_allclose(corr, corr.T, atol=1e-12)
    assert abs(corr[0, 1]) < 0.95
    fm = record["first_mode_hz"]
    assert fm["fitted_plant"] == pytest.approx(fm["log"], rel=0.01)
    # the fitted plant file: extends the original, reads back to the fitted values
    fitted_file = out / f"{PLANT}_fitted.toml"
    text = fitted_file.read_text()
    assert 'extends = "genta_ex31_1_nonlinear"' in text and "+- " in text
    spec = load_plant_spec(fitted_file)
    for name in STIFFNESS.split("+"):
        assert parameter_value(spec, name) == k["fitted"]
    assert parameter_value(spec, FRICTION) == friction["fitted"]
    assert parameter_value(spec, "wheel_shaft_1.stiffness_Nm_per_rad") == 7500.0
    assert (out / "overlay.png").stat().st_size > 20_000
    # check on the fitted plant file: the first mode within 1 % of the log's
    check = _json(capsys, ["check", str(fitted_file), "synthetic_ex31_1", "--json"])
    f = check["events"]["tip_in"]["frequency_hz"]
    assert f["model"] == pytest.approx(f["log"], rel=0.01)


def test_mdf4_and_csv_give_the_same_fit(capsys):
    """The same samples in both forms: the fits agree to 1e-9 (the linear plant keeps it cheap;
    also a parameter starting at 0 with explicit bounds)."""
    argv = ["--params", "clutch.stiffness_Nm_per_rad,clutch.damping_Nms_per_rad", "--bounds",
            "clutch.damping_Nms_per_rad=0.5:20", "--linear", "--max-evaluations", "25", "--json"]
    a = _json(capsys, ["fit", PLANT, str(LOGS / "synthetic_ex31_1.csv"), *argv])
    b = _json(capsys, ["fit", PLANT, str(LOGS / "synthetic_ex31_1.mf4"), *argv])
    assert a["log_sha256"] != b["log_sha256"]
    for pa, pb in zip(a["parameters"], b["parameters"]):
        assert pb["fitted"] == pytest.approx(pa["fitted"], rel=1e-9)
        assert pb["std_error"] == pytest.approx(pa["std_error"], rel=1e-9)
    assert b["residual_rms"] == pytest.approx(a["residual_rms"], rel=1e-9)
    assert a["linear"] and a["parameters"][1]["initial"] == 0.0
    assert a["parameters"][0]["fitted"] != a["parameters"][0]["initial"]


def test_a_parameter_the_log_cannot_see_is_flagged(capsys):
    """On the linear plant the [nonlinear] table is ignored: its pre-sliding damping has no
    effect on the replay, and the fit says so."""
    presliding = "nonlinear.elements.clutch.presliding_damping_Nms_per_rad"
    record = _json(capsys, ["fit", PLANT, "synthetic_ex31_1", "--linear", "--params",
                            f"clutch.stiffness_Nm_per_rad,{presliding}", "--window", "0:1.5",
                            "--max-evaluations", "12", "--json"])
    flags = {p["name"]: p["identifiable"] for p in record["parameters"]}
    assert flags == {"clutch.stiffness_Nm_per_rad": True, presliding: False}
    assert record["window_s"] == [0.0, 1.5]
    assert any(w.startswith(presliding) and "not identifiable" in w
               for w in record["warnings"])


@pytest.mark.parametrize("params, extra, needle", [
    ("clutch.stifness_Nm_per_rad", [], "clutch.stifness_Nm_per_rad"),
    ("clutch.stiffness_Nm_per_rad,clutch.damping_Nms_per_rad", [], "clutch.damping_Nms_per_rad"),
    ("clutch.stiffness_Nm_per_rad", ["--bounds", "vehicle.mass_kg=900:1200"], "vehicle.mass_kg"),
    ("nonlinear.elements.clutch.drive_stiffness_Nm_per_rad[7]", [], "[7]"),
    ("clutch.stiffness_Nm_per_rad+nonlinear.elements.clutch.coast_stiffness_Nm_per_rad[1]", [],
     "same value"),
])
def test_bad_params_are_one_line_exit_2(capsys, params, extra, needle):
    assert main(["fit", PLANT, "synthetic_ex31_1", "--params", params, *extra]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err and err.startswith("throttlectl: error:")


def test_indexed_parameter_names():
    name = "nonlinear.elements.clutch.drive_stiffness_Nm_per_rad[1]"
    assert parameter_value(PLANT, name) == 975.0
    spec = with_parameters(PLANT, {name: 1200.0})
    assert spec.raw["nonlinear"]["elements"]["clutch"]["drive_stiffness_Nm_per_rad"] == [
        40.0, 1200.0, 3000.0]
    assert parameter_value(PLANT, "nonlinear.elements.clutch.drive_stiffness_Nm_per_rad[0]") == 40
    with pytest.raises(PlantFileError, match=r"drive_stiffness_Nm_per_rad\[0\] \.\."):
        parameter_value(PLANT, "nonlinear.elements.clutch.drive_stiffness_Nm_per_rad")
    # the format's own checks still apply (stages must stay within the plausible range)
    with pytest.raises(PlantFileError, match=re.escape(name)):
        with_parameters(PLANT, {name: -5.0})


def test_noise_level_of_white_noise_on_a_slow_signal():
    rng = np.random.default_rng(3)
    t = np.arange(0, 5, 0.005)
    y = 1500 + 100 * np.sin(2 * math.pi * 0.3 * t) + 1.5 * rng.standard_normal(t.size)
    assert noise_level(y) == pytest.approx(1.5, rel=0.08)
