"""A plant checked against a measured log: the log's pedal replayed through the model, compared.

:func:`replay_log` runs one case (:func:`throttlectl.studies.pipeline.run_case`): the plant at the
log's gear (the most frequent logged gear; the plant file's without a gear channel) and its
initial engine speed (the mean of the first 50 ms), no strategy, the manoeuvre
:func:`~throttlectl.sim.log_manoeuvre.log_manoeuvre` replaying the logged pedal. The model's
signals are then interpolated onto the log's time base (:func:`on_log_base`).

:func:`check_log` compares, for each pedal event of the log, measured against modelled:

* first-mode frequency and damping ratio: a damped-sinusoid least-squares fit of the vehicle
  acceleration (:mod:`throttlectl.evaluation.oscillation`) over the same window for both, the
  window found on the log (first extremum after the event, 1.2 s or to the next event);
* the p2p of the first oscillation and the residual-vibration scores
  (:func:`throttlectl.evaluation.scores.score`): the log's by scoring the model's record with its
  vehicle acceleration replaced by the logged one (interpolated onto the model's 1 ms grid), so
  both see the same demand, reference response and seat model;
* the r.m.s. of logged minus modelled acceleration and speeds over the whole log.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from throttlectl.errors import LogFileError

__all__ = ["COMPARED", "LogCheck", "check_log", "load_log", "on_log_base", "replay_log",
           "shuffle_estimates"]

COMPARED = ("engine_speed_rpm", "wheel_speed_rpm", "vehicle_accel_mps2")
"""Signals compared (and fitted) where the log has them."""
EVENTS = {"tip_in": ("tip-in", 1.0), "tip_out": ("tip-out", -1.0)}


def load_log(plant, log, channel_map=None):
    """Read ``log`` (path or bundled name; its ``.map.toml`` beside it unless ``channel_map``)
    checked against ``plant``'s gears. Returns ``(path, map_path_or_None, VehicleLog)``."""
    from throttlectl.io.logs import read_log
    from throttlectl.sim.log_manoeuvre import resolve_log

    path = resolve_log(str(log))
    if channel_map is None:
        sidecar = path.with_name(path.stem + ".map.toml")
        channel_map = sidecar if sidecar.is_file() else None
    return path, channel_map, read_log(path, channel_map, plant=plant)


def log_operating_point(spec, log) -> tuple[int, float]:
    """The gear (most frequent non-neutral logged gear, else the file's) and the initial engine
    speed [rpm] a replay starts from."""
    gear = spec.gear
    if log.gear is not None:
        engaged = np.asarray(log.gear)[np.asarray(log.gear) > 0]
        if engaged.size:
            values, counts = np.unique(engaged, return_counts=True)
            gear = int(values[np.argmax(counts)])
    if "engine_speed_rpm" not in log.channels:
        raise LogFileError(log.source, "engine_speed", "a replay needs the logged engine speed "
                           "(its initial value sets the operating point)")
    return gear, float(log.initial("engine_speed_rpm"))


def replay_log(spec, manoeuvre, log, linear: bool = False, score: bool = True):
    """The model's replay of the log (module docstring) -> CaseResult."""
    from throttlectl.sim.loop import SimulationSettings
    from throttlectl.studies.case import Case
    from throttlectl.studies.pipeline import run_case

    gear, rpm = log_operating_point(spec, log)
    return run_case(Case(spec, gear, rpm, "none", manoeuvre, SimulationSettings(score=score),
                         linear=linear, label="none"))


def on_log_base(result, log, names=COMPARED) -> dict[str, np.ndarray]:
    """The model's ``names`` interpolated linearly onto the log's time base."""
    return {n: np.interp(log.t_s, result.t_s, result.signals[n]) for n in names
            if n in result.signals}


def shuffle_estimates(t_s, accel_mps2, events: dict, windows: dict | None = None) -> dict:
    """Damped-sinusoid fit per event -> ``{event: DampedSinusoid}``; ``windows`` (from a
    previous call's results) fixes the windows, else they are found on this signal."""
    from throttlectl.evaluation.oscillation import fit_damped_sinusoid, shuffle_window

    out = {}
    ordered = sorted((t, k) for k, t in events.items() if k in EVENTS)
    for i, (t_event, key) in enumerate(ordered):
        stop = ordered[i + 1][0] if i + 1 < len(ordered) else None
        window = (windows or {}).get(key) or shuffle_window(t_s, accel_mps2, t_event,
                                                            EVENTS[key][1], stop)
        try:
            out[key] = fit_damped_sinusoid(t_s, accel_mps2, tuple(window))
        except ValueError:
            continue
    return out


