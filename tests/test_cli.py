"""The command line: outputs, JSON shapes, one-line errors with exit code 2, atomic outputs."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from throttlectl.cli.main import main


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_modes_json(capsys):
    code, out, _ = run(capsys, "modes", "--json")
    data = json.loads(out)
    assert code == 0
    first = data["first_mode"]
    assert first["imag"] == pytest.approx(35.58, rel=5e-3)
    assert data["rigid_body_modes"] == 3
    assert {"real", "imag", "frequency_hz", "damping_ratio", "rigid_body"} <= set(data["modes"][0])


def test_modes_all_gears(capsys):
    code, out, _ = run(capsys, "modes", "genta_ex31_1", "--all-gears", "--rpm", "2000", "--json")
    gears = json.loads(out)["gears"]
    assert [g["gear"] for g in gears] == [1, 2, 3, 4, 5]
    assert all(g["engine_speed_rpm"] == pytest.approx(2000) for g in gears)


def test_simulate_writes_complete_outputs(capsys, tmp_path):
    out_dir = tmp_path / "run"
    code, out, _ = run(capsys, "simulate", "genta_ex31_1", "--controller", "zv_auto",
                       "--out", str(out_dir), "--json")
    assert code == 0
    data = json.loads(out)
    assert data["scores"]["p2p_seat_accel_mps2"] < 0.1
    assert sorted(p.name for p in out_dir.iterdir() if p.name != ".throttlectl-output") == ["scores.json", "simulation.png",
                                                        "timeseries.csv"]
    assert json.loads((out_dir / "scores.json").read_text())["scores"] == data["scores"]


@pytest.mark.parametrize("argv,match", [
    (["simulate", "--manoeuvre", "tipin"], "unknown manoeuvre 'tipin'"),
    (["simulate", "--controller", "nosuch"], "nosuch"),
    (["simulate", "genta_ex31_1", "--rpm", "-5"], "engine_speed_rpm (requested): must be > 0"),
    (["compare", "--controllers", "none,nosuch"], "nosuch"),
    (["compare", "--controllers", "none", "--rank-by", "comfort"], "unknown score 'comfort'"),
    (["design", "rate_limit"], "is not a linear filter"),
    (["modes", "plants/nope.toml"], "file not found"),
])
def test_bad_input_one_line_exit_2_nothing_written(capsys, tmp_path, argv, match):
    out_dir = tmp_path / "out"
    code, out, err = run(capsys, *argv, "--out", str(out_dir)) if argv[0] != "modes" else run(
        capsys, *argv)
    assert code == 2
    assert match in err and err.count("\n") == 1 and "Traceback" not in err
    assert not out_dir.exists()
    assert not list(tmp_path.iterdir())


def test_compare_json_shape(capsys, tmp_path):
    code, out, _ = run(capsys, "compare", "--controllers", "none,notch_auto", "--json",
                       "--out", str(tmp_path / "cmp"))
    data = json.loads(out)
    assert [r["controller"] for r in data["results"]] == ["notch_auto", "none"]
    assert "response_time_s" in data["results"][0]
    files = {p.name for p in (tmp_path / "cmp").iterdir() if p.name != ".throttlectl-output"}
    assert {"comparison.json", "comparison.csv", "overlay.png", "comfort_vs_response.png"} <= files


def test_design_export(capsys, tmp_path):
    code, out, _ = run(capsys, "design", "notch_auto", "--out", str(tmp_path / "d"), "--export",
                       "--json")
    data = json.loads(out)
    assert data["design"]["plant_file_sha256"]
    assert data["sample_time_s"] == 0.01
    names = {p.suffix for p in (tmp_path / "d").iterdir() if p.name != ".throttlectl-output"}
    assert names == {".png", ".json", ".h", ".c"}


def test_console_script_usage_error_is_one_line():
    proc = subprocess.run([sys.executable, "-m", "throttlectl.cli.main", "simulate", "--bogus"],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1


def test_list_names_what_the_other_commands_accept(capsys):
    # Issue 16: no command listed the bundled plants, controllers and manoeuvres.
    import tomllib

    from throttlectl.io.bundled import bundled_dir
    from throttlectl.sim.manoeuvres import MANOEUVRES

    assert main(["list", "--json"]) == 0
    listing = json.loads(capsys.readouterr().out)
    plants = {p["name"]: p for p in listing["plants"]}
    assert set(plants) == {p.stem for p in bundled_dir("plants").glob("*.toml")}
    assert plants["genta_ex31_1_nonlinear"]["nonlinear"] and not plants["genta_ex31_1"]["nonlinear"]
    source = tomllib.loads((bundled_dir("plants") / "genta_ex31_2.toml").read_text())["source"]
    assert plants["genta_ex31_2"]["source"] == source
    controllers = {c["name"]: c for c in listing["controllers"]}
    assert set(controllers) == {p.stem for p in bundled_dir("controllers").glob("*.toml")}
    assert controllers["notch_auto"]["type"] == "notch"
    assert [m["name"] for m in listing["manoeuvres"]] == list(MANOEUVRES)
    # Every listed name is accepted where the listing says.
    for name in plants:
        assert main(["modes", name, "--json"]) == 0
    capsys.readouterr()
    assert main(["list"]) == 0
    text = capsys.readouterr().out
    for section in ("Plants (PLANT):", "Controllers (--controller, --controllers):",
                    "Manoeuvres (--manoeuvre):"):
        assert section in text
    assert "  zv_auto " in text and "  ex31_1 " in text


def test_tex_markup_in_names_reaches_no_parser(capsys, tmp_path):
    # Issue 16: a plant named "$\frac{a$" ended `simulate --out` in matplotlib's mathtext
    # ParseSyntaxException; a controller file named so did the same in `compare --out`.
    from throttlectl.io.bundled import bundled_dir

    text = (bundled_dir("plants") / "genta_ex31_1.toml").read_text()
    plant = tmp_path / "tex_plant.toml"
    plant.write_text(text.replace('name = "genta_ex31_1"', 'name = "$\\\\frac{a$ ^_"', 1))
    controller = tmp_path / "$\\frac{x$.toml"
    controller.write_text((bundled_dir("controllers") / "lowpass_2hz.toml").read_text())
    assert main(["simulate", str(plant), "--manoeuvre", "tip_in", "--out", str(tmp_path / "s")]) == 0
    assert (tmp_path / "s" / "simulation.png").stat().st_size > 0
    assert main(["compare", str(plant), "--controllers", f"none,{controller}", "--manoeuvre",
                 "tip_in", "--out", str(tmp_path / "c")]) == 0
    assert main(["sweep", str(plant), "--controllers", str(controller), "--gears", "2",
                 "--rpm", "1500", "--out", str(tmp_path / "w")]) == 0
    assert capsys.readouterr().err == ""


def test_every_command_prints_its_help(capsys):
    # `robustness --help` crashed on the unescaped % of its default ranges (argparse formats
    # help strings with %).
    from throttlectl.cli.main import _commands, main

    for name in _commands():
        with pytest.raises(SystemExit) as stop:
            main([name, "--help"])
        assert stop.value.code == 0, name
        assert "usage:" in capsys.readouterr().out, name
