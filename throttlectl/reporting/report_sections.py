"""The sections of the report (:mod:`throttlectl.reporting.report`), one function each.

Each function reads the studies' results and fills a :class:`~throttlectl.reporting.page.Section`
with text, tables and figures; none computes physics of its own. Labels come from
:mod:`throttlectl.reporting.labels`.
"""

from __future__ import annotations

import math
from pathlib import Path

from throttlectl.reporting.labels import label
from throttlectl.reporting.page import Section, score_cell
from throttlectl.studies import ranking

REPORT_GEARS_RPM = (1500.0, 2500.0, 3500.0)
SWEEP_STRATEGIES = ("none", "notch_auto", "zv_auto", "mpc", "active_damping", "lqg")
PARETO_FAMILIES = ("lowpass1", "butterworth", "notch", "zv")
ROBUSTNESS_STRATEGIES = ("none", "notch_auto", "zv_auto", "active_damping", "mpc")
COMPARISON_KEYS = ("residual_wd_rms_mps2", "p2p_seat_accel_mps2", "p2p_seat_accel_tip_out_mps2",
                   "iso_wd_rms_mps2", "vdv_mps175", "peak_jerk_mps3", "response_time_s")
BODE_GROUP = 4
"""Filters per frequency-response figure (plus the engine torque and the unfiltered demand:
at most 6 series per panel)."""


def _rpm(plant) -> float:
    return plant.engine_speed_radps * 30 / math.pi


def plant_section(spec, figs: Path, no_nonlinear: str | None) -> tuple[Section, object]:
    """Parameters, modes (residue, design mode), mode shapes, first mode per gear."""
    from throttlectl.reporting.plant_table import parameter_rows
    from throttlectl.reporting.report_figures import plot_mode_shapes
    from throttlectl.studies.pipeline import plant_point

    point = plant_point(spec, linear=True)
    linear = point.design
    sec = Section("plant", "The plant")
    sec.text(f"{spec.name}: {spec.source}.")
    sec.text(f"Operating point: gear {linear.gear}, {_rpm(linear):.0f} rpm. Torque path: "
             f"{torque_path_text(spec)}.")
    sec.heading("Parameters")
    sec.table(["field", "value", "unit", "provenance"], parameter_rows(spec),
              f"Plant file {Path(spec.path).name}: every number, its unit and where it comes "
              "from: the mark (typical, assumed, back-computed, measured, estimated) the plant "
              "file gives that value in its notes or in a comment beside it, else 'source' (the "
              "file's source above; 'source of BASE.toml': inherited through extends, that "
              "file's source)")
    sec.heading("Modes")
    analysis = linear.modes()
    rows, classes = [], []
    for m in analysis.modes:
        design = m is analysis.shuffle_mode
        kind = ("rigid body" if m.rigid_body else "shuffle mode (design mode)" if design
                else "oscillatory" if m.oscillatory else "overdamped")
        rows.append([m.eigenvalue.real, m.eigenvalue.imag, m.damped_frequency_hz,
                     None if m.rigid_body else m.damping_ratio,
                     None if m.rigid_body or m.residue is None else abs(m.residue),
                     None if m.rigid_body else m.step_amplitude_mps2_per_Nm, kind])
        classes.append("best" if design else "")
    sec.table(["Re(s) [1/s]", "Im(s) [rad/s]", "damped frequency [Hz]", "damping ratio [-]",
               "|residue| [m/s³ per N m]", "step amplitude [m/s² per N m]", "kind"], rows,
              "Eigenvalues of the state equation (Eq. 31.54); residue and step amplitude 2|r/s| "
              "of each mode in engine torque -> vehicle acceleration. Filters and shapers are "
              "designed on the mode with the largest step amplitude (highlighted).", classes)
    sec.figure(plot_mode_shapes(analysis, figs / "mode_shapes.png"),
               "Mode shapes of the lowest oscillatory modes; the design mode drawn bold")
    if no_nonlinear:
        sec.note(f"No nonlinear section: {no_nonlinear}.")
    return sec, point


