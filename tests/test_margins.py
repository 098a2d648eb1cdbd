"""Loop margins at the engine-torque input (issue 11, item 2) and active damping's margin rule.

Independent checks:

* closed forms of a sampled integrator with a pure delay under proportional feedback
  (``L(z) = g z^-m / (z - 1)``, ``g = K_p Ts / J``): phase crossover ``theta = pi / (2m + 1)``,
  ``GM = 2 sin(theta / 2) / g``; gain crossover ``theta_c = 2 asin(g / 2)``,
  ``PM = pi / 2 - (m + 1/2) theta_c``, delay margin ``PM / (theta_c / Ts)``; disk margin
  ``alpha = min 2 |1 + L| / |1 - L|`` and ``Ms = max |1 / (1 + L)|`` from the closed-form ``L``;
* the loop of the real plant against scipy's own ZOH discretisation of the driveline;
* the MPC's LQR gain against ``control.dlqr``;
* every feedback strategy's linear controller against the strategy stepped with small inputs.
"""

from __future__ import annotations

import json
import math

import control
import numpy as np
import pytest
import scipy.signal

from throttlectl.cli.main import main
from throttlectl.evaluation.margins import (frequency_grid, loop_transfer, margins,
                                            plant_loop_model, strategy_margins)
from throttlectl.evaluation.responses import acceleration_responses, frequencies_hz
from throttlectl.plant.torque_path import TorquePath, TorqueRequest
from throttlectl.strategies.active_damping_file import fast_leads
from throttlectl.strategies.feedback import ActiveDamping
from throttlectl.strategies.mpc.problem import augmented_dynamics, move_weights, stage_weight
from throttlectl.studies.pipeline import design_strategy, plant_point

TS = 0.01


def integrator_with_delay(J: float, m: int) -> control.StateSpace:
    """``w[k+1] = w[k] + Ts / J u[k - m]`` (an inertia J driven through m samples of delay),
    with the loop plant's signal names; the wheel does not move."""
    n = 1 + m
    A = np.zeros((n, n))
    B = np.zeros((n, 1))
    A[0, 0] = 1.0
    if m == 0:
        B[0, 0] = TS / J
    else:
        B[1, 0] = 1.0
        for i in range(1, m):
            A[i + 1, i] = 1.0
        A[0, m] = TS / J
    C = np.zeros((3, n))
    C[0, 0] = 1.0
    return control.ss(A, B, C, np.zeros((3, 1)), TS, inputs=["air_request"],
                      outputs=["engine_speed_radps", "wheel_speed_radps", "vehicle_accel_mps2"])


@pytest.mark.parametrize("kp, J, m", [(4.0, 0.2, 3), (10.0, 0.5, 1), (2.0, 0.1, 5)])
def test_margins_of_a_delayed_integrator_match_the_closed_forms(kp, J, m):
    G = integrator_with_delay(J, m)
    K = ActiveDamping(kp, sample_time_s=TS).linear_controller()
    L = loop_transfer(G, K)
    got = margins(L)
    g = kp * TS / J
    theta180 = math.pi / (2 * m + 1)
    theta_c = 2 * math.asin(g / 2)
    pm = math.pi / 2 - (m + 0.5) * theta_c
    assert got.gain_margin_db == pytest.approx(20 * math.log10(2 * math.sin(theta180 / 2) / g),
                                               abs=1e-3)
    assert got.phase_crossover_hz == pytest.approx(theta180 / (2 * math.pi * TS), rel=1e-4)
    assert got.phase_margin_deg == pytest.approx(math.degrees(pm), abs=1e-2)
    assert got.delay_margin_s == pytest.approx(pm / (theta_c / TS), rel=1e-4)
    # Disk margin and peak sensitivity from the closed-form L on a fine grid.
    th = np.linspace(1e-4, math.pi * 0.9995, 400_001)
    Lz = g * np.exp(-1j * m * th) / (np.exp(1j * th) - 1)
    assert got.disk_margin["alpha"] == pytest.approx(np.min(2 * np.abs(1 + Lz) / np.abs(1 - Lz)),
                                                     rel=2e-3)
    assert got.peak_sensitivity == pytest.approx(np.max(np.abs(1 / (1 + Lz))), rel=2e-3)
    # Stable exactly when the gain margin is positive (gain below the critical one).
    assert got.closed_loop_stable


def test_a_gain_beyond_the_gain_margin_is_unstable():
    G = integrator_with_delay(0.2, 3)
    gm = 2 * math.sin(math.pi / 14) / (4.0 * TS / 0.2)
    for factor, stable in ((0.98, True), (1.02, False)):
        K = ActiveDamping(4.0 * gm * factor, sample_time_s=TS).linear_controller()
        assert margins(loop_transfer(G, K)).closed_loop_stable is stable


