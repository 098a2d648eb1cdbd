"""The design memo of the pipeline (issue 15): a design is made once per operating point and
controller file, every case gets a copy that runs exactly as a fresh design would."""

from __future__ import annotations

import numpy as np
import pytest

from throttlectl.studies import design_memo, pipeline
from throttlectl.studies.case import Case
from throttlectl.studies.pipeline import design_strategy, plant_point, run_case


@pytest.fixture(autouse=True)
def _fresh_memo():
    pipeline.clear_memo()
    yield
    pipeline.clear_memo()


@pytest.mark.parametrize("controller", ["zv_auto", "active_damping", "lqg"])
def test_a_memoised_design_runs_as_a_fresh_one_bit_for_bit(controller):
    case = Case("genta_ex31_1_si", gear=2, engine_speed_rpm=2250.0, strategy=controller,
                manoeuvre="tip_in_tip_out")
    first = run_case(case)                      # designs, memoises, runs the design itself
    second = run_case(case)                     # a copy of the memoised template
    pipeline.clear_memo()
    fresh = run_case(case)
    for other in (second, fresh):
        assert np.array_equal(first.result.states, other.result.states)
        assert repr(dict(first.scores)) == repr(dict(other.scores))   # nan-safe, exact
    assert first.strategy is not second.strategy


def test_copies_are_independent_and_the_mpc_is_designed_afresh():
    point = plant_point("genta_ex31_1_si", 3, 2000.0, linear=True)
    a, b = design_strategy("active_damping", point), design_strategy("active_damping", point)
    assert a is not b and a.kp == b.kp and a.observer is not b.observer
    m1, m2 = design_strategy("mpc", point), design_strategy("mpc", point)
    assert m1 is not m2 and m1.backend is not m2.backend


def test_an_edited_controller_file_is_designed_afresh(tmp_path):
    path = tmp_path / "ad.toml"
    text = ('type = "active_damping"\nsample_time_s = 0.01\n[parameters]\n'
            'kp_Nms_per_rad = {}\ncutoff_hz = 20.0\n')
    path.write_text(text.format("4.0"))
    point = plant_point("genta_ex31_1_si", 3, 2000.0, linear=True)
    assert design_strategy(str(path), point).kp == 4.0
    path.write_text(text.format("6.0"))
    assert design_strategy(str(path), point).kp == 6.0
    other = plant_point("genta_ex31_1_si", 4, 2000.0, linear=True)
    assert design_strategy(str(path), other).observer.model is not \
        design_strategy(str(path), point).observer.model


def test_a_file_with_its_own_design_torque_path_is_not_memoised(tmp_path):
    # The table may name another plant file, whose edits the memo's key would not see.
    path = tmp_path / "ad.toml"
    path.write_text('type = "active_damping"\nsample_time_s = 0.01\n[parameters]\n'
                    'kp_Nms_per_rad = 4.0\ncutoff_hz = 20.0\n[design_torque_path]\n'
                    'plant = "genta_ex31_1_si"\n')
    point = plant_point("genta_ex31_1_si", 3, 2000.0, linear=True)
    design_strategy(str(path), point)
    assert not any(str(path.resolve()) in key for key in design_memo._DESIGNS)
