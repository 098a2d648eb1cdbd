"""Closed-form tests of throttlectl.evaluation.scores, of the ISO dose measures it uses and of the
seat model that feeds it."""

import math

import control
import numpy as np
import pytest

from throttlectl.evaluation import comfort

from throttlectl.evaluation import scores
from throttlectl.errors import InputFileError, SimulationError
from throttlectl.evaluation.seat import SeatModel, second_order_lowpass, seat_accelerations

FS_HZ = 1000.0


def _time(duration_s, fs_hz=FS_HZ):
    return np.arange(int(round(duration_s * fs_hz)) + 1) / fs_hz


def _second_order_step(t, t0, a_ss, zeta, fn_hz):
    """a_ss (1 - e^{-zeta wn tau} (cos wd tau + zeta/sqrt(1-zeta^2) sin wd tau)), tau = t - t0."""
    wn = 2 * math.pi * fn_hz
    wd = wn * math.sqrt(1 - zeta**2)
    tau = np.clip(t - t0, 0.0, None)
    return a_ss * (1 - np.exp(-zeta * wn * tau)
                   * (np.cos(wd * tau) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * tau)))


def _closed_form(a_ss, zeta, fn_hz):
    m = math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2))  # overshoot M
    fd = fn_hz * math.sqrt(1 - zeta**2)
    # First peak a_ss (1 + M) at pi/wd, first trough a_ss (1 - M^2) at 2 pi/wd.
    return {"overshoot": m, "decay_ratio": m**2, "frequency_hz": fd, "p2p": a_ss * (m + m**2)}


# (a_ss [m/s^2], zeta, fn [Hz], record [s]): records long enough for the oscillation to
# decay below 1e-5 of a_ss inside the steady window.
SECOND_ORDER_CASES = [(2.0, 0.2, 3.0, 8.0), (1.5, 0.1, 2.0, 12.0), (3.0, 0.35, 6.0, 4.0)]


@pytest.mark.parametrize("a_ss, zeta, fn_hz, duration_s", SECOND_ORDER_CASES)
def test_second_order_tip_in(a_ss, zeta, fn_hz, duration_s):
    t = _time(duration_s)
    a = _second_order_step(t, 0.5, a_ss, zeta, fn_hz)
    s = scores.score_manoeuvre(t, a, a, t_tip_in_s=0.5)
    ref = _closed_form(a_ss, zeta, fn_hz)
    assert s["overshoot"] == pytest.approx(ref["overshoot"], abs=1e-3)
    assert s["decay_ratio"] == pytest.approx(ref["decay_ratio"], abs=1e-3)
    assert s["tip_in_frequency_hz"] == pytest.approx(ref["frequency_hz"], rel=0.005)
    assert s["p2p_seat_accel_mps2"] == pytest.approx(ref["p2p"], abs=1e-3 * a_ss)
    assert math.isnan(s["p2p_seat_accel_tip_out_mps2"])
    assert math.isnan(s["tip_out_frequency_hz"])


@pytest.mark.parametrize("a_ss, zeta, fn_hz, duration_s", SECOND_ORDER_CASES)
def test_second_order_tip_out_mirrors_tip_in(a_ss, zeta, fn_hz, duration_s):
    # Tip-in at 0.5 s, tip-out (same dynamics, back to 0) after the tip-in has settled. The
    # tip-in scores must not see the tip-out (zero-phase filter look-ahead).
    t_out = 0.5 + duration_s
    t = _time(2 * duration_s + 0.5)
    a = (_second_order_step(t, 0.5, a_ss, zeta, fn_hz)
         - _second_order_step(t, t_out, a_ss, zeta, fn_hz))
    s = scores.score_manoeuvre(t, a, a, t_tip_in_s=0.5, t_tip_out_s=t_out)
    ref = _closed_form(a_ss, zeta, fn_hz)
    for key in ("tip_in_frequency_hz", "tip_out_frequency_hz"):
        assert s[key] == pytest.approx(ref["frequency_hz"], rel=0.005), key
    for key in ("p2p_seat_accel_mps2", "p2p_seat_accel_tip_out_mps2"):
        assert s[key] == pytest.approx(ref["p2p"], abs=1e-3 * a_ss), key
    assert s["overshoot"] == pytest.approx(ref["overshoot"], abs=1e-3)
    assert s["decay_ratio"] == pytest.approx(ref["decay_ratio"], abs=1e-3)


