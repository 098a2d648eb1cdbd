"""Direction-dependent input shaper (issue 11 item 5): separate tip-in and tip-out designs.

Residual vibration after the tip-out is measured here as the r.m.s. of the vehicle acceleration
about its quadratic trend from 0.5 s to 2.0 s after the pedal release: by then every strategy's
torque command has settled at the engine braking torque (the shaper's last impulse is 0.09 s
after the release, the air path's lag 60 ms), so what is left is the driveline's free ringing.
"""

from __future__ import annotations

import numpy as np
import pytest

from throttlectl.errors import ControllerFileError
from throttlectl.plant.modes import modal_analysis
from throttlectl.plant.nonlinear import parse_nonlinear
from throttlectl.plant.nonlinear.stages import coast_linearisation, coast_plant, stage_index
from throttlectl.plant.spec import load_plant_spec
from throttlectl.strategies import shapers
from throttlectl.strategies.controller_file import load_controller_dict
from throttlectl.strategies.directional_shaper import DirectionalShaper
from throttlectl.studies.case import Case
from throttlectl.studies.pipeline import plant_point, run_case

NONLINEAR = "genta_ex31_1_nonlinear"


def _residual_after_tip_out(result, start_s=0.5, stop_s=2.0) -> float:
    t, a = result.t_s, result.signals["vehicle_accel_mps2"]
    t_out = result.events["tip_out"]
    w = (t >= t_out + start_s) & (t <= t_out + stop_s)
    trend = np.polyval(np.polyfit(t[w], a[w], 2), t[w])
    return float(np.sqrt(np.mean((a[w] - trend) ** 2)))


def _ring_hz(result, start_s=0.4, stop_s=2.0) -> float:
    """Mean frequency from the zero crossings about the quadratic trend."""
    t, a = result.t_s, result.signals["vehicle_accel_mps2"]
    t_out = result.events["tip_out"]
    sel = (t > t_out + start_s) & (t < t_out + stop_s)
    tt = t[sel]
    aa = a[sel] - np.polyval(np.polyfit(tt, a[sel], 2), tt)
    idx = np.nonzero(np.diff(np.sign(aa)))[0]
    zc = tt[idx] - aa[idx] * (tt[idx + 1] - tt[idx]) / (aa[idx + 1] - aa[idx])
    return (len(zc) - 1) / 2.0 / (zc[-1] - zc[0])


# ---- the strategy itself -----------------------------------------------------------------------
def _shaper_pair(ts=0.01):
    return (shapers.InputShaper.from_shaper(shapers.zv(5.67, 0.047), ts),
            shapers.InputShaper.from_shaper(shapers.zvd(4.30, 0.035), ts))


def _fir(shaper, x):
    """Independent: the shaper as a convolution of the demand with its taps (numpy)."""
    h = np.zeros(max(shaper.fir_delays) + 1)
    for d, g in zip(shaper.fir_delays, shaper.fir_gains):
        h[d] += g
    return np.convolve(x, h)[: len(x)]


def test_rising_and_falling_parts_are_shaped_by_their_own_shaper():
    up, down = _shaper_pair()
    ds = DirectionalShaper("zv/zvd", up, down)
    rng = np.random.default_rng(11)
    demand = np.concatenate([np.full(5, 3.0), np.linspace(3, 40, 12), np.full(30, 40.0),
                             np.linspace(40, -4, 7), np.full(40, -4.0),
                             3.0 + np.cumsum(rng.normal(0, 2, 60))])
    ds.reset(demand[0])
    got = np.array([ds.step(d) for d in demand])
    inc = np.diff(demand, prepend=demand[0])
    expected = demand[0] + _fir(up, np.cumsum(np.maximum(inc, 0))) + _fir(
        down, np.cumsum(np.minimum(inc, 0)))
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
    # A pure tip-in is the tip-in shaper's output exactly; the output settles on the demand.
    ds.reset(3.0)
    step_up = np.array([ds.step(40.0) for _ in range(40)])
    up.reset(3.0)
    np.testing.assert_allclose(step_up, [up.step(40.0) for _ in range(40)], atol=1e-12)
    assert step_up[-1] == pytest.approx(40.0, abs=1e-12)


