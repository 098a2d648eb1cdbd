"""The CLI's sub-commands: argument definitions and thin wrappers over the library."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from throttlectl.cli.precision import add_precision_argument, export_precision
from throttlectl.errors import PlantFileError

#: Default of the studies (compare, sweep, report, tune, pareto, schedule): the book's driveline
#: with a port-injected SI engine's torque path, so that every design meets a real engine.
DEFAULT_PLANT = "genta_ex31_1_si"
#: Default of modes, simulate and design: Example 31.1 as the book states it (ideal torque step).
BOOK_PLANT = "genta_ex31_1"


def _add_plant_arguments(p: argparse.ArgumentParser, default: str = DEFAULT_PLANT) -> None:
    p.add_argument("plant", nargs="?", default=default,
                   help=f"plant file or bundled plant name (default: {default})")
    p.add_argument("--gear", type=int, help="gear engaged (default: the file's operating point)")
    p.add_argument("--rpm", type=float, help="engine speed [rpm] (default: the file's)")


# ---- modes -----------------------------------------------------------------------------------
def add_modes_arguments(p: argparse.ArgumentParser) -> None:
    _add_plant_arguments(p, BOOK_PLANT)
    p.add_argument("--json", action="store_true", help="print JSON on stdout")
    p.add_argument("--all-gears", action="store_true",
                   help="first-mode frequency in every gear of the table at the given speed")


def run_modes(args):
    """Print the plant's modes (eigenvalues, frequencies, damping ratios)."""
    from throttlectl.plant.driveline import build_plant
    from throttlectl.plant.spec import load_plant_spec

    spec = load_plant_spec(args.plant)
    if args.all_gears:
        if not spec.gearbox_ratios:
            raise PlantFileError(spec.path, "gears", "--all-gears needs a [gears] table")
        rows = []
        for gear in range(1, len(spec.gearbox_ratios) + 1):
            plant = build_plant(spec, gear=gear, engine_speed_rpm=args.rpm)
            first = plant.modes().first_mode
            rows.append({"gear": gear, "engine_speed_rpm": _rpm(plant),
                         "first_mode": first.to_dict() if first else None})
        if args.json:
            return {"plant": spec.name, "plant_file_sha256": spec.file_hash, "gears": rows}
        lines = [f"First mode of {spec.name} in every gear",
                 f"{'gear':>4}  {'rpm':>7}  {'freq [Hz]':>9}  {'zeta [-]':>8}  {'Re(s)':>8}  {'Im(s)':>8}"]
        for r in rows:
            m = r["first_mode"]
            if m is None:
                lines.append(f"{r['gear']:>4}  {r['engine_speed_rpm']:>7.0f}  no oscillatory mode")
            else:
                lines.append(f"{r['gear']:>4}  {r['engine_speed_rpm']:>7.0f}  {m['frequency_hz']:>9.3f}"
                             f"  {m['damping_ratio']:>8.4f}  {m['real']:>8.3f}  {m['imag']:>8.3f}")
        return "\n".join(lines)

    plant = build_plant(spec, gear=args.gear, engine_speed_rpm=args.rpm)
    analysis = plant.modes()
    if args.json:
        first = analysis.first_mode
        return {"plant": spec.name, "plant_file_sha256": spec.file_hash, "gear": plant.gear,
                "engine_speed_rpm": _rpm(plant),
                "rigid_body_modes": analysis.rigid_body_count,
                "first_mode": first.to_dict() if first else None,
                "design_mode": (analysis.shuffle_mode.to_dict() if analysis.shuffle_mode
                                else None),
                "modes": [m.to_dict() for m in analysis.modes]}
    return format_modes(plant, analysis)


def _rpm(plant):
    return None if plant.engine_speed_radps is None else plant.engine_speed_radps * 30 / math.pi


