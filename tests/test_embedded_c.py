"""Embedded C of the feedback strategies, compiled with gcc and run in the closed loop (SIL).

Each exported strategy is compiled (``gcc -std=c99 -Wall -Wextra -Werror``, shared library) and
run through ctypes as the strategy of :func:`throttlectl.studies.pipeline.run_case` over
``tip_in_tip_out`` on ``genta_ex31_1_si`` (SI torque path with the spark fast path), the Python
strategy fed the same inputs every sample (:class:`~throttlectl.strategies.embedded.sil.LockStep`):
the commands sent are the C's, and every sample's requests are compared.

Tolerances. float64: 1e-6 N m (measured 2e-11 for active damping and LQG; the MPC on OSQP's
generated code 1e-11 on ``genta_ex31_1_si`` and 6e-11 on ``genta_ex31_1``, with the same ADMM
iteration count as the Python solver on every step; the Python MPC's own change under a 1-ulp
change of a measured speed is 1.6e-11 / 1e-10 N m). float32: 1e-2 N m
(measured 1.5e-3): float's unit roundoff 6e-8 on the observer's 157 rad/s engine speed is a
~1e-5 rad/s quantisation of every speed state; the LQ gains and the Smith predictor's PD (Kp =
10 N m s/rad) turn it into 1e-4..1e-3 N m, and the observer's integrating load state lets it
wander a few times that over 400 samples. The float32 MPC compiles (tested) but OSQP does not
reach ``eps_abs = 1e-5`` in float (README "Embedded C"): no SIL tolerance is claimed for it.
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


def python_self_sensitivity(plant=PLANT, relative: float = 1e-15) -> float:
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

    a = design(mpc_osqp_definition(), plant).strategy
    b = design(mpc_osqp_definition(), plant).strategy
    diff, _ = lockstep_run(Perturbed(a), b, plant)
    return float(diff.max())


class IterationLockStep(LockStep):
    """LockStep that also records each sample's ADMM iterations, (Python, C)."""

    def reset(self, demand_Nm, measurement):
        super().reset(demand_Nm, measurement)
        self.iterations: list[tuple[int, int]] = []

    def step(self, demand_Nm, measurement):
        got = super().step(demand_Nm, measurement)
        self.iterations.append((int(self.reference.backend.last_iterations),
                                int(self.compiled.counters()["last_iterations"])))
        return got


@pytest.fixture(scope="module", params=[PLANT, "genta_ex31_1"])
def mpc_run(request, tmp_path_factory):
    plant = request.param
    compiled, reference = build(tmp_path_factory, mpc_osqp_definition(), plant)
    options = reference.backend.options
    assert reference.backend.name == "osqp" and reference.backend.formulation == "condensed"
    assert not options.polishing and options.adaptive_rho and options.dual_warm_start
    loop = IterationLockStep(compiled, reference)
    result = run_case(Case(plant, strategy=loop, manoeuvre=MANOEUVRE))
    assert result.healthy, result.health
    return compiled, reference, np.array(loop.differences_Nm), np.array(loop.iterations), plant


def test_mpc_float64_matches_python_to_1e_6(mpc_run):
    """Issue 12 item 5: the compiled MPC's command within 1e-6 N m of the Python OSQP MPC's at
    every sample (measured: 1e-11 on genta_ex31_1_si, 6e-11 on genta_ex31_1)."""
    compiled, reference, diff, _, _ = mpc_run
    assert diff.size == round(4.0 / reference.sample_time_s)
    assert diff.max() <= 1e-6, (diff.max(), int(np.argmax(diff)))
    c = compiled.counters()
    assert c["solver_failures"] == reference.solver_failures
    assert c["fallback_shifted"] == reference.fallback_shifted
    assert c["fallback_shaped"] == reference.fallback_shaped
    assert c["constraint_violations"] == reference.constraint_violations
    assert c["projections"] == reference.projections


def test_mpc_follows_the_python_solver_iteration_for_iteration(mpc_run):
    """Same ADMM iterations on every step (embedded mode 2 adapts rho as the Python solver, the
    primal and dual warm starts are the backend's), including the tip-in/tip-out solves that
    need hundreds of them."""
    _, _, _, iterations, _ = mpc_run
    mismatch = np.flatnonzero(iterations[:, 0] != iterations[:, 1])
    assert mismatch.size == 0, (mismatch[:5], iterations[mismatch[:5]])
    assert iterations[:, 0].max() >= 200      # the hard solves are in the run
    assert np.median(iterations[:, 0]) <= 50  # the warm starts work (25 = first check)


def test_mpc_tolerance_is_above_the_python_strategys_own_reproducibility(mpc_run):
    """The premise of comparing at 1e-6 N m: the Python strategy itself moves by far less
    (measured 1.6e-11 and 1e-10 N m) when a measured speed changes by one ulp."""
    own = python_self_sensitivity(mpc_run[4])
    assert own <= 1e-8, own


def test_mpc_export_of_a_polishing_backend_is_an_error():
    from throttlectl.errors import ControllerFileError
    from throttlectl.strategies.embedded import strategy_sources
    from throttlectl.strategies.mpc.osqp_backend import OSQPBackend, OSQPOptions

    ctrl = design(mpc_osqp_definition()).strategy
    ctrl.backend = OSQPBackend(ctrl.problem, "condensed", OSQPOptions(polishing=True))
    with pytest.raises(ControllerFileError, match="polishing"):
        strategy_sources(ctrl, "thr")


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