def test_controller_file_keys_and_errors():
    mode = plant_point("genta_ex31_1").first_mode
    plant = plant_point("genta_ex31_1").design
    single = load_controller_dict({"type": "zv"}, mode, plant=plant)
    assert isinstance(single, shapers.InputShaper)
    # Without [nonlinear], "auto" of the tip-out is the design mode: both halves are the same.
    both = load_controller_dict({"type": "ei", "parameters": {"tip_out_frequency_hz": "auto"}},
                                mode, plant=plant)
    assert both.tip_out.shaper == both.tip_in.shaper
    given = load_controller_dict({"type": "zv", "parameters": {"tip_out_frequency_hz": 4.0,
                                                               "tip_out_damping_ratio": 0.03}},
                                 mode, plant=plant)
    assert (given.tip_out.shaper.natural_frequency_hz, given.tip_out.shaper.damping_ratio) == (
        4.0, 0.03)
    with pytest.raises(ControllerFileError, match="parameters.tip_out_model: only with "
                                                  "tip_out_frequency_hz"):
        load_controller_dict({"type": "zv", "parameters": {"tip_out_model": "loaded"}}, mode,
                             plant=plant)
    with pytest.raises(ControllerFileError, match="parameters.tip_out_model: expected one of "
                                                  "loaded, coast_stage"):
        load_controller_dict({"type": "zv", "parameters": {"tip_out_frequency_hz": "auto",
                                                           "tip_out_model": "stuck"}},
                             mode, plant=plant)
    with pytest.raises(ControllerFileError, match=r"parameters.tip_out_frequency_hz: .*Nyquist"):
        load_controller_dict({"type": "zv", "parameters": {"tip_out_frequency_hz": 60.0}}, mode,
                             plant=plant)


# ---- the tip-out models on the nonlinear plant -------------------------------------------------
def test_coast_stage_and_loaded_models():
    spec = load_plant_spec(NONLINEAR)
    # M_f = -4 N m lies on the coast side's second stage (150 N m/rad), past the pre-damper
    # (0.6 N m at 0.015 rad); 40 N m on the drive side's second, 68.9 N m ends it.
    damper = parse_nonlinear(spec).elements["clutch"]
    assert stage_index(damper, -4.0) == ("coast", 1)
    assert stage_index(damper, 40.0) == ("drive", 1)
    assert stage_index(damper, 0.3) == ("drive", 0)
    assert stage_index(damper, 70.0) == ("drive", 2)
    coast = coast_plant(spec).modes().shuffle_mode
    # The file's notes: the coast stage was chosen for 4.30 Hz (5.66 Hz on the drive stage).
    assert coast.damped_frequency_hz == pytest.approx(4.30, rel=5e-3)
    loaded = modal_analysis(coast_linearisation(spec)).shuffle_mode
    assert loaded.damped_frequency_hz == pytest.approx(6.03, rel=5e-3)  # friction in stick
    assert coast_plant(load_plant_spec("genta_ex31_1_si")) is None


def test_direction_dependent_shaper_lowers_the_tip_out_vibration():
    """On genta_ex31_1_nonlinear (SI air path, engine braking -4 N m) the tip-out's swing stays
    within the clutch damper's friction torque: the damper sticks and the driveline rings at
    ~6.0 Hz, the loaded linearisation's frequency (6.03 Hz), not at the coast stage's 4.30 Hz.
    A ZV shaper whose tip-out half is designed on the loaded model leaves less residual
    vibration after the tip-out than the single 5.67 Hz design (measured 0.0107 against 0.0118
    m/s^2 r.m.s.), with the same tip-in; one designed on the sliding coast stage leaves more
    (measured 0.0139)."""
    def run(params):
        return run_case(Case(NONLINEAR, strategy={"type": "zv", "parameters": params},
                             manoeuvre="tip_in_tip_out"))

    single = run({})
    loaded = run({"tip_out_frequency_hz": "auto", "tip_out_damping_ratio": "auto"})
    sliding = run({"tip_out_frequency_hz": "auto", "tip_out_model": "coast_stage"})
    assert loaded.strategy.tip_out.shaper.natural_frequency_hz == pytest.approx(6.05, rel=5e-3)
    assert sliding.strategy.tip_out.shaper.natural_frequency_hz == pytest.approx(4.30, rel=5e-3)
    r_single, r_loaded, r_sliding = (_residual_after_tip_out(x.result)
                                     for x in (single, loaded, sliding))
    assert r_loaded < 0.95 * r_single
    assert r_sliding > r_single
    # The tip-in is the same design in all three.
    assert loaded.scores["p2p_seat_accel_mps2"] == pytest.approx(
        single.scores["p2p_seat_accel_mps2"], rel=1e-9)
    # The ring the tip-out leaves is the stuck damper's, as the loaded model says.
    ring = _ring_hz(single.result)
    assert ring == pytest.approx(6.03, rel=0.1) and ring > 1.3 * 4.30
    assert all(x.health.healthy for x in (single, loaded, sliding))
