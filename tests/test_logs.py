"""Measured logs in (throttlectl.io.logs) and a logged pedal as a manoeuvre (issue 13, items 1, 2, 5).

Checks against hand-computed conversions, the raw samples of the bundled synthetic log, and an
exact independent reference: a run replayed from its own ``timeseries.csv`` must reproduce it.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from throttlectl.cli.main import main
from throttlectl.errors import LogFileError, ThrottlectlError
from throttlectl.io.channel_map import parse_channel_map
from throttlectl.io.logs import read_log
from throttlectl.sim.log_manoeuvre import detect_events
from throttlectl.sim.manoeuvres import get_manoeuvre
from throttlectl.studies.case import Case
from throttlectl.studies.pipeline import run_case

ROOT = Path(__file__).resolve().parent.parent
LOGS = ROOT / "logs"
EXAMPLE_CSV = LOGS / "synthetic_ex31_1.csv"
EXAMPLE_MF4 = LOGS / "synthetic_ex31_1.mf4"
EXAMPLE_MAP = LOGS / "synthetic_ex31_1.map.toml"


def raw_csv(path: Path) -> dict[str, np.ndarray]:
    """The example CSV's columns, parsed independently of throttlectl (numpy)."""
    skip = sum(1 for line in path.read_text().splitlines() if line.startswith("#"))
    data = np.genfromtxt(path, delimiter=",", names=True, skip_header=skip)
    return {n: data[n] for n in data.dtype.names}


