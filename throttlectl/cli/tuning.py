"""CLI sub-commands ``tune``, ``pareto`` and ``schedule`` (registered in :mod:`throttlectl.cli.main`).

Each ``run_*`` returns text, or a dict with ``--json``; bad input raises a
:class:`~throttlectl.errors.ThrottlectlError` subclass (one line, exit code 2). Outputs under
``--out`` are written atomically and record the plant file's SHA-256 and the package versions.
"""

from __future__ import annotations

import argparse

from throttlectl.cli.commands import DEFAULT_PLANT, add_torque_path_argument
from throttlectl.cli.precision import add_precision_argument, export_precision
from throttlectl.errors import SimulationError



def _plant_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("plant", nargs="?", default=DEFAULT_PLANT,
                   help=f"plant file or bundled plant name (default: {DEFAULT_PLANT})")


def _operating_point_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--gear", type=int, help="gear engaged (default: the file's operating point)")
    p.add_argument("--rpm", type=float, help="engine speed [rpm] (default: the file's)")


def _run_arguments(p: argparse.ArgumentParser, default_manoeuvre: str = "ex31_1") -> None:
    p.add_argument("--manoeuvre", default=default_manoeuvre,
                   help=f"manoeuvre name (default: {default_manoeuvre}): ex31_1, tip_in, "
                        "tip_out, tip_in_tip_out, ramp_in, ramp_in_out, cycle")
    add_torque_path_argument(p)
    p.add_argument("--linear", action="store_true",
                   help="use the linear plant even if the file describes nonlinearities")


def _comfort_argument(p: argparse.ArgumentParser) -> None:
    from throttlectl.studies.families import COMFORT_KEYS, DEFAULT_COMFORT

    p.add_argument("--comfort", default=DEFAULT_COMFORT, choices=COMFORT_KEYS,
                   help=f"comfort score to minimise or limit (default: {DEFAULT_COMFORT})")


def _settings(args):
    from throttlectl.cli.commands import run_settings

    return run_settings(args)


def _point(args) -> dict:
    """The plant at the chosen operating point (the file's by default): the nonlinear truth plant
    if the file has a [nonlinear] table and --linear is not given, as ``simulate`` and ``compare``
    do; filters are designed on its linear plant."""
    return {"gear": args.gear, "engine_speed_rpm": args.rpm, "linear": args.linear}


def _split(text: str, what: str, cast=str) -> list:
    items = [s.strip() for s in text.split(",") if s.strip()]
    if not items:
        raise SimulationError(f"{what}: empty list")
    out = []
    for s in items:
        try:
            out.append(cast(s))
        except ValueError:
            raise SimulationError(f"{what}: {s!r} is not a valid {cast.__name__}") from None
    return out


def _options(args, family: str) -> dict:
    """Family options given on the command line (only those that apply)."""
    opts = {}
    if getattr(args, "order", None) is not None:
        if family != "butterworth":
            raise SimulationError(f"--order applies to the butterworth family, not {family!r}")
        opts["order"] = args.order
    if getattr(args, "vtol", None) is not None:
        if family != "ei":
            raise SimulationError(f"--vtol applies to the ei family, not {family!r}")
        opts["vtol"] = args.vtol
    return opts


# ---- tune ------------------------------------------------------------------------------------
def add_tune_arguments(p: argparse.ArgumentParser) -> None:
    from throttlectl.studies.families import FAMILIES
    from throttlectl.studies.tuning import DEFAULT_SCAN

    _plant_argument(p)
    _operating_point_arguments(p)
    p.add_argument("--family", required=True, choices=tuple(FAMILIES),
                   help="filter family; tuned parameter: cutoff_hz (lowpass1, butterworth), "
                        "pole_damping (notch), frequency_scale (zv, zvd, ei), vtol (ei_vtol)")
    _comfort_argument(p)
    limit = p.add_mutually_exclusive_group(required=True)
    limit.add_argument("--max-response-time", type=float, metavar="S",
                       help="minimise comfort with response_time_s <= S [s]")
    limit.add_argument("--max-comfort", type=float, metavar="X",
                       help="minimise response_time_s with the comfort score <= X")
    p.add_argument("--bounds", metavar="LO,HI",
                   help="search interval of the tuned parameter (default: the family's)")
    p.add_argument("--scan", type=int, default=DEFAULT_SCAN,
                   help=f"points of the coarse scan (default: {DEFAULT_SCAN})")
    p.add_argument("--order", type=int, help="butterworth: filter order (default 2)")
    p.add_argument("--vtol", type=float, help="ei: tolerable residual vibration (default 0.05)")
    _run_arguments(p)
    p.add_argument("-o", "--out", help="folder for tuning.json, points.csv, controller.toml, tuning.png")
    p.add_argument("--json", action="store_true", help="print the result as JSON")


def run_tune(args):
    """Tune a filter family's parameter for comfort under a response-time limit, or the reverse."""
    from throttlectl.studies.tuning import tune

    bounds = None
    if args.bounds:
        bounds = _split(args.bounds, "--bounds", float)
        if len(bounds) != 2:
            raise SimulationError(f"--bounds: expected LO,HI, got {args.bounds!r}")
    result = tune(args.plant, args.family, args.comfort,
                  max_response_time_s=args.max_response_time, max_comfort=args.max_comfort,
                  manoeuvre=args.manoeuvre, settings=_settings(args), bounds=bounds,
                  options=_options(args, args.family), scan=args.scan, **_point(args))
    if args.out:
        result.save(args.out)
    if args.json:
        return result.to_json()
    text = result.summary()
    return text + (f"\nwritten: {args.out}" if args.out else "")


# ---- pareto ----------------------------------------------------------------------------------
def add_pareto_arguments(p: argparse.ArgumentParser) -> None:
    _plant_argument(p)
    _operating_point_arguments(p)
    p.add_argument("--families", default="lowpass1,butterworth,notch,zv",
                   help="comma-separated families (default: lowpass1,butterworth,notch,zv; "
                        "also zvd, ei, ei_vtol)")
    _comfort_argument(p)
    p.add_argument("--points", type=_pareto_points, default=15,
                   help=f"designs scanned per family, 2 to {MAX_PARETO_POINTS} (default: 15)")
    _run_arguments(p)
    p.add_argument("-o", "--out", help="folder for pareto.json, pareto.csv, pareto.png")
    p.add_argument("--json", action="store_true", help="print the fronts as JSON")


MAX_PARETO_POINTS = 200
"""Each point is one simulation per family (~0.1 s): 200 keep a four-family front under about a
minute and a half; 100000 asked for hours."""


def _pareto_points(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if not 2 <= value <= MAX_PARETO_POINTS:
        raise argparse.ArgumentTypeError(f"must be between 2 and {MAX_PARETO_POINTS}, got {value}")
    return value


def run_pareto(args):
    """Pareto fronts of comfort versus response time, one per filter family."""
    from throttlectl.studies.pareto import pareto_front

    families = _split(args.families, "--families")
    result = pareto_front(args.plant, families, args.comfort, points=args.points,
                          manoeuvre=args.manoeuvre, settings=_settings(args), **_point(args))
    if args.out:
        result.save(args.out)
    if args.json:
        return result.to_json()
    return result.table() + (f"\nwritten: {args.out}" if args.out else "")


# ---- schedule --------------------------------------------------------------------------------
def add_schedule_arguments(p: argparse.ArgumentParser) -> None:
    from throttlectl.studies.scheduling import SCHEDULABLE

    _plant_argument(p)
    p.add_argument("--family", default="notch", choices=SCHEDULABLE,
                   help="scheduled filter (default: notch)")
    p.add_argument("--gears", help="comma-separated gears (default: every gear of the table)")
    p.add_argument("--rpm", default="1500,2500,3500",
                   help="comma-separated engine speeds [rpm] (default: 1500,2500,3500)")
    p.add_argument("--nominal", default="2,1500", metavar="GEAR,RPM",
                   help="operating point of the fixed filter (default: 2,1500)")
    p.add_argument("--pole-damping", type=float, help="notch width zeta_p (default 0.7)")
    p.add_argument("--vtol", type=float, help="ei: tolerable residual vibration (default 0.05)")
    p.add_argument("--no-compare", action="store_true",
                   help="only the schedule and the first-mode map, no fixed-vs-scheduled runs")
    p.add_argument("--manoeuvre", default="tip_in_tip_out",
                   help="manoeuvre of the comparison (default: tip_in_tip_out with a 1 s hold, "
                        "valid from any start speed)")
    add_torque_path_argument(p)
    _comfort_argument(p)
    p.add_argument("-o", "--out", help="folder for schedule.json, first_mode_map.csv/png, "
                                 "fixed_vs_scheduled.json/csv/png and with --export "
                                 "<family>_schedule.dcm/.h/.c")
    p.add_argument("--json", action="store_true",
                   help="print the schedule (and the comparison) as JSON")
    p.add_argument("--export", action="store_true",
                   help="also write the scheduled parameters as gear x engine-speed calibration "
                        "maps, <family>_schedule.dcm (DCM format) and <family>_schedule.h/.c "
                        "(C look-up tables), into --out")
    add_precision_argument(p)


def run_schedule(args):
    """Schedule a notch or shaper over gear and engine speed; compare with a fixed design."""
    from throttlectl.plant.spec import load_plant_spec
    from throttlectl.studies.fixed_vs_scheduled import default_manoeuvre, fixed_vs_scheduled
    from throttlectl.studies.scheduling import save_schedule, schedule

    if args.export and not args.out:
        raise SimulationError("--export writes files: give the folder with --out DIR")
    precision = export_precision(args)
    spec = load_plant_spec(args.plant)
    gears = _split(args.gears, "--gears", int) if args.gears is not None else None
    rpms = _split(args.rpm, "--rpm", float)
    options = {}
    if args.pole_damping is not None:
        if args.family != "notch":
            raise SimulationError(f"--pole-damping applies to the notch, not {args.family!r}")
        options["pole_damping"] = args.pole_damping
    if args.vtol is not None:
        if args.family != "ei":
            raise SimulationError(f"--vtol applies to the ei family, not {args.family!r}")
        options["vtol"] = args.vtol
    if args.no_compare:
        sched = schedule(spec, args.family, gears, rpms, options)
        if args.out:
            save_schedule(sched, args.out, export=args.export, precision=precision)
        if args.json:
            return sched.to_json()
        return "\n".join([sched.table(), "", sched.modes.table()]
                         + ([f"written: {args.out}"] if args.out else []))
    nominal = _split(args.nominal, "--nominal", float)
    if len(nominal) != 2 or nominal[0] != int(nominal[0]):
        raise SimulationError(f"--nominal: expected GEAR,RPM, got {args.nominal!r}")
    manoeuvre = default_manoeuvre() if args.manoeuvre == "tip_in_tip_out" else args.manoeuvre
    comparison = fixed_vs_scheduled(spec, args.family, gears, rpms,
                                    nominal=(int(nominal[0]), nominal[1]), manoeuvre=manoeuvre,
                                    settings=_settings(args), comfort=args.comfort,
                                    options=options)
    if args.out:
        comparison.save(args.out, export=args.export, precision=precision)
    if args.json:
        return comparison.to_json()
    lines = [comparison.schedule.table(), "", comparison.table(), "",
             "per gear (worst over the engine speeds):"]
    for g, d in comparison.per_gear().items():
        ratio = "inf" if d["worst_ratio"] == float("inf") else f"{d['worst_ratio']:.3g}"
        lines.append(f"  gear {g}: fixed/scheduled up to {ratio}, excess up to "
                     f"{d['worst_excess']:.4g} m/s², lost cut up to {d['worst_lost_cut']:.1%}")
    if args.out:
        lines.append(f"written: {args.out}")
    return "\n".join(lines)