@pytest.mark.parametrize("tau_s, a0, a_ss", [(0.05, 0.0, 2.0), (0.2, 0.5, 2.5), (0.3, 1.0, -1.0)])
def test_first_order_response_time(tau_s, a0, a_ss):
    # a0 + (a_ss - a0)(1 - e^{-t/tau}) reaches 90 % of the way at tau ln 10; within 1 ms.
    t = _time(0.3 + 25 * tau_s)
    tau = np.clip(t - 0.3, 0.0, None)
    a = a0 + (a_ss - a0) * (1 - np.exp(-tau / tau_s))
    s = scores.score_manoeuvre(t, a, a, t_tip_in_s=0.3)
    assert s["response_time_s"] == pytest.approx(tau_s * math.log(10), abs=1e-3)
    # Monotone response: no oscillation to score; reported as the resolution, never 0.
    assert s["p2p_seat_accel_mps2"] == scores.P2P_RESOLUTION_MPS2
    assert s["overshoot"] == pytest.approx(0.0, abs=1e-6)
    assert math.isnan(s["decay_ratio"])
    assert math.isnan(s["tip_in_frequency_hz"])


def test_keys_and_types():
    t = _time(3.0)
    a = _second_order_step(t, 0.5, 1.0, 0.3, 4.0)
    s = scores.score_manoeuvre(t, a, a, 0.5, 2.0)
    assert tuple(s) == scores.SCORE_KEYS
    assert len(scores.SCORE_KEYS) == 20
    assert all(type(v) is float for v in s.values())


def test_iso_measures_of_sine_record():
    # Steady 4 Hz sine on the seat, 2 Hz on the back: weighted r.m.s. = |W(f)| A / sqrt 2
    # (1 %); Wd at 4 Hz and Wc at 2 Hz from ISO 2631-1 Tables 3 and 4: 0.512 and 1.012.
    t = _time(60.0)
    seat = 0.8 * np.sin(2 * math.pi * 4.0 * t)
    back = 0.6 * np.sin(2 * math.pi * 2.0 * t)
    s = scores.score_manoeuvre(t, seat, back, t_tip_in_s=0.0)
    assert s["iso_wd_rms_mps2"] == pytest.approx(0.512 * 0.8 / math.sqrt(2), rel=0.01)
    assert s["iso_wc_rms_mps2"] == pytest.approx(1.012 * 0.6 / math.sqrt(2), rel=0.01)
    # Weighted VDV of a sine ~ (3 (|W| A)^4 T / 8)^(1/4) (1 %). MTVV is not checked here:
    # the weighting's start-up transient in the first second rightly raises it ~4 %.
    aw = 0.512 * 0.8
    assert s["vdv_mps175"] == pytest.approx((3 * aw**4 * 60.0 / 8) ** 0.25, rel=0.01)


@pytest.mark.parametrize("amplitude, f_hz, duration_s", [(1.0, 2.0, 10.0), (0.3, 7.0, 3.0)])
def test_vdv_of_sine(amplitude, f_hz, duration_s):
    # VDV = (int (A sin wt)^4 dt)^(1/4) = (3 A^4 T / 8)^(1/4) over whole periods.
    t = np.arange(int(duration_s * FS_HZ)) / FS_HZ
    a = amplitude * np.sin(2 * math.pi * f_hz * t)
    assert comfort.vdv(t, a) == pytest.approx((3 * amplitude**4 * duration_s / 8) ** 0.25,
                                              rel=1e-9)


def test_mtvv_of_bursts():
    # Quiet record with a 5 Hz burst of amplitude A: a 3 s burst contains whole 1 s windows,
    # MTVV = A / sqrt 2; a 0.5 s burst fits in one window, MTVV = sqrt(A^2/2 * 0.5 / 1) = A/2.
    t = np.arange(int(10 * FS_HZ)) / FS_HZ
    amplitude = 0.7
    for length_s, expected in ((3.0, amplitude / math.sqrt(2)), (0.5, amplitude / 2)):
        burst = (t >= 4.0) & (t < 4.0 + length_s)
        a = np.where(burst, amplitude * np.sin(2 * math.pi * 5.0 * (t - 4.0)), 0.0)
        assert comfort.mtvv(t, a, 1.0) == pytest.approx(expected, rel=1e-6)
    with pytest.raises(SimulationError, match="integration_time_s"):
        comfort.mtvv(t, a, 20.0)


