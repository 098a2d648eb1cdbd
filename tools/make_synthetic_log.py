"""Synthetic vehicle logs from the nonlinear truth plant, as CSV and MDF4 (test data, issue 13).

The truth plant (``genta_ex31_1_nonlinear``) with perturbed parameters runs a manoeuvre without a
strategy; its signals are then "measured" as a logger on the car would: sampled at ``--rate-hz``,
delayed per channel, with seeded Gaussian noise and quantised, under vendor-like channel names and
units (EngSpd [rpm], WhlSpd_FL/WhlSpd_FR [rad/s] at the wheel, AccelX [g], APP [%], Gear [-]).
The same samples are written as ``NAME.csv`` (``#`` header lines) and ``NAME.mf4`` (asammdf; the
header comment), with the channel map ``NAME.map.toml`` that reads both; each file's header says
that it is synthetic and what made it.

The bundled example, ``logs/synthetic_ex31_1.*``, is this script's default output::

    PYTHONPATH=. python tools/make_synthetic_log.py --out logs

Perturbation (:data:`PERTURBATION`, names as :mod:`throttlectl.plant.variation` spells them,
applied with its ``with_parameters``): the clutch stiffness +25 % -- the book's k_f, which is the
linear element's ``clutch.stiffness_Nm_per_rad`` and the nonlinear clutch damper's main drive stage
(``drive_stiffness_Nm_per_rad[1]``, the stage cruise and tip-in sit in), both scaled so that the
file's linear plant stays the local model of its nonlinear one -- and the clutch's damping
doubled. The bundled clutch has no viscous damping (``damping_Nms_per_rad`` is 0, and doubling 0
changes nothing); its dissipation is the damper's dry friction (``friction_torque_Nm``, the
hysteresis loop of Fig. 31.12b), which is doubled. (The pre-sliding damping sigma_1 is left alone:
it acts only while the damper sticks, and doubling it changes the logged acceleration by 4e-5 m/s^2
r.m.s., far below the accelerometer's noise -- no log could tell.) ``throttlectl fit`` recovers
these two (``tests/test_fit.py``).
"""

from __future__ import annotations

import argparse
import datetime
import math
import sys
from pathlib import Path

import numpy as np

PLANT = "genta_ex31_1_nonlinear"
PERTURBATION = {
    "clutch.stiffness_Nm_per_rad": 1.25,
    "nonlinear.elements.clutch.drive_stiffness_Nm_per_rad[1]": 1.25,
    "nonlinear.elements.clutch.friction_torque_Nm": 2.0,
}
"""Parameter name -> factor applied to the bundled value."""

# channel: (quantity, unit, noise std in that unit, quantisation step, delay [s])
CHANNELS = {
    "EngSpd": ("engine_speed", "rpm", 1.5, 0.125, 0.0),
    "WhlSpd_FL": ("wheel_speed", "rad/s", 0.02, 0.01, 0.010),
    "WhlSpd_FR": ("wheel_speed", "rad/s", 0.02, 0.01, 0.010),
    "AccelX": ("vehicle_accel", "g", 0.003, 0.0005, 0.020),
    "APP": ("pedal", "%", 0.1, 0.4, 0.0),
    "Gear": ("gear", "-", 0.0, 1.0, 0.0),
}
G = 9.80665


def perturbed_plant(factors: dict[str, float]):
    """The bundled truth plant with each named parameter scaled by its factor
    (:func:`throttlectl.plant.variation.with_parameters`), and the base file chain's hash."""
    from throttlectl.plant.spec import load_plant_spec
    from throttlectl.plant.variation import parameter_value, with_parameters

    base = load_plant_spec(PLANT)
    spec = with_parameters(base, {name: parameter_value(base, name) * factor
                                  for name, factor in factors.items()})
    return spec, base.file_hash


def simulate_truth(spec, manoeuvre: str, duration_s: float):
    """The truth plant's run of ``manoeuvre`` without a strategy (ideal sensors: the logger's
    noise is added afterwards)."""
    from throttlectl.sim.loop import SimulationSettings
    from throttlectl.sim.manoeuvres import get_manoeuvre
    from throttlectl.studies.case import Case
    from throttlectl.studies.pipeline import run_case

    return run_case(Case(spec, None, None, "none", get_manoeuvre(manoeuvre, duration_s=duration_s),
                         SimulationSettings(score=False))).result


