"""Scheduled filters as DCM calibration maps (issue 14, item 5): ``schedule --export --out DIR``.

The DCM file is read back by a minimal parser written here (independent of
throttlectl.io.dcm), and every axis point and value is compared with the schedule computed
in-process and with the command's own schedule.json.
"""

from __future__ import annotations

import json
import os
import shutil
import stat
import subprocess

import pytest

from throttlectl.cli.main import main
from throttlectl.io.dcm import DcmFileError, DcmMap, format_dcm, read_dcm
from throttlectl.plant.spec import load_plant_spec
from throttlectl.studies import scheduling

TOL = 1e-9
PLANT = "genta_ex31_1_si"


def parse_kennfelder(text: str) -> tuple[list[str], dict]:
    """Header comments and {name: {nx, ny, x, y, w, units..., langname}} of a DCM text."""
    lines = text.splitlines()
    comments = [ln[1:].strip() for ln in lines if ln.startswith("*")]
    body = [ln.split() for ln in lines if ln.strip() and ln.strip()[0] not in "*!."]
    assert body[0] == ["KONSERVIERUNG_FORMAT", "2.0"]
    maps, cur = {}, None
    for toks in body[1:]:
        key = toks[0]
        if key == "KENNFELD":
            assert cur is None and len(toks) == 4
            cur = {"nx": int(toks[2]), "ny": int(toks[3]), "x": [], "y": [], "w": []}
            maps[toks[1]] = cur
        elif key == "END":
            cur = None
        elif key == "ST/X":
            cur["x"] += map(float, toks[1:])
        elif key == "ST/Y":
            cur["y"].append(float(toks[1]))
            cur["w"].append([])
        elif key == "WERT":
            cur["w"][-1] += map(float, toks[1:])
        else:  # LANGNAME / EINHEIT_*: one quoted text
            cur[key] = " ".join(toks[1:]).strip('"')
    assert cur is None
    return comments, maps


def check_against(maps: dict, sched, family: str) -> None:
    gears, rpms = sorted(sched.gears), sorted(sched.rpms)
    params = sched.entries[(gears[0], rpms[0])]["parameters"]
    assert set(maps) == {f"{family}_{p}" for p in params}
    for p in params:
        m = maps[f"{family}_{p}"]
        assert (m["nx"], m["ny"]) == (len(rpms), len(gears))
        assert m["EINHEIT_X"] == "rpm" and m["EINHEIT_Y"] == "gear"
        assert m["EINHEIT_W"] == ("Hz" if p == "frequency_hz" else "-")
        assert m["LANGNAME"]
        assert m["x"] == pytest.approx(rpms, abs=TOL, rel=0)
        assert m["y"] == pytest.approx(gears, abs=TOL, rel=0)
        assert len(m["w"]) == len(gears)
        for j, g in enumerate(gears):
            want = [sched.entries[(g, n)]["parameters"][p] for n in rpms]
            assert m["w"][j] == pytest.approx(want, abs=TOL, rel=0), (p, g)


def test_notch_export_parses_back_to_the_schedule(tmp_path, capsys):
    """Speeds given out of order: the map's axes are sorted and the values follow them."""
    out = tmp_path / "sched"
    old = os.umask(0o077)  # the deliverable is 0644 whatever the umask
    try:
        code = main(["schedule", PLANT, "--family", "notch", "--gears", "1,2",
                     "--rpm", "2500,1500", "--no-compare", "--export", "--out", str(out)])
    finally:
        os.umask(old)
    capsys.readouterr()
    assert code == 0
    path = out / "notch_schedule.dcm"
    assert stat.S_IMODE(path.stat().st_mode) == 0o644
    text = path.read_text()
    comments, maps = parse_kennfelder(text)

    spec = load_plant_spec(PLANT)
    sched = scheduling.schedule(spec, "notch", (1, 2), (2500.0, 1500.0))
    check_against(maps, sched, "notch")
    assert maps["notch_pole_damping"]["w"] == [[0.7, 0.7], [0.7, 0.7]]
    # the notch frequency follows the first mode: rising with the gear
    f = maps["notch_frequency_hz"]["w"]
    assert f[1][0] > 1.5 * f[0][0]

    # the same numbers as the command's own schedule.json (rpm columns in the given order)
    saved = json.loads((out / "schedule.json").read_text())
    assert saved["engine_speeds_rpm"] == [2500.0, 1500.0]
    for j, row in enumerate(saved["tables"]["frequency_hz"]):
        assert maps["notch_frequency_hz"]["w"][j] == pytest.approx(row[::-1], abs=TOL, rel=0)

    header = "\n".join(comments)
    assert f"plant: {PLANT}" in header and spec.file_hash in header
    from throttlectl import __version__
    assert f"throttlectl {__version__}" in header

    # the package's reader agrees with the independent parser
    mine = read_dcm(text, str(path))
    for name, m in maps.items():
        assert list(mine[name].x) == m["x"] and list(mine[name].y) == m["y"]
        assert [list(r) for r in mine[name].values] == m["w"]
        assert mine[name].unit_w == m["EINHEIT_W"]