def test_peak_jerk_of_sine():
    # d/dt (A sin 2 pi f t) peaks at 2 pi f A; the 25 Hz low-pass leaves 2 Hz untouched.
    t = _time(5.0)
    a = 1.5 * np.sin(2 * math.pi * 2.0 * t)
    assert scores.peak_jerk(t, a) == pytest.approx(2 * math.pi * 2.0 * 1.5, rel=0.005)


def test_lowpass_removes_driveline_ringing():
    # 55 Hz through the forward-backward digital Butterworth (bilinear, pre-warped at fc):
    # |H|^2 = 1 / (1 + (tan(pi f/fs) / tan(pi fc/fs))^8). Amplitude from the r.m.s. over
    # 110 whole periods away from the ends; 1 %.
    t = _time(4.0)
    lp = scores.lowpass_fig31(t, np.sin(2 * math.pi * 55.0 * t))
    ratio = math.tan(math.pi * 55.0 / FS_HZ) / math.tan(math.pi * 25.0 / FS_HZ)
    expected = 1 / (1 + ratio**8)
    amplitude = math.sqrt(2 * np.mean(lp[1000:3000] ** 2))
    assert amplitude == pytest.approx(expected, rel=0.01)


class TestBadInput:
    t = _time(3.0)
    a = _second_order_step(t, 0.5, 1.0, 0.3, 4.0)

    def test_non_uniform_time(self):
        t = self.t.copy()
        t[1000:] += 2e-4
        with pytest.raises(SimulationError, match="uniformly"):
            scores.score_manoeuvre(t, self.a, self.a, 0.5)

    def test_lengths_differ(self):
        with pytest.raises(SimulationError, match="shape"):
            scores.score_manoeuvre(self.t, self.a, self.a[:-3], 0.5)

    @pytest.mark.parametrize("t_in, t_out", [(-0.1, None), (3.0, None), (5.0, None),
                                             (0.5, 0.4), (0.5, 3.5), (math.nan, None)])
    def test_event_outside_record_or_out_of_order(self, t_in, t_out):
        with pytest.raises(SimulationError, match="t_tip_"):
            scores.score_manoeuvre(self.t, self.a, self.a, t_in, t_out)

    def test_phase_shorter_than_steady_window(self):
        with pytest.raises(SimulationError, match="shorter than"):
            scores.score_manoeuvre(self.t, self.a, self.a, 0.5, 0.7)
        with pytest.raises(SimulationError, match="steady_window_s"):
            scores.score_manoeuvre(self.t, self.a, self.a, 0.5, steady_window_s=0.0)

    def test_sample_rate_too_low_for_iso_weighting(self):
        t = _time(3.0, fs_hz=200.0)
        with pytest.raises(SimulationError, match="sample rate"):
            scores.score_manoeuvre(t, np.zeros_like(t), np.zeros_like(t), 0.5)


# --- seat model -------------------------------------------------------------------------

def test_seat_back_ramp_response_closed_form():
    # Ramp of slope r from a steady a0 at t1 through wn^2/(s^2 + 2 zeta wn s + wn^2):
    # y = a0 + r [tau - 2 zeta/wn + e^{-zeta wn tau}(2 zeta/wn cos wd tau
    #     + (2 zeta^2 - 1)/wd sin wd tau)]. lsim is exact for piecewise-linear input.
    zeta, fn = 0.3, 7.0
    wn, wd = 2 * math.pi * fn, 2 * math.pi * fn * math.sqrt(1 - zeta**2)
    t = _time(2.0)
    a0, r, t1 = 0.8, 3.0, 0.5
    u = a0 + r * np.clip(t - t1, 0.0, None)
    tau = np.clip(t - t1, 0.0, None)
    expected = a0 + r * (tau - 2 * zeta / wn + np.exp(-zeta * wn * tau)
                         * (2 * zeta / wn * np.cos(wd * tau)
                            + (2 * zeta**2 - 1) / wd * np.sin(wd * tau)))
    attachment, back = seat_accelerations(t, u, SeatModel.default())
    np.testing.assert_allclose(attachment, u, rtol=0, atol=1e-12)
    np.testing.assert_allclose(back, expected, rtol=0, atol=1e-9)