# ---- CSV and MDF4 -------------------------------------------------------------------------
def test_csv_and_mdf4_forms_read_identically():
    a = read_log(EXAMPLE_CSV, EXAMPLE_MAP, plant="genta_ex31_1_nonlinear")
    b = read_log(EXAMPLE_MF4, EXAMPLE_MAP, plant="genta_ex31_1_nonlinear")
    assert a.metadata["format"] == "csv" and b.metadata["format"] == "mdf4"
    np.testing.assert_allclose(a.t_s, b.t_s, rtol=0, atol=1e-12)
    assert set(a.channels) == set(b.channels) == {
        "engine_speed_rpm", "wheel_speed_at_wheel_rpm", "wheel_speed_rpm", "vehicle_accel_mps2",
        "pedal"}
    for name in a.channels:
        np.testing.assert_allclose(a.channels[name], b.channels[name], rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(a.gear, b.gear)
    for log in (a, b):  # the header says it is synthetic and what made it
        assert log.metadata["header"].startswith("SYNTHETIC LOG")
        assert "clutch.stiffness_Nm_per_rad x1.25" in log.metadata["header"]
        assert "friction_torque_Nm x2" in log.metadata["header"]
    assert EXAMPLE_CSV.stat().st_size + EXAMPLE_MF4.stat().st_size < 300_000


def test_example_log_against_its_raw_samples():
    """Units, averaging and delays against the CSV's raw columns, by hand."""
    raw = raw_csv(EXAMPLE_CSV)
    log = read_log(EXAMPLE_CSV, EXAMPLE_MAP, plant="genta_ex31_1_nonlinear")
    h = 0.005
    assert log.sample_step_s == h and log.metadata["time_origin_s"] == 0.0
    # engine speed: no delay, rpm -> rpm, on the raw base
    np.testing.assert_allclose(log.channels["engine_speed_rpm"], raw["EngSpd"][:len(log.t_s)],
                               rtol=0, atol=1e-12)
    # wheel speed: 10 ms delay = 2 samples earlier, rad/s -> rpm, mean of FL and FR
    wheel = (raw["WhlSpd_FL"] + raw["WhlSpd_FR"]) / 2 * 30 / math.pi
    np.testing.assert_allclose(log.channels["wheel_speed_at_wheel_rpm"],
                               wheel[2:2 + len(log.t_s)], rtol=1e-12, atol=1e-9)
    # acceleration: 20 ms = 4 samples earlier, g -> m/s^2
    np.testing.assert_allclose(log.channels["vehicle_accel_mps2"],
                               raw["AccelX"][4:4 + len(log.t_s)] * 9.80665, rtol=0, atol=1e-9)
    np.testing.assert_allclose(log.channels["pedal"], raw["APP"][:len(log.t_s)] / 100, atol=1e-15)
    assert log.duration_s == pytest.approx(5.0 - 0.020, abs=1e-12)  # the common span
    # reduced to the engine shaft by the 2nd gear's overall ratio 1 / (23/63 * 0.2884)
    tau = 0.365079365079365 * 0.2884
    np.testing.assert_allclose(log.channels["wheel_speed_rpm"],
                               log.channels["wheel_speed_at_wheel_rpm"] / tau, rtol=1e-12)
    assert abs(np.median(log.channels["wheel_speed_rpm"]) / 1500 - 1) < 0.3


def write_log(tmp_path: Path, header: str, rows: list[str], map_text: str, name="log.csv"):
    log = tmp_path / name
    log.write_text(header + "\n" + "\n".join(rows) + "\n")
    cmap = tmp_path / "map.toml"
    cmap.write_text(map_text)
    return log, cmap


HAND_MAP = """
[log]
time = "t"
time_unit = "ms"
[channels.engine_speed]
name = "w"
unit = "rad/s"
[channels.wheel_speed]
name = "raw_counts"
unit = "rpm"
scale = 10.0
offset = 5.0
[channels.vehicle_accel]
name = "ax"
unit = "g"
delay_s = 0.02
[channels.vehicle_speed]
name = "v"
unit = "km/h"
[channels.pedal]
name = "app"
unit = "%"
[channels.torque_demand]
name = "trq"
unit = "N m"
"""


def test_unit_conversion_scale_offset_and_delay_by_hand(tmp_path):
    rows = [f"{10 * i},100,2,{0.5 + i},36,50,10" for i in range(6)]  # t in ms, 10 ms apart
    log, cmap = write_log(tmp_path, "t,w,raw_counts,ax,v,app,trq", rows, HAND_MAP)
    got = read_log(log, cmap)
    # the 20 ms accelerometer delay trims the common span to 0..30 ms
    np.testing.assert_allclose(got.t_s, [0.0, 0.01, 0.02, 0.03], atol=1e-15)
    np.testing.assert_allclose(got.channels["engine_speed_rpm"], 100 * 30 / math.pi, rtol=1e-15)
    np.testing.assert_allclose(got.channels["wheel_speed_at_wheel_rpm"], 25.0)  # 10 * 2 + 5
    # value at t is the sensor's reading 20 ms later: (0.5 + i + 2) g
    np.testing.assert_allclose(got.channels["vehicle_accel_mps2"],
                               [(2.5 + i) * 9.80665 for i in range(4)], rtol=1e-15)
    np.testing.assert_allclose(got.channels["vehicle_speed_mps"], 10.0, rtol=1e-15)
    np.testing.assert_allclose(got.channels["pedal"], 0.5)
    np.testing.assert_allclose(got.channels["torque_demand_Nm"], 10.0)
    assert got.metadata["units"]["engine_speed"] == "rad/s"


def test_short_nan_runs_interpolated_and_said_so(tmp_path):
    rows = ["0,1000", "1,1010", "2,", "3,nan", "4,1040", "5,1050"]
    log, cmap = write_log(tmp_path, "time,n", rows,
                          '[log]\nmax_gap_samples = 2\n[channels.engine_speed]\nname = "n"\n'
                          'unit = "rpm"\n')
    got = read_log(log, cmap)
    np.testing.assert_allclose(got.channels["engine_speed_rpm"], [1000, 1010, 1020, 1030, 1040,
                                                                   1050])
    assert got.metadata["gaps_bridged"] == {"n": 2}
    assert "interpolated" in got.metadata["notes"][0]


def test_gear_resampled_by_previous_value(tmp_path):
    rows = [f"{0.1 * i:.1f},{2 if i < 3 else 3}" for i in range(6)]
    log, cmap = write_log(tmp_path, "time,g", rows,
                          '[log]\nsample_step_s = 0.04\n[channels.gear]\nname = "g"\n')
    got = read_log(log, cmap)  # the gear has no unit to state: "-" is its only one
    i = np.searchsorted(np.arange(6) * 0.1, got.t_s + 1e-12, side="right") - 1
    np.testing.assert_array_equal(got.gear, np.where(i < 3, 2, 3))
    assert got.gear.dtype.kind == "i"


# ---- bad input ----------------------------------------------------------------------------
ENGINE = '[channels.engine_speed]\nname = "n"\nunit = "rpm"\n'
BAD = [
    # (header, rows, map, field in the message, reason pattern)
    ("time,n", ["0,1", "1,2"], '[channels.engine_speed]\nname = "N_eng"\nunit = "rpm"\n',
     "channels.engine_speed", r"channel 'N_eng' not in the log"),
    ("time,n", ["0,1", "1,2"], '[channels.engine_speed]\nname = "n"\nunit = "furlong/s"\n',
     "channels.engine_speed.unit", r"unit 'furlong/s' does not convert to engine_speed_rpm"),
    ("time,n", ["0,1", "1,2"], '[channels.engine_speed]\nname = "n"\n',
     "channels.engine_speed.unit", r"no unit in the map and none in the log"),
    ("time,n", ["0,1", "2,2", "1,3"], ENGINE,
     "channels.engine_speed", r"time \(time\) is not increasing at sample 2"),
    ("time,n", ["0,1", "1,2", "1,3"], ENGINE,
     "channels.engine_speed", r"not increasing at sample 2 \(1 s then 1 s\)"),
    ("time,n", [f"{i},{'' if 1 <= i <= 7 else i}" for i in range(10)], ENGINE,
     "channels.engine_speed", r"7 consecutive NaN samples from t = 1 s"),
    ("time,n", ["0,1", "1,2"], ENGINE + 'delay = 0.01\n',
     "channels.engine_speed.delay", r"unknown key 'delay'; did you mean 'delay_s'"),
    ("time,g", ["0,1", "1,2.5"], '[channels.gear]\nname = "g"\n',
     "channels.gear", r"gear 2.5 at t = 1 s is not a whole number"),
    ("time,n", ["0,1", "1,x"], ENGINE, "n", r"line 3: 'x' is not a number"),
]


@pytest.mark.parametrize("header, rows, map_text, field, reason", BAD)
def test_bad_input_is_one_line_naming_file_and_channel(tmp_path, header, rows, map_text, field,
                                                       reason):
    log, cmap = write_log(tmp_path, header, rows, map_text)
    with pytest.raises(LogFileError, match=reason) as info:
        read_log(log, cmap)
    message = str(info.value)
    assert "\n" not in message and info.value.field == field
    assert str(log) in message or str(cmap) in message
    assert isinstance(info.value, ThrottlectlError) and isinstance(info.value, ValueError)


def test_gear_channel_disagreeing_with_the_speeds(tmp_path):
    lines = EXAMPLE_CSV.read_text().splitlines()
    head = [ln for ln in lines if ln.startswith("#") or ln.startswith("time")]
    body = [ln for ln in lines if ln and not ln.startswith(("#", "time"))]
    body = [ln[:-len("2.0")] + "3.0" for ln in body]  # logged as 3rd, driven in 2nd
    log = tmp_path / "wrong_gear.csv"
    log.write_text("\n".join(head + body) + "\n")
    with pytest.raises(LogFileError, match=r"gear 3 from t = 0.000 s to 4.980 s disagrees with "
                       r"the speeds: engine/wheel speed ratio 9.\d+ \(median\), gear 3 of "
                       r"genta_ex31_1_nonlinear gives 6.588, gear 2 9.498 \(tolerance 5%\)") as info:
        read_log(log, EXAMPLE_MAP, plant="genta_ex31_1_nonlinear")
    assert info.value.field == "channels.gear" and str(log) in str(info.value)
    read_log(log, EXAMPLE_MAP)  # without a plant there is nothing to check the gear against


def test_mdf4_unit_disagreeing_with_the_map(tmp_path):
    cmap = tmp_path / "m.toml"
    cmap.write_text('[channels.vehicle_accel]\nname = "AccelX"\nunit = "m/s^2"\n')
    with pytest.raises(LogFileError, match=r"channels.vehicle_accel.unit: channel 'AccelX': "
                       r"the map says 'm/s\^2', the log's channel carries 'g'"):
        read_log(EXAMPLE_MF4, cmap)
    cmap.write_text('[channels.vehicle_accel]\nname = "AccelX"\n')  # the MDF4's own unit
    np.testing.assert_allclose(read_log(EXAMPLE_MF4, cmap).channels["vehicle_accel_mps2"],
                               raw_csv(EXAMPLE_CSV)["AccelX"] * 9.80665, atol=1e-12)


def test_map_errors_name_the_map():
    with pytest.raises(LogFileError, match=r"m.toml: channels: maps no channel"):
        parse_channel_map({"channels": {}}, "m.toml")
    with pytest.raises(LogFileError, match=r"m.toml: channels.engine_speed.name: must be a "
                                           r"channel name"):
        parse_channel_map({"channels": {"engine_speed": {"name": ["a", "b"]}}}, "m.toml")


def test_a_csv_without_own_names_needs_a_map(tmp_path):
    log = tmp_path / "x.csv"
    log.write_text("time,n\n0,1\n1,2\n")
    with pytest.raises(LogFileError, match=r"x.csv: no channel map given and the columns are not "
                                           r"throttlectl's own"):
        read_log(log)


@pytest.mark.parametrize("manoeuvre, message", [
    ("log:{tmp}/missing.csv", r"missing.csv: file not found"),
    ("log:{tmp}/bad.csv,map={tmp}/bad.map.toml", r"bad.csv: channels.engine_speed: channel "
                                                  r"'N_eng' not in the log"),
    ("log:{tmp}/nopedal.csv", r"nopedal.csv: pedal: the log has neither a pedal nor a "
                              r"torque_demand channel"),
    ("log:no_such_bundled_log", r"no_such_bundled_log: no such file and no bundled log of that "
                                r"name \(bundled: synthetic_ex31_1\)"),
])
def test_cli_bad_log_is_one_line_exit_2(tmp_path, capsys, manoeuvre, message):
    (tmp_path / "bad.csv").write_text("time,n\n0,1\n1,2\n")
    (tmp_path / "bad.map.toml").write_text('[channels.engine_speed]\nname = "N_eng"\nunit = "rpm"\n')
    (tmp_path / "nopedal.csv").write_text("t_s,engine_speed_rpm\n0,1500\n1,1500\n")
    code = main(["simulate", "genta_ex31_1", "--manoeuvre", manoeuvre.format(tmp=tmp_path)])
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert __import__("re").search(message, err), err


def test_cli_bad_log_in_a_fresh_process(tmp_path):
    (tmp_path / "bad.csv").write_text("time,n\n0,1\n0,2\n")
    (tmp_path / "bad.map.toml").write_text(ENGINE)
    proc = subprocess.run([sys.executable, "-m", "throttlectl.cli.main", "compare", "genta_ex31_1",
                           "--controllers", "none,notch_auto", "--manoeuvre",
                           f"log:{tmp_path}/bad.csv"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert "bad.csv: channels.engine_speed: channel 'n': time (time) is not increasing" in \
        proc.stderr


# ---- a log as a manoeuvre -----------------------------------------------------------------
def test_event_rule_on_hand_traces():
    t = np.arange(10) * 0.1
    step = np.r_[[0.2] * 3, [1.0] * 4, [0.0] * 3]
    assert detect_events(t, step, 1.0) == pytest.approx({"tip_in": 0.3, "tip_out": 0.7})
    ramp = np.r_[0.2, 0.2, 0.3, 0.4, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5]
    assert detect_events(t, ramp, 1.0) == pytest.approx({"tip_in": 0.2})
    noisy = 0.3 + np.r_[0.01, -0.01, 0.015, -0.012, 0.0, 0.01, -0.01, 0.0, 0.01, 0.0]
    assert detect_events(t, noisy, 1.0) == {}


def test_simulate_the_bundled_log_and_its_events(tmp_path, capsys):
    code = main(["simulate", "genta_ex31_1_si", "--manoeuvre", "log:synthetic_ex31_1",
                 "-o", str(tmp_path / "run")])
    assert code == 0, capsys.readouterr().err
    out = capsys.readouterr().out
    assert "log:synthetic_ex31_1.csv" in out and "health: ok" in out
    # the events from the raw pedal column: the first sample of the step up and of the release
    raw = raw_csv(EXAMPLE_CSV)
    t, app = raw["time"], raw["APP"]
    up = t[np.argmax(app > 50)]
    down = t[np.argmax((app < 50) & (t > up))]
    result = run_case(Case("genta_ex31_1_si", manoeuvre="log:synthetic_ex31_1"))
    assert result.events == pytest.approx({"tip_in": up, "tip_out": down}, abs=1e-9)
    assert up == pytest.approx(0.2) and 1.0 < down < 2.0
    m = get_manoeuvre("log:synthetic_ex31_1")
    assert m.duration_s == pytest.approx(4.98) and m.parameters["map"].endswith(".map.toml")
    assert result.metadata["manoeuvre_parameters"]["file_sha256"] == m.parameters["file_sha256"]
    # the pedal applied at each ECU sample is the log's sample there
    k = np.arange(0, len(result.t_s) - 1, 10)  # ECU samples (10 ms) on the 1 ms output grid
    applied = result.signals["pedal"][k + 1]
    logged = app[np.round(result.t_s[k] / 0.005).astype(int)] / 100
    np.testing.assert_allclose(applied, logged, rtol=0, atol=1e-15)
    assert result.health.healthy


@pytest.mark.parametrize("plant, strategy", [("genta_ex31_1", "none"),
                                             ("genta_ex31_1_si", "notch_auto")])
def test_replaying_a_runs_timeseries_reproduces_it(tmp_path, plant, strategy):
    """Independent check: the run's own pedal, written by ``simulate --out`` and replayed as a
    log, drives the same plant and strategy to the same signals (the only difference is the
    CSV's 10 significant digits of the pedal: 1e-8 of each signal's range)."""
    original = run_case(Case(plant, strategy=strategy, manoeuvre="ex31_1"))
    original.save(tmp_path / "run", plots=False)
    replayed = run_case(Case(plant, strategy=strategy,
                             manoeuvre=f"log:{tmp_path}/run/timeseries.csv"))
    assert replayed.events == pytest.approx(original.events, abs=1e-12)
    np.testing.assert_allclose(replayed.result.t_s, original.result.t_s, atol=1e-12)
    for name, ref in original.result.signals.items():
        scale = max(1.0, float(np.ptp(ref)))
        np.testing.assert_allclose(replayed.result.signals[name], ref, rtol=0, atol=1e-8 * scale,
                                   err_msg=name)
    for key in ("p2p_seat_accel_mps2", "tip_in_frequency_hz", "response_time_s"):
        assert replayed.scores[key] == pytest.approx(original.scores[key], rel=1e-6)


def test_replaying_a_torque_request_reproduces_the_run(tmp_path):
    """Without a pedal the logged torque_demand_Nm is the demand (the pedal that asks for it)."""
    original = run_case(Case("genta_ex31_1", manoeuvre="tip_in_tip_out"))
    s, t = original.result.signals, original.result.t_s
    lines = ["t_s,engine_speed_rpm,torque_demand_Nm"]
    lines += [",".join(repr(float(v)) for v in (t[i], s["engine_speed_rpm"][i],
                                                 s["torque_demand_Nm"][i]))
              for i in range(len(t))]
    (tmp_path / "trq.csv").write_text("\n".join(lines) + "\n")
    m = get_manoeuvre(f"log:{tmp_path}/trq.csv")
    assert m.replay.kind == "torque_demand_Nm"
    replayed = run_case(Case("genta_ex31_1", manoeuvre=m))
    assert replayed.events == pytest.approx(original.events, abs=1e-12)
    for name in ("engine_speed_rpm", "vehicle_accel_mps2", "torque_demand_Nm", "pedal"):
        ref = s[name]
        np.testing.assert_allclose(replayed.result.signals[name], ref, rtol=0,
                                   atol=1e-12 * max(1.0, float(np.ptp(ref))), err_msg=name)


def test_the_generator_script_writes_matching_csv_and_mdf4(tmp_path):
    proc = subprocess.run([sys.executable, str(ROOT / "tools" / "make_synthetic_log.py"),
                           "--out", str(tmp_path), "--name", "short", "--duration", "1.0",
                           "--rate-hz", "100", "--manoeuvre", "tip_in"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    a = read_log(tmp_path / "short.csv", tmp_path / "short.map.toml")
    b = read_log(tmp_path / "short.mf4", tmp_path / "short.map.toml")
    assert a.sample_step_s == 0.01 and len(a.t_s) == 99  # 0..0.98 s: the 20 ms delay trims
    for name in a.channels:
        np.testing.assert_allclose(a.channels[name], b.channels[name], rtol=1e-12, atol=1e-12)
    assert a.metadata["header"] == b.metadata["header"]
    assert a.metadata["header"].startswith("SYNTHETIC LOG")
    assert "manoeuvre: tip_in, no strategy; logger 100 Hz, noise seed 13" in a.metadata["header"]
    # seeded: the same command makes the same samples
    again = tmp_path / "again"
    subprocess.run([sys.executable, str(ROOT / "tools" / "make_synthetic_log.py"), "--out",
                    str(again), "--name", "short", "--duration", "1.0", "--rate-hz", "100",
                    "--manoeuvre", "tip_in"], check=True, capture_output=True, timeout=300)
    assert (again / "short.csv").read_text() == (tmp_path / "short.csv").read_text()


def test_cli_log_summary(capsys):
    import json

    assert main(["log", "synthetic_ex31_1", "--plant", "genta_ex31_1_nonlinear", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    raw = raw_csv(EXAMPLE_CSV)
    assert summary["gears"] == [2] and summary["sample_step_s"] == 0.005
    assert summary["channels"]["engine_speed_rpm"]["max"] == raw["EngSpd"][:997].max()
    assert summary["events"]["tip_in"] == pytest.approx(0.2)
    assert summary["metadata"]["header"].startswith("SYNTHETIC LOG")