def _logged_scores(case_result, log):
    """The scores of the model's record with the logged vehicle acceleration in it."""
    from throttlectl.evaluation.scores import score

    result = case_result.result
    signals = dict(result.signals)
    signals["vehicle_accel_mps2"] = np.interp(result.t_s, log.t_s,
                                              log.channels["vehicle_accel_mps2"])
    return score(dataclasses.replace(result, signals=signals))


@dataclass(eq=False)
class LogCheck:
    """Measured against modelled (module docstring).

    Attributes
    ----------
    log : VehicleLog
    case : CaseResult
        The model's replay.
    modelled : dict of str -> ndarray
        The model's :data:`COMPARED` signals on the log's time base.
    events : dict
        The log's pedal events [s].
    comparison : dict
        Per event ``{"frequency_hz", "damping_ratio", "p2p_mps2", "residual_wd_rms_mps2"}`` each
        ``{"log", "model"}``, the fit windows, and ``error_rms`` per signal.
    """

    log: object
    case: object
    modelled: dict
    events: dict
    comparison: dict = field(default_factory=dict)

    def first_mode_hz(self, source: str = "log", event: str = "tip_in") -> float | None:
        entry = self.comparison["events"].get(event)
        return entry["frequency_hz"][source] if entry else None


def check_log(spec, manoeuvre, log, linear: bool = False) -> LogCheck:
    """Replay ``log`` through ``spec`` and compare (module docstring)."""
    from throttlectl.evaluation.residual import RESIDUAL_KEYS
    from throttlectl.evaluation.scores import P2P_BY_EVENT
    from throttlectl.sim.log_manoeuvre import trace_events

    if "vehicle_accel_mps2" not in log.channels:
        raise LogFileError(log.source, "vehicle_accel", "a check needs the logged longitudinal "
                           "acceleration (the shuffle is measured on it)")
    case = replay_log(spec, manoeuvre, log, linear=linear, score=True)
    modelled = on_log_base(case.result, log)
    events = trace_events(log)
    measured = shuffle_estimates(log.t_s, log.channels["vehicle_accel_mps2"], events)
    model = shuffle_estimates(log.t_s, modelled["vehicle_accel_mps2"], events,
                              {k: v.window_s for k, v in measured.items()})
    logged_scores = _logged_scores(case, log)
    per_event = {}
    for key, (label, _sign) in EVENTS.items():
        if key not in measured or key not in model:
            continue
        p2p_key = P2P_BY_EVENT[label][0]
        res_key = RESIDUAL_KEYS[label]["wd_rms"]
        per_event[key] = {
            "window_s": list(measured[key].window_s),
            "frequency_hz": {"log": measured[key].frequency_hz, "model": model[key].frequency_hz},
            "damping_ratio": {"log": measured[key].damping_ratio,
                              "model": model[key].damping_ratio},
            "p2p_mps2": {"log": _num(logged_scores.get(p2p_key)),
                         "model": _num(case.scores.get(p2p_key))},
            "residual_wd_rms_mps2": {"log": _num(logged_scores.get(res_key)),
                                     "model": _num(case.scores.get(res_key))},
        }
    errors = {n: float(np.sqrt(np.mean((log.channels[n] - modelled[n]) ** 2)))
              for n in COMPARED if n in log.channels and n in modelled}
    comparison = {"events": per_event, "error_rms": errors,
                  "estimator": "damped-sinusoid least squares on vehicle_accel_mps2 "
                               "(throttlectl.evaluation.oscillation)"}
    return LogCheck(log, case, modelled, events, comparison)


def _num(value):
    return float(value) if value is not None and math.isfinite(float(value)) else None


def check_record(check: LogCheck, plant_label: str, log_path: Path, map_path) -> dict:
    """What ``throttlectl check --json`` prints and ``check.json`` holds."""
    from throttlectl.io.provenance import package_versions

    meta = check.case.result.metadata
    return {"plant": plant_label, "plant_sha256": meta.get("plant_file_sha256"),
            "log": str(log_path), "log_sha256": check.log.metadata["file_sha256"],
            "map": str(map_path) if map_path else None,
            "gear": meta.get("gear"), "engine_speed_rpm": meta.get("engine_speed_rpm"),
            "linear": bool(check.case.case.linear), "log_events": check.events,
            **check.comparison, "versions": package_versions()}
