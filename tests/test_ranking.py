"""Run health in every ranked table (issue 11 item 1; issue 10: a mismatch visible in the table).

An unhealthy run is never ranked best, is marked, and one line says why; a run designed on
another torque path than simulated is marked with a legend naming both. Checked on runs whose
health is known by construction: a shaper that holds 10 N m with the pedal released (the best
tip-in score of the lot, but not at the braking torque when released), a rate limiter so slow that
the car never moves, and feedback designs on the SI torque path simulated on an ideal one.
"""

from __future__ import annotations

import csv
import io
import json
import math

import pytest

from throttlectl.studies import pipeline, ranking
from throttlectl.evaluation.shape import P2P_RESOLUTION_MPS2
from throttlectl.studies.case import Case
from throttlectl.studies.compare import compare

PLANT = "genta_ex31_1_si"
SLOW = """type = "rate_limit"
[parameters]
rising_rate_Nm_per_s = 1e-9
falling_rate_Nm_per_s = 1e-9
"""


class HoldsTorqueWhenReleased:
    """zv_auto's shaper, plus 10 N m whenever the pedal is released: the tip-in is zv_auto's."""

    name = "zv_leaky"

    def __init__(self):
        self.inner = pipeline.prepare(Case(PLANT, strategy="zv_auto")).strategy
        self.sample_time_s = self.inner.sample_time_s

    def reset(self, demand, measurement):
        self.inner.reset(demand, measurement)

    def step(self, demand, measurement):
        out = self.inner.step(demand, measurement)
        return out + 10.0 if demand <= -4.0 else out

    def __str__(self):
        return self.name


@pytest.fixture(scope="module")
def leaky_comparison():
    return compare(PLANT, ["none", "notch_auto", HoldsTorqueWhenReleased()], "tip_in_tip_out")


def test_an_unhealthy_run_with_the_best_score_is_ranked_last(leaky_comparison):
    c = leaky_comparison
    by_name = dict(zip(c.names, c.results))
    leaky = by_name["zv_leaky"]
    # the best tip-in score of the three: below the p2p's resolution, the others above it ...
    assert leaky.scores["p2p_seat_accel_mps2"] == P2P_RESOLUTION_MPS2 < min(
        by_name[n].scores["p2p_seat_accel_mps2"] for n in ("none", "notch_auto"))
    # ... but unhealthy, for the reason built in
    assert not leaky.healthy
    assert [ch.name for ch in leaky.health.checks if not ch.ok] == ["delivers_demand",
                                                                    "released_torque"]
    assert "10.00 N m off the braking torque" in leaky.health.summary()
    assert [n for n, _ in c.ranked()] == ["notch_auto", "none", "zv_leaky"]
    assert c.best()[0] == "notch_auto"
    rows = c.rows()
    assert [(r["controller"], r["rank"], r["healthy"]) for r in rows] == [
        ("notch_auto", 1, True), ("none", 2, True), ("zv_leaky", 3, False)]
    assert rows[2]["health"]["problems"] == leaky.health.problems


def test_the_table_marks_the_unhealthy_row_and_says_why(leaky_comparison):
    lines = leaky_comparison.table().splitlines()
    row = next(ln for ln in lines if " zv_leaky " in ln and ln.lstrip().startswith("3"))
    assert ranking.UNHEALTHY_MARK in row and "released torque" in row  # the health column
    assert all(ranking.UNHEALTHY_MARK not in ln for ln in lines[1:3])  # the healthy rows
    why = [ln for ln in lines if ln.startswith(f"{ranking.UNHEALTHY_MARK} zv_leaky: ")]
    assert len(why) == 1 and "released_torque: pedal released" in why[0]
    assert "unhealthy runs (✗) last" in lines[4]


def test_compare_csv_carries_health(leaky_comparison):
    rows = list(csv.DictReader(io.StringIO(leaky_comparison.to_csv())))
    assert [(r["controller"], r["healthy"]) for r in rows] == [
        ("notch_auto", "True"), ("none", "True"), ("zv_leaky", "False")]
    assert rows[0]["health"] == "ok" and rows[2]["health"].startswith("delivers_demand: after the tip_out")


def test_a_torque_path_mismatch_is_marked_with_both_paths(capsys):
    """Issue 10: designed on the SI engine's torque path, simulated on an ideal one
    (``--torque-path ideal``): marked, and the legend names both."""
    from throttlectl.cli.main import main

    argv = ["compare", PLANT, "--controllers", "none,lqg", "--manoeuvre", "tip_in_tip_out",
            "--torque-path", "ideal"]
    assert main(argv) == 0
    lines = capsys.readouterr().out.splitlines()
    lqg = next(ln for ln in lines if " lqg " in ln and ln.lstrip()[:1].isdigit())
    none = next(ln for ln in lines if " none " in ln and ln.lstrip()[:1].isdigit())
    assert ranking.MISMATCH_MARK in lqg and ranking.MISMATCH_MARK not in none
    legend = [ln for ln in lines if ln.startswith(f"{ranking.MISMATCH_MARK} lqg: ")]
    assert len(legend) == 1
    assert "designed on genta_ex31_1_si at 1500 rpm (air 50.0 ms + lag 60.0 ms" in legend[0]
    assert legend[0].endswith("simulated on ideal (--torque-path) at 1500 rpm (ideal)")
    assert main([*argv, "--json"]) == 0
    rows = {r["controller"]: r for r in json.loads(capsys.readouterr().out)["results"]}
    assert rows["lqg"]["torque_path_mismatch"] is True
    assert rows["none"]["torque_path_mismatch"] is False
    assert rows["lqg"]["design_torque_path"]["delay_s"] > 0
    assert rows["lqg"]["simulated_torque_path"]["ideal"] is True
    assert rows["none"]["design_torque_path"] is None  # model-free


