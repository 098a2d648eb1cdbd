"""Embedded C of the feedback strategies, compiled with gcc and run in the closed loop (SIL).

Each exported strategy is compiled (``gcc -std=c99 -Wall -Wextra -Werror``, shared library) and
run through ctypes as the strategy of :func:`throttlectl.studies.pipeline.run_case` over
``tip_in_tip_out`` on ``genta_ex31_1_si`` (SI torque path with the spark fast path), the Python
strategy fed the same inputs every sample (:class:`~throttlectl.strategies.embedded.sil.LockStep`):
the commands sent are the C's, and every sample's requests are compared.

Tolerances. float64: 1e-6 N m (measured 2e-11 for active damping and LQG). float32: 1e-2 N m
(measured 1.5e-3): float's unit roundoff 6e-8 on the observer's 157 rad/s engine speed is a
~1e-5 rad/s quantisation of every speed state; the LQ gains and the Smith predictor's PD (Kp =
10 N m s/rad) turn it into 1e-4..1e-3 N m, and the observer's integrating load state lets it
wander a few times that over 400 samples. The MPC (OSQP backend): the Python strategy is itself
not reproducible to 1e-6 N m once a solve takes its ~1000 ADMM iterations with the polished
answer rejected: a relative 1e-15 change of one measured speed moves its command by ~8e-4 N m
(measured here, :func:`python_self_sensitivity`). So the test asserts exactness (1e-8 N m) up to
the first such solve, the whole run within 4 times the Python's own 1-ulp sensitivity, and keeps
the 1e-6 target as a strict xfail until the OSQP conditioning work lands.
"""

from __future__ import annotations

import math
import os
import stat
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from throttlectl.errors import SimulationError
from throttlectl.strategies.embedded import export_strategy
from throttlectl.strategies.embedded.mpc_maps import parameter_map
from throttlectl.strategies.embedded.sil import (CompiledStrategy, LockStep, compile_export,
                                                 gcc)
from throttlectl.studies.case import Case
from throttlectl.studies.pipeline import design_record, prepare, run_case

pytestmark = pytest.mark.skipif(gcc() is None, reason="gcc not installed")

ROOT = Path(__file__).resolve().parents[1]
PLANT = "genta_ex31_1_si"
MANOEUVRE = "tip_in_tip_out"


def mpc_osqp_definition() -> dict:
    d = tomllib.loads((ROOT / "controllers" / "mpc.toml").read_text())
    d["parameters"]["backend"] = "osqp"
    return d


def design(controller, plant=PLANT):
    """Prepared case of a controller name, definition, or a factory of strategy objects."""
    label = "mpc" if isinstance(controller, dict) else None
    strategy = controller() if callable(controller) else controller
    return prepare(Case(plant, strategy=strategy, label=label))


def build(tmp_path_factory, controller, plant=PLANT, float32=False):
    """(C strategy, fresh Python strategy) for ``controller`` on ``plant``."""
    prepared = design(controller, plant)
    out = tmp_path_factory.mktemp("export")
    export_strategy(prepared.strategy, out, "thr", design_record(prepared.design),
                    "float32" if float32 else "float64")
    lib = compile_export(out, "thr", float32=float32, out=tmp_path_factory.mktemp("build"))
    ref = design(controller, plant).strategy
    n = 2 if ref.uses_fast_path else 1
    return CompiledStrategy(lib, "thr", n, ref.sample_time_s, float32=float32), ref


def lockstep_run(compiled, reference, plant=PLANT, healthy=True):
    loop = LockStep(compiled, reference)
    result = run_case(Case(plant, strategy=loop, manoeuvre=MANOEUVRE))
    assert result.healthy or not healthy, result.health
    return np.array(loop.differences_Nm), result


@pytest.mark.parametrize("controller", ["active_damping", "lqg"])
@pytest.mark.parametrize("plant", [PLANT, "genta_ex31_1", "genta_ex31_1_hev"])
def test_float64_matches_python_in_the_loop(tmp_path_factory, controller, plant):
    compiled, reference = build(tmp_path_factory, controller, plant)
    diff, result = lockstep_run(compiled, reference, plant)
    assert diff.size == round(4.0 / reference.sample_time_s)
    assert diff.max() <= 1e-6, (diff.max(), int(np.argmax(diff)))
    # the nonlinear part ran: the limits changed LQG's requests (it counts its projections)
    if controller == "lqg":
        assert reference.saturated_steps > 0
    # the C commanded the plant: the run reached the full-pedal torque
    assert np.max(result.signals["torque_command_Nm"]) > 30.0


def test_classic_active_damping_matches_python(tmp_path_factory):
    """The PD on the measured speed difference (no observer), with its derivative term, clipped
    to the engine's range."""
    from throttlectl.strategies.feedback import ActiveDamping

    def classic():
        return ActiveDamping(kp_Nms_per_rad=2.0, kd_Nms2_per_rad=0.02, torque_min_Nm=-4.0,
                             torque_max_Nm=30.0, sample_time_s=0.01)

    compiled, reference = build(tmp_path_factory, classic, "genta_ex31_1")
    assert reference.observer is None
    # torque capped at 30 N m below the 40 N m demand: the run is unhealthy by design
    diff, result = lockstep_run(compiled, reference, "genta_ex31_1", healthy=False)
    assert diff.max() <= 1e-9, diff.max()
    assert np.isclose(np.max(result.signals["torque_command_Nm"]), 30.0)  # the clip acted


