"""``throttlectl robustness``: designs made on the nominal plant, scored on varied plants."""

from __future__ import annotations

import argparse

from throttlectl.cli.commands import DEFAULT_PLANT


def add_robustness_arguments(p: argparse.ArgumentParser) -> None:
    from throttlectl.studies.families import DEFAULT_COMFORT
    from throttlectl.studies.robustness import DEFAULT_MANOEUVRE, DEFAULT_VARY

    p.add_argument("plant", nargs="?", default=DEFAULT_PLANT,
                   help=f"nominal plant file or bundled name (default: {DEFAULT_PLANT})")
    p.add_argument("--controllers", required=True,
                   help="comma-separated controller files or bundled names, e.g. none,notch_auto")
    p.add_argument("--vary", action="append", metavar="NAME=LO:HI",
                   help="a plant-file parameter and its range, absolute (vehicle.mass_kg=950:1400) "
                        "or relative to the file's value (clutch.stiffness_Nm_per_rad=-30%%:+30%%); "
                        "repeat for more. Default: " + " ".join(DEFAULT_VARY).replace("%", "%%"))
    p.add_argument("--samples", type=int, default=64,
                   help="Latin-hypercube samples (default 64), or the grid's budget with --grid")
    p.add_argument("--grid", action="store_true", help="a full grid instead of a Latin hypercube")
    p.add_argument("--seed", type=int, default=0, help="seed of the Latin hypercube (default 0)")
    p.add_argument("--manoeuvre", default=DEFAULT_MANOEUVRE,
                   help=f"manoeuvre of every run (default: {DEFAULT_MANOEUVRE})")
    p.add_argument("--comfort", default=None,
                   help=f"score the sensitivity ranking is made for (default: {DEFAULT_COMFORT})")
    p.add_argument("--linear", action="store_true",
                   help="simulate the linear plant even if the file has [nonlinear]")
    p.add_argument("--executor", default="local", help="serial, local (default) or dask[:ADDRESS]")
    p.add_argument("--workers", type=int, default=None,
                   help="local worker processes (default: the number of cores)")
    p.add_argument("-o", "--out", help="folder for robustness.json, robustness.csv (every run) "
                                       "and robustness.png")
    p.add_argument("--json", action="store_true",
                   help='print {"results": [{"controller", "scores", "unhealthy_fraction", '
                        '"sensitivity"}], ...} as JSON')


def run_robustness(args):
    """Score strategies designed on the nominal plant over varied plants (median, p95, worst)."""
    from throttlectl.cli.commands import progress_bar
    from throttlectl.errors import SimulationError
    from throttlectl.evaluation.scores import SCORE_KEYS
    from throttlectl.studies.robustness import robustness

    controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
    if args.comfort is not None and args.comfort not in SCORE_KEYS:
        raise SimulationError(f"unknown score {args.comfort!r} for --comfort")
    if args.samples < 1:
        raise SimulationError(f"--samples must be >= 1, found {args.samples}")
    with progress_bar(None if args.grid else args.samples, "robustness") as bar:
        study = robustness(args.plant, controllers, args.vary, samples=args.samples,
                           design="grid" if args.grid else "lhs", seed=args.seed,
                           manoeuvre=args.manoeuvre, comfort=args.comfort,
                           executor=args.executor, workers=args.workers, linear=args.linear,
                           progress=bar.update)
    if args.out:
        study.save(args.out)
    if args.json:
        return study.to_json()
    return format_study(study) + (f"\nwritten: {args.out}" if args.out else "")


def format_study(study) -> str:
    """The study as text: what was varied (and skipped), then per strategy the comfort score's
    median / p95 / worst, the unhealthy share and the parameter that moves the score most."""
    meta = study.metadata
    comfort = meta["comfort"]
    lines = [f"Robustness of {', '.join(meta['controllers'])} on {meta['plant']} "
             f"({meta['samples']} samples, {meta['design']}"
             + (f", seed {meta['seed']}" if meta["seed"] is not None else "") + ")"]
    for p in meta["parameters"]:
        lines.append(f"  varied {p['parameter']}: {p['low']:g} to {p['high']:g}"
                     + (f" (nominal {p['nominal']:g})" if p["nominal"] is not None else ""))
    for s in meta["skipped_parameters"]:
        lines.append(f"  skipped {s['parameter']}: {s['reason']}")
    lines.append(f"{'controller':<16} {comfort + ' median':>28} {'p95':>9} {'worst':>9} "
                 f"{'unhealthy':>9}  most sensitive to (Spearman rho)")
    for r in study.results:
        st = r["scores"].get(comfort, {})
        top = next((s for s in r["sensitivity"] if s["spearman_rho"] is not None), None)
        lines.append(f"{r['controller']:<16} {_num(st.get('median')):>28} "
                     f"{_num(st.get('p95')):>9} {_num(st.get('worst')):>9} "
                     f"{r['unhealthy_fraction']:>9.0%}  "
                     + (f"{top['parameter']} ({top['spearman_rho']:+.2f})" if top else "-"))
    return "\n".join(lines)


def _num(value) -> str:
    return "n/a" if value is None else f"{value:.4g}"