def test_ei_export_with_the_comparison_writes_every_parameter(tmp_path, capsys):
    out = tmp_path / "ei"
    code = main(["schedule", PLANT, "--family", "ei", "--gears", "2", "--rpm", "1500,2500",
                 "--export", "--out", str(out)])
    capsys.readouterr()
    assert code == 0
    assert (out / "fixed_vs_scheduled.json").is_file()
    path = out / "ei_schedule.dcm"
    assert stat.S_IMODE(path.stat().st_mode) == 0o644
    _, maps = parse_kennfelder(path.read_text())
    sched = scheduling.schedule(load_plant_spec(PLANT), "ei", (2,), (1500.0, 2500.0))
    check_against(maps, sched, "ei")
    assert set(maps) == {"ei_frequency_hz", "ei_damping_ratio", "ei_vtol"}


def test_export_without_out_is_a_one_line_error(capsys):
    code = main(["schedule", PLANT, "--gears", "1", "--rpm", "1500", "--export"])
    out, err = capsys.readouterr()
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and "--out" in err


def test_long_axes_wrap_six_numbers_a_line_and_read_back():
    x = tuple(1000.0 + 250.0 * i for i in range(8))
    values = ((0.1 + 1e-12, *range(1, 8)), tuple(v / 3 for v in range(8)))
    m = DcmMap("m", "a map", x, (1.0, 2.0), values, "rpm", "gear", "Hz")
    text = format_dcm([m], ["head"])
    assert max(len(ln.split()) - 1 for ln in text.splitlines()
               if ln.strip().startswith(("ST/X", "WERT"))) == 6
    back = read_dcm(text)["m"]
    assert back.x == x and back.values == tuple(tuple(float(v) for v in r) for r in values)


def test_malformed_map_names_the_file_and_line():
    text = "KONSERVIERUNG_FORMAT 2.0\nKENNFELD m 2 1\n   ST/X 1 2\n   ST/Y 1\n   WERT 3\nEND\n"
    with pytest.raises(DcmFileError, match=r"f\.dcm: line 6: .*2 x 1"):
        read_dcm(text, "f.dcm")
    with pytest.raises(ValueError, match="strictly increasing"):
        DcmMap("m", "", (2.0, 1.0), (1.0,), ((1.0, 2.0),))


GCC = shutil.which("gcc")

DRIVER_C = r"""
#include <stdio.h>
#include "{p}.h"
int main(void)
{{
    int gear;
    double rpm;
    {p}_params q;
    while (scanf("%d %lf", &gear, &rpm) == 2) {{
        int rc = {p}_lookup(gear, rpm, &q);
        if (rc != 0) {{ printf("%d\n", rc); continue; }}
        printf("0 %.17g %.17g %.17g\n", q.frequency_hz, q.damping_ratio, q.pole_damping);
    }}
    return 0;
}}
"""


@pytest.mark.skipif(GCC is None, reason="gcc not found on PATH: cannot compile the C export")
def test_c_lookup_tables_match_the_python_schedule(tmp_path, capsys):
    """The exported C tables, compiled with gcc, give Schedule.controller_at to 1e-9 on the grid,
    between its speeds and outside them (held), and refuse an unscheduled gear."""
    out = tmp_path / "sched"
    assert main(["schedule", PLANT, "--family", "notch", "--gears", "1,3", "--rpm",
                 "3500,1500,2500", "--no-compare", "--export", "--out", str(out)]) == 0
    capsys.readouterr()
    p = "notch_schedule"
    for ext in (".h", ".c"):
        assert stat.S_IMODE((out / f"{p}{ext}").stat().st_mode) == 0o644
    (tmp_path / "main.c").write_text(DRIVER_C.format(p=p))
    exe = tmp_path / "lookup"
    subprocess.run([GCC, "-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-O2",
                    "-I", str(out), "-o", str(exe), str(tmp_path / "main.c"),
                    str(out / f"{p}.c"), "-lm"], check=True, capture_output=True, text=True)
    queries = [(g, n) for g in (1, 3) for n in (900.0, 1500.0, 1800.5, 2500.0, 3000.0,
                                                 3499.9, 3500.0, 6000.0)]
    text = "\n".join(f"{g} {n!r}" for g, n in queries + [(2, 1500.0)])
    lines = subprocess.run([str(exe)], input=text, check=True, capture_output=True,
                           text=True).stdout.splitlines()
    assert len(lines) == len(queries) + 1 and lines[-1] == "-1"
    sched = scheduling.schedule(load_plant_spec(PLANT), "notch", (1, 3),
                                (3500.0, 1500.0, 2500.0))
    for (g, n), line in zip(queries, lines):
        rc, *got = line.split()
        want = sched.controller_at(g, n)["parameters"]
        assert rc == "0"
        assert [float(v) for v in got] == pytest.approx(
            [want["frequency_hz"], want["damping_ratio"], want["pole_damping"]],
            abs=TOL, rel=0), (g, n)
    # on the grid, the design itself
    grid = dict(zip(queries, lines))
    assert float(grid[(3, 2500.0)].split()[1]) == pytest.approx(
        sched.controller(3, 2500.0)["parameters"]["frequency_hz"], abs=TOL, rel=0)


