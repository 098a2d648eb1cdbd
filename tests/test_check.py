"""``throttlectl check``: the shuffle estimator, the replay and the measured-vs-modelled record
(issue 13 item 3).

The estimator is checked on exact damped sinusoids (with and without noise); the replay on a log
that is the model's own run (``timeseries.csv``: measured and modelled must then agree to the
interpolation's precision); the CLI's record and figure on the bundled synthetic log.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from throttlectl.cli.main import main
from throttlectl.evaluation.oscillation import fit_damped_sinusoid, shuffle_window


@pytest.mark.parametrize("f_n, zeta, noise", [(5.66, 0.05, 0.0), (4.3, 0.12, 0.0),
                                              (5.2, 0.08, 0.03)])
def test_damped_sinusoid_fit_on_exact_signals(f_n, zeta, noise):
    rng = np.random.default_rng(7)
    h = 0.005
    t = np.arange(0.0, 1.2, h)
    w_n = 2 * math.pi * f_n
    w_d = w_n * math.sqrt(1 - zeta ** 2)
    y = (1.1 - 0.05 * t + 0.4 * np.exp(-zeta * w_n * t) * np.cos(w_d * t + 0.7)
         + noise * rng.standard_normal(t.size))
    fit = fit_damped_sinusoid(t, y)
    if noise == 0:  # exact model: the least-squares solution is the signal's own
        assert fit.natural_frequency_hz == pytest.approx(f_n, rel=1e-7)
        assert fit.damping_ratio == pytest.approx(zeta, rel=1e-6)
        assert fit.frequency_hz == pytest.approx(w_d / (2 * math.pi), rel=1e-7)
        assert fit.residual_rms < 1e-9
    else:  # 0.03 noise on a 0.4 ring-down: f to 0.5 %, zeta to 10 %, the noise recovered
        assert fit.natural_frequency_hz == pytest.approx(f_n, rel=5e-3)
        assert fit.damping_ratio == pytest.approx(zeta, rel=0.10)
        assert fit.residual_rms == pytest.approx(noise, rel=0.15)
    assert fit.amplitude == pytest.approx(0.4, rel=0.05 if noise else 1e-6)


def test_window_starts_at_the_first_extremum_after_the_event():
    t = np.arange(0.0, 3.0, 0.005)
    a = np.where(t >= 0.5, 1.0 - np.exp(-3 * (t - 0.5)) * np.cos(2 * math.pi * 5 * (t - 0.5)), 0)
    start, stop = shuffle_window(t, a, 0.5, +1.0, 1.2)
    k = np.flatnonzero((t >= 0.5) & (t < 1.1))
    assert start == pytest.approx(t[k[np.argmax(a[k])]]) and stop == 1.2
    start_out, _ = shuffle_window(t, -a, 0.5, -1.0)
    assert start_out == start


def test_check_of_a_plant_against_its_own_run_agrees(tmp_path, capsys):
    """A log that is the model's own replay of the bundled log: every measured quantity equals
    the modelled one to the interpolation's and the estimator's precision."""
    out = tmp_path / "run"
    assert main(["simulate", "genta_ex31_1_nonlinear", "--manoeuvre", "log:synthetic_ex31_1",
                 "--gear", "2", "--rpm", "1500.5125", "-o", str(out)]) == 0
    capsys.readouterr()
    assert main(["check", "genta_ex31_1_nonlinear", str(out / "timeseries.csv"), "--json"]) == 0
    record = json.loads(capsys.readouterr().out)
    assert set(record["events"]) == {"tip_in", "tip_out"}
    for event in record["events"].values():
        assert event["frequency_hz"]["model"] == pytest.approx(event["frequency_hz"]["log"],
                                                               rel=1e-4)
        assert event["damping_ratio"]["model"] == pytest.approx(event["damping_ratio"]["log"],
                                                                rel=1e-3)
        assert event["p2p_mps2"]["model"] == pytest.approx(event["p2p_mps2"]["log"], rel=1e-3)
    assert record["error_rms"]["vehicle_accel_mps2"] < 1e-3


def test_check_cli_on_the_bundled_log(tmp_path, capsys):
    out = tmp_path / "check"
    assert main(["check", "genta_ex31_1_nonlinear", "synthetic_ex31_1", "-o", str(out),
                 "--json"]) == 0
    record = json.loads(capsys.readouterr().out)
    saved = json.loads((out / "check.json").read_text())
    assert saved["events"] == record["events"]
    assert record["gear"] == 2 and record["engine_speed_rpm"] == pytest.approx(1500.5, abs=0.1)
    tip_in = record["events"]["tip_in"]
    # The log's clutch is 25 % stiffer than the nominal plant's: its shuffle is faster.
    assert tip_in["frequency_hz"]["log"] > 1.02 * tip_in["frequency_hz"]["model"]
    assert 4.0 < tip_in["frequency_hz"]["log"] < 7.0
    assert record["log_sha256"] and record["plant_sha256"]
    png = (out / "overlay.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000
    # the text form names the estimator and prints a row per event and quantity
    assert main(["check", "genta_ex31_1_nonlinear", "synthetic_ex31_1", "--linear"]) == 0
    text = capsys.readouterr().out
    assert "damped-sinusoid" in text and text.count("frequency_hz") == 2


def test_check_bad_plant_is_one_line_exit_2(capsys):
    assert main(["check", "no_such_plant", "synthetic_ex31_1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no_such_plant" in err
