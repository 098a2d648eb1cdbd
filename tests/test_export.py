"""Tests of throttlectl.strategies.export: JSON round trip and the generated C code, compiled with gcc
and checked against python-control's forced_response of the filter's discrete system."""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess

import control
import numpy as np
import pytest

from throttlectl.strategies import export
from throttlectl.errors import ControllerFileError
from throttlectl.strategies.filters import (butterworth_lowpass, cascade, discretise, first_order_lowpass,
                                 notch_from_mode, pass_through)
from throttlectl.strategies.shapers import InputShaper, RateLimiter, ei, zv, zvd

TS = 0.01
WN = math.hypot(1.69, 35.58)  # Genta & Morello Ex. 31.1 first mode
F_N, ZETA = WN / (2 * math.pi), 1.69 / WN
DESIGN = {"plant": "genta_ex31_1", "plant_sha256": "0" * 64, "gear": 1,
          "engine_speed_rpm": 1500.0, "first_mode_hz": F_N}


def _filters():
    notch = discretise(notch_from_mode(F_N, ZETA, 0.7), TS, name="notch")
    return {
        "none": pass_through(TS),
        "lowpass1": discretise(first_order_lowpass(2.0), TS, name="lp"),
        "butter4": discretise(butterworth_lowpass(4, 1.0), TS, name="b4"),
        "notch": notch,
        "zv_round": InputShaper.from_shaper(zv(F_N, ZETA), TS, "round"),
        "ei": InputShaper.from_shaper(ei(F_N, ZETA), TS),
        "zvd_notch_lp": cascade(InputShaper.from_shaper(zvd(F_N, ZETA), TS), notch,
                                discretise(first_order_lowpass(8.0), TS)),
    }


def _input(n=600, seed=2024):
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.normal(0.0, 15.0, n)) + 100.0


def test_json_export(tmp_path):
    flt = _filters()["zvd_notch_lp"]
    path = export.export_json(flt, tmp_path / "f.json", DESIGN)
    data = json.loads(path.read_text())
    assert data["format"] == export.FORMAT_NAME and data["sample_time_s"] == TS
    assert data["design"] == DESIGN
    assert [tuple(s) for s in data["sections"]] == list(flt.sos)
    assert tuple(data["fir"]["delays_samples"]) == flt.fir_delays
    assert tuple(data["fir"]["gains"]) == flt.fir_gains  # 17 digits: exact round trip
    assert data["dc_gain"] == pytest.approx(1.0, abs=1e-12)
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".tmp")]


def test_atomic_write_keeps_old_file_on_error(tmp_path):
    target = tmp_path / "f.json"
    target.write_text("old")
    with pytest.raises(ControllerFileError, match="design: not JSON-serialisable"):
        export.export_json(_filters()["notch"], target, {"bad": object()})
    assert target.read_text() == "old"
    assert os.listdir(tmp_path) == ["f.json"]


@pytest.mark.parametrize("bad, match", [
    (RateLimiter("rl", TS, 100.0, 100.0), "filter: RateLimiter is not a linear filter"),
])
def test_nonlinear_export_rejected(tmp_path, bad, match):
    with pytest.raises(ControllerFileError, match=match):
        export.export_json(bad, tmp_path / "x.json")


def test_bad_prefix_rejected(tmp_path):
    with pytest.raises(ControllerFileError, match="prefix: not a C identifier"):
        export.export_c(_filters()["notch"], tmp_path, "1notch")


GCC = shutil.which("gcc")

MAIN_C = r"""
#include <stdio.h>
#include "{p}.h"
int main(int argc, char **argv)
{{
    {p}_state s;
    {t} u;
    {t} u0 = 0;
    if (argc > 1 && sscanf(argv[1], "{fmt}", &u0) != 1) return 2;
    {p}_init(&s, u0);
    while (scanf("{fmt}", &u) == 1) printf("%.17g\n", (double){p}_step(&s, u));
    return 0;
}}
"""
C_TYPES = {"float64": ("double", "%lf"), "float32": ("float", "%f")}


def _compile(flt, tmp_path, prefix="tf", precision="float64"):
    export.export_c(flt, tmp_path, prefix, DESIGN, precision)
    t, fmt = C_TYPES[precision]
    (tmp_path / "main.c").write_text(MAIN_C.format(p=prefix, t=t, fmt=fmt))
    exe = tmp_path / "prog"
    subprocess.run([GCC, "-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-O2",
                    "-o", str(exe), str(tmp_path / "main.c"), str(tmp_path / f"{prefix}.c"),
                    "-lm"], check=True, capture_output=True, text=True)
    return exe


def _run_c(exe, u, u0=0.0):
    out = subprocess.run([str(exe), repr(u0)], input="\n".join(repr(float(x)) for x in u),
                         check=True, capture_output=True, text=True).stdout
    return np.array([float(v) for v in out.split()])


