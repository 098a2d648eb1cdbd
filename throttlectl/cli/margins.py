"""``throttlectl margins``: gain, phase, delay and disk margins of strategies on a plant."""

from __future__ import annotations

import argparse
import json

from throttlectl.cli.commands import DEFAULT_PLANT


def add_margins_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("plant", nargs="?", default=DEFAULT_PLANT,
                   help=f"plant file or bundled plant name (default: {DEFAULT_PLANT})")
    p.add_argument("--controllers", required=True,
                   help="comma-separated controller files or bundled names, e.g. "
                        "active_damping,lqg,mpc,notch_auto")
    p.add_argument("--gear", type=int, help="gear engaged (default: the file's operating point)")
    p.add_argument("--rpm", type=float, help="engine speed [rpm] (default: the file's)")
    p.add_argument("--json", action="store_true", help='print {"plant": ..., "results": [...]}')
    p.add_argument("-o", "--out", help="folder for margins.json and the acceleration Bode plot "
                                       "(bode_acceleration.png)")


def run_margins(args):
    """Loop margins at the engine-torque input of each strategy on the linearised plant with its torque path."""
    from throttlectl.studies.loop_analysis import loop_analysis

    names = [c.strip() for c in args.controllers.split(",") if c.strip()]
    record, point, strategies = loop_analysis(args.plant, names, args.gear, args.rpm)
    if args.out:
        _save(args.out, record, point, strategies)
    if args.json:
        return record
    return format_margins(record) + (f"\nwritten: {args.out}/ (margins.json, "
                                     "bode_acceleration.png)" if args.out else "")


def format_margins(record: dict) -> str:
    """One table row per strategy."""
    def num(v, fmt):
        return "inf" if v is None else format(v, fmt)

    rpm = record["engine_speed_rpm"]
    lines = [f"Loop margins at the engine-torque input: {record['plant']}, gear {record['gear']}, "
             f"{rpm:.0f} rpm" if rpm is not None else f"Loop margins: {record['plant']}",
             f"{'controller':<18} {'loop':<4} {'GM [dB]':>8} {'PM [deg]':>9} {'DM [ms]':>8} "
             f"{'disk a':>7} {'dGM [dB]':>8} {'dPM [deg]':>9} {'Ms':>6} {'stable':>6}"]
    for r in record["results"]:
        if not r["feedback"]:
            lines.append(f"{r['controller']:<18} {'none':<4} no feedback loop (feedforward): "
                         "margins infinite")
            continue
        d = r["disk_margin"]
        dm = None if r["delay_margin_s"] is None else 1e3 * r["delay_margin_s"]
        lines.append(f"{r['controller']:<18} {'yes':<4} {num(r['gain_margin_db'], '8.2f'):>8} "
                     f"{num(r['phase_margin_deg'], '9.1f'):>9} {num(dm, '8.1f'):>8} "
                     f"{num(d['alpha'], '7.3f'):>7} {num(d['gain_margin_db'], '8.2f'):>8} "
                     f"{num(d['phase_margin_deg'], '9.1f'):>9} "
                     f"{num(r['peak_sensitivity'], '6.2f'):>6} "
                     f"{'yes' if r['closed_loop_stable'] else 'NO':>6}")
    return "\n".join(lines)


def _save(out, record, point, strategies) -> None:
    from throttlectl.evaluation.responses import acceleration_responses, frequencies_hz
    from throttlectl.io.atomic import atomic_directory
    from throttlectl.reporting.response_plots import save_acceleration_bode
    from throttlectl.strategies.filters import pass_through

    filters = [(n, s) for n, s in strategies if callable(getattr(s, "frequency_response", None))]
    ts = filters[0][1].sample_time_s if filters else 0.01
    responses = acceleration_responses(point.design, filters or [("none", pass_through(ts))],
                                       frequencies_hz(ts))
    with atomic_directory(out) as tmp:
        (tmp / "margins.json").write_text(json.dumps(record, indent=2, allow_nan=False))
        save_acceleration_bode(responses, tmp / "bode_acceleration.png",
                               f"{record['plant']}: engine torque and pedal demand -> "
                               "acceleration (seat: back)")
