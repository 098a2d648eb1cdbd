"""The fast sweep (issue 15): one task per operating point, shared plant builds, rows equal to the
one-case path bit for bit."""

from __future__ import annotations

import json

import pytest

from throttlectl.errors import SimulationError
from throttlectl.studies import pipeline
from throttlectl.studies.case import Case
from throttlectl.studies.sweep import point_chunks, run_items, sweep, sweep_cases, sweep_row

PLANT = "genta_ex31_1_si"
CONTROLLERS = ["none", "notch_auto", "zv_auto", "active_damping", "lqg", "mpc"]


def exact(rows):
    """Rows as text: every float by its shortest exact repr (bit for bit), nan equal to nan;
    without the solver's wall-clock times (``solve_*_ms``: measured, not computed)."""
    return json.dumps([{k: v for k, v in r.items() if not k.endswith("_ms")} for r in rows])


def alone(case):
    """The one-case path with nothing shared: the plant memo cleared before the case."""
    pipeline.clear_memo()
    return sweep_row(case)


def test_point_chunks_group_each_operating_point_in_case_order():
    cases = sweep_cases("genta_ex31_1", ["none", "zv_auto"], [1, 2], [1500.0, 2500.0])
    chunks = point_chunks(cases)
    assert [(c[0].gear, c[0].engine_speed_rpm) for c in chunks] == [
        (1, 1500.0), (1, 2500.0), (2, 1500.0), (2, 2500.0)]
    assert all([c.strategy for c in chunk] == ["none", "zv_auto"] for chunk in chunks)
    assert [c for chunk in chunks for c in chunk] == cases


@pytest.mark.parametrize("executor", ["serial", "local"])
def test_sweep_rows_equal_each_case_run_alone(executor):
    # Every strategy of the sweep at two points, on the default plant (SI torque path):
    # the rows of the chunked sweep equal each case run by itself, bit for bit.
    gears, rpms = [1, 4], [2200.0]
    result = sweep(PLANT, CONTROLLERS, gears, rpms, executor=executor)
    expected = [alone(c) for c in sweep_cases(PLANT, CONTROLLERS, gears, rpms)]
    assert exact(result.rows) == exact(expected)
    assert [r["controller"] for r in result.rows] == CONTROLLERS * 2


def test_progress_counts_cases_not_chunks():
    seen = []
    sweep("genta_ex31_1", ["none", "zv_auto", "notch_auto"], [1, 2], [1500.0],
          executor="serial", progress=seen.append)
    assert seen == [3, 3]


def test_run_items_chunksize():
    items = list(range(7))
    assert run_items(abs, items, "local", workers=2, chunksize=3) == items
    with pytest.raises(SimulationError, match="chunksize must be >= 1"):
        run_items(abs, items, "local", workers=2, chunksize=0)


def test_a_case_runs_with_blas_on_one_thread(monkeypatch):
    from threadpoolctl import threadpool_info

    seen = []
    real = pipeline.design_strategy

    def spy(*args, **kwargs):
        seen.append({i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"})
        return real(*args, **kwargs)

    monkeypatch.setattr(pipeline, "design_strategy", spy)
    pipeline.run_case(Case("genta_ex31_1", strategy="notch_auto", manoeuvre="tip_in_tip_out"))
    assert seen == [{1}]


def test_a_sweep_on_an_existing_dask_cluster_equals_serial():
    distributed = pytest.importorskip("dask.distributed")
    args = ("genta_ex31_1_si", ["none", "zv_auto", "lqg"], [2, 3], [1500.0])
    serial = sweep(*args, executor="serial")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        seen = []
        dask = sweep(*args, executor=f"dask:{cluster.scheduler_address}", progress=seen.append)
    assert exact(dask.rows) == exact(serial.rows)
    # One task per operating point: progress comes in whole points (3 cases each).
    assert sum(seen) == 6 and all(n % 3 == 0 for n in seen)
    assert dask.metadata["executor"] == "dask"
