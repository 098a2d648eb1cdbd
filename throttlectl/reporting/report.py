"""The one-command strategy report: a self-contained HTML page with embedded plots and tables.

``throttlectl report [PLANT] [-o DIR]`` answers which strategy wins for this vehicle, in which
gear, at what cost in responsiveness: the plant's modes per gear, every bundled strategy on the
tip-in/tip-out manoeuvre (time histories, Bode plots), the ranked comparison, the comfort versus
response-time trade-off, a gear x speed sweep, and the nonlinear plant when the file has one.
The page is built in a temporary folder and moved into place when complete.
"""

from __future__ import annotations

import base64
import html
import json
import math
import shutil
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from throttlectl.io.atomic import atomic_directory
from throttlectl.io.bundled import bundled_names
from throttlectl.io.provenance import package_versions
from throttlectl.studies import ranking

REPORT_GEARS_RPM = (1500.0, 2500.0, 3500.0)
SWEEP_STRATEGIES = ("none", "notch_auto", "zv_auto", "mpc", "active_damping", "lqg")
PARETO_FAMILIES = ("lowpass1", "butterworth", "notch", "zv")


@dataclass
class Section:
    """A titled block of the page: paragraphs, tables and figures, in order."""

    title: str
    parts: list[str] = field(default_factory=list)

    def text(self, s: str) -> None:
        self.parts.append(f"<p>{html.escape(s)}</p>")

    def note(self, s: str) -> None:
        self.parts.append(f'<p class="note">{html.escape(s)}</p>')

    def table(self, header: Sequence[str], rows: Sequence[Sequence], caption: str = "") -> None:
        head = "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
        body = "".join("<tr>" + "".join(f"<td>{html.escape(_cell(c))}</td>" for c in r) + "</tr>"
                       for r in rows)
        cap = f"<caption>{html.escape(caption)}</caption>" if caption else ""
        self.parts.append(f"<table>{cap}<thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>")

    def figure(self, png: Path, caption: str) -> None:
        data = base64.b64encode(Path(png).read_bytes()).decode("ascii")
        self.parts.append(f'<figure><img alt="{html.escape(caption)}" '
                          f'src="data:image/png;base64,{data}"/>'
                          f"<figcaption>{html.escape(caption)}</figcaption></figure>")

    def html(self) -> str:
        return f"<section><h2>{html.escape(self.title)}</h2>{''.join(self.parts)}</section>"


def _cell(c) -> str:
    if c is None or (isinstance(c, float) and math.isnan(c)):
        return "n/a"
    if isinstance(c, float):
        return f"{c:.4g}"
    return str(c)


def available_strategies() -> list[str]:
    """Bundled controller names, ``none`` first."""
    names = bundled_names("controllers")
    return ["none"] + [n for n in names if n != "none"]


