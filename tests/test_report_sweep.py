"""The report (main job), sweeps on every executor, and what a wheel ships."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import zipfile

import pytest

from throttlectl.errors import SimulationError
from throttlectl.studies.sweep import sweep


def exact(rows):
    """Rows as text: every float by its shortest exact repr, nan equal to nan."""
    return json.dumps(rows)


def test_sweep_local_processes_equal_serial():
    args = ("genta_ex31_1", ["none", "zv_auto"], [1, 2], [1500.0, 2500.0])
    serial = sweep(*args, executor="serial")
    local = sweep(*args, executor="local")
    assert exact(serial.rows) == exact(local.rows)
    assert len(serial.rows) == 8
    assert [(r["gear"], r["engine_speed_rpm"], r["controller"]) for r in serial.rows][:3] == [
        (1, 1500.0, "none"), (1, 1500.0, "zv_auto"), (1, 2500.0, "none")]


def test_sweep_on_a_dask_local_cluster_equals_serial():
    pytest.importorskip("dask.distributed")
    args = ("genta_ex31_1", ["none", "notch_auto"], [2, 3], [1500.0])
    serial = sweep(*args, executor="serial")
    dask = sweep(*args, executor="dask")
    assert exact(dask.rows) == exact(serial.rows)  # exactly: same pure function of the same inputs


@pytest.mark.parametrize("kwargs,match", [
    (dict(controllers=[]), "empty sweep"),
    (dict(gears=[]), "empty sweep"),
    (dict(gears=[9]), "gear 9 is outside the gear table"),
    (dict(controllers=["nope"]), "nope"),
    (dict(executor="cluster"), "unknown executor"),
])
def test_bad_sweeps(kwargs, match):
    args = dict(plant="genta_ex31_1", controllers=["none"], gears=[2], rpms=[1500.0])
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        sweep(**args)


def test_unreachable_dask_scheduler():
    pytest.importorskip("dask.distributed")
    with pytest.raises(SimulationError, match="cannot reach the Dask scheduler"):
        sweep("genta_ex31_1", ["none"], [2], [1500.0], executor="dask:tcp://127.0.0.1:9")


def test_sweep_cli_writes_csv_and_heatmaps(tmp_path):
    from throttlectl.cli.main import main

    out = tmp_path / "sw"
    assert main(["sweep", "--controllers", "none,zv_auto", "--gears", "1,2", "--rpm", "1500",
                 "--executor", "serial", "-o", str(out)]) == 0
    lines = (out / "sweep.csv").read_text().splitlines()
    assert len(lines) == 1 + 4 and lines[0].startswith("gear,engine_speed_rpm,controller")
    assert (out / "heatmap_residual_wd_rms_mps2.png").stat().st_size > 5000
    assert main(["sweep", "--controllers", "none", "--gears", "7", "--rpm", "1500",
                 "-o", str(tmp_path / "bad")]) == 2
    assert not (tmp_path / "bad").exists()


def test_report_is_self_contained(tmp_path):
    from throttlectl.reporting.report import build_report

    out = build_report("genta_ex31_1_si", tmp_path / "rep", strategies=["none", "notch_auto", "zv_auto"],
                       sweep_rpm=[1500.0], executor="serial", robustness_samples=4,
                       command=["throttlectl", "report", "--test"])
    page = (out / "index.html").read_text()
    assert page.count("data:image/png;base64,") >= 10
    assert not re.search(r'(src|href)="(?!data:|#)', page)  # nothing fetched from elsewhere
    assert "<script" not in page
    ids = set(re.findall(r' id="([^"]+)"', page))
    anchors = re.findall(r'href="#([^"]+)"', page)
    assert len(anchors) >= 12 and set(anchors) <= ids  # every TOC entry resolves
    for section in ("summary", "plant", "strategies", "margins", "robustness", "maps",
                    "nonlinear", "validation", "provenance"):
        assert f'<section id="{section}">' in page
    for text in ("Ranked comparison", "First (shuffle) mode in every gear", "Pareto",
                 "Calibration", "notch frequency", "impulse times", "design mode",
                 "throttlectl report --test", "Residual vibration, tip-in (Wd r.m.s.) [m/s²]",
                 "over 4 varied plants", "Example 31.1", "SHA-256"):
        assert text in page, text
    assert "residual_wd_rms_mps2" not in page  # labels, not identifiers
    info = json.loads((out / "report.json").read_text())
    assert info["command"] == ["throttlectl", "report", "--test"]
    assert set(info["stage_times_s"]) >= {"plant and modes", "robustness", "page"}
    assert info["recommendation"]["recommended"] in ("notch_auto", "zv_auto")
    assert sorted(p.name for p in out.iterdir() if p.name != ".throttlectl-output") == ["index.html", "report.json"]


def test_interrupted_report_leaves_nothing(tmp_path, monkeypatch):
    from throttlectl.reporting import report

    def boom(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(report.rs, "maps_section", boom)
    with pytest.raises(KeyboardInterrupt):
        report.build_report("genta_ex31_1", tmp_path / "rep", strategies=["none"],
                            sweep_rpm=[1500.0], executor="serial")
    assert list(tmp_path.iterdir()) == []


def test_wheel_ships_the_bundled_files(tmp_path):
    # A non-editable install must find plants/ and controllers/: they are force-included.
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w",
                           str(tmp_path), "."], capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.fail(f"pip wheel failed: {proc.stderr[-2000:]}")
    wheel = next(tmp_path.glob("throttlectl-*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    assert "throttlectl/_bundled/plants/genta_ex31_1.toml" in names
    assert "throttlectl/_bundled/controllers/notch_auto.toml" in names
    assert "throttlectl/_bundled/plants/README.md" in names
    # the report's templates are package data: a wheel install renders the report
    assert "throttlectl/reporting/templates/report.html.j2" in names
    assert "throttlectl/reporting/templates/report.css" in names


def test_report_with_an_unknown_controller_fails_cleanly(tmp_path, capsys):
    from throttlectl.cli.main import main

    assert main(["report", "-o", str(tmp_path / "rep"), "--controllers", "none,notch_autp"]) == 2
    err = capsys.readouterr().err
    assert "notch_autp" in err and err.count("\n") == 1
    assert list(tmp_path.iterdir()) == []


def test_dask_cluster_without_workers_is_an_error_not_a_hang(monkeypatch):
    """Issue 16 item 7: with every worker gone the client waited for ever."""
    from dask.distributed import LocalCluster

    from throttlectl.studies import sweep as sweep_module

    monkeypatch.setattr(sweep_module, "DASK_NO_WORKER_TIMEOUT_S", 1.0)
    with LocalCluster(n_workers=0, processes=False, dashboard_address=None) as cluster:
        with pytest.raises(SimulationError, match="no worker for 1 s with 1 cases still to run"):
            sweep_module.sweep("genta_ex31_1", ["none"], [2], [1500.0],
                               executor=f"dask:{cluster.scheduler_address}")
