"""Modal residues of engine torque -> vehicle acceleration, and the mode designs are made on.

The residues come from the eigenvectors (throttlectl.plant.modes); they are checked here against
the transfer function evaluated by python-control (``StateSpace.__call__`` solves
``(sI - A) x = B`` directly, no eigen-decomposition): the limit ``(s - p) G(s)`` next to the pole,
and the partial-fraction sum, which must reproduce ``G`` at test frequencies.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from throttlectl.plant.driveline import load_plant
from throttlectl.plant.modes import PARTICIPATION_INPUT, PARTICIPATION_OUTPUT
from throttlectl.studies import pipeline

BUNDLED = ("genta_ex31_1", "genta_ex31_1_si", "genta_ex31_1_hev", "genta_ex31_1_nonlinear",
           "genta_ex31_2", "genta_fig31_9b")


def _siso(plant):
    sys = plant.state_space()
    return sys[sys.output_labels.index(PARTICIPATION_OUTPUT),
               sys.input_labels.index(PARTICIPATION_INPUT)]


def _modal_terms(analysis, s):
    """Sum of r_k/(s - p_k) over every non-rigid eigenvalue (conjugates included)."""
    total = np.zeros_like(s, dtype=complex)
    for m in analysis.modes:
        if m.rigid_body:
            continue
        p, r = m.eigenvalue, m.residue
        total += r / (s - p)
        if p.imag > 0:
            total += np.conj(r) / (s - np.conj(p))
    return total


@pytest.mark.parametrize("name", ["genta_ex31_1", "genta_ex31_2", "genta_fig31_9b"])
def test_residue_is_the_limit_of_s_minus_p_times_g(name):
    plant = load_plant(name)
    g = _siso(plant)
    largest = max(abs(m.residue) for m in plant.modes().oscillatory)
    for m in plant.modes().oscillatory:
        p = m.eigenvalue
        # (s - p) G(s) = r + (s - p) H(p) + O(|s - p|^2), H analytic at p: the mean over
        # s - p = +-delta cancels the first-order term (a near pole, like the second tire mode
        # 0.3 Hz from the first, would otherwise dominate the error).
        for direction in (1.0, 1j):
            delta = 1e-6 * abs(p) * direction
            est = 0.5 * sum(complex(h * g(p + h)) for h in (delta, -delta))
            # 1e-9 of the largest residue absolute: the two tire modes 0.3 Hz apart have
            # ill-conditioned eigenvectors (measured error 2.7e-10 on a residue of 1e-5).
            assert abs(est - m.residue) <= 1e-6 * abs(m.residue) + 1e-9 * largest, (m, est)


@pytest.mark.parametrize("name", ["genta_ex31_1", "genta_ex31_2", "genta_fig31_9b"])
def test_partial_fractions_reproduce_the_transfer(name):
    """G(s) = D + sum_k r_k/(s - p_k) + (rigid-body part: a/s + b/s^2 + c/s^3, the zero
    eigenvalue's Jordan block), to 1e-8 of |G| at frequencies not used in fitting a, b, c."""
    plant = load_plant(name)
    g = _siso(plant)
    analysis = plant.modes()
    d = float(np.asarray(g.D).ravel()[0])

    def rest(s):
        return np.array([complex(g(x)) for x in s]) - d - _modal_terms(analysis, s)

    fit_s = 2j * np.pi * np.array([0.3, 1.0, 3.0, 9.0, 27.0, 81.0])
    basis = lambda s: np.column_stack([1 / s, 1 / s**2, 1 / s**3])  # noqa: E731
    coef, *_ = np.linalg.lstsq(basis(fit_s), rest(fit_s), rcond=None)
    test_s = 2j * np.pi * np.geomspace(0.2, 300.0, 25) + 0.7
    full = np.array([complex(g(x)) for x in test_s])
    err = np.abs(rest(test_s) - basis(test_s) @ coef)
    assert np.max(err / np.abs(full)) < 1e-8


@pytest.mark.parametrize("name", BUNDLED)
def test_every_bundled_plant_designs_on_its_first_mode(name):
    """On every bundled plant the largest step amplitude is the lowest oscillatory mode's (the
    ~5.6 Hz shuffle mode), by a factor of at least 10 over any other mode."""
    analysis = load_plant(name).modes()
    chosen = analysis.shuffle_mode
    assert chosen is analysis.first_mode
    assert 5.5 < chosen.damped_frequency_hz < 5.8
    others = [m.step_amplitude_mps2_per_Nm for m in analysis.oscillatory if m is not chosen]
    assert chosen.step_amplitude_mps2_per_Nm > 10 * max(others)
    designed_on = pipeline.plant_point(name).first_mode
    assert designed_on.eigenvalue == pytest.approx(chosen.eigenvalue, rel=1e-9)


def test_the_design_point_uses_the_shuffle_mode():
    point = pipeline.plant_point("genta_ex31_1_nonlinear")
    assert point.first_mode is point.design.modes().shuffle_mode
    assert point.first_mode.residue is not None


def test_shuffle_mode_is_the_largest_peak_not_the_lowest_frequency():
    """A driveline whose lowest mode barely shows in the vehicle acceleration: a light, soft,
    undamped side branch on the engine (an absorber hanging off the crank) makes a 2 Hz mode
    that the vehicle hardly feels; the design mode is the drive mode above it. (Its resonant
    peak is not small: nearly undamped, see the module docstring of throttlectl.plant.modes.)"""
    from networks import ex31_1_dict

    from throttlectl.plant.spec import parse_plant
    from throttlectl.plant.driveline import build_plant

    data = ex31_1_dict()
    data["nodes"].append({"name": "absorber", "shaft": "engine", "inertia_kgm2": 1e-4})
    data["elements"].append({"name": "absorber_spring", "type": "spring",
                             "nodes": ["engine", "absorber"], "shaft": "engine",
                             "stiffness_Nm_per_rad": 1e-4 * (2 * math.pi * 2.0) ** 2})
    analysis = build_plant(parse_plant(data)).modes()
    lowest, chosen = analysis.first_mode, analysis.shuffle_mode
    assert lowest.damped_frequency_hz < 2.1
    assert chosen is not lowest
    assert 5.0 < chosen.damped_frequency_hz < 6.0
    assert chosen.step_amplitude_mps2_per_Nm > 1000 * lowest.step_amplitude_mps2_per_Nm


def test_mode_record_states_the_residue():
    m = load_plant("genta_ex31_1").modes().shuffle_mode
    rec = json.loads(json.dumps(m.to_dict(), allow_nan=False))
    assert rec["residue"][0] == pytest.approx(abs(m.residue), rel=1e-12)
    assert rec["step_amplitude_mps2_per_Nm"] == pytest.approx(
        2 * abs(m.residue) / m.natural_frequency_radps, rel=1e-12)
    assert rec["resonant_peak_mps2_per_Nm"] == pytest.approx(
        abs(m.residue) / (m.damping_ratio * m.natural_frequency_radps), rel=1e-12)
    rigid = next(x for x in load_plant("genta_ex31_1").modes().modes if x.rigid_body)
    assert rigid.to_dict()["residue"] is None
