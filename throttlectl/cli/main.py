"""Command-line interface: ``throttlectl modes | simulate | design | compare ...``.

Every deliberate error (bad file, bad option) prints one line on stderr and exits with code 2;
no traceback reaches the user for bad input.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence

from throttlectl.errors import ThrottlectlError

EXIT_USAGE = 2
_SIGNALLED: str | None = None  # "interrupted" (SIGINT) or "terminated" (SIGTERM), once received


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors, exit code 2."""

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def _commands() -> dict[str, tuple[Callable, Callable]]:
    from throttlectl.cli import check as chk
    from throttlectl.cli import commands as c
    from throttlectl.cli import fit as fit
    from throttlectl.cli import listing
    from throttlectl.cli import logs
    from throttlectl.cli import margins as m
    from throttlectl.cli import robustness as r
    from throttlectl.cli import tuning as t

    return {
        "modes": (c.add_modes_arguments, c.run_modes),
        "simulate": (c.add_simulate_arguments, c.run_simulate),
        "compare": (c.add_compare_arguments, c.run_compare),
        "design": (c.add_design_arguments, c.run_design),
        "sweep": (c.add_sweep_arguments, c.run_sweep),
        "report": (c.add_report_arguments, c.run_report),
        "tune": (t.add_tune_arguments, t.run_tune),
        "pareto": (t.add_pareto_arguments, t.run_pareto),
        "schedule": (t.add_schedule_arguments, t.run_schedule),
        "robustness": (r.add_robustness_arguments, r.run_robustness),
        "list": (listing.add_list_arguments, listing.run_list),
        "log": (logs.add_log_arguments, logs.run_log),
        "check": (chk.add_check_arguments, chk.run_check),
        "fit": (fit.add_fit_arguments, fit.run_fit),
        "margins": (m.add_margins_arguments, m.run_margins),
    }


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="throttlectl",
                     description="By-wire throttle filters and anti-jerk control on driveline "
                                 "models (Genta & Morello, Ch. 31).")
    from throttlectl import __version__

    parser.add_argument("--version", action="version", version=f"throttlectl {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name, (add_arguments, run) in _commands().items():
        p = sub.add_parser(name, help=(run.__doc__ or "").strip().splitlines()[0])
        add_arguments(p)
        if any("--out" in a.option_strings for a in p._actions):
            p.add_argument("--force", action="store_true",
                           help="replace an existing output folder that throttlectl did not write")
        p.set_defaults(run=run)
    return parser


def _interrupt_on_signals() -> None:
    """SIGINT and SIGTERM both unwind as a KeyboardInterrupt (every atomic output cleans up),
    and are remembered: a library that turns the interrupt into another exception while it
    unwinds (Dask's LocalCluster interrupted while starting raises an AssertionError) still ends
    in one line and the signal's exit code."""
    import signal

    def handler(signum, frame):
        global _SIGNALLED
        _SIGNALLED = "terminated" if signum == signal.SIGTERM else "interrupted"
        raise KeyboardInterrupt

    try:
        signal.signal(signal.SIGTERM, handler)
        if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
            signal.signal(signal.SIGINT, handler)
    except ValueError:  # not the main thread (embedded use): leave the host's handlers alone
        pass


def _signal_exit() -> int:
    word = _SIGNALLED or "interrupted"
    print(f"throttlectl: {word}", file=sys.stderr)
    return 143 if word == "terminated" else 130


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``throttlectl`` console script."""
    _interrupt_on_signals()
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)  # the provenance of a report
    from throttlectl.io.atomic import check_output_target, replace_existing_outputs

    try:
        with replace_existing_outputs(getattr(args, "force", False)):
            if getattr(args, "out", None) is not None:
                _note_input_arguments(args)
                check_output_target(args.out)  # refuse before the work, not after it
            output = args.run(args)
    except KeyboardInterrupt:
        return _signal_exit()
    except ThrottlectlError as exc:
        if _SIGNALLED:
            return _signal_exit()
        print(f"throttlectl: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except Exception:
        if _SIGNALLED:  # raised while unwinding the interrupt
            return _signal_exit()
        raise
    if output is not None:
        if isinstance(output, (dict, list)):
            output = json.dumps(output, indent=2, allow_nan=False, default=_json_default)
        try:
            print(output)
        except BrokenPipeError:  # e.g. piped into `head`
            sys.stderr.close()
    return 0


def _note_input_arguments(args) -> None:
    """Record the files named on the command line as inputs, before any output is checked."""
    from pathlib import Path

    from throttlectl.io.atomic import note_input

    for attr in ("plant", "controller", "controllers", "log", "map", "torque_path"):
        value = getattr(args, attr, None)
        for item in str(value).split(",") if isinstance(value, str) else []:
            if Path(item.strip()).is_file():
                note_input(item.strip())


def _json_default(obj):
    import numpy as np

    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


if __name__ == "__main__":
    sys.exit(main())