def format_modes(plant, analysis) -> str:
    """Readable table of the modes."""
    head = f"Modes of {plant.name}"
    if plant.gear is not None:
        head += f", gear {plant.gear}"
    if plant.engine_speed_radps is not None:
        head += f", {_rpm(plant):.0f} rpm"
    lines = [head, f"{'#':>3}  {'Re(s) [1/s]':>12}  {'Im(s) [rad/s]':>13}  {'f_d [Hz]':>9}  "
                   f"{'f_n [Hz]':>9}  {'zeta [-]':>8}  kind"]
    for i, m in enumerate(analysis.modes, 1):
        kind = ("rigid body" if m.rigid_body else "shuffle (design) mode" if m is analysis.shuffle_mode
                else "oscillatory" if m.oscillatory else "real (overdamped)")
        zeta = "" if m.rigid_body else f"{m.damping_ratio:8.4f}"
        lines.append(f"{i:>3}  {m.eigenvalue.real:>12.4f}  {m.eigenvalue.imag:>13.4f}  "
                     f"{m.damped_frequency_hz:>9.3f}  {m.natural_frequency_hz:>9.3f}  {zeta:>8}  {kind}")
    return "\n".join(lines)


# ---- simulate --------------------------------------------------------------------------------
def _add_run_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--manoeuvre", default="ex31_1",
                   help="manoeuvre name: ex31_1 (default), tip_in, tip_out, tip_in_tip_out, "
                        "ramp_in, ramp_in_out, cycle")
    add_torque_path_argument(p)
    p.add_argument("--linear", action="store_true",
                   help="use the linear plant even if the file describes nonlinearities")


def add_simulate_arguments(p: argparse.ArgumentParser) -> None:
    _add_plant_arguments(p, BOOK_PLANT)
    p.add_argument("--controller", default="none",
                   help="controller file or bundled name (default: none)")
    _add_run_arguments(p)
    p.add_argument("-o", "--out", help="folder for timeseries.csv, scores.json and plots")
    p.add_argument("--json", action="store_true", help="print scores and metadata as JSON")


def add_torque_path_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("--torque-path", metavar="PATH",
                   help="engine torque path simulated (default: the plant's own "
                        "[engine.torque_path]): 'ideal', or a plant file or bundled name whose "
                        "torque path is simulated instead, a deliberate override recorded in the "
                        "results")


def torque_path_override(args):
    """``--torque-path`` as a TorquePathSpec (evaluated at each run's engine speed), or None."""
    from throttlectl.plant.spec import load_plant_spec
    from throttlectl.plant.torque_path import TorquePathSpec

    value = getattr(args, "torque_path", None)
    if value is None:
        return None
    if value == "ideal":
        return TorquePathSpec(name="ideal (--torque-path)")
    from throttlectl.errors import SimulationError

    try:
        spec = load_plant_spec(value).engine.torque_path
    except PlantFileError as exc:
        raise SimulationError(f"--torque-path {value!r}: {exc}") from None
    return TorquePathSpec(spec.air, spec.fast, f"{spec.name} (--torque-path)")


def run_settings(args):
    from throttlectl.sim.loop import SimulationSettings

    return SimulationSettings(torque_path=torque_path_override(args))


def run_simulate(args):
    """Simulate a manoeuvre through a strategy and score the seat acceleration."""
    from throttlectl.studies.case import Case
    from throttlectl.studies.pipeline import run_case

    result = run_case(Case(args.plant, args.gear, args.rpm, args.controller, args.manoeuvre,
                           run_settings(args), linear=args.linear))
    if args.out:
        result.save(args.out)
    if args.json:
        return result.to_json()
    return format_scores(result, args.out)


