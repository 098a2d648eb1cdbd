"""Residual-vibration scores (issue 11 item 4): against an independent computation of the
ISO 2631-1 weighted r.m.s. and VDV, and on runs of the bundled plants."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate
import scipy.signal

from throttlectl.evaluation import residual, scores
from throttlectl.evaluation.demand import RigidBodyPath
from throttlectl.evaluation.seat import SeatModel, seat_accelerations
from throttlectl.studies.case import Case
from throttlectl.studies.pipeline import run_case

FS_HZ = 1000.0

# ISO 2631-1:1997 Table 3, written out here (not read from throttlectl.evaluation.comfort):
# band limiting f1, f2 [Hz] (Q = 1/sqrt 2), a-v transition f3, f4 [Hz] and Q4; f5 = f6 = inf.
ISO_TABLE3 = {"Wd": (0.4, 100.0, 2.0, 2.0, 0.63), "Wc": (0.4, 100.0, 8.0, 8.0, 0.63)}


def _iso_weighting(name):
    """Continuous W(s) = Hh Hl Ht of ISO 2631-1 Annex A as a scipy LTI system."""
    f1, f2, f3, f4, q4 = ISO_TABLE3[name]
    w1, w2, w3, w4 = (2 * math.pi * f for f in (f1, f2, f3, f4))
    q = 1 / math.sqrt(2)
    num = np.polymul(np.polymul([1, 0, 0], [w2**2]), np.polymul([1, w3], [w4**2 / w3]))
    den = np.polymul(np.polymul([1, w1 / q, w1**2], [1, w2 / q, w2**2]), [1, w4 / q4, w4**2])
    return scipy.signal.lti(num, den)


def _damped_sine(tau, amplitude, f_hz, zeta):
    wn = 2 * math.pi * f_hz
    return np.where(tau >= 0, amplitude * np.exp(-zeta * wn * tau)
                    * np.sin(wn * math.sqrt(1 - zeta**2) * np.clip(tau, 0, None)), 0.0)


def _independent(t_event, t_stop, amplitude, f_hz, zeta, name):
    """RMS and VDV of W * d over [t_event, t_stop] by lsim on a 20x finer grid and trapezoidal
    integration; d is the damped sine, zero before the event (the system at rest)."""
    tau = np.linspace(0.0, t_stop - t_event, int(round((t_stop - t_event) * 20 * FS_HZ)) + 1)
    _, y, _ = scipy.signal.lsim(_iso_weighting(name), _damped_sine(tau, amplitude, f_hz, zeta), tau)
    length = tau[-1]
    return (math.sqrt(scipy.integrate.trapezoid(y**2, tau) / length),
            scipy.integrate.trapezoid(y**4, tau) ** 0.25)


@pytest.mark.parametrize("name, f_hz, zeta", [("Wd", 5.66, 0.05), ("Wd", 1.5, 0.2),
                                              ("Wc", 5.66, 0.05), ("Wd", 12.0, 0.1)])
def test_event_residual_against_direct_integration(name, f_hz, zeta):
    # Seat = reference + a constant offset + a damped sine from the event on: the residual sees
    # only the damped sine (the offset goes with the pre-event level), whatever the reference.
    t = np.arange(int(4.0 * FS_HZ) + 1) / FS_HZ
    t_event, t_stop, amplitude = 1.0, 3.5, 0.3
    reference = 0.8 * (1 - np.exp(-np.clip(t - 0.9, 0, None) / 0.05)) + 0.1 * np.sin(t)
    seat = reference + 0.37 + _damped_sine(t - t_event, amplitude, f_hz, zeta)
    rms, vdv, _ = residual.event_residual(t, seat, reference, t_event, t_stop, name,
                                          max_alignment_s=0.0)
    ref_rms, ref_vdv = _independent(t_event, t_stop, amplitude, f_hz, zeta, name)
    # Aligning the reference can only lower the r.m.s.
    assert residual.event_residual(t, seat, reference, t_event, t_stop, name)[0] <= rms + 1e-15
    # Tustin at 1 kHz against the continuous weighting: measured within 5e-4 up to 12 Hz.
    assert rms == pytest.approx(ref_rms, rel=2e-3)
    assert vdv == pytest.approx(ref_vdv, rel=2e-3)


def test_no_deviation_no_residual_and_offsets_do_not_count():
    t = np.arange(int(3.0 * FS_HZ) + 1) / FS_HZ
    reference = np.where(t >= 1.0, 1.2, 0.0)
    for offset in (0.0, 0.5, -2.0):
        rms, vdv, shift = residual.event_residual(t, reference + offset, reference, 1.0, 3.0,
                                                  "Wd")
        assert rms == pytest.approx(0.0, abs=1e-12) and vdv == pytest.approx(0.0, abs=1e-12)


def test_a_pure_delay_is_aligned_away_and_the_unaligned_deviation_is_its_pulse():
    # Unaligned, a pure delay of the reference step is a rectangular deviation pulse: the
    # residual equals the independent weighted r.m.s. of that pulse (lsim of the ISO Wd) and
    # grows with the lag. Aligned (the default) the same response is no residual at all, at the
    # delay found: a lag is the response time's business.
    t = np.arange(int(3.0 * FS_HZ) + 1) / FS_HZ
    reference = np.where(t >= 1.0, 1.0, 0.0)
    got = []
    for lag in (0.05, 0.1, 0.2):
        seat = np.where(t >= 1.0 + lag, 1.0, 0.0)
        rms, _, _ = residual.event_residual(t, seat, reference, 1.0, 3.0, "Wd",
                                            max_alignment_s=0.0)
        tt = t[t >= 1.0] - 1.0
        pulse = np.where(tt < lag, -1.0, 0.0)
        _, y, _ = scipy.signal.lsim(_iso_weighting("Wd"), pulse, tt)
        assert rms == pytest.approx(math.sqrt(np.mean(y**2)), rel=0.02)
        got.append(rms)
        aligned, vdv, shift = residual.event_residual(t, seat, reference, 1.0, 3.0, "Wd")
        assert aligned == pytest.approx(0.0, abs=1e-12) and vdv == pytest.approx(0.0, abs=1e-12)
        assert shift == round(lag * FS_HZ)
    assert got[0] < got[1] < got[2]


def test_alignment_is_the_best_delay_of_all_searched():
    # The delay chosen (by correlation) is the minimum of the r.m.s. over every whole-sample
    # delay, each computed directly; a shaken, delayed and softened step.
    t = np.arange(int(3.0 * FS_HZ) + 1) / FS_HZ
    reference = np.where(t >= 0.5, 1.0, 0.0)
    seat = (np.interp(t - 0.123, t, 1 - np.exp(-np.clip(t - 0.5, 0, None) / 0.03))
            + 0.1 * np.sin(2 * np.pi * 5 * (t - 0.6)) * (t > 0.6) * np.exp(-(t - 0.6)))
    rms, _, shift = residual.event_residual(t, seat, reference, 0.5, 3.0, "Wd")
    direct = [residual.event_residual(t, seat, reference, 0.5, 3.0, "Wd", shift_samples=j)[0]
              for j in range(int(residual.MAX_ALIGNMENT_S * FS_HZ) + 1)]
    assert shift == int(np.argmin(direct))
    assert rms == pytest.approx(min(direct), rel=1e-9)


def test_air_path_torque_is_the_delayed_first_order_step():
    # A demand step through delay D and lag tau: 1 - exp(-(t - D) / tau) after D, exactly at the
    # samples (the lag is discretised exactly for a held input, the step is held).
    t = np.arange(0, 1.0, 1e-3)
    demand = np.where(t >= 0.2, 30.0, 5.0)
    got = residual.air_path_torque(t, demand, delay_s=0.05, time_constant_s=0.06)
    late = t - 0.2 - 0.05
    expected = 5.0 + 25.0 * (1 - np.exp(-np.clip(late, 0, None) / 0.06))
    np.testing.assert_allclose(got[t > 0.26], expected[t > 0.26], rtol=1e-9)
    assert np.all(got[t < 0.25] == 5.0)


def test_reference_is_the_rigid_car_with_the_demanded_torque():
    path = RigidBodyPath(0.032, -0.032)
    demand, road = np.array([10.0, 50.0]), np.array([3.0, 4.0])
    np.testing.assert_allclose(residual.reference_vehicle_accel(path, demand, road),
                               0.032 * (demand - road))


@pytest.fixture(scope="module")
def runs():
    return {c: run_case(Case("genta_ex31_1", strategy=c, manoeuvre="tip_in_tip_out"))
            for c in ("none", "notch_auto")}


def test_score_uses_the_demand_through_the_seat_model(runs):
    # The scored residual equals event_residual on the seat signals against the rigid-car
    # reference built by hand here from the record; the reference is the same for both strategies.
    refs = []
    for name, res in runs.items():
        r, s = res.result, res.scores
        path = RigidBodyPath.from_dict(r.metadata["rigid_body_path"])
        # genta_ex31_1's torque path is ideal: the reference torque is the demand itself.
        assert r.metadata["simulated_torque_path"]["ideal"]
        ref_vehicle = path.acceleration(r.signals["torque_demand_Nm"], r.signals["drag_torque_Nm"])
        ref_seat, _ = seat_accelerations(r.t_s, ref_vehicle, SeatModel.default())
        t_in, t_out = r.events["tip_in"], r.events["tip_out"]
        rms, vdv, _ = residual.event_residual(r.t_s, s.seat_signals["seat_accel_mps2"], ref_seat,
                                              t_in, t_out, "Wd")
        assert s["residual_wd_rms_mps2"] == pytest.approx(rms, rel=1e-12)
        assert s["residual_vdv_mps175"] == pytest.approx(vdv, rel=1e-12)
        refs.append(ref_seat)
    # The pedal map's demand does not depend on the strategy: neither does the reference (the
    # road load differs a little with the speed reached).
    np.testing.assert_allclose(refs[0], refs[1], atol=2e-3)


def test_pure_tip_out_is_scored_under_the_tip_out_keys():
    res = run_case(Case("genta_ex31_1", manoeuvre="tip_out"))
    s = res.scores
    for key in ("p2p_seat_accel_mps2", "p2p_seat_back_mps2", "residual_wd_rms_mps2",
                "residual_vdv_mps175", "residual_wc_rms_mps2", "overshoot",
                "tip_in_frequency_hz", "response_time_s"):
        assert math.isnan(s[key]), key
    for key in ("p2p_seat_accel_tip_out_mps2", "p2p_seat_back_tip_out_mps2",
                "residual_wd_rms_tip_out_mps2", "residual_vdv_tip_out_mps175",
                "residual_wc_rms_tip_out_mps2", "tip_out_frequency_hz"):
        assert math.isfinite(s[key]) and s[key] > 0, key
    # The unfiltered tip-out shuffles: its p2p is the tip-out of tip_in_tip_out's size.
    both = run_case(Case("genta_ex31_1", manoeuvre="tip_in_tip_out")).scores
    assert s["p2p_seat_accel_tip_out_mps2"] > 0.1
    assert both["p2p_seat_accel_tip_out_mps2"] > 0.1


def test_seat_back_scores_exist_and_follow_the_backrest(runs):
    none, notch = runs["none"].scores, runs["notch_auto"].scores
    for s in (none, notch):
        assert s["p2p_seat_back_mps2"] > 0 and s["residual_wc_rms_mps2"] > 0
    # The backrest resonance amplifies the shuffle: its p2p exceeds the attachment's.
    assert none["p2p_seat_back_mps2"] > none["p2p_seat_accel_mps2"]
    assert notch["p2p_seat_back_mps2"] < 0.2 * none["p2p_seat_back_mps2"]


def test_residual_keys_are_score_keys():
    for keys in residual.RESIDUAL_KEYS.values():
        assert set(keys.values()) <= set(scores.SCORE_KEYS)