def frequency_response_blocks(sec: Section, point, comparison, figs: Path) -> None:
    """Bode of engine torque / demand -> vehicle and seat acceleration, each linear filter in
    series with the plant, :data:`BODE_GROUP` filters per figure."""
    from throttlectl.evaluation.responses import acceleration_responses, frequencies_hz
    from throttlectl.reporting.response_plots import save_acceleration_bode

    filters = [(n, r.strategy) for n, r in zip(comparison.names, comparison.results)
               if n != "none" and callable(getattr(r.strategy, "frequency_response", None))]
    sec.heading("Frequency response")
    if not filters:
        sec.note("No linear filter among the strategies: no frequency response in series.")
        return
    f = frequencies_hz(min(s.sample_time_s for _, s in filters))
    for k in range(0, len(filters), BODE_GROUP):
        group = filters[k:k + BODE_GROUP]
        resp = acceleration_responses(point.design, group, f)
        names = ", ".join(n for n, _ in group)
        sec.figure(save_acceleration_bode(resp, figs / f"bode_{k}.png"),
                   f"Engine torque (black dashed) and pedal demand through the ECU and torque "
                   f"path -> vehicle and seat-back acceleration, without a filter and with {names}")


def strategies_section(spec, comparison, point, figs: Path, comfort: str) -> Section:
    """Calibration table, ranked comparison with health marks, time histories, Bode."""
    from throttlectl.reporting.calibration import calibration
    from throttlectl.reporting.report_figures import plot_time_histories

    sec = Section("strategies", "Strategies on the Example 31.1 tip-in / tip-out")
    sec.text("Full torque until the engine reaches 2000 rpm, then the pedal released (the pedal "
             f"program of Example 31.1), on the linear plant through its own torque path: "
             f"{torque_path_text(spec)}. Ranked by {label(comfort)} (lower is better); "
             "unhealthy runs last.")
    sec.heading("Calibration")
    rows = []
    for n, r in zip(comparison.names, comparison.results):
        values = calibration(r.strategy) or [("(no parameters)", "", "")]
        for i, (p, v, u) in enumerate(values):
            rows.append([n if i == 0 else "", getattr(r.strategy, "name", n) if i == 0 else "",
                         p, v, u])
    sec.table(["strategy", "as built", "parameter", "value", "unit"], rows,
              "Calibrated values of each strategy as designed on this plant ('auto' resolved)")
    sec.heading("Ranked comparison")
    base = dict(zip(comparison.names, comparison.results)).get("none")
    rows, classes = [], []
    comparison.rank_key = comfort
    for i, (n, r) in enumerate(comparison.ranked(), 1):
        ref = base.scores.get(comfort) if base is not None else None
        own = r.scores.get(comfort)
        cut = (f"{100 * (1 - own / ref):.1f} %" if ref and own is not None and own == own
               and ref == ref else None)
        rows.append([i, ranking.marks(r), n, ranking.health_label(r)]
                    + [score_cell(k, r.scores.get(k)) for k in COMPARISON_KEYS] + [cut])
        classes.append("unhealthy" if not r.healthy else "best" if i == 1 else "")
    sec.table(["#", "", "strategy", "health"] + [label(k) for k in COMPARISON_KEYS]
              + ["cut vs none"], rows,
              f"Ranked by {label(comfort)}; {ranking.UNHEALTHY_MARK} unhealthy, "
              f"{ranking.MISMATCH_MARK} designed on another torque path than simulated", classes)
    for line in ranking.notes(comparison.ranked()):
        sec.note(line)
    for n, why in comparison.skipped:
        sec.note(f"{n}: not included ({why})")
    sec.heading("Time histories")
    sec.figure(plot_time_histories(comparison.results, comparison.names, figs / "histories.png"),
               "Engine torque and seat acceleration; no filter (grey, dotted) in every row")
    spectrum_block(sec, point, comparison, figs)
    frequency_response_blocks(sec, point, comparison, figs)
    return sec