def test_loop_of_the_driveline_matches_an_independent_discretisation():
    plant = plant_point("genta_ex31_1", linear=True).design
    path = TorquePath(delay_s=0.03)                         # 3 whole samples, no lag
    G = plant_loop_model(plant, TS, path)
    ad = ActiveDamping(5.0, sample_time_s=TS)
    L = loop_transfer(G, ad.linear_controller())
    sys = plant.control_oriented
    rows = [list(sys.output_labels).index(k) for k in ("engine_speed_radps",
                                                       "hub_1_speed_radps", "hub_2_speed_radps")]
    C = sys.C[rows[0]] - 0.5 * (sys.C[rows[1]] + sys.C[rows[2]])   # engine - mean hub speed
    Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete((sys.A, sys.B[:, :1], C[None, :],
                                                    np.zeros((1, 1))), TS, method="zoh")
    f = np.array([0.5, 3.0, 5.7, 12.0, 31.0, 47.0])
    z = np.exp(2j * np.pi * f * TS)
    want = np.array([5.0 * (Cd @ np.linalg.solve(zk * np.eye(len(Ad)) - Ad, Bd))[0, 0] * zk**-3
                     for zk in z])
    got = np.array([complex(np.squeeze(L(zk))) for zk in z])
    np.testing.assert_allclose(got, want, rtol=1e-8, atol=1e-12)


@pytest.mark.parametrize("plant", ["genta_ex31_1_si", "genta_ex31_1_hev"])
def test_the_mpc_gain_is_the_dlqr_of_its_weights(plant):
    mpc = design_strategy("mpc", plant_point(plant, linear=True))
    p = mpc.problem
    Phi, Gamma = augmented_dynamics(p.model)
    Q = stage_weight(p.model, p.settings)
    Q = Q + 1e-9 * max(np.abs(Q).max(), 1e-12) * np.eye(Q.shape[0])  # the problem's regularisation
    R = np.diag(move_weights(p.model, p.settings))
    K, _, _ = control.dlqr(Phi, Gamma, Q, R)
    np.testing.assert_allclose(p.K, K, rtol=1e-6, atol=1e-9 * np.abs(K).max())
    # and the LQG designed from the same weights has the same gain
    lqg = design_strategy("lqg", plant_point(plant, linear=True))
    np.testing.assert_allclose(lqg.problem.K, K, rtol=1e-6, atol=1e-9 * np.abs(K).max())


def stepped_vs_linear(strategy, n=80, seed=3):
    """Largest difference between the stepped strategy's requests (minus the steady ones) and
    the linear controller's response to the same small deviations, and the response's size."""
    rng = np.random.default_rng(seed)
    d0, y0 = 10.0, 157.0
    dy = 1e-3 * rng.standard_normal((n, 2))
    dd = 1e-2 * rng.standard_normal(n)
    strategy.reset(d0, {"engine_speed_radps": y0, "wheel_speed_radps": y0})
    out = []
    for k in range(n):
        u = strategy.step(d0 + dd[k], {"engine_speed_radps": y0 + dy[k, 0],
                                       "wheel_speed_radps": y0 + dy[k, 1]})
        out.append(np.array([u.air_Nm, u.total_Nm] if isinstance(u, TorqueRequest) else [u]) - d0)
    K = strategy.linear_controller()
    r = control.forced_response(K, np.arange(n) * K.dt, np.column_stack([dy, dd]).T)
    lin = np.atleast_2d(np.asarray(r.outputs)).T
    return np.max(np.abs(np.array(out) - lin)), np.max(np.abs(lin))


@pytest.mark.parametrize("plant, controller, tol", [
    ("genta_ex31_1", "active_damping", 1e-9),
    ("genta_ex31_1_si", "active_damping", 1e-9),
    ("genta_ex31_1_hev", "active_damping", 1e-9),
    ("genta_ex31_1_si", "lqg", 1e-9),
    ("genta_ex31_1_hev", "lqg", 1e-9),
    ("genta_ex31_1_si", "mpc", 1e-6),       # the QP solver's tolerance, not the model's
])
def test_the_linear_controller_is_the_stepped_strategy(plant, controller, tol):
    strategy = design_strategy(controller, plant_point(plant, linear=True))
    diff, size = stepped_vs_linear(strategy)
    assert size > 1e-3                      # the deviations do move the requests
    assert diff < tol


def test_the_classic_law_is_a_linear_controller_too():
    ad = design_strategy({"type": "active_damping", "parameters": {"kp_Nms_per_rad": 7.0,
                                                                  "kd_Nms2_per_rad": 0.02}},
                         plant_point("genta_ex31_1", linear=True))
    assert ad.observer is None
    diff, size = stepped_vs_linear(ad)
    assert size > 1e-3 and diff < 1e-9