def build_report(plant: str = "genta_ex31_1_si", out_dir: str | Path = "throttlectl-report",
                 strategies: Sequence[str] | None = None, sweep_rpm: Sequence[float] = (1500, 2500),
                 notebooks: bool = False, executor: str = "local",
                 progress: Callable[[str], None] | None = None) -> Path:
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
    progress : callable, optional
        Called with a short label as each step starts.
    """
    from throttlectl.plant.spec import load_plant_spec

    step = progress or (lambda label: None)
    spec = load_plant_spec(plant)
    with atomic_directory(out_dir) as tmp:
        figs = tmp / "figures"
        figs.mkdir()
        sections: list[Section] = []
        truth_spec, truth_why = nonlinear_variant(spec)
        step("plant and modes")
        _plant_section(spec, truth_why if truth_spec is None else None, figs, sections)
        step("strategies on the manoeuvre")
        comparison = _comparison_section(spec, strategies, figs, sections)
        skipped = comparison.skipped
        step("comfort versus response time")
        _tradeoff_section(spec, comparison, figs, sections)
        step("gear x speed sweep")
        _sweep_section(spec, comparison.names, sweep_rpm, executor, figs, sections)
        if truth_spec is not None:
            step("nonlinear plant")
            _nonlinear_section(truth_spec, truth_why, comparison.names, figs, sections)
        if notebooks:
            step("notebooks")
            _render_notebooks(tmp / "notebooks")
        page = _page(spec, sections, skipped, comparison, notebooks)
        (tmp / "index.html").write_text(page)
        (tmp / "report.json").write_text(json.dumps(
            {"plant": spec.name, "plant_file_sha256": spec.file_hash,
             "comparison": comparison.to_json(), "versions": package_versions()},
            indent=2, allow_nan=False) + "\n")
        shutil.rmtree(figs)  # every figure is embedded in index.html
    return Path(out_dir)


# ---- sections -------------------------------------------------------------------------------
def _plant_section(spec, no_nonlinear: str | None, figs: Path, sections: list[Section]):
    from throttlectl.studies.pipeline import plant_point

    linear = plant_point(spec, linear=True).design
    sec = Section("Plant and modes")
    sec.text(f"{spec.name}: {spec.source}. Operating point: gear {linear.gear}, "
             f"{linear.engine_speed_radps * 30 / math.pi:.0f} rpm. Plant file SHA-256 "
             f"{spec.file_hash[:16]}...")
    analysis = linear.modes()
    rows = []
    for m in analysis.modes:
        kind = ("rigid body" if m.rigid_body else "shuffle (design) mode" if m is analysis.shuffle_mode
                else "oscillatory" if m.oscillatory else "overdamped")
        rows.append([m.eigenvalue.real, m.eigenvalue.imag, m.damped_frequency_hz,
                     None if m.rigid_body else m.damping_ratio,
                     None if m.rigid_body or m.residue is None else abs(m.residue),
                     None if m.rigid_body else m.step_amplitude_mps2_per_Nm, kind])
    sec.table(["Re(s) [1/s]", "Im(s) [rad/s]", "f_d [Hz]", "zeta [-]",
               "|residue| [m/s³ / N m]", "step amplitude [m/s² / N m]", "kind"], rows,
              "Eigenvalues of the state equation (Eq. 31.54); residue and step amplitude "
              "2|r/s| of each mode in engine torque -> vehicle acceleration: filters and "
              "shapers are designed on the mode with the largest step amplitude")
    if no_nonlinear:
        sec.note(f"No nonlinear section: {no_nonlinear}.")
    if spec.gearbox_ratios:
        from throttlectl.studies.modemap import first_mode_map

        fmap = first_mode_map(spec, rpms=REPORT_GEARS_RPM)
        rows = [[g] + [f"{fmap[(g, n)].damped_frequency_hz:.3f} / {fmap[(g, n)].damping_ratio:.4f}"
                       for n in fmap.rpms] for g in fmap.gears]
        sec.table(["gear"] + [f"{n:.0f} rpm: f [Hz] / zeta" for n in fmap.rpms], rows,
                  "First (shuffle) mode in every gear: the filters are scheduled on it")
        sec.figure(fmap.plot(figs / "first_mode.png"),
                   "First-mode frequency and damping versus gear and engine speed")
    sections.append(sec)


def _comparison_section(spec, strategies, figs, sections):
    from throttlectl.reporting.plots import plot_comparison, plot_result
    from throttlectl.reporting.filter_plots import bode_plot
    from throttlectl.studies.compare import compare

    names = list(strategies) if strategies else available_strategies()
    # Asked for by name: an error, before anything is written; a bundled file this plant cannot
    # use: noted.
    comparison = compare(spec, names, "ex31_1", linear=True, skip_unusable=not strategies)
    usable = comparison.names
    sec = Section("Strategies on the Example 31.1 tip-in / tip-out (linear plant)")
    path = _torque_path_text(spec)
    sec.text("Full torque until the engine reaches 2000 rpm, then the pedal released (the pedal "
             f"program of Example 31.1), through the plant's own torque path: {path}. Ranked by "
             "the peak-to-peak seat acceleration of the first oscillation after the tip-in "
             "(lower is better).")
    base = comparison.results[comparison.names.index("none")].scores if "none" in usable else None
    rows = []
    by_name = dict(zip(comparison.names, comparison.results))
    for row in comparison.rows():
        cut = (1 - row["p2p_seat_accel_mps2"] / base["p2p_seat_accel_mps2"]) if base else None
        res = by_name[row["controller"]]
        rows.append([row["rank"], ranking.marks(res), row["controller"], ranking.health_label(res),
                     row["p2p_seat_accel_mps2"],
                     None if cut is None else f"{100 * cut:.1f} %",
                     row["p2p_seat_accel_tip_out_mps2"], row["iso_wd_rms_mps2"],
                     row["vdv_mps175"], row["peak_jerk_mps3"], row["response_time_s"],
                     row["diagnostics"].get("solver_failures", ""),
                     row["diagnostics"].get("constraint_violations", "")])
    sec.table(["#", "", "strategy", "health", "p2p tip-in [m/s²]", "cut vs none",
               "p2p tip-out [m/s²]", "Wd rms [m/s²]", "VDV [m/s^1.75]", "max jerk [m/s³]",
               "response [s]", "solver failures", "violations"], rows,
              f"Ranked comparison (healthy runs first; {ranking.UNHEALTHY_MARK} unhealthy, "
              f"{ranking.MISMATCH_MARK} designed on another torque path than simulated)")
    for line in ranking.notes(comparison.ranked()):
        sec.note(line)
    for n, why in comparison.skipped:
        sec.note(f"{n}: not included ({why})")
    sec.figure(plot_comparison(comparison.results, figs / "overlay.png", comparison.names),
               "Engine speed, engine torque and seat acceleration of every strategy")
    linear_filters = [s for s in (r.strategy for r in comparison.results)
                      if hasattr(s, "sos") and getattr(s, "name", "none") != "none"]
    if linear_filters:
        sec.figure(bode_plot(linear_filters, figs / "bode.png"),
                   "Bode plots of the linear feedforward filters (discrete at the ECU rate)")
    for n, res in zip(comparison.names, comparison.results):
        sec.figure(plot_result(res, figs / f"run_{_safe(n)}.png"),
                   f"{n}: speeds reduced to the engine shaft (Fig. 31.10), torque, accelerations")
    sections.append(sec)
    return comparison


def _tradeoff_section(spec, comparison, figs, sections):
    from throttlectl.reporting.plots import plot_tradeoff
    from throttlectl.studies.pareto import pareto_front

    sec = Section("Comfort versus responsiveness")
    points = {n: [(r.scores["response_time_s"], r.scores["p2p_seat_accel_mps2"])]
              for n, r in zip(comparison.names, comparison.results)}
    front = pareto_front(spec, PARETO_FAMILIES, linear=True)
    fronts = {}
    for fam, data in front.families.items():
        points[f"{fam} (swept)"] = [(p[0], p[1]) for p in data.points]
        fronts[f"{fam} (swept)"] = [(p[0], p[1]) for p in data.front]
    sec.text("Each filter family swept over its tuning parameter; lines join the "
             "non-dominated designs (Pareto fronts).")
    sec.figure(plot_tradeoff(points, figs / "tradeoff.png", "p2p_seat_accel_mps2", fronts),
               "Peak-to-peak seat acceleration after the tip-in versus response time")
    sections.append(sec)


def _sweep_section(spec, strategies, rpms, executor, figs, sections):
    from throttlectl.reporting.plots import plot_sweep_heatmaps
    from throttlectl.studies.sweep import sweep

    if not spec.gearbox_ratios:
        return
    chosen = [s for s in SWEEP_STRATEGIES if s in strategies]
    gears = list(range(1, len(spec.gearbox_ratios) + 1))
    result = sweep(spec.path, chosen, gears, list(rpms), executor=executor)
    sec = Section("Every gear and speed")
    sec.text("Tip-in held 1.5 s then released, from steady running at each gear and engine speed, "
             f"through the plant's own torque path ({_torque_path_text(spec)}, evaluated at each "
             "speed). Filters with \"auto\" parameters are designed on each case's first mode "
             "(scheduled); feedback designs on each case's plant and torque path.")
    for score in ("p2p_seat_accel_mps2", "response_time_s"):
        sec.figure(plot_sweep_heatmaps(result.rows, score, figs / f"sweep_{score}.png"),
                   f"{score} over gear and engine speed (grey, hatched, 'x': unhealthy run)")
    for line in ranking.sweep_health_lines(result.rows):
        sec.note(line)
    sections.append(sec)


def _nonlinear_section(spec, why, strategies, figs, sections):
    from throttlectl.reporting.plots import plot_comparison
    from throttlectl.studies.compare import compare

    comparison = compare(spec, list(strategies), "ex31_1")
    sec = Section("The same strategies on the nonlinear plant")
    sec.text(f"Nonlinear plant: {spec.name} (file {spec.path}, SHA-256 {spec.file_hash[:16]}...), "
             f"{why}. Multi-stage clutch damper with dry-friction hysteresis, backlash and "
             "nonlinear tire slip; the strategies are still designed on its linear plant.")
    by_name = dict(zip(comparison.names, comparison.results))
    sec.table(["#", "", "strategy", "health", "p2p tip-in [m/s²]", "p2p tip-out [m/s²]",
               "response [s]", "tip-in f [Hz]", "tip-out f [Hz]"],
              [[r["rank"], ranking.marks(by_name[r["controller"]]), r["controller"],
                ranking.health_label(by_name[r["controller"]]), r["p2p_seat_accel_mps2"],
                r["p2p_seat_accel_tip_out_mps2"], r["response_time_s"], r["tip_in_frequency_hz"],
                r["tip_out_frequency_hz"]] for r in comparison.rows()],
              f"Healthy runs first; {ranking.UNHEALTHY_MARK} unhealthy, {ranking.MISMATCH_MARK} "
              "designed on another torque path than simulated")
    for line in ranking.notes(comparison.ranked()):
        sec.note(line)
    sec.figure(plot_comparison(comparison.results, figs / "nonlinear.png", comparison.names),
               "Nonlinear plant: engine speed, torque and seat acceleration")
    sections.append(sec)


#: Tables of a plant file that are not the plant: a nonlinear variant may differ in these only.
_DESCRIPTIVE_KEYS = ("name", "source", "notes", "nonlinear")


def _torque_path_text(spec) -> str:
    """The plant's torque path in words, at its operating point (ideal if the file says so)."""
    from throttlectl.plant.driveline import build_plant

    path = build_plant(spec).torque_path
    return ("ideal, as the book states Example 31.1" if path.is_ideal
            else f"{path.describe()} at {spec.engine_speed_rpm:g} rpm")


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


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in name)