def measure(result, spec, rate_hz: float, seed: int) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The logger's channels: each truth signal at ``t - delay``, noise, quantisation."""
    rng = np.random.default_rng(seed)
    t_out, s = result.t_s, result.signals
    tau_wheel = spec.gearbox_ratios[spec.gear - 1] * spec.final_drive_ratio
    held = np.append(s["pedal"][1:], s["pedal"][-1])  # pedal from each sample on
    truth = {
        "engine_speed": s["engine_speed_rpm"],
        "wheel_speed": s["wheel_speed_rpm"] * tau_wheel * math.pi / 30,  # at the wheel [rad/s]
        "vehicle_accel": s["vehicle_accel_mps2"] / G,
        "pedal": held * 100.0,
        "gear": np.full(len(t_out), float(spec.gear)),
    }
    n = int(math.floor(t_out[-1] * rate_hz + 1e-9)) + 1
    t = np.arange(n) / rate_hz
    out = {}
    for name, (quantity, _unit, noise, step, delay) in CHANNELS.items():
        if quantity == "pedal":  # a held signal: sampled, not interpolated
            idx = np.searchsorted(t_out, t - delay + 1e-9, side="right") - 1
            v = truth[quantity][np.clip(idx, 0, len(t_out) - 1)]
        else:
            v = np.interp(t - delay, t_out, truth[quantity])  # before 0: the steady start
        v = v + noise * rng.standard_normal(n)
        out[name] = np.round(v / step) * step
    out["APP"] = np.clip(out["APP"], 0.0, 100.0)
    return t, out


def header_lines(spec_hash: str, manoeuvre: str, seed: int, rate_hz: float) -> list[str]:
    perturbed = ", ".join(f"{k} x{v:g}" for k, v in PERTURBATION.items())
    channels = "; ".join(f"{n} [{u}] noise {s:g}, step {q:g}, delay {d * 1e3:g} ms"
                         for n, (_q, u, s, q, d) in CHANNELS.items())
    return [
        "SYNTHETIC LOG - not a measurement. Made by tools/make_synthetic_log.py (throttlectl).",
        f"plant: {PLANT} (file chain sha256 {spec_hash}) with {perturbed}",
        f"manoeuvre: {manoeuvre}, no strategy; logger {rate_hz:g} Hz, noise seed {seed}",
        f"channels: {channels}",
        "read with the channel map of the same name (.map.toml)",
    ]


MAP_TEXT = '''# Channel map of the synthetic logs made by tools/make_synthetic_log.py (format: logs/README.md).
# The same map reads the CSV and the MDF4 form.
[log]
time = "time"               # the CSV's time column (MDF4 channels carry their own)
time_unit = "s"
sample_step_s = {step!r}       # common time base: the logger's rate
max_gap_samples = 5         # NaN runs up to 5 samples are interpolated, longer ones an error
gear_ratio_tolerance = 0.05

[channels.engine_speed]
name = "EngSpd"
unit = "rpm"

[channels.wheel_speed]
name = ["WhlSpd_FL", "WhlSpd_FR"]   # the driven wheels, averaged
unit = "rad/s"
delay_s = 0.010                     # ABS wheel-speed message latency

[channels.vehicle_accel]
name = "AccelX"
unit = "g"
delay_s = 0.020                     # accelerometer filter and bus latency

[channels.pedal]
name = "APP"
unit = "%"

[channels.gear]
name = "Gear"
unit = "-"
'''


def write_csv(path: Path, header: list[str], t: np.ndarray, channels: dict) -> None:
    from throttlectl.io.atomic import atomic_write_text

    lines = [f"# {h}" for h in header] + [",".join(["time", *channels])]
    for i in range(len(t)):
        lines.append(",".join(repr(float(v)) for v in (t[i], *(c[i] for c in channels.values()))))
    atomic_write_text(path, "\n".join(lines) + "\n")


def write_mdf(path: Path, header: list[str], t: np.ndarray, channels: dict) -> None:
    from asammdf import MDF, Signal

    mdf = MDF(version="4.10")
    mdf.header.comment = "\n".join(header)
    mdf.header.start_time = datetime.datetime(2026, 1, 1, tzinfo=datetime.timezone.utc)
    units = {n: u for n, (_q, u, *_rest) in CHANNELS.items()}
    mdf.append([Signal(samples=v.astype(np.float64), timestamps=t, name=n, unit=units[n])
                for n, v in channels.items()], comment="synthetic log")
    mdf.save(str(path), overwrite=True)
    mdf.close()


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", default="logs", help="folder to write into (default: logs)")
    p.add_argument("--name", default="synthetic_ex31_1", help="file stem (default: %(default)s)")
    p.add_argument("--manoeuvre", default="ex31_1")
    p.add_argument("--duration", type=float, default=5.0, help="record length [s]")
    p.add_argument("--rate-hz", type=float, default=200.0, help="logger rate [Hz]")
    p.add_argument("--seed", type=int, default=13)
    args = p.parse_args(argv)
    spec, chain = perturbed_plant(PERTURBATION)
    result = simulate_truth(spec, args.manoeuvre, args.duration)
    t, channels = measure(result, spec, args.rate_hz, args.seed)
    header = header_lines(chain, args.manoeuvre, args.seed, args.rate_hz)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / f"{args.name}.csv", header, t, channels)
    write_mdf(out / f"{args.name}.mf4", header, t, channels)
    (out / f"{args.name}.map.toml").write_text(MAP_TEXT.replace("{step!r}",
                                                                repr(1.0 / args.rate_hz)))
    print(f"written: {out}/{args.name}.csv, .mf4, .map.toml ({len(t)} samples)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