def format_scores(result, out=None) -> str:
    """A run's scores, the strategy's diagnostics and the pedal events, one per line."""
    meta = result.metadata
    lines = [f"{meta['plant']} / {meta['manoeuvre']} / strategy {meta['strategy']} "
             f"(gear {meta['gear']}, {meta['engine_speed_rpm']:.0f} rpm)"]
    if result.health is not None:
        lines.append(f"  health: {'ok' if result.health.healthy else 'UNHEALTHY: '}"
                     f"{'' if result.health.healthy else result.health.summary()}")
    from throttlectl.evaluation.scores import format_score

    for key, value in result.scores.items():
        lines.append(f"  {key:<30} {format_score(key, value)}")
    for key, value in result.diagnostics.items():
        lines.append(f"  diagnostic {key:<19} {_number(value)}")
    for key, value in result.events.items():
        lines.append(f"  event {key:<24} t = {value:.3f} s")
    if out:
        lines.append(f"written: {out}/timeseries.csv, scores.json, simulation.png")
    return "\n".join(lines)


def _number(value) -> str:
    return "n/a" if isinstance(value, float) and math.isnan(value) else f"{value:.4g}"


# ---- compare ---------------------------------------------------------------------------------
def add_compare_arguments(p: argparse.ArgumentParser) -> None:
    _add_plant_arguments(p)
    p.add_argument("--controllers", required=True,
                   help="comma-separated controller files or bundled names, e.g. none,notch_auto,zv_auto")
    _add_run_arguments(p)
    p.add_argument("--rank-by", default="residual_wd_rms_mps2",
                   help="score to rank by (lower is better; default the residual vibration)")
    p.add_argument("-o", "--out", help="folder for the table, overlay plots and the comfort/response scatter")
    p.add_argument("--json", action="store_true", help='print {"results": [...]} as JSON')


def run_compare(args):
    """Run several strategies on the same manoeuvre and rank them."""
    from throttlectl.studies.compare import compare

    names = [c.strip() for c in args.controllers.split(",") if c.strip()]
    comparison = compare(args.plant, names, args.manoeuvre, run_settings(args), args.rank_by,
                         gear=args.gear, engine_speed_rpm=args.rpm, linear=args.linear)
    if args.out:
        comparison.save(args.out)
    if args.json:
        return comparison.to_json()
    text = comparison.table()
    return text + (f"\nwritten: {args.out}" if args.out else "")


# ---- design ----------------------------------------------------------------------------------
def add_design_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("controller", help="controller file or bundled name, e.g. notch_auto")
    p.add_argument("--plant", default=BOOK_PLANT, help=f"plant (default: {BOOK_PLANT})")
    p.add_argument("--gear", type=int)
    p.add_argument("--rpm", type=float)
    p.add_argument("-o", "--out", default="throttlectl-design",
                   help="folder for bode.png, pole_zero.png and, with --export, the filter as "
                        "JSON and C (default: ./throttlectl-design)")
    p.add_argument("--export", action="store_true",
                   help="also write <name>.json, <name>.h and <name>.c for an ECU; for a feedback "
                        "strategy (active damping, LQG, MPC) its embedded C (README, "
                        "'Embedded C')")
    add_precision_argument(p)
    p.add_argument("--json", action="store_true", help="print the coefficients as JSON")