def test_the_margin_rule_takes_the_largest_admissible_gain():
    point = plant_point("genta_ex31_1", linear=True)
    # The classic law on the measured speed difference (no cutoff_hz): Kp = 10 is unstable
    # (the 57 Hz mode aliased to 43 Hz), the rule settles lower.
    params = {"kp_Nms_per_rad": "auto"}
    ad = design_strategy({"type": "active_damping", "parameters": params}, point)
    assert not strategy_margins(ActiveDamping(10.0, sample_time_s=TS), point.design) \
        .closed_loop_stable
    assert 1.0 < ad.kp < 10.0
    omega = frequency_grid(TS, 1200)
    got = strategy_margins(ad, point.design, None, omega)
    assert got.meets(6.0, 45.0, 2.0) and got is not None
    above = ActiveDamping(ad.kp / 0.9, sample_time_s=TS)
    assert not strategy_margins(above, point.design, None, omega).meets(6.0, 45.0, 2.0)


def test_the_bundled_active_damping_meets_its_targets_on_every_bundled_feedback_plant():
    for plant in ("genta_ex31_1", "genta_ex31_1_si", "genta_ex31_1_hev"):
        point = plant_point(plant, linear=True)
        ad = design_strategy("active_damping", point)
        m = strategy_margins(ad, point.design)
        assert m.meets(6.0, 45.0, 2.0), (plant, m)


def test_fast_path_lead_candidates():
    assert fast_leads(0.003, TS) == (0, 1)
    assert fast_leads(0.020, TS) == (2,)
    assert fast_leads(0.012, TS) == (1, 2)


def test_bad_auto_gain_keys_name_the_field():
    from throttlectl.errors import ControllerFileError

    point = plant_point("genta_ex31_1", linear=True)
    with pytest.raises(ControllerFileError, match="parameters.kp_max_Nms_per_rad"):
        design_strategy({"type": "active_damping",
                         "parameters": {"kp_Nms_per_rad": 5.0, "kp_max_Nms_per_rad": 8.0}}, point)


def test_acceleration_bode_peaks_at_the_first_mode():
    point = plant_point("genta_ex31_1_si", linear=True)
    notch = design_strategy("notch_auto", point)
    f = frequencies_hz(TS, 0.5, 3000)
    r = acceleration_responses(point.design, [("notch_auto", notch)], f)
    plant, none, filtered = r["vehicle"]
    assert [x.label for x in r["vehicle"]] == ["engine torque", "demand, no filter",
                                               "demand, notch_auto"]
    f1 = point.first_mode.damped_frequency_hz
    assert f[np.argmax(plant.magnitude)] == pytest.approx(f1, rel=0.01)
    k = np.argmin(np.abs(f - f1))
    assert filtered.magnitude[k] < 0.2 * none.magnitude[k]       # the notch takes the peak off
    seat = r["seat"][0]
    back = np.abs(np.asarray(control.tf(*control.tfdata(
        __import__("throttlectl.evaluation.seat", fromlist=["SeatModel"]).SeatModel.default()
        .back)[:2])(2j * np.pi * f))).ravel()
    np.testing.assert_allclose(seat.magnitude, plant.magnitude * back, rtol=1e-9)


# ---- CLI ---------------------------------------------------------------------------------------
def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_margins_json_shape(capsys):
    code, out, _ = run(capsys, "margins", "--controllers", "active_damping,lqg,notch_auto",
                       "--json")
    assert code == 0
    data = json.loads(out)
    assert data["plant"] == "genta_ex31_1_si" and len(data["plant_file_sha256"]) == 64
    assert "control" in data["versions"]
    rows = {r["controller"]: r for r in data["results"]}
    for name in ("active_damping", "lqg"):
        r = rows[name]
        assert r["feedback"] and r["closed_loop_stable"]
        for key in ("gain_margin_db", "phase_margin_deg", "delay_margin_s", "peak_sensitivity"):
            assert isinstance(r[key], float), key
        assert set(r["disk_margin"]) == {"alpha", "gain_margin_db", "phase_margin_deg"}
    ff = rows["notch_auto"]
    assert not ff["feedback"] and ff["gain_margin_db"] is None and "no feedback loop" in ff["note"]


def test_cli_margins_writes_json_and_bode(capsys, tmp_path):
    out = tmp_path / "m"
    code, text, _ = run(capsys, "margins", "genta_ex31_1_hev", "--controllers",
                        "active_damping,zv_auto", "-o", str(out))
    assert code == 0 and "active_damping" in text and "no feedback loop" in text
    assert json.loads((out / "margins.json").read_text())["plant"] == "genta_ex31_1_hev"
    assert (out / "bode_acceleration.png").read_bytes()[:4] == b"\x89PNG"


def test_cli_margins_unknown_controller_is_one_line_exit_2(capsys, tmp_path):
    code, out, err = run(capsys, "margins", "--controllers", "active_damping,nonesuch", "-o",
                         str(tmp_path / "m"))
    assert code == 2 and "nonesuch" in err and err.count("\n") == 1 and not out
    assert not (tmp_path / "m").exists()
