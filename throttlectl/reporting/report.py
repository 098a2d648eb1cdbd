"""The one-command strategy report: a self-contained HTML page with embedded figures and tables.

``throttlectl report [PLANT] [-o DIR]`` answers which strategy wins for this vehicle, at what cost
in responsiveness, and whether it still works on the car next to it. The page (Jinja2 template
``templates/report.html.j2``, :mod:`throttlectl.reporting.page`) has a table of contents and
these sections (:mod:`throttlectl.reporting.report_sections`): summary and recommendation, the
plant, the strategies (calibration, ranked comparison, time histories, frequency responses,
comfort versus response), loop margins, robustness, gear x speed maps, the nonlinear plant,
validation against the book, provenance. The page is built in a temporary folder and moved into
place when complete; ``report.json`` beside it holds the comparison, the robustness summary and
the time each stage took.
"""

from __future__ import annotations

import datetime
import json
import shutil
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from throttlectl.io.atomic import atomic_directory
from throttlectl.io.bundled import bundled_names
from throttlectl.io.provenance import package_versions
from throttlectl.reporting import report_sections as rs
from throttlectl.reporting.page import Section, render_page

#: Samples per strategy of the report's robustness study (``throttlectl robustness`` for more).
ROBUSTNESS_SAMPLES = 16
ROBUSTNESS_SEED = 0


def available_strategies() -> list[str]:
    """Bundled controller names, ``none`` first."""
    names = bundled_names("controllers")
    return ["none"] + [n for n in names if n != "none"]


class Stages:
    """Names each stage to ``progress`` as it starts, records how long it took [s], and counts
    the work inside a stage (:mod:`throttlectl.reporting.progress`)."""

    def __init__(self, progress):
        if progress is not None and hasattr(progress, "stage"):
            self._stage, self._count = progress.stage, getattr(progress, "count", None)
        else:  # a plain callable: stage names only
            self._stage, self._count = progress or (lambda label: None), None
        self.times_s: dict[str, float] = {}
        self._current: tuple[str, float] | None = None

    def __call__(self, name: str) -> None:
        self.done()
        self._stage(name)
        self._current = (name, time.perf_counter())

    def counter(self, total: int, unit: str, per_tick: int = 1) -> Callable[[int], None] | None:
        """A ``progress(n)`` callback for a study (:func:`throttlectl.studies.sweep.run_items`:
        ``n`` items finished since the last call), each item ``per_tick`` units of work, that
        reports ``count(done, total, unit)``; None when nobody listens."""
        if self._count is None:
            return None
        report, done = self._count, [0]
        report(0, total, unit)

        def tick(n: int) -> None:
            done[0] = min(total, done[0] + n * per_tick)
            report(done[0], total, unit)

        return tick

    def done(self) -> None:
        if self._current is not None:
            name, t0 = self._current
            self.times_s[name] = round(time.perf_counter() - t0, 3)
            self._current = None


def stage_names(has_maps: bool = True, has_nonlinear: bool = True,
                notebooks: bool = False) -> list[str]:
    """The stages :func:`build_report` reports, in order (for a progress count)."""
    names = ["plant and modes", "strategies on the manoeuvre", "comfort versus response time",
             "loop margins", "robustness", "gear x speed maps", "nonlinear plant",
             "validation against the book", "notebooks", "page"]
    skip = {"gear x speed maps": not has_maps, "nonlinear plant": not has_nonlinear,
            "notebooks": not notebooks}
    return [n for n in names if not skip.get(n)]


