"""True progress of the report (issue 14, item 2): the stages named, a count of the work inside
the sweep and the robustness study, and without a terminal a bounded number of stderr lines per
stage (not one per case)."""

from __future__ import annotations

import io
import re

from throttlectl.reporting.progress import LogProgress, TerminalProgress


def test_log_lines_are_bounded_per_stage_whatever_the_count():
    out = io.StringIO()
    p = LogProgress(3, out)
    p.stage("plant and modes")
    p.stage("gear x speed maps")
    for done in range(0, 61):  # one call per case, as the sweep's progress comes
        p.count(done, 60, "cases")
    p.stage("page")
    lines = out.getvalue().splitlines()
    counted = [ln for ln in lines if "gear x speed maps:" in ln]
    assert [re.search(r"(\d+/60) cases", ln).group(1) for ln in counted] == [
        "15/60", "30/60", "45/60", "60/60"]
    assert len(lines) == 3 + LogProgress.LINES_PER_STAGE
    assert lines[0] == "report: [1/3] plant and modes"
    assert lines[-1].startswith("report: [3/3] page (previous stage ")


def test_a_count_in_big_steps_still_ends_at_its_total():
    out = io.StringIO()
    p = LogProgress(1, out)
    p.stage("robustness")
    for done in (0, 5, 80):  # workers report in chunks
        p.count(done, 80, "runs")
    lines = out.getvalue().splitlines()
    # 5/80 is below the first quarter: no line; 80/80 passes all four at once: one line
    assert len(lines) == 2 and lines[1].startswith("report: [1/1] robustness: 80/80 runs (")


def test_the_terminal_bar_shows_the_stage_and_its_count_without_an_eta():
    out = io.StringIO()
    with TerminalProgress(4, out, disable=False) as p:
        p.stage("plant and modes")
        p.stage("robustness")
        p.count(40, 80, "runs")
        text = out.getvalue()
    assert "robustness 40/80 runs" in text and "1/4 stages" in text
    assert "<" not in text and "it/s" not in text  # no remaining-time estimate, no rate


def test_report_without_a_terminal_counts_cases_and_runs(tmp_path, capsys):
    from throttlectl.cli.main import main

    assert main(["report", "-o", str(tmp_path / "rep"), "--controllers", "none,zv_auto",
                 "--sweep-rpm", "1500", "--robustness-samples", "4", "--executor", "serial"]) == 0
    err = capsys.readouterr().err.splitlines()
    lines = [ln for ln in err if ln.startswith("report: [")]
    stages = [ln for ln in lines if ":" not in ln.split("] ", 1)[1].split(" (")[0]]
    assert len(stages) == 9 and stages[-1].startswith("report: [9/9] page")
    # 5 gears x 1 speed x 2 strategies; 4 varied plants x 2 strategies
    maps = [ln for ln in lines if "gear x speed maps: " in ln]
    robust = [ln for ln in lines if "] robustness: " in ln]
    assert maps and "10/10 cases" in maps[-1] and len(maps) <= LogProgress.LINES_PER_STAGE
    assert robust and "8/8 runs" in robust[-1] and len(robust) <= LogProgress.LINES_PER_STAGE
    assert len(lines) <= 9 * (1 + LogProgress.LINES_PER_STAGE)