def test_seat_starts_in_steady_state():
    t = _time(1.0)
    _, back = seat_accelerations(t, np.full_like(t, 1.7), SeatModel.default())
    np.testing.assert_allclose(back, 1.7, rtol=0, atol=1e-12)


def test_seat_model_requires_unit_dc_gain():
    with pytest.raises(SimulationError, match="DC gain"):
        SeatModel(attachment=control.tf([1.0], [1.0]), back=control.tf([2.0], [1.0, 1.0]))
    with pytest.raises(SimulationError, match="stable"):
        SeatModel(attachment=control.tf([-1.0], [1.0, -1.0]), back=control.tf([1.0], [1.0]))
    with pytest.raises(SimulationError, match="continuous"):
        SeatModel(attachment=control.tf([0.5], [1.0, -0.5], 0.01),
                  back=control.tf([1.0], [1.0]))


def test_seat_model_from_mapping():
    m = SeatModel.from_mapping(
        {"attachment": {"type": "unity"},
         "back": {"type": "second_order", "frequency_hz": 5.0, "damping_ratio": 0.5}},
        "car.toml")
    wn = 2 * math.pi * 5.0
    np.testing.assert_allclose(m.back.den[0][0], [1.0, wn, wn**2])
    assert abs(m.attachment(1j)) == 1.0
    unity = SeatModel.unity()
    assert abs(unity.back(10j)) == 1.0
    assert abs(second_order_lowpass(7.0, 0.3)(0)) == pytest.approx(1.0, rel=1e-12)


@pytest.mark.parametrize("table, field", [
    ({"bak": {"type": "unity"}}, "seat.bak"),
    ({"back": {"type": "secnd_order"}}, "seat.back.type"),
    ({"back": {"type": "second_order", "frequency_hz": 5.0}}, "seat.back.damping_ratio"),
    ({"back": {"type": "second_order", "frequency_hz": -5.0, "damping_ratio": 0.3}},
     "seat.back.frequency_hz"),
    ({"back": {"type": "unity", "frequency_hz": 5.0}}, "seat.back.frequency_hz"),
])
def test_seat_model_from_mapping_errors(table, field):
    with pytest.raises(InputFileError) as err:
        SeatModel.from_mapping(table, "car.toml", field_prefix="seat")
    assert err.value.field == field and err.value.source == "car.toml"


def test_late_rise_is_not_mistaken_for_pre_ringing():
    # A step response delayed by 80 ms: the zero-phase 25 Hz low-pass rings before the rise,
    # which must not count as the first oscillation (found on a lagged tip-in in 3rd gear).
    t = np.arange(0.0, 3.0, 1e-3)
    t_in, delay, zeta, wn = 0.2, 0.08, 0.05, 2 * np.pi * 7.0
    wd = wn * np.sqrt(1 - zeta**2)
    tau = np.clip(t - t_in - delay, 0.0, None)
    a = 0.9 * (1 - np.exp(-zeta * wn * tau) * (np.cos(wd * tau)
                                                + zeta / np.sqrt(1 - zeta**2) * np.sin(wd * tau)))
    a[t < t_in + delay] = 0.0
    result = scores.score_manoeuvre(t, a, a, t_in)
    first_peak = 0.9 * (1 + np.exp(-zeta * np.pi / np.sqrt(1 - zeta**2)))
    first_trough = 0.9 * (1 - np.exp(-2 * zeta * np.pi / np.sqrt(1 - zeta**2)))
    assert result["p2p_seat_accel_mps2"] == pytest.approx(first_peak - first_trough, rel=0.01)
    assert result["tip_in_frequency_hz"] == pytest.approx(wd / (2 * np.pi), rel=0.01)


# ---- issue 11 item 4: scores without artefacts ---------------------------------------------
def _spline_response(t, t0, knots):
    """A smooth response through ``(time after t0, value)`` knots, its extrema at the knots
    (PCHIP: monotone between knots)."""
    import scipy.interpolate

    x, y = zip(*knots)
    f = scipy.interpolate.PchipInterpolator(x, y)
    tau = np.clip(t - t0, x[0], x[-1])
    return np.where(t < t0, y[0], f(tau))