def spectrum_block(sec: Section, point, comparison, figs: Path) -> None:
    """The seat acceleration's ISO 2631-1 Wd-weighted amplitude spectrum over each strategy's
    tip-in (:mod:`throttlectl.reporting.spectrum`), the first mode marked."""
    from throttlectl.reporting.spectrum import tip_in_spectrum
    from throttlectl.reporting.spectrum_plots import plot_seat_spectra

    spectra = {n: tip_in_spectrum(r) for n, r in zip(comparison.names, comparison.results)}
    missing = [n for n, s in spectra.items() if s is None]
    drawn = [s for s in spectra.values() if s is not None]
    sec.heading("Seat-acceleration spectrum")
    if not drawn:
        sec.note("No run has a finite seat acceleration over a tip-in: no spectrum.")
        return
    mode = point.design.modes().shuffle_mode
    f1 = mode.damped_frequency_hz if mode is not None else None
    res = max(s.resolution_hz for s in drawn)
    sec.figure(plot_seat_spectra(spectra, comparison.names, f1, figs / "seat_spectrum.png"),
               "Amplitude spectrum of the seat acceleration from tip-in to tip-out, weighted "
               "with ISO 2631-1 Wd (applied to the time signal before the transform; the top "
               "row draws |Wd|), trend removed, Hann window, amplitude-corrected; resolution "
               f"{res:.2f} Hz (1 / window length). The vertical line marks the first mode"
               + (f" ({f1:.2f} Hz)" if f1 is not None else "") + ". The hump below 2 Hz is "
               "the weighted step to the new acceleration (the response itself, alike for every "
               "strategy); the shuffle shows at the first mode. Strategies with equal runs draw "
               "on top of each other.")
    if missing:
        sec.note("No spectrum (no finite seat acceleration over a tip-in): "
                 + ", ".join(missing))


def tradeoff_blocks(sec: Section, spec, comparison, figs: Path, comfort: str) -> None:
    from throttlectl.reporting.plots import plot_tradeoff
    from throttlectl.studies.pareto import pareto_front

    sec.heading("Comfort versus response time")
    points = {n: [(r.scores.get("response_time_s"), r.scores.get(comfort))]
              for n, r in zip(comparison.names, comparison.results) if r.healthy}
    front = pareto_front(spec, PARETO_FAMILIES, comfort, linear=True)
    fronts = {}
    for fam, data in front.families.items():
        points[f"{fam} (swept)"] = [(p[0], p[1]) for p in data.points]
        fronts[f"{fam} (swept)"] = [(p[0], p[1]) for p in data.front]
    sec.text("Each filter family swept over its tuning parameter (Pareto front: the line through "
             "the non-dominated designs); the bundled strategies as single markers.")
    sec.figure(plot_tradeoff(points, figs / "tradeoff.png", comfort, fronts),
               f"{label(comfort)} against {label('response_time_s')}; lower left is better")


def margins_section(spec, comparison) -> Section:
    """Margins of the feedback strategies (those without a frequency response of their own),
    reusing the comparison's designs (same plant point)."""
    from throttlectl.studies.loop_analysis import FIELDS, loop_analysis

    sec = Section("margins", "Loop margins")
    sec.text("Loop broken at the engine-torque input, on the linear plant with its torque path "
             "(python-control's stability margins, disk margin, peak sensitivity). Feedforward "
             "filters are open loop and have no margins of their own.")
    designed = {n: r.strategy for n, r in zip(comparison.names, comparison.results)
                if not callable(getattr(r.strategy, "frequency_response", None))
                and not hasattr(r.strategy, "rising_rate_Nm_per_s")}
    if not designed:
        sec.note("No feedback strategy among those compared.")
        return sec
    record, _point, _s = loop_analysis(spec, list(designed), designed=designed)
    keys = [k for k in FIELDS if k != "phase_crossover_hz"]
    rows, notes = [], []
    for row in record["results"]:
        if not row["feedback"]:
            continue
        rows.append([row["controller"]] + [row[k] for k in keys]
                    + [row["disk_margin"].get("gain_margin_db"),
                       row["disk_margin"].get("phase_margin_deg"), row["closed_loop_stable"]])
        if row["note"]:
            notes.append(f"{row['controller']}: {row['note']}")
    sec.table(["strategy"] + [label(k) for k in keys]
              + [label("disk_margin.gain_margin_db"), label("disk_margin.phase_margin_deg"),
                 "closed loop stable"], rows,
              f"Margins of the feedback strategies at gear {record['gear']}, "
              f"{record['engine_speed_rpm']:.0f} rpm",
              ["" if r[-1] else "unhealthy" for r in rows])
    for line in notes:
        sec.note(line)
    return sec