@pytest.mark.parametrize("controller", ["active_damping", "lqg"])
def test_float32_within_stated_tolerance(tmp_path_factory, controller):
    compiled, reference = build(tmp_path_factory, controller, float32=True)
    diff, _ = lockstep_run(compiled, reference)
    assert 1e-9 < diff.max() <= 1e-2  # float32 really is in use, and close (module docstring)


def python_self_sensitivity(relative: float = 1e-15) -> float:
    """Largest change of the Python OSQP MPC's command when the measured engine speed is
    changed by ``relative`` (about one ulp) every sample [N m]."""

    class Perturbed:
        def __init__(self, inner):
            self.inner, self.sample_time_s = inner, inner.sample_time_s
            self.name = f"{inner.name} (perturbed)"

        def reset(self, demand, measurement):
            self.inner.reset(demand, measurement)

        def step(self, demand, measurement):
            m = dict(measurement)
            m["engine_speed_radps"] = m["engine_speed_radps"] * (1.0 + relative)
            return self.inner.step(demand, m)

    a = design(mpc_osqp_definition()).strategy
    b = design(mpc_osqp_definition()).strategy
    diff, _ = lockstep_run(Perturbed(a), b)
    return float(diff.max())


@pytest.fixture(scope="module")
def mpc_run(tmp_path_factory):
    compiled, reference = build(tmp_path_factory, mpc_osqp_definition())
    assert reference.backend.name == "osqp" and reference.backend.options.polishing
    diff, result = lockstep_run(compiled, reference)
    return compiled, reference, diff, result


def test_mpc_exact_until_the_first_unreproducible_solve(mpc_run):
    compiled, reference, diff, _ = mpc_run
    # Samples 0..119 hold the pre-roll and the tip-in's first solves (up to 1775 ADMM
    # iterations, polished and rejected polishes among them): observer, parameter, OSQP's
    # vectors, warm start and the polish reimplementation agree to rounding there.
    assert diff[:120].max() <= 1e-8, (diff[:120].max(), int(np.argmax(diff[:120])))
    c = compiled.counters()
    assert c["solver_failures"] == reference.solver_failures
    assert c["fallback_shaped"] == reference.fallback_shaped


def test_mpc_within_the_python_strategys_own_reproducibility(mpc_run):
    _, _, diff, _ = mpc_run
    own = python_self_sensitivity()
    assert own > 1e-6  # the premise of the tolerance (module docstring)
    assert diff.max() <= 4.0 * own, (diff.max(), own)


@pytest.mark.xfail(strict=True, reason="the OSQP MPC is not reproducible to 1e-6 N m under "
                   "1-ulp input changes (ill-conditioned condensed QP, issue 12 item 3)")
def test_mpc_float64_matches_python_to_1e_6(mpc_run):
    assert mpc_run[2].max() <= 1e-6


def test_parameter_map_is_the_controllers_parameter():
    ctrl = design(mpc_osqp_definition()).strategy
    pm = parameter_map(ctrl)
    rng = np.random.default_rng(12)
    na = ctrl.observer.model.n_states
    for demand in (-10.0, 3.5, 25.0, 60.0):
        x = rng.normal(size=na) * 10
        u_prev = rng.normal(size=ctrl.model.n_inputs) * 5
        z = ctrl.model.projection @ x[:-1]
        expected = ctrl.problem.parameter(z, u_prev, demand, float(x[-1]))
        _, u_ref = ctrl.problem.reference(demand, float(x[-1]))
        np.testing.assert_allclose(pm(x, u_prev, u_ref), expected, rtol=1e-10, atol=1e-10)


def test_non_finite_measurement_is_an_error(tmp_path_factory):
    compiled, _ = build(tmp_path_factory, "lqg")
    compiled.reset(3.5, {"engine_speed_radps": 157.0, "wheel_speed_radps": 157.0})
    with pytest.raises(SimulationError, match="non-finite"):
        compiled.step(3.5, {"engine_speed_radps": math.nan, "wheel_speed_radps": 157.0})


def _cli(*args):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "throttlectl.cli.main", *args],
                          capture_output=True, text=True, env=env, cwd=ROOT)


@pytest.mark.parametrize("controller", ["active_damping", "lqg", "mpc"])
def test_design_export_writes_c_that_compiles(tmp_path, controller):
    out = tmp_path / "out"
    done = _cli("design", controller, "--plant", PLANT, "--export", "--out", str(out))
    assert done.returncode == 0, done.stderr
    header = (out / f"{controller}.h").read_text()
    from throttlectl import __version__
    from throttlectl.studies.pipeline import plant_spec

    for needle in ("sample time: 0.01 s", f"throttlectl version: {__version__}",
                   plant_spec(PLANT).file_hash, "torque path assumed: air", "[rad/s]", "[N m]",
                   "static only (no malloc)"):
        assert needle in header, needle
    for path in out.rglob("*"):
        if path.is_file() and path.name != ".throttlectl-output":
            assert stat.S_IMODE(path.stat().st_mode) == 0o644, path
    source = "\n".join(p.read_text() for p in out.glob("*.c"))
    assert "malloc" not in source
    compile_export(out, controller, out=tmp_path / "build")
    compile_export(out, controller, float32=True, out=tmp_path / "build32")


def test_design_export_float32_precision(tmp_path):
    out = tmp_path / "out"
    done = _cli("design", "lqg", "--plant", PLANT, "--export", "--precision", "float32",
                "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert "#define THROTTLECTL_FLOAT32" in (out / "lqg.h").read_text()


def test_design_feedback_without_export_is_a_one_line_error(tmp_path):
    done = _cli("design", "lqg", "--out", str(tmp_path / "x"))
    assert done.returncode == 2
    assert "add --export" in done.stderr and len(done.stderr.strip().splitlines()) == 1