def run_design(args):
    """Design a filter against a plant: discrete coefficients, Bode and pole-zero plots, export."""
    from throttlectl.errors import ControllerFileError
    from throttlectl.io.atomic import atomic_directory
    from throttlectl.reporting import filter_plots
    from throttlectl.strategies import export
    from throttlectl.studies.case import Case
    from throttlectl.studies.pipeline import design_record, prepare

    prepared = prepare(Case(args.plant, args.gear, args.rpm, args.controller, linear=True))
    plant, strategy = prepared.design.design, prepared.strategy
    from throttlectl.strategies import embedded

    if embedded.is_exportable(strategy):
        return _export_feedback(args, prepared, design_record(prepared.design))
    if not hasattr(strategy, "sos"):
        raise ControllerFileError(args.controller, "type", "is not a linear filter: only linear "
                                  "filters have coefficients, Bode plots and exports")
    precision = export_precision(args)
    design = design_record(prepared.design)
    record = export.filter_to_dict(strategy, design)
    safe = "".join(c if c.isalnum() else "_" for c in strategy.name) or "filter"
    with atomic_directory(args.out) as tmp:
        filter_plots.bode_plot([strategy], tmp / "bode.png")
        filter_plots.pole_zero_plot(strategy, tmp / "pole_zero.png")
        if args.export:
            export.export_json(strategy, tmp / f"{safe}.json", design)
            export.export_c(strategy, tmp, safe, design, precision)
    if args.json:
        return record
    lines = [f"{strategy.name}: sample time {strategy.sample_time_s:g} s, DC gain "
             f"{record['dc_gain']:.12g}, designed on {plant.name} gear {plant.gear} at "
             f"{_rpm(plant):.0f} rpm (first mode {design['first_mode_hz']:.3f} Hz, "
             f"zeta {design['first_mode_damping_ratio']:.4f})"]
    fir = record["fir"]
    if fir["delays_samples"] != [0] or fir["gains"] != [1.0]:
        lines.append("FIR (delay [samples]: gain): " + ", ".join(
            f"{d}: {g:.10g}" for d, g in zip(fir["delays_samples"], fir["gains"])))
    lines.append("second-order sections (b0 b1 b2 / a0 a1 a2), direct form II transposed:")
    for s in record["sections"]:
        lines.append("  " + " ".join(f"{c:+.12e}" for c in s[:3]) + "  /  "
                     + " ".join(f"{c:+.12e}" for c in s[3:]))
    written = "bode.png, pole_zero.png" + (f", {safe}.json, {safe}.h, {safe}.c ({precision} C)"
                                           if args.export else "")
    lines.append(f"written: {args.out}/ ({written})")
    return "\n".join(lines)


def _export_feedback(args, prepared, design: dict):
    """``design --export`` of a feedback strategy: its embedded C into ``--out``."""
    from throttlectl.errors import ControllerFileError
    from throttlectl.io.atomic import atomic_directory
    from throttlectl.strategies import embedded

    strategy = prepared.strategy
    if not args.export:
        raise ControllerFileError(args.controller, "type", "is a feedback strategy: it has no "
                                  "filter coefficients or Bode plots; add --export to write its "
                                  "embedded C")
    stem = "".join(c if c.isalnum() else "_" for c in Path(str(args.controller)).stem)
    prefix = stem if stem[:1].isalpha() else f"c_{stem}"
    precision = export_precision(args)
    with atomic_directory(args.out) as tmp:
        written = embedded.export_strategy(strategy, tmp, prefix, design, precision)
    names = sorted(str(p.relative_to(tmp)) for p in written)
    ours = [n for n in names if not n.startswith("osqp/")]
    extra = f" and OSQP's generated solver ({len(names) - len(ours)} files under osqp/)" \
        if len(ours) < len(names) else ""
    if args.json:
        return {"strategy": strategy.name, "prefix": prefix, "precision": precision,
                "files": names, "design": design}
    return (f"{strategy.name}: embedded C ({precision}), sample time "
            f"{strategy.sample_time_s:g} s, designed on {design['plant']} gear {design['gear']}"
            f"\nwritten: {args.out}/ ({', '.join(ours)}{extra})")