def robustness_section(spec, names, samples: int, seed: int, executor: str, figs: Path,
                       comfort: str, counter=None):
    """The robustness study's summary; ``counter(total, unit, per_tick)`` (optional, as
    :meth:`throttlectl.reporting.report.Stages.counter`) gives its progress callback, counting
    runs (varied plants x strategies)."""
    from throttlectl.reporting.robustness_plots import plot_robustness
    from throttlectl.studies.robustness import robustness

    chosen = [n for n in ROBUSTNESS_STRATEGIES if n in names]
    sec = Section("robustness", "Robustness")
    if not chosen:
        sec.note("None of the main strategies is among those compared.")
        return sec, None
    # one item of the study is a varied plant, run with every chosen strategy
    progress = (counter(samples * len(chosen), "runs", len(chosen))
                if counter is not None else None)
    study = robustness(spec, chosen, samples=samples, seed=seed, comfort=comfort,
                       executor=executor, progress=progress)
    meta = study.metadata
    ranges = "; ".join(f"{p['parameter']} {p['low']:g} to {p['high']:g}"
                       for p in meta["parameters"])
    sec.text(f"Designs made on the nominal plant, tested on the {meta['manoeuvre']} manoeuvre "
             f"of {meta['samples']} varied plants "
             f"(seeded Latin hypercube, seed {seed}; a small sample for the report: run "
             "'throttlectl robustness' for more). Varied: " + ranges + ".")
    for s in meta.get("skipped_parameters", []):
        sec.note(f"{s['parameter']}: not varied ({s['reason']})")
    rows = []
    for e in study.results:
        st = e["scores"]
        top = next((s for s in e["sensitivity"] if s["spearman_rho"] is not None), None)
        rows.append([e["controller"]]
                     + [st.get(comfort, {}).get(q) for q in ("median", "p95", "worst")]
                     + [st.get("response_time_s", {}).get("p95"),
                        f"{100 * (e['unhealthy_fraction'] or 0):.0f} %",
                        f"{top['parameter']} (rho {top['spearman_rho']:+.2f})" if top else "n/a"])
    sec.table(["strategy", f"median {label(comfort)}", "p95", "worst",
               f"p95 {label('response_time_s')}", "unhealthy runs", "most influential parameter"],
              rows, f"Over {meta['samples']} varied plants per strategy")
    sec.figure(plot_robustness(study, figs / "robustness.png"),
               f"{label(comfort)} over the varied plants; unhealthy runs as crosses")
    return sec, study


def maps_section(spec, names, rpms, executor, figs: Path, comfort: str,
                 counter=None) -> Section | None:
    """First mode per gear and speed, the sweep's heat maps; ``counter`` as in
    :func:`robustness_section` (counting cases)."""
    from throttlectl.reporting.plots import plot_sweep_heatmaps
    from throttlectl.studies.modemap import first_mode_map
    from throttlectl.studies.sweep import sweep

    if not spec.gearbox_ratios:
        return None
    sec = Section("maps", "Every gear and speed")
    fmap = first_mode_map(spec, rpms=REPORT_GEARS_RPM)
    rows = [[g] + [f"{fmap[(g, n)].damped_frequency_hz:.3f} / {fmap[(g, n)].damping_ratio:.4f}"
                   for n in fmap.rpms] for g in fmap.gears]
    sec.table(["gear"] + [f"{n:.0f} rpm: frequency [Hz] / damping [-]" for n in fmap.rpms],
              rows, "First (shuffle) mode in every gear: the filters are scheduled on it")
    sec.figure(fmap.plot(figs / "first_mode.png"),
               "First-mode frequency and damping versus gear and engine speed")
    chosen = [s for s in SWEEP_STRATEGIES if s in names]
    gears = list(range(1, len(spec.gearbox_ratios) + 1))
    progress = (counter(len(chosen) * len(gears) * len(rpms), "cases")
                if counter is not None else None)
    result = sweep(spec.path, chosen, gears, list(rpms), executor=executor, progress=progress)
    sec.text("Tip-in held 1.5 s then released, from steady running at each gear and engine speed, "
             "through the plant's own torque path evaluated at each speed. 'auto' filters are "
             "designed on each case's first mode (scheduled), feedback on each case's plant.")
    for score in (comfort, "response_time_s"):
        sec.figure(plot_sweep_heatmaps(result.rows, score, figs / f"sweep_{score}.png"),
                   f"{label(score)} over gear and engine speed (grey, hatched, 'x': unhealthy)")
    for line in ranking.sweep_health_lines(result.rows):
        sec.note(line)
    return sec