@pytest.mark.skipif(GCC is None, reason="gcc not found on PATH: cannot compile the C export")
@pytest.mark.parametrize("key", list(_filters()))
def test_c_export_matches_forced_response(tmp_path, key):
    flt = _filters()[key]
    exe = _compile(flt, tmp_path)
    u = _input()
    y_c = _run_c(exe, u)
    y_ref = control.forced_response(flt.discrete(), np.arange(u.size) * TS, u).outputs
    scale = max(1.0, float(np.max(np.abs(y_ref))))
    assert y_c.shape == u.shape
    assert np.max(np.abs(y_c - y_ref)) <= 1e-9 * scale
    # and the C code reproduces the Python step() to rounding
    flt.reset(0.0, {})
    y_py = np.array([flt.step(float(x), {}) for x in u])
    assert np.max(np.abs(y_c - y_py)) <= 1e-12 * scale


@pytest.mark.skipif(GCC is None, reason="gcc not found on PATH: cannot compile the C export")
@pytest.mark.parametrize("key", ["butter4", "zvd_notch_lp", "none"])
def test_c_init_is_steady_state(tmp_path, key):
    exe = _compile(_filters()[key], tmp_path)
    y = _run_c(exe, np.full(200, 321.5), u0=321.5)
    assert np.max(np.abs(y - 321.5)) <= 1e-9 * 321.5


@pytest.mark.skipif(GCC is None, reason="gcc not found on PATH: cannot compile the C export")
@pytest.mark.parametrize("key", list(_filters()))
def test_float32_c_export_matches_python_to_its_stated_tolerance(tmp_path, key):
    """Compiled with -std=c99 -pedantic -Wall -Wextra -Werror; within float32_tolerance of the
    double-precision Python filter, and really single precision (further off than doubles)."""
    flt = _filters()[key]
    exe = _compile(flt, tmp_path, precision="float32")
    header = (tmp_path / "tf.h").read_text()
    assert "float tf_step(tf_state *s, float u);" in header and "double" not in header
    assert "double" not in (tmp_path / "tf.c").read_text()
    u = _input(3000)
    y_c = _run_c(exe, u)
    flt.reset(0.0, {})
    y_py = np.array([flt.step(float(x), {}) for x in u])
    scale = max(1.0, float(np.max(np.abs(y_py))))
    err = np.max(np.abs(y_c - y_py)) / scale
    assert err <= export.float32_tolerance(flt)
    assert err > 1e-9  # single precision, not double
    # steady state from init, to float32 accuracy
    y0 = _run_c(exe, np.full(50, 321.5), u0=321.5)
    assert np.max(np.abs(y0 - 321.5)) <= export.float32_tolerance(flt) * 321.5


def test_float32_tolerance_from_the_conditioning():
    notch, butter = _filters()["notch"], _filters()["butter4"]
    (b0, b1, b2, _a0, a1, a2), = notch.sos
    assert export.section_conditioning(notch) == pytest.approx(
        [(1 + abs(a1) + abs(a2)) / abs(1 + a1 + a2)], rel=1e-12)
    u = 2.0 ** -24
    assert export.float32_tolerance(notch) == pytest.approx(
        9 * u * (1 + export.section_conditioning(notch)[0]), rel=1e-12)
    # 1 Hz corners at 100 Hz: poles within 0.07 of z = 1, conditioning ~1e3 per section
    assert all(k > 500 for k in export.section_conditioning(butter))
    assert export.float32_tolerance(butter) < 2e-3


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_exported_files_are_0644_whatever_the_umask(tmp_path, precision):
    import stat

    old = os.umask(0o077)
    try:
        paths = export.export_c(_filters()["notch"], tmp_path, "n", DESIGN, precision)
        paths += (export.export_json(_filters()["notch"], tmp_path / "n.json", DESIGN),)
    finally:
        os.umask(old)
    assert [stat.S_IMODE(p.stat().st_mode) for p in paths] == [0o644] * 3


def test_unknown_precision_and_float32_overflow_are_errors():
    from throttlectl.errors import ThrottlectlError
    from throttlectl.strategies.c_precision import precision

    with pytest.raises(ThrottlectlError, match="unknown precision 'float16'"):
        export.c_sources(_filters()["notch"], "n", DESIGN, "float16")
    with pytest.raises(ThrottlectlError, match="overflows float32"):
        precision("float32").literal(1e39)
    assert precision("float32").literal(0.1) == "1e-01f"  # shortest text of float32(0.1)
    # reads back (as C's strtof does: the nearest float32) as the float32 of the value
    assert np.float32(float(precision("float32").literal(1 / 3)[:-1])) == np.float32(1 / 3)


def test_header_documents_design(tmp_path):
    header, source = export.c_sources(_filters()["ei"], "ei_filter", DESIGN)
    assert "genta_ex31_1" in header and "EI_FILTER_SAMPLE_TIME_S 0.01" in header
    assert "void ei_filter_init(ei_filter_state *s, double u0);" in header
    assert "double ei_filter_step(ei_filter_state *s, double u);" in header
    assert '#include "ei_filter.h"' in source


def test_design_cli_exports_float32_c(tmp_path, capsys):
    import stat

    from throttlectl.cli.main import main

    out = tmp_path / "d"
    assert main(["design", "notch_auto", "--export", "--precision", "float32",
                 "-o", str(out)]) == 0
    assert "(float32 C)" in capsys.readouterr().out
    header = next(out.glob("*.h")).read_text()
    assert "Precision: float32" in header and "double" not in header
    assert {stat.S_IMODE(p.stat().st_mode) for p in out.iterdir()
            if p.suffix in (".h", ".c", ".json")} == {0o644}
