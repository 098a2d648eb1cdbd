"""Issue 16 items 2-3, controller side: bad controller values end in one line and exit 2 from the
CLI, never in a traceback, a multi-GB allocation or minutes of set-up; the plausible ranges are
the ones controllers/README.md states; MPC/LQG find the shaft by role; a non-finite measurement
stops a feedback strategy; CasADi never dumps its QP on stderr.

The CLI cases run in one child process whose address space is capped (``RLIMIT_AS``, 3 GB): a
regression fails there (MemoryError -> traceback, or exit 0) instead of swapping the machine
(``horizon = 10000`` asked 11.9 GiB, a 1000 s design delay 74.5 GiB). Each case's stderr is taken
at the file-descriptor level, so C-level output (CasADi, qpOASES) counts as well.
"""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from throttlectl.cli.main import main
from throttlectl.errors import ControllerFileError, SimulationError
from throttlectl.io.bundled import bundled_dir
from throttlectl.strategies.controller_file import load_controller, load_controller_dict
from throttlectl.strategies.ranges import RANGES

ADDRESS_SPACE_LIMIT = 3 * 2**30

# (name, controller file text, field the one line must name). Each is run as
# ``throttlectl simulate --controller <file>`` on the default (book) plant.
FILES = [
    ("mpc_horizon_10000", 'type = "mpc"\n[parameters]\nhorizon = 10000\n', "parameters.horizon"),
    ("design_path_delay_1000s", 'type = "mpc"\n[design_torque_path]\ndelay_s = 1000.0\n',
     "design_torque_path.delay_s"),
    ("design_path_lag_1e308", 'type = "lqg"\n[design_torque_path]\ntime_constant_s = 1e308\n',
     "design_torque_path.time_constant_s"),
    ("design_path_spark_reserve_1e308", 'type = "active_damping"\n[parameters]\n'
     'kp_Nms_per_rad = 10.0\n[design_torque_path]\ndelay_s = 0.05\n'
     '[design_torque_path.spark]\nreserve_Nm = 1e308\nmax_retard_Nm = 1e308\n',
     "design_torque_path.spark.reserve_Nm"),
    ("old_actuator_delay_1000s", 'type = "mpc"\n[parameters]\nactuator_delay_s = 1000.0\n',
     "parameters.actuator_delay_s"),
    ("zv_1e-9_hz", 'type = "zv"\n[parameters]\nfrequency_hz = 1e-9\ndamping_ratio = 0.05\n',
     "parameters.frequency_hz"),
    ("zvd_damping_near_1", 'type = "zvd"\n[parameters]\nfrequency_hz = 0.06\n'
     'damping_ratio = 0.999999\n', "parameters.frequency_hz"),
    ("zv_sample_time_1e-9", 'type = "zv"\nsample_time_s = 1e-9\n', "sample_time_s"),
    ("active_damping_prediction_1e6", 'type = "active_damping"\n[parameters]\n'
     'kp_Nms_per_rad = 10.0\nprediction_steps = 1000000\n', "parameters.prediction_steps"),
    ("kp_inf", 'type = "active_damping"\n[parameters]\nkp_Nms_per_rad = inf\n',
     "parameters.kp_Nms_per_rad"),
    ("kp_1e308", 'type = "active_damping"\n[parameters]\nkp_Nms_per_rad = 1e308\n',
     "parameters.kp_Nms_per_rad"),
    ("lqg_torque_noise_inf", 'type = "lqg"\n[parameters]\ntorque_noise_Nm = inf\n',
     "parameters.torque_noise_Nm"),
    ("lqg_torque_noise_1e308", 'type = "lqg"\n[parameters]\ntorque_noise_Nm = 1e308\n',
     "parameters.torque_noise_Nm"),
    ("mpc_speed_noise_1e308", 'type = "mpc"\n[parameters]\nspeed_noise_radps = 1e308\n',
     "parameters.speed_noise_radps"),
    ("active_damping_load_rate_inf", 'type = "active_damping"\n[parameters]\n'
     'kp_Nms_per_rad = 10.0\nload_rate_Nm = inf\n', "parameters.load_rate_Nm"),
    ("lqg_cutoff_inf", 'type = "lqg"\n[parameters]\ncutoff_hz = inf\n', "parameters.cutoff_hz"),
    ("lqg_cutoff_1e-6", 'type = "lqg"\n[parameters]\ncutoff_hz = 1e-6\n', "parameters.cutoff_hz"),
    ("mpc_cutoff_below_every_mode", 'type = "mpc"\n[parameters]\ncutoff_hz = 0.2\n',
     "parameters.cutoff_hz"),
    ("lowpass_cutoff_1e-6", 'type = "lowpass1"\n[parameters]\ncutoff_hz = 1e-6\n',
     "parameters.cutoff_hz"),
    ("lowpass_cutoff_1e308", 'type = "lowpass1"\n[parameters]\ncutoff_hz = 1e308\n',
     "parameters.cutoff_hz"),
    ("butterworth_cutoff_inf", 'type = "butterworth"\n[parameters]\ncutoff_hz = inf\n',
     "parameters.cutoff_hz"),
    ("notch_pole_damping_1e308", 'type = "notch"\n[parameters]\npole_damping = 1e308\n',
     "parameters.pole_damping"),
    ("lqg_accel_weight_1e308", 'type = "lqg"\n[parameters]\naccel_weight = 1e308\n',
     "parameters.accel_weight"),
    ("mpc_move_weight_inf", 'type = "mpc"\n[parameters]\nmove_weight = inf\n',
     "parameters.move_weight"),
    ("mpc_oscillation_weight_1e308", 'type = "mpc"\n[parameters]\noscillation_weight = 1e308\n',
     "parameters.oscillation_weight"),
    ("mpc_jerk_1e308", 'type = "mpc"\n[parameters]\njerk_max_mps3 = 1e308\n',
     "parameters.jerk_max_mps3"),
    ("mpc_torque_max_1e308", 'type = "mpc"\n[parameters]\ntorque_max_Nm = 1e308\n',
     "parameters.torque_max_Nm"),
    ("mpc_rate_1e-12", 'type = "mpc"\n[parameters]\nrate_max_Nm_per_s = 1e-12\n',
     "parameters.rate_max_Nm_per_s"),
    ("rate_limit_nan", 'type = "rate_limit"\n[parameters]\nrising_rate_Nm_per_s = nan\n'
     'falling_rate_Nm_per_s = 1000.0\n', "parameters.rising_rate_Nm_per_s"),
]

