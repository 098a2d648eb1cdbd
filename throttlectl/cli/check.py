"""``throttlectl check PLANT LOG``: the plant replaying a measured log, measured against modelled
(first-mode frequency and damping, p2p, residual vibration, an overlay figure)."""

from __future__ import annotations

import argparse
import json
import math


def add_log_input_arguments(p: argparse.ArgumentParser) -> None:
    """PLANT, LOG, --map, --linear: shared by ``check`` and ``fit``."""
    p.add_argument("plant", help="plant file or bundled plant name (genta_ex31_1_nonlinear)")
    p.add_argument("log", help="a CSV or MDF4 log, or a bundled log's name (synthetic_ex31_1)")
    p.add_argument("--map", help="channel map (TOML, logs/README.md); default <log>.map.toml "
                                 "beside the log, else throttlectl's own column names")
    p.add_argument("--linear", action="store_true",
                   help="use the linear plant even if the file has a [nonlinear] table")


def add_check_arguments(p: argparse.ArgumentParser) -> None:
    add_log_input_arguments(p)
    p.add_argument("-o", "--out", help="folder for check.json and overlay.png")
    p.add_argument("--json", action="store_true",
                   help='print {"events": {event: {"frequency_hz", "damping_ratio", "p2p_mps2", '
                        '"residual_wd_rms_mps2": {"log", "model"}}}, "error_rms", ...} as JSON')


def prepare_log(args):
    """(spec, log path, map path, VehicleLog, replaying manoeuvre) from the arguments."""
    from throttlectl.plant.spec import load_plant_spec
    from throttlectl.sim.log_manoeuvre import log_manoeuvre
    from throttlectl.studies.log_check import load_log

    spec = load_plant_spec(args.plant)
    path, cmap, log = load_log(spec, args.log, args.map)
    return spec, path, cmap, log, log_manoeuvre(path, cmap)


def _fmt(value, digits=4) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value:.{digits}g}"


def check_lines(record: dict) -> list[str]:
    """The comparison table of a check record."""
    lines = [f"{'event':<8} {'quantity':<22} {'log':>10} {'model':>10} {'model/log':>10}"]
    for event, entry in record["events"].items():
        for key in ("frequency_hz", "damping_ratio", "p2p_mps2", "residual_wd_rms_mps2"):
            a, b = entry[key]["log"], entry[key]["model"]
            ratio = b / a if a and b is not None else None
            lines.append(f"{event:<8} {key:<22} {_fmt(a):>10} {_fmt(b):>10} {_fmt(ratio):>10}")
    lines.append("error r.m.s. (model - log): " + ", ".join(
        f"{k} {v:.4g}" for k, v in record["error_rms"].items()))
    return lines


def run_check(args):
    """Replay a measured log through a plant and compare: shuffle frequency and damping, p2p,
    residual vibration, overlay figure."""
    from throttlectl.io.atomic import atomic_directory
    from throttlectl.reporting.log_plots import plot_log_overlay
    from throttlectl.studies.log_check import check_log, check_record

    spec, path, cmap, log, manoeuvre = prepare_log(args)
    check = check_log(spec, manoeuvre, log, linear=args.linear)
    record = check_record(check, args.plant, path, cmap)
    if args.out:
        with atomic_directory(args.out) as tmp:
            (tmp / "check.json").write_text(json.dumps(record, indent=2, default=_plain) + "\n")
            plot_log_overlay(log, {"model": check.modelled}, tmp / "overlay.png", check.events,
                             f"{spec.name} replaying {path.name}")
    if args.json:
        return record
    lines = [f"{spec.name} ({'linear' if args.linear else 'as the file says'}) replaying "
             f"{path.name}: gear {record['gear']}, {record['engine_speed_rpm']:.1f} rpm, events "
             + ", ".join(f"{k} {v:.3f} s" for k, v in check.events.items()),
             f"shuffle: {record['estimator']}", *check_lines(record)]
    if args.out:
        lines.append(f"written: {args.out}/ (check.json, overlay.png)")
    return "\n".join(lines)


def _plain(obj):
    import numpy as np

    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return str(obj)