def nonlinear_section(spec, why, names, figs: Path, comfort: str) -> Section:
    from throttlectl.reporting.report_figures import plot_time_histories
    from throttlectl.studies.compare import compare

    comparison = compare(spec, list(names), "ex31_1", rank_key=comfort)
    sec = Section("nonlinear", "The nonlinear plant")
    sec.text(f"Nonlinear plant: {spec.name} (SHA-256 {spec.file_hash[:16]}...), {why}. "
             "Multi-stage clutch damper with dry-friction hysteresis, backlash and nonlinear "
             "tire slip; the strategies are still designed on its linear plant.")
    keys = (comfort, "p2p_seat_accel_mps2", "p2p_seat_accel_tip_out_mps2", "response_time_s",
            "tip_in_frequency_hz", "tip_out_frequency_hz")
    ranked = comparison.ranked()
    sec.table(["#", "", "strategy", "health"] + [label(k) for k in keys],
              [[i, ranking.marks(r), n, ranking.health_label(r)]
               + [score_cell(k, r.scores.get(k)) for k in keys]
               for i, (n, r) in enumerate(ranked, 1)],
              f"Ranked by {label(comfort)}; healthy runs first",
              ["unhealthy" if not r.healthy else "" for _, r in ranked])
    for line in ranking.notes(ranked):
        sec.note(line)
    sec.figure(plot_time_histories(comparison.results, comparison.names, figs / "nonlinear.png"),
               "Nonlinear plant: engine torque and seat acceleration")
    return sec


#: Example 31.1's printed numbers (Genta & Morello Vol. 2, Ch. 31) and the quantity compared.
BOOK_EX31_1 = (("first mode, Im(s)", 35.58, "rad/s"), ("first mode, Re(s)", -1.69, "1/s"),
               ("first mode, damped frequency", 5.66, "Hz"),
               ("second mode, Im(s)", 347.0, "rad/s"), ("second mode, Re(s)", -4.32, "1/s"),
               ("second mode, damped frequency", 55.23, "Hz"))


def validation_section(figs: Path) -> Section:
    """Example 31.1 as the book states it: ideal torque step (``genta_ex31_1``)."""
    from throttlectl.reporting.plots import plot_result
    from throttlectl.studies.compare import compare
    from throttlectl.studies.pipeline import plant_point

    sec = Section("validation", "Validation against the book")
    sec.text("Example 31.1 of Genta & Morello as the book states it: the plant genta_ex31_1 with "
             "an ideal torque step (no torque path), no filter.")
    modes = [m for m in plant_point("genta_ex31_1", linear=True).design.modes().modes
             if m.oscillatory and not m.rigid_body]
    first, second = sorted(modes, key=lambda m: m.damped_frequency_hz)[:2]
    ours = (first.eigenvalue.imag, first.eigenvalue.real, first.damped_frequency_hz,
            second.eigenvalue.imag, second.eigenvalue.real, second.damped_frequency_hz)
    sec.table(["quantity", "book", "throttlectl", "difference", "unit"],
              [[q, b, o, f"{100 * (o - b) / abs(b):+.2f} %", u]
               for (q, b, u), o in zip(BOOK_EX31_1, ours)],
              "Eigenvalues of Example 31.1 (the book prints rounded values)")
    run = compare("genta_ex31_1", ["none"], "ex31_1", linear=True)
    sec.figure(plot_result(run.results[0], figs / "book_ex31_1.png"),
               "Example 31.1 on its ideal torque step: speeds reduced to the engine shaft "
               "(compare Fig. 31.10), torque, vehicle and seat accelerations")
    return sec


def torque_path_text(spec) -> str:
    """The plant's torque path in words, at its operating point (ideal if the file says so)."""
    from throttlectl.plant.driveline import build_plant

    path = build_plant(spec).torque_path
    return ("ideal, as the book states Example 31.1" if path.is_ideal
            else f"{path.describe()} at {spec.engine_speed_rpm:g} rpm")