def build_report(plant: str = "genta_ex31_1_si", out_dir: str | Path = "throttlectl-report",
                 strategies: Sequence[str] | None = None, sweep_rpm: Sequence[float] = (1500, 2500),
                 notebooks: bool = False, executor: str = "local",
                 progress: Callable[[str], None] | None = None,
                 max_response_time_s: float | None = None,
                 robustness_samples: int = ROBUSTNESS_SAMPLES,
                 command: Sequence[str] | None = None) -> Path:
    """Build the report into ``out_dir/index.html``.

    Parameters
    ----------
    plant : str
        Plant file or bundled name.
    strategies : sequence of str, optional
        Controllers to compare; default every bundled one.
    sweep_rpm : sequence of float
        Engine speeds of the sweep (every gear of the table) [rpm].
    notebooks : bool
        Also execute the bundled notebooks and render them to HTML beside the report.
    progress : object or callable, optional
        ``progress.stage(name)`` as each stage starts (:func:`stage_names`) and
        ``progress.count(done, total, unit)`` inside the sweep and the robustness study
        (:mod:`throttlectl.reporting.progress`); a plain callable gets the stage names only.
    max_response_time_s : float, optional
        Response-time limit of the recommendation [s]: slower strategies are not recommended.
    robustness_samples : int
        Varied plants of the robustness section (0: no robustness study).
    command : sequence of str, optional
        The command line to record in the provenance (default ``sys.argv``).
    """
    from throttlectl.plant.spec import load_plant_spec
    from throttlectl.reporting.recommendation import recommend
    from throttlectl.studies.compare import compare
    from throttlectl.studies.families import DEFAULT_COMFORT

    comfort = DEFAULT_COMFORT
    stage = Stages(progress)
    started = datetime.datetime.now(datetime.timezone.utc)
    spec = load_plant_spec(plant)
    names = list(strategies) if strategies else available_strategies()
    if strategies:  # a strategy asked for by name that cannot be built: an error before any stage
        from throttlectl.studies.case import Case
        from throttlectl.studies.pipeline import prepare

        for n in names:
            prepare(Case(spec, strategy=n, manoeuvre="ex31_1", linear=True, label=n))
    with atomic_directory(out_dir) as tmp:
        figs = tmp / "figures"
        figs.mkdir()
        truth_spec, truth_why = nonlinear_variant(spec)
        stage("plant and modes")
        plant_sec, point = rs.plant_section(spec, figs, truth_why if truth_spec is None else None)
        stage("strategies on the manoeuvre")
        # Asked for by name: an error, before anything is written; a bundled file this plant
        # cannot use: noted.
        comparison = compare(spec, names, "ex31_1", rank_key=comfort, linear=True,
                             skip_unusable=not strategies)
        strat_sec = rs.strategies_section(spec, comparison, point, figs, comfort)
        stage("comfort versus response time")
        rs.tradeoff_blocks(strat_sec, spec, comparison, figs, comfort)
        stage("loop margins")
        margins_sec = rs.margins_section(spec, comparison)
        stage("robustness")
        robust_sec, study = (rs.robustness_section(spec, comparison.names, robustness_samples,
                                                   ROBUSTNESS_SEED, executor, figs, comfort,
                                                   stage.counter)
                             if robustness_samples else (None, None))
        sections: list[Section] = [plant_sec, strat_sec, margins_sec]
        sections += [robust_sec] if robust_sec is not None else []
        if spec.gearbox_ratios:
            stage("gear x speed maps")
            sections.append(rs.maps_section(spec, comparison.names, sweep_rpm, executor, figs,
                                            comfort, stage.counter))
        if truth_spec is not None:
            stage("nonlinear plant")
            sections.append(rs.nonlinear_section(truth_spec, truth_why, comparison.names, figs,
                                                 comfort))
        stage("validation against the book")
        sections.append(rs.validation_section(figs))
        if notebooks:
            stage("notebooks")
            _render_notebooks(tmp / "notebooks")
        stage("page")
        summary = recommend(comparison.names, comparison.results, comfort, max_response_time_s,
                            study)
        sections.insert(0, _summary_section(summary, max_response_time_s, notebooks))
        info = provenance(spec, command, started, stage.times_s)  # the stages before the page
        sections.append(_provenance_section(info))
        page = render_page(spec.name, f"Generated {info['date']} by throttlectl "
                           f"{info['throttlectl_version']} from {Path(spec.path).name} "
                           f"(SHA-256 {spec.file_hash[:12]}...)", sections)
        (tmp / "index.html").write_text(page)
        stage.done()
        info["stage_times_s"] = dict(stage.times_s)
        info["total_time_s"] = round(sum(stage.times_s.values()), 3)
        (tmp / "report.json").write_text(json.dumps(
            {"plant": spec.name, "plant_file_sha256": spec.file_hash,
             "comparison": comparison.to_json(), "recommendation": summary,
             "robustness": study.to_json() if study is not None else None,
             **info}, indent=2, allow_nan=False, default=str) + "\n")
        shutil.rmtree(figs)  # every figure is embedded in index.html
    return Path(out_dir)


def _summary_section(summary: dict, max_response_time_s, notebooks: bool) -> Section:
    sec = Section("summary", "Summary and recommendation", lead=summary["text"])
    sec.table(["criterion", "best strategy", "value", "rule"],
              [[c["criterion"], c["winner"] or "none qualifies", c["value"], c["rule"]]
               for c in summary["criteria"]], "Best strategy per criterion (healthy runs only"
              + (f", response time at most {max_response_time_s:g} s)" if max_response_time_s
                 is not None else "; no response-time limit: set one with --max-response-time)"))
    for name, why in summary["excluded"]:
        sec.note(f"{name}: not eligible ({why})")
    if notebooks:
        sec.text("Notebooks rendered beside this page, in the folder notebooks/.")
    return sec