CSS = """
body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;color:#222;line-height:1.4}
h1{font-size:1.6em} h2{font-size:1.25em;border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:2em}
table{border-collapse:collapse;margin:1em 0;font-size:.85em} caption{text-align:left;font-weight:600;margin-bottom:.3em}
th,td{border:1px solid #ccc;padding:.25em .5em;text-align:right} th{background:#f3f3f3}
td:nth-child(2){text-align:left} figure{margin:1em 0} img{max-width:100%}
figcaption{font-size:.85em;color:#555} .note{color:#a33;font-size:.85em} code{background:#f5f5f5}
"""


def _page(spec, sections, skipped, comparison, notebooks) -> str:
    versions = package_versions()
    best = comparison.best()
    unhealthy = [n for n, r in zip(comparison.names, comparison.results) if not r.healthy]
    if best is None:
        summary = ("No strategy ran healthily on the tip-in / tip-out: nothing is ranked best "
                   "(see the ranked comparison for why each run is unhealthy).")
    else:
        summary = (f"Best tip-in comfort among the healthy runs: {best[0]} (p2p "
                   f"{best[1].scores['p2p_seat_accel_mps2']:.3g} m/s², response "
                   f"{best[1].scores['response_time_s']:.3g} s).")
    if unhealthy:
        summary += (f" Unhealthy runs, ranked last and marked {ranking.UNHEALTHY_MARK} in the "
                    f"tables: {', '.join(unhealthy)}.")
    nb = ('<p>Notebooks rendered beside this page: <a href="notebooks/">notebooks/</a>.</p>'
          if notebooks else "")
    meta = html.escape(", ".join(f"{k} {v}" for k, v in versions.items()))
    return (f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
            f"<title>throttlectl report: {html.escape(spec.name)}</title><style>{CSS}</style>"
            f"</head><body><h1>throttlectl report: {html.escape(spec.name)}</h1>"
            f"<p>{html.escape(summary)}</p>{nb}"
            + "".join(s.html() for s in sections)
            + f"<section><h2>Provenance</h2><p>Plant file <code>{html.escape(str(spec.path))}"
              f"</code>, SHA-256 <code>{spec.file_hash}</code>.</p><p>{meta}</p></section>"
              "</body></html>\n")

