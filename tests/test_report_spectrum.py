"""The report's seat-acceleration spectrum (issue 14, item 1): amplitudes against closed forms,
the ISO 2631-1 Wd weighting against its analogue Annex A transfer function, the shuffle peak at
the plant's first mode."""

from __future__ import annotations

import math

import numpy as np
import pytest

from throttlectl.errors import SimulationError
from throttlectl.evaluation.comfort import weighting
from throttlectl.reporting.spectrum import event_spectrum, tip_in_spectrum

FS_HZ = 1000.0


def _sine(f_hz, amp, t_end_s=12.0, offset=0.4):
    t = np.arange(0.0, t_end_s, 1.0 / FS_HZ)
    return t, offset + 0.05 * t + amp * np.sin(2 * math.pi * f_hz * t)


@pytest.mark.parametrize("f_hz", [3.0, 5.66, 9.2])
def test_a_sine_reads_its_amplitude_at_its_frequency(f_hz):
    t, a = _sine(f_hz, 0.3)
    s = event_spectrum(t, a, 2.0, 4.0, weighting=None)
    f_peak, amp = s.peak(1.0, 20.0)
    # Hann window, 8x zero padding: scalloping below 0.3 %; trend and offset removed
    assert amp == pytest.approx(0.3, rel=5e-3)
    assert abs(f_peak - f_hz) <= s.resolution_hz / 16 + 1e-12
    assert s.resolution_hz == pytest.approx(0.5, rel=1e-9)  # 1 / (2 s)


@pytest.mark.parametrize("f_hz", [1.0, 5.66, 16.0])
def test_the_wd_weighting_scales_a_sine_by_its_annex_a_factor(f_hz):
    # after 6 s the 0.4 Hz high-pass's start-up transient is gone; the digital Wd at 1 kHz
    # reads within 0.5 % of the analogue W(s) below 31.5 Hz (evaluation.comfort)
    t, a = _sine(f_hz, 0.3, offset=0.0)
    a -= 0.05 * t
    s = event_spectrum(t, a, 6.0, 12.0, weighting="Wd")
    w = abs(complex(weighting("Wd")(2j * math.pi * f_hz)))
    assert s.peak(0.5 * f_hz, 1.5 * f_hz)[1] == pytest.approx(0.3 * w, rel=1e-2)
    assert s.weighting == "Wd"


def test_bad_windows_are_errors():
    t, a = _sine(5.0, 0.3)
    with pytest.raises(SimulationError, match="holds 5 samples"):
        event_spectrum(t, a, 1.0, 1.005)
    bad = a.copy()
    bad[100] = np.nan
    with pytest.raises(SimulationError, match="NaN or infinite"):
        event_spectrum(t, bad, 1.0, 2.0)
    with pytest.raises(SimulationError, match="pad"):
        event_spectrum(t, a, 1.0, 2.0, pad=0)


def test_the_shuffle_peak_sits_at_the_first_mode_and_a_shaper_removes_it():
    from throttlectl.studies.compare import compare
    from throttlectl.studies.pipeline import plant_point

    mode = plant_point("genta_ex31_1_si", linear=True).design.modes().shuffle_mode
    run = compare("genta_ex31_1_si", ["none", "zv_auto"], "ex31_1", linear=True)
    none, zv = (tip_in_spectrum(r) for r in run.results)
    f_peak, amp = none.peak(3.0, 12.0)
    assert abs(f_peak - mode.damped_frequency_hz) <= none.resolution_hz / 2
    # the ZV shaper cancels the first mode: at least 20 dB less there
    at_mode = np.interp(mode.damped_frequency_hz, zv.frequency_hz, zv.amplitude_mps2)
    assert at_mode < 0.1 * amp
    # the window is the tip-in's: tip-in to tip-out
    ev = run.results[0].events
    assert none.resolution_hz == pytest.approx(1.0 / (ev["tip_out"] - ev["tip_in"]), rel=1e-3)


def test_the_spectrum_figure_draws(tmp_path):
    from PIL import Image

    from throttlectl.reporting.spectrum_plots import plot_seat_spectra

    t, a = _sine(5.0, 0.3)
    spectra = {n: event_spectrum(t, a * (k + 1), 2.0, 4.0) for k, n in
               enumerate(["none"] + [f"s{i}" for i in range(7)])}
    spectra["broken"] = None  # an unhealthy run: left out
    path = plot_seat_spectra(spectra, list(spectra), 5.66, tmp_path / "s.png")
    with Image.open(path) as im:
        # 8 strategies: two rows of at most 6 under the weighting row
        assert im.size[0] > 1000 and im.size[1] > 600