# ---- sweep -----------------------------------------------------------------------------------
def _int_list(text: str) -> list[int]:
    try:
        return [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated integers, found {text!r}") from None


def _float_list(text: str) -> list[float]:
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, found {text!r}") from None


def add_sweep_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("plant", nargs="?", default=DEFAULT_PLANT)
    p.add_argument("--controllers", required=True, help="comma-separated controllers")
    p.add_argument("--gears", type=_int_list, required=True, help="e.g. 1,2,3")
    p.add_argument("--rpm", type=_float_list, required=True, help="e.g. 1500,2500")
    p.add_argument("--manoeuvre", default="tip_in_tip_out")
    p.add_argument("--executor", default="local", help="serial, local (default) or dask[:ADDRESS]")
    p.add_argument("--score", default="residual_wd_rms_mps2",
                   help="score of the heat maps (default the residual vibration)")
    p.add_argument("-o", "--out", default="throttlectl-sweep", help="output folder")
    p.add_argument("--json", action="store_true", help="print the rows as JSON")


def progress_bar(total: int, description: str):
    """A tqdm bar on stderr (silent when stderr is not a terminal)."""
    from tqdm import tqdm

    return tqdm(total=total, desc=description, unit="case", disable=None, leave=False)


def run_sweep(args):
    """Every gear x engine speed x strategy: scores as CSV and heat maps."""
    from throttlectl.errors import SimulationError
    from throttlectl.studies.ranking import sweep_health_lines
    from throttlectl.studies.sweep import sweep

    controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
    total = len(controllers) * len(args.gears) * len(args.rpm)
    if total and args.score not in _known_scores():
        raise SimulationError(f"unknown score {args.score!r} for the heat maps")
    with progress_bar(total, "sweep") as bar:
        result = sweep(args.plant, controllers, args.gears, args.rpm, args.manoeuvre,
                       args.executor, progress=bar.update)
    result.save(args.out, args.score)
    if args.json:
        return result.to_json()
    lines = [f"{len(result.rows)} cases written to {args.out}/ (sweep.csv, sweep.json, heat maps)"]
    lines += sweep_health_lines(result.rows)
    return "\n".join(lines)


def _known_scores():
    from throttlectl.evaluation.scores import SCORE_KEYS

    return set(SCORE_KEYS)


# ---- report ----------------------------------------------------------------------------------
def add_report_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("plant", nargs="?", default=DEFAULT_PLANT,
                   help=f"plant file or bundled name (default: {DEFAULT_PLANT})")
    p.add_argument("-o", "--out", default="throttlectl-report",
                   help="output folder (default: ./throttlectl-report)")
    p.add_argument("--controllers", help="comma-separated strategies (default: every bundled one)")
    p.add_argument("--sweep-rpm", type=_float_list, default=[1500.0, 2500.0],
                   help="engine speeds of the gear sweep (default: 1500,2500)")
    p.add_argument("--executor", default="local", help="sweep executor: serial, local, dask[:ADDR]")
    p.add_argument("--notebooks", action="store_true",
                   help="also execute the notebooks and render them to HTML beside the report")
    p.add_argument("--max-response-time", type=float, default=None, metavar="SECONDS",
                   help="response-time limit of the recommendation [s]: slower strategies are "
                        "not recommended (default: no limit)")
    p.add_argument("--robustness-samples", type=int, default=16, metavar="N",
                   help="varied plants of the report's robustness section (default 16; 0: none)")


def run_report(args):
    """Write the HTML strategy report (the main job).

    Progress (:mod:`throttlectl.reporting.progress`): on a terminal a bar over the stages with
    the count of the work inside the long ones (``gear x speed maps 23/60 cases``); otherwise
    lines on stderr, one per stage (``report: [3/10] loop margins (previous stage 4.2 s)``) and at
    most four more inside a counted stage, so that a log shows where the time goes."""
    from throttlectl.plant.spec import load_plant_spec
    from throttlectl.reporting.progress import LogProgress, TerminalProgress
    from throttlectl.reporting.report import build_report, nonlinear_variant, stage_names

    strategies = ([c.strip() for c in args.controllers.split(",") if c.strip()]
                  if args.controllers else None)
    spec = load_plant_spec(args.plant)
    stages = stage_names(bool(spec.gearbox_ratios), nonlinear_variant(spec)[0] is not None,
                         args.notebooks)
    command = ["throttlectl", *getattr(args, "argv", sys.argv[1:])]

    def build(progress):
        return build_report(args.plant, args.out, strategies, args.sweep_rpm, args.notebooks,
                            args.executor, progress, args.max_response_time,
                            args.robustness_samples, command)

    if sys.stderr.isatty():
        with TerminalProgress(len(stages)) as progress:
            out = build(progress)
    else:
        out = build(LogProgress(len(stages)))
    return f"report written: {out}/index.html"