def test_decay_ratio_needs_two_peaks_beyond_the_steady_level():
    # Peak 1.2, trough 0.8, second maximum 0.95 *below* the steady level 1.0: the old score gave
    # (0.95 - 1) / (1.2 - 1) = -0.25; there are no two same-sign peaks, so NaN.
    t = _time(4.0)
    knots = [(0.0, 0.0), (0.1, 1.2), (0.2, 0.8), (0.3, 0.95), (0.4, 0.9), (0.6, 1.0), (3.5, 1.0)]
    s = scores.score_manoeuvre(t, _spline_response(t, 0.5, knots), np.zeros_like(t), 0.5)
    assert math.isnan(s["decay_ratio"])
    # p2p: first peak minus the trough after it.
    assert s["p2p_seat_accel_mps2"] == pytest.approx(0.4, abs=0.01)


def test_response_time_waits_for_the_torque_path():
    # A response already at its target at the event (e.g. a limit cycle in progress) is no
    # response: never shorter than the torque path's shortest delay.
    t = _time(3.0)
    a = 2.0 * (1 - np.exp(-np.clip(t - 0.3, 0, None) / 0.01))  # 90 % at 23 ms
    quick = scores.score_manoeuvre(t, a, a, 0.3)["response_time_s"]
    held = scores.score_manoeuvre(t, a, a, 0.3, dead_time_s=0.05)["response_time_s"]
    assert quick == pytest.approx(0.01 * math.log(10), abs=1e-3)
    assert held == pytest.approx(0.05, abs=1e-9)


@pytest.mark.parametrize("record, fast, expected", [
    (None, None, 0.0),
    ({"delay_s": 0.05, "fast": None}, None, 0.05),
    ({"delay_s": 0.05, "fast": {"delay_s": 0.02}}, None, 0.02),
])
def test_torque_path_dead_time_from_the_metadata(record, fast, expected):
    from throttlectl.evaluation.demand import torque_path_dead_time

    assert torque_path_dead_time({"simulated_torque_path": record}) == expected


def test_pure_tip_out_record_fills_the_tip_out_keys():
    a_ss, zeta, fn_hz = 1.5, 0.1, 4.0
    t = _time(6.0)
    a = a_ss - _second_order_step(t, 0.5, a_ss, zeta, fn_hz)  # falls from 1.5 to 0
    s = scores.score_manoeuvre(t, a, a, None, 0.5)
    assert math.isnan(s["p2p_seat_accel_mps2"]) and math.isnan(s["tip_in_frequency_hz"])
    ref = _closed_form(a_ss, zeta, fn_hz)
    assert s["p2p_seat_accel_tip_out_mps2"] == pytest.approx(ref["p2p"], abs=1e-3 * a_ss)
    assert s["p2p_seat_back_tip_out_mps2"] == pytest.approx(ref["p2p"], abs=1e-3 * a_ss)
    assert s["tip_out_frequency_hz"] == pytest.approx(ref["frequency_hz"], rel=0.005)


def test_p2p_below_resolution_is_the_bound_and_prints_as_such():
    # A shuffle of amplitude A on a step: p2p = A (1 + e^-...) falls continuously to the
    # resolution and stays there, never 0; tables print "< 0.001".
    t = _time(4.0)
    got = []
    for amplitude in np.geomspace(1e-2, 1e-5, 31):
        tau = np.clip(t - 0.5, 0, None)
        a = np.where(t >= 0.5, 1.0 - np.exp(-tau / 0.02), 0.0) \
            + amplitude * np.where(t >= 0.5, np.sin(2 * math.pi * 5 * tau) * np.exp(-tau), 0.0)
        got.append(scores.score_manoeuvre(t, a, a, 0.5)["p2p_seat_accel_mps2"])
    got = np.array(got)
    assert np.all(got >= scores.P2P_RESOLUTION_MPS2) and np.all(np.diff(got) <= 1e-12)
    assert got[-1] == scores.P2P_RESOLUTION_MPS2 and got[0] > 10 * scores.P2P_RESOLUTION_MPS2
    assert scores.format_score("p2p_seat_accel_mps2", got[-1]) == "< 0.001"
    assert scores.format_score("p2p_seat_accel_mps2", 0.0123) == "0.0123"
    assert scores.format_score("residual_wd_rms_mps2", 1e-4) == "0.0001"
    assert scores.format_score("overshoot", math.nan) == "n/a"
    s = scores.Scores({"p2p_seat_accel_mps2": got[-1], "p2p_seat_back_mps2": 0.2})
    assert s.below_resolution == ["p2p_seat_accel_mps2"]