DRIVER_F32_C = r"""
#include <stdio.h>
#include "{p}.h"
int main(void)
{{
    int gear;
    float rpm;
    {p}_params q;
    while (scanf("%d %f", &gear, &rpm) == 2) {{
        int rc = {p}_lookup(gear, rpm, &q);
        if (rc != 0) {{ printf("%d\n", rc); continue; }}
        printf("0 %.9g %.9g %.9g\n", (double)q.frequency_hz, (double)q.damping_ratio,
               (double)q.pole_damping);
    }}
    return 0;
}}
"""


@pytest.mark.skipif(GCC is None, reason="gcc not found on PATH: cannot compile the C export")
def test_float32_lookup_tables_match_the_schedule_to_their_stated_tolerance(tmp_path, capsys):
    """``schedule --export --precision float32``: float tables and arithmetic, compiled with
    -std=c99 -pedantic -Wall -Wextra -Werror, within calibration_c.float32_tolerance of
    Schedule.controller_at for each map row, on, between and outside the axis points."""
    from throttlectl.strategies.calibration_c import float32_tolerance
    from throttlectl.strategies.calibration_maps import schedule_maps

    out = tmp_path / "sched"
    assert main(["schedule", PLANT, "--family", "notch", "--gears", "1,3", "--rpm",
                 "3500,1500,2500", "--no-compare", "--export", "--precision", "float32",
                 "--out", str(out)]) == 0
    capsys.readouterr()
    p = "notch_schedule"
    h, c = (out / f"{p}{ext}" for ext in (".h", ".c"))
    assert "float frequency_hz;" in h.read_text() and "double" not in c.read_text()
    assert [stat.S_IMODE(f.stat().st_mode) for f in (h, c)] == [0o644, 0o644]
    (tmp_path / "main.c").write_text(DRIVER_F32_C.format(p=p))
    exe = tmp_path / "lookup"
    subprocess.run([GCC, "-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-O2",
                    "-I", str(out), "-o", str(exe), str(tmp_path / "main.c"), str(c), "-lm"],
                   check=True, capture_output=True, text=True)
    queries = [(g, n) for g in (1, 3) for n in (900.0, 1500.0, 1800.5, 2500.0, 3123.4, 3500.0,
                                                 6000.0)]
    text = "\n".join(f"{g} {n!r}" for g, n in queries + [(2, 1500.0)])
    lines = subprocess.run([str(exe)], input=text, check=True, capture_output=True,
                           text=True).stdout.splitlines()
    assert lines[-1] == "-1"
    sched = scheduling.schedule(load_plant_spec(PLANT), "notch", (1, 3),
                                (3500.0, 1500.0, 2500.0))
    maps = {m.name.split("_", 1)[1]: m for m in schedule_maps(sched)}
    keys = ("frequency_hz", "damping_ratio", "pole_damping")
    worst = 0.0
    for (g, n), line in zip(queries, lines):
        rc, *got = line.split()
        assert rc == "0"
        want = sched.controller_at(g, n)["parameters"]
        row = list(maps["frequency_hz"].y).index(g)
        for k, v in zip(keys, got):
            tol = float32_tolerance(maps[k].values[row], maps[k].x)
            err = abs(float(v) - want[k])
            assert err <= tol, (g, n, k, err, tol)
            worst = max(worst, err / tol)
    assert worst > 0.0  # single precision, not double: some error shows


def test_precision_needs_export(capsys):
    assert main(["schedule", PLANT, "--gears", "1", "--rpm", "1500", "--no-compare",
                 "--precision", "float32"]) == 2
    assert "--precision applies to the exported C code" in capsys.readouterr().err
