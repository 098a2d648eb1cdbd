"""``throttlectl fit PLANT LOG --params NAME,...``: grey-box fit of plant-file parameters to a
measured log, with standard errors, correlations, identifiability warnings, a fitted plant file
and a before/after overlay."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from throttlectl.cli.check import _plain, add_log_input_arguments, prepare_log


def add_fit_arguments(p: argparse.ArgumentParser) -> None:
    add_log_input_arguments(p)
    p.add_argument("--params", required=True,
                   help="comma-separated parameter names as plants/README.md spells them "
                        "(clutch.stiffness_Nm_per_rad, "
                        "nonlinear.elements.clutch.friction_torque_Nm, ...); a+b ties two "
                        "names to one fitted value")
    p.add_argument("--bounds", action="append", default=[], metavar="NAME=LO:HI",
                   help="bounds of a fitted parameter, absolute (NAME=500:2000) or relative "
                        "(NAME=-50%%:+100%%); repeatable; default 0.2x..5x the initial value")
    p.add_argument("--window", type=_window, metavar="START:END",
                   help="fit only the log's samples START <= t < END [s] (the replay runs "
                        "from the start): e.g. the tip-in, where a linear plant is a fair model")
    p.add_argument("--max-evaluations", type=int, default=60,
                   help="most replays the solver may make (default %(default)s)")
    p.add_argument("-o", "--out", help="folder for the fitted plant file (<plant>_fitted.toml), "
                                       "fit.json and overlay.png")
    p.add_argument("--json", action="store_true",
                   help='print {"parameters": [{"name", "initial", "fitted", "std_error"}], '
                        '"residual_rms", "first_mode_hz": {"log", "fitted_plant"}, ...} as JSON')


def _window(text: str) -> tuple[float, float]:
    try:
        start, end = (float(v) for v in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected START:END in seconds, found {text!r}") from None
    if not 0 <= start < end:
        raise argparse.ArgumentTypeError(f"window {text!r}: need 0 <= START < END")
    return start, end


def run_fit(args):
    """Fit named plant-file parameters to a measured log (least squares on the replay)."""
    from throttlectl.io.atomic import atomic_directory
    from throttlectl.io.provenance import package_versions
    from throttlectl.plant.fitted_file import fitted_plant_text
    from throttlectl.reporting.log_plots import plot_log_overlay
    from throttlectl.studies.grey_box import fit_parameters, parse_bounds
    from throttlectl.studies.log_check import check_log

    spec, path, cmap, log, manoeuvre = prepare_log(args)
    names = ["+".join(m.strip() for m in n.split("+")) for n in args.params.split(",")
             if n.strip()]
    ranges = {r.name: r for r in (parse_bounds(spec, text) for text in args.bounds)}
    fit = fit_parameters(spec, manoeuvre, log, names, ranges, linear=args.linear,
                         max_nfev=args.max_evaluations, window_s=args.window)
    before = check_log(spec, manoeuvre, log, linear=args.linear)
    after = check_log(fit.spec, manoeuvre, log, linear=args.linear)
    record = {
        "parameters": [p.to_dict() for p in fit.parameters],
        "residual_rms": fit.residual_rms,
        "first_mode_hz": {"log": after.first_mode_hz("log"),
                          "fitted_plant": after.first_mode_hz("model"),
                          "initial_plant": before.first_mode_hz("model")},
        **{k: v for k, v in fit.to_dict().items() if k not in ("parameters", "residual_rms")},
        "check": {"initial_plant": before.comparison["events"],
                  "fitted_plant": after.comparison["events"]},
        "plant": args.plant, "plant_sha256": spec.file_hash,
        "fitted_plant_sha256": fit.spec.file_hash, "log": str(path),
        "log_sha256": log.metadata["file_sha256"], "map": str(cmap) if cmap else None,
        "versions": package_versions(),
    }
    stem = f"{spec.name}_fitted"
    if args.out:
        out = Path(args.out)
        with atomic_directory(out) as tmp:
            text = fitted_plant_text(
                fit.spec, args.plant, fit.parameters, out, stem,
                f"{spec.name} fitted to {path.name} (sha256 {log.metadata['file_sha256'][:12]}"
                f"...), {'linear' if args.linear else 'as the file says'} plant",
                "\n".join(["Fitted signals: " + ", ".join(fit.signals) + " (each / its noise "
                           "level)", *fit.warnings]))
            (tmp / f"{stem}.toml").write_text(text)
            (tmp / "fit.json").write_text(json.dumps(record, indent=2, default=_plain) + "\n")
            plot_log_overlay(log, {"initial plant": before.modelled,
                                   "fitted plant": after.modelled}, tmp / "overlay.png",
                             before.events, f"{spec.name} before and after the fit to "
                                            f"{path.name}")
        record["fitted_plant_file"] = str(out / f"{stem}.toml")
    if args.json:
        return record
    lines = [f"fit of {spec.name} ({'linear' if args.linear else 'as the file says'}) to "
             f"{path.name}: {fit.nfev} replays, {fit.elapsed_s:.1f} s; normalised residual "
             f"r.m.s. {fit.residual_rms_initial:.4g} -> {fit.residual_rms:.4g}"]
    width = max(len(p.name) for p in fit.parameters)
    for p in fit.parameters:
        lines.append(f"  {p.name:<{width}} {p.initial:>12.6g} -> {p.fitted:<12.6g} "
                     f"+- {p.std_error:.3g}{'' if p.identifiable else '  (not identifiable)'}")
    if len(names) > 1:
        lines.append("  correlation: " + "; ".join(" ".join(f"{c:+.2f}" for c in row)
                                                   for row in fit.correlation))
    fm = record["first_mode_hz"]
    if fm["log"] is not None:
        lines.append(f"  first mode after tip-in: log {fm['log']:.4f} Hz, initial plant "
                     f"{fm['initial_plant']:.4f} Hz, fitted plant {fm['fitted_plant']:.4f} Hz")
    lines += [f"  warning: {w}" for w in fit.warnings]
    if args.out:
        lines.append(f"written: {args.out}/ ({stem}.toml, fit.json, overlay.png)")
    return "\n".join(lines)