# Extra command lines (no controller file): (name, argv, text the one line must contain).
COMMANDS = [
    ("pareto_points_100000", ["pareto", "--points", "100000"], "--points"),
]

_RUNNER = r"""
import json, os, resource, sys, tempfile, traceback
resource.setrlimit(resource.RLIMIT_AS, ({limit}, {limit}))
from throttlectl.cli.main import main
results = {{}}
for name, argv in json.loads(sys.argv[1]):
    with tempfile.TemporaryFile(mode="w+b") as err:
        sys.stderr.flush()
        saved = os.dup(2)
        os.dup2(err.fileno(), 2)
        try:
            try:
                code = main(argv)
            except SystemExit as exc:          # argparse errors exit through SystemExit
                code = exc.code
            except BaseException:              # a traceback: exactly what must not happen
                traceback.print_exc()
                code = "traceback"
            sys.stderr.flush()
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        err.seek(0)
        results[name] = {{"code": code, "stderr": err.read().decode(errors="replace")}}
print(json.dumps(results))
"""


@pytest.fixture(scope="module")
def cli_results(tmp_path_factory):
    folder = tmp_path_factory.mktemp("bad_controllers")
    jobs = []
    for name, text, _ in FILES:
        path = folder / f"{name}.toml"
        path.write_text(text)
        jobs.append((name, ["simulate", "--controller", str(path)]))
    jobs += [(name, argv) for name, argv, _ in COMMANDS]
    proc = subprocess.run([sys.executable, "-c", _RUNNER.format(limit=ADDRESS_SPACE_LIMIT),
                           json.dumps(jobs)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout.splitlines()[-1])


@pytest.mark.parametrize("name, field", [(n, f) for n, _, f in FILES] +
                         [(n, t) for n, _, t in COMMANDS])
def test_bad_value_is_one_line_exit_2(cli_results, name, field):
    result = cli_results[name]
    err = result["stderr"]
    assert "Traceback" not in err and result["code"] == 2, err[-3000:]
    lines = err.splitlines()
    assert len(lines) == 1, err[:3000]
    assert lines[0].startswith("throttlectl") and " error: " in lines[0]
    assert field in lines[0]


def test_ranges_are_the_readmes():
    """controllers/README.md states every plausible range of ``RANGES``, with the same bounds."""
    readme = (Path(bundled_dir("controllers")) / "README.md").read_text()
    table = readme[readme.index("## Plausible ranges"):]
    rows = {m.group(1): (float(m.group(2)), float(m.group(3))) for m in re.finditer(
        r"^\| `([A-Za-z0-9_]+)` \| ([-0-9.e+]+) \| ([-0-9.e+]+) \|", table, re.M)}
    assert {k: (lo, hi) for k, (lo, hi, _) in RANGES.items()} == rows


# ---- the bounds themselves: the extreme allowed values build, the next ones do not ------------

def _design(kind, params, plant, first_mode, **top):
    return load_controller_dict({"type": kind, "parameters": params, **top}, first_mode,
                                plant=plant, source="limits.toml")


@pytest.fixture(scope="module")
def si():
    from throttlectl.plant.driveline import load_plant

    return load_plant("genta_ex31_1_si")


def test_extreme_allowed_values_build_small(si):
    """The widest allowed corners build (or name the field), in bounded size: the horizon's QP and
    the design delay at the shortest ECU period are refused by their size, not allocated."""
    mode = si.modes().first_mode
    hi = {k: v[1] for k, v in RANGES.items()}
    mpc = _design("mpc", {"horizon": hi["horizon"], "backend": "daqp"}, si, mode)
    assert mpc.settings.horizon == 100 and mpc.problem.P.shape[0] < 20
    ad = _design("active_damping", {"kp_Nms_per_rad": hi["kp_Nms_per_rad"],
                                    "prediction_steps": 100}, si, mode)
    assert ad.prediction_steps == 100
    lqg = _design("lqg", {"torque_noise_Nm": hi["torque_noise_Nm"],
                          "speed_noise_radps": RANGES["speed_noise_radps"][0]}, si, mode)
    assert np.all(np.isfinite(lqg.observer.gain))
    with pytest.raises(ControllerFileError, match=r"limits\.toml: parameters\.horizon: 100 "
                                                  r"samples on a model of \d+ states"):
        _design("mpc", {"horizon": 100, "backend": "daqp"}, si, mode, sample_time_s=0.001,
                design_torque_path={"delay_s": 0.5})
    zvd = _design("zvd", {"frequency_hz": RANGES["frequency_hz"][0], "damping_ratio": 0.0},
                  si, mode)
    assert zvd.shaper.duration_s == pytest.approx(20.0) and max(zvd.fir_delays) == 2000


@pytest.mark.parametrize("key, kind, extra", [
    ("horizon", "mpc", {"backend": "daqp"}),
    ("rate_max_Nm_per_s", "mpc", {"backend": "daqp"}),
    ("move_weight", "lqg", {}),
    ("speed_noise_radps", "lqg", {}),
    ("kp_Nms_per_rad", "active_damping", {}),
])
def test_just_outside_the_range_is_refused(si, key, kind, extra):
    low, high, _ = RANGES[key]
    params = {"kp_Nms_per_rad": 10.0} if kind == "active_damping" else {}
    mode = si.modes().first_mode
    for value in ([high + 1] if isinstance(high, int) and key == "horizon" else
                  [high * 1.001] + ([low * 0.999] if low > 0 else [])):
        with pytest.raises(ControllerFileError,
                           match=rf"parameters\.{key}: .* must be between "
                                 rf"{re.escape(f'{low:g}')} and {re.escape(f'{high:g}')}"):
            _design(kind, {**params, **extra, key: value}, si, mode)


# ---- shaft torque by role, not by the name "clutch" --------------------------------------------

def test_mpc_and_lqg_on_a_plant_without_a_clutch_element(capsys, tmp_path):
    """The shaft the designs watch is the element downstream of the engine node, whatever its
    name: the SI plant with its clutch renamed gives the same run, to the last digit, as the
    bundled one."""
    plants = Path(bundled_dir("plants"))
    book = (plants / "genta_ex31_1.toml").read_text()
    assert book.count('name = "clutch"') == 1
    (tmp_path / "book.toml").write_text(book.replace('name = "clutch"', 'name = "flexplate"')
                                        .replace('name = "genta_ex31_1"', 'name = "renamed"'))
    si_text = (plants / "genta_ex31_1_si.toml").read_text()
    assert 'extends = "genta_ex31_1"' in si_text
    renamed = tmp_path / "si.toml"
    renamed.write_text(si_text.replace('extends = "genta_ex31_1"', 'extends = "book.toml"'))
    for controller in ("lqg", "mpc"):
        runs = []
        for plant in (str(renamed), "genta_ex31_1_si"):
            code = main(["simulate", plant, "--controller", controller, "--manoeuvre",
                         "tip_in", "--json"])
            out, err = capsys.readouterr()
            assert code == 0, err
            runs.append(json.loads(out))
        assert "flexplate" not in json.dumps(runs[1]) and runs[0]["scores"] == runs[1]["scores"]
        assert runs[0]["scores"]["p2p_seat_accel_mps2"] > 0


# ---- a non-finite measurement stops a feedback strategy ----------------------------------------

@pytest.mark.parametrize("name", ["active_damping", "lqg", "mpc"])
@pytest.mark.parametrize("bad", ["engine_speed_radps", "wheel_speed_radps"])
def test_non_finite_measurement_is_a_simulation_error(si, name, bad):
    """Before: the observer turned NaN into a NaN state and the clipping into -4 N m, held for the
    whole run and reported as a success. Now: a SimulationError naming the strategy, at reset and
    at every step; finite measurements still give a finite request."""
    strategy = load_controller(name, si.modes().first_mode, plant=si)
    speed = si.engine_speed_radps
    good = {"engine_speed_radps": speed, "wheel_speed_radps": speed}
    strategy.reset(10.0, good)
    first = strategy.step(20.0, good)
    assert all(math.isfinite(v) for v in np.atleast_1d(getattr(first, "total_Nm", first)))
    for value in (math.nan, math.inf):
        with pytest.raises(SimulationError, match=re.escape(repr(strategy.name)) +
                           rf".*non-finite measurement \({bad} = {value}\)"):
            strategy.step(20.0, {**good, bad: value})
    with pytest.raises(SimulationError, match=re.escape(repr(strategy.name))):
        strategy.reset(10.0, {**good, bad: math.nan})
    with pytest.raises(SimulationError, match="as numbers"):
        strategy.step(20.0, {"engine_speed_radps": speed})


def test_classic_active_damping_rejects_nan_too(ex31_1):
    """The PD without an observer (ideal torque path, no cutoff_hz: the bundled file's
    cutoff_hz builds the observer) reads the speeds itself."""
    from throttlectl.strategies.controller_file import load_controller_dict

    strategy = load_controller_dict({"type": "active_damping",
                                     "parameters": {"kp_Nms_per_rad": 10.0}},
                                    ex31_1.modes().first_mode, plant=ex31_1)
    assert strategy.observer is None
    good = {"engine_speed_radps": 157.0, "wheel_speed_radps": 157.0}
    strategy.reset(10.0, good)
    assert strategy.step(20.0, good) == pytest.approx(20.0)
    with pytest.raises(SimulationError, match="non-finite measurement"):
        strategy.step(20.0, {**good, "engine_speed_radps": math.nan})


# ---- CasADi never writes its QP to stderr ------------------------------------------------------

_CASADI_NAN = r"""
import math, numpy as np
from throttlectl.errors import SimulationError
from throttlectl.plant.driveline import load_plant
from throttlectl.strategies.controller_file import load_controller
plant = load_plant("genta_ex31_1")
mpc = load_controller("mpc_casadi", plant.modes().first_mode, plant=plant)
speed = plant.engine_speed_radps
good = {"engine_speed_radps": speed, "wheel_speed_radps": speed}
mpc.reset(10.0, good)
print("step", mpc.step(20.0, good))
p = np.full(mpc.problem.n_parameters, math.nan)
for _ in range(20):
    sol = mpc.backend.solve(p)
print("solve", sol.ok, sol.status)
try:
    mpc.step(20.0, {"engine_speed_radps": math.nan, "wheel_speed_radps": speed})
except SimulationError as exc:
    print("error", exc)
"""


def test_casadi_writes_nothing_to_stderr_on_nan():
    """Before: each NaN solve made CasADi's conic fail its bound check and print every QP input
    (H, g, A, bounds) to the C-level stderr, ~4 kB a call and 1.5 MB a run. The backend now
    refuses a non-finite parameter before calling CasADi, and the strategy refuses a non-finite
    measurement before its observer."""
    proc = subprocess.run([sys.executable, "-c", _CASADI_NAN], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stderr == ""
    out = proc.stdout
    assert "solve False non-finite QP parameter" in out
    assert re.search(r"error strategy 'mpc \(casadi.*non-finite measurement", out)
    assert re.search(r"^step ", out, re.M)
