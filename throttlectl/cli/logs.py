"""``throttlectl log LOG [--map MAP] [--plant PLANT] [--json]``: what a measured log holds, as
throttlectl reads it (channels, time base, gear, the events a replay would detect, notes)."""

from __future__ import annotations

import argparse

import numpy as np


def add_log_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("log", help="a CSV or MDF4 log, or the name of a bundled log "
                               "(synthetic_ex31_1)")
    p.add_argument("--map", help="channel map (TOML, format in logs/README.md); default "
                                 "<log name>.map.toml beside the log, else throttlectl's own "
                                 "column names")
    p.add_argument("--plant", help="check the gear against this plant's gear ratios and give the "
                                   "wheel speed reduced to the engine shaft")
    p.add_argument("--json", action="store_true",
                   help='print {"file", "channels": {name: {"min", "max", "initial"}}, '
                        '"sample_step_s", "duration_s", "gears", "events", "metadata"} as JSON')


def run_log(args):
    """Read a measured log (CSV or MDF4) and summarise it: channels, time base, gear, events."""
    from throttlectl.io.logs import read_log
    from throttlectl.sim.log_manoeuvre import resolve_log, trace_events

    path = resolve_log(args.log)
    cmap = args.map
    if cmap is None:
        sidecar = path.with_name(path.stem + ".map.toml")
        cmap = sidecar if sidecar.is_file() else None
    log = read_log(path, cmap, plant=args.plant)
    channels = {name: {"min": float(np.min(v)), "max": float(np.max(v)),
                       "initial": log.initial(name)} for name, v in log.channels.items()}
    gears = sorted({int(g) for g in log.gear}) if log.gear is not None else []
    summary = {"file": str(path), "channels": channels, "sample_step_s": log.sample_step_s,
               "duration_s": log.duration_s, "gears": gears, "events": trace_events(log),
               "metadata": log.metadata}
    if args.json:
        return summary
    lines = [f"{path} ({log.metadata['format']}, map {log.metadata['map'] or 'none: own names'}): "
             f"{len(log.t_s)} samples every {log.sample_step_s * 1e3:g} ms, "
             f"{log.duration_s:.3f} s, gear {', '.join(map(str, gears)) or 'not logged'}"]
    for name, c in channels.items():
        lines.append(f"  {name:<26} {c['min']:>12.5g} .. {c['max']:<12.5g} start {c['initial']:.5g}")
    for label, t in summary["events"].items():
        lines.append(f"  event {label:<20} t = {t:.3f} s")
    lines += [f"  note: {n}" for n in log.metadata["notes"]]
    return "\n".join(lines)