def git_commit(folder: Path | None = None) -> str | None:
    """The commit of the checkout ``folder`` (default: this package's) is in, with ``-dirty``
    when it has uncommitted changes; None outside a git checkout."""
    folder = folder or Path(__file__).resolve().parent
    try:
        head = subprocess.run(["git", "-C", str(folder), "rev-parse", "HEAD"],
                              capture_output=True, text=True, timeout=5)
        if head.returncode != 0:
            return None
        dirty = subprocess.run(["git", "-C", str(folder), "status", "--porcelain",
                                "--untracked-files=no"], capture_output=True, text=True,
                               timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return head.stdout.strip() + ("-dirty" if dirty else "")


def provenance(spec, command, started, stage_times_s) -> dict:
    """Date, command line, version and commit, plant file and hash, package versions, stage
    times: what the page's provenance section and ``report.json`` record."""
    from importlib import metadata

    from throttlectl import __version__

    versions = package_versions()
    try:
        versions["jinja2"] = metadata.version("jinja2")
    except metadata.PackageNotFoundError:
        pass
    argv = list(command) if command is not None else ["throttlectl", *sys.argv[1:]]
    return {"date": started.isoformat(timespec="seconds"), "command": argv,
            "throttlectl_version": __version__, "git_commit": git_commit(),
            "plant_file": str(spec.path), "plant_file_sha256": spec.file_hash,
            "versions": versions,
            "stage_times_s": dict(stage_times_s),
            "total_time_s": round(sum(stage_times_s.values()), 3)}


def _provenance_section(info: dict) -> Section:
    import shlex

    sec = Section("provenance", "Provenance")
    sec.table(["item", "value"], [
        ["date (UTC)", info["date"]], ["command", shlex.join(info["command"])],
        ["throttlectl version", info["throttlectl_version"]],
        ["git commit", info["git_commit"] or "not run from a git checkout"],
        ["plant file", info["plant_file"]], ["plant file SHA-256", info["plant_file_sha256"]]],
              "This report")
    sec.table(["package", "version"], [[k, v] for k, v in info["versions"].items()],
              "Package versions")
    sec.table(["stage", "time [s]"], [[k, v] for k, v in info["stage_times_s"].items()],
              f"Time per stage (total {info['total_time_s']:.1f} s)")
    return sec


#: Tables of a plant file that are not the plant: a nonlinear variant may differ in these only.
_DESCRIPTIVE_KEYS = ("name", "source", "notes", "nonlinear")


def nonlinear_variant(spec):
    """The nonlinear plant of the report and why it is the same plant, or None and why none.

    * The plant file's own ``[nonlinear]`` table: the file itself.
    * The bundled plant given by name (the file read is the bundled one): a bundled plant with
      a ``[nonlinear]`` table whose every other table but ``name``, ``source``, ``notes`` equals
      it (``genta_ex31_1_si`` has ``genta_ex31_1_nonlinear``, which extends it);
    * Otherwise none, also for a user's file that merely shares a bundled plant's name or stem:
      the bundled nonlinear plant describes the bundled linear one, not that file.

    Returns
    -------
    (PlantSpec or None, str)
    """
    from throttlectl.io.bundled import bundled_dir
    from throttlectl.plant.spec import load_plant_spec

    if spec.nonlinear:
        return spec, "the plant file's own [nonlinear] table"
    stem = Path(spec.path).stem
    bundled = bundled_dir("plants") / f"{stem}.toml"
    if not bundled.is_file() or Path(spec.path).resolve() != bundled.resolve():
        return None, (f"{spec.path} has no [nonlinear] table, and a bundled nonlinear plant "
                      f"describes a bundled plant, not this file")

    def differences(truth):
        return sorted(k for k in set(spec.raw) | set(truth.raw)
                      if k not in _DESCRIPTIVE_KEYS and spec.raw.get(k) != truth.raw.get(k))

    # the conventional name first, then any bundled plant that is this one plus [nonlinear]
    names = sorted(bundled_names("plants"), key=lambda n: n != f"{stem}_nonlinear")
    for name in names:
        if name == stem:
            continue
        truth = load_plant_spec(name)
        if truth.nonlinear and not differences(truth):
            return truth, f"the bundled {stem} (given by name) with the [nonlinear] table of {name}"
    return None, (f"no bundled plant is the bundled {stem} plus a [nonlinear] table"
                  " (genta_ex31_1_nonlinear extends genta_ex31_1_si)")


def _render_notebooks(folder: Path) -> None:
    from throttlectl.reporting.notebooks import render_notebooks

    render_notebooks(folder)