def test_sweep_rows_csv_and_heat_maps_mark_unhealthy_cases(tmp_path, monkeypatch, capsys):
    from matplotlib.figure import Figure

    from throttlectl.cli.main import main

    slow = tmp_path / "slow.toml"
    slow.write_text(SLOW)
    texts = []
    save = Figure.savefig

    def record(fig, *args, **kwargs):
        texts.extend(t.get_text() for ax in fig.axes for t in ax.texts)
        texts.extend(t.get_text() for t in fig.texts)
        return save(fig, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", record)
    out = tmp_path / "sw"
    assert main(["sweep", "--controllers", f"zv_auto,{slow}", "--gears", "1,2", "--rpm", "1500",
                 "--executor", "serial", "-o", str(out)]) == 0
    said = capsys.readouterr().out.splitlines()
    assert said[1].startswith(f"{ranking.UNHEALTHY_MARK} {slow}: unhealthy in 2 of 2 cases")
    rows = list(csv.DictReader(io.StringIO((out / "sweep.csv").read_text())))
    assert {(r["controller"], r["healthy"]) for r in rows} == {
        ("zv_auto", "True"), (str(slow), "False")}
    assert all(r["health"] == "ok" for r in rows if r["controller"] == "zv_auto")
    assert all(r["health"].startswith("delivers_demand: after the tip_in")
               for r in rows if r["controller"] == str(slow))
    marked = [t for t in texts if t.startswith("x ")]
    assert len(marked) == 4  # 2 cells of the slow limiter in each of the two heat maps
    assert any("unhealthy run" in t for t in texts)


def test_the_report_headline_never_names_an_unhealthy_run(tmp_path, leaky_comparison):
    from throttlectl.plant.spec import load_plant_spec
    from throttlectl.reporting import report_sections
    from throttlectl.reporting.page import render_page
    from throttlectl.reporting.recommendation import recommend
    from throttlectl.studies.compare import compare
    from throttlectl.studies.families import DEFAULT_COMFORT

    c = leaky_comparison
    leaky = dict(zip(c.names, c.results))["zv_leaky"]
    # the leak scores best on the comfort score, yet is never recommended nor best of a criterion
    assert leaky.scores[DEFAULT_COMFORT] < min(r.scores[DEFAULT_COMFORT]
                                               for n, r in zip(c.names, c.results)
                                               if n != "zv_leaky")
    summary = recommend(c.names, c.results, DEFAULT_COMFORT)
    assert summary["recommended"] == "notch_auto"
    assert all(row["winner"] != "zv_leaky" for row in summary["criteria"])
    assert [n for n, _ in summary["excluded"]] == ["zv_leaky"]
    assert "unhealthy run" in summary["excluded"][0][1]
    # a response-time limit below every run's: nothing is recommended, and the page says so
    strict = recommend(c.names, c.results, DEFAULT_COMFORT, max_response_time_s=1e-3)
    assert strict["recommended"] is None and "nothing is recommended" in strict["text"]
    spec = load_plant_spec(PLANT)
    slow = tmp_path / "slow.toml"
    slow.write_text(SLOW)
    figs = tmp_path / "figs"
    figs.mkdir()
    comparison = compare(spec, ["none", "zv_auto", str(slow)], "ex31_1", linear=True)
    point = report_sections.plant_section(spec, figs, None)[1]
    sec = report_sections.strategies_section(spec, comparison, point, figs, DEFAULT_COMFORT)
    html = render_page(spec.name, "", [sec])
    ranked = html[html.index("Ranked comparison</h3>"):]
    table = ranked[ranked.index("<tbody>"):ranked.index("</tbody>")]
    last = table.split("<tr")[-1]
    assert "slow.toml" in last and ranking.UNHEALTHY_MARK in last and "unhealthy" in last
    assert f"{ranking.UNHEALTHY_MARK} {slow}: " in html  # why, below


def test_every_nan_score_sorts_last_among_the_healthy():
    class R:
        def __init__(self, v, healthy):
            self.scores = {"k": v}
            self.healthy = healthy

    items = [R(math.nan, True), R(0.0, False), R(2.0, True), R(1.0, True)]
    order = sorted(items, key=lambda r: ranking.sort_key(r, "k"))
    assert [r.scores["k"] for r in order[:2]] == [1.0, 2.0]
    assert math.isnan(order[2].scores["k"]) and order[2].healthy
    assert order[3].healthy is False  # its 0.0 does not help it
