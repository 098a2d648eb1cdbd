"""A measured pedal (or torque request) as a manoeuvre: ``--manoeuvre log:FILE``.

``log:FILE`` reads ``FILE`` (CSV or MDF4, :func:`throttlectl.io.logs.read_log`) through the
channel map ``FILE``'s stem + ``.map.toml`` beside it if there is one (``log:FILE,map=MAP`` names
another; none: throttlectl's own column names). ``FILE`` may also be the name of a bundled log
(``log:synthetic_ex31_1``, in ``logs/``). The manoeuvre replays the logged ``pedal`` or, if the log
has none, its ``torque_demand_Nm`` as the driver's demand, sampled at the ECU samples (linear
interpolation on the log's time base; the last value held beyond its end); it lasts as long as the
log. The run starts from the plant's steady state at the case's operating point, as every
manoeuvre does (the log's own start speed is ``parameters["initial_engine_speed_rpm"]``).

Events, so that scores and health work as for the built-in manoeuvres. On the trace ``v`` with a
full scale ``F`` (the pedal's travel, 1; a torque request's range max - min):

* ``tip_in``: the first sample ``k`` where ``v`` has risen :data:`EVENT_STEP` ``* F`` above its
  running minimum ``m_k``; the event is the first sample of that rise, the one after the last
  sample before ``k`` still within :data:`LEVEL_BAND` ``* F`` of ``m_k``;
* ``tip_out``: the same for a fall below the running maximum.

A step at ``t`` gives the event at ``t``; a ramp from ``t`` gives it one sample after ``t`` (the
first sample off the start level).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from throttlectl.errors import LogFileError

PREFIX = "log:"
EVENT_STEP = 0.1
"""A move of at least this fraction of full scale is a tip-in or tip-out."""
LEVEL_BAND = 0.02
"""Within this fraction of full scale the trace is still at its level before the move."""
LOG_SUFFIXES = (".csv", ".mf4")


@dataclass(frozen=True, eq=False)
class PedalTrace:
    """A logged demand to replay.

    Attributes
    ----------
    t_s : ndarray
        Uniform time base [s], from 0.
    values : ndarray
        ``pedal`` [0..1] or ``torque_demand_Nm`` [N m] on ``t_s``.
    kind : {"pedal", "torque_demand_Nm"}
    events : dict of str -> float
        ``tip_in`` / ``tip_out`` times detected from the trace [s].
    """

    t_s: np.ndarray
    values: np.ndarray
    kind: str
    events: dict

    def at(self, t: float) -> float:
        """The trace at ``t`` [s]: its sample if ``t`` is on the base (to 1e-6 of a step), else
        linear interpolation; the first/last value outside the log."""
        step = self.t_s[1] - self.t_s[0]
        u = t / step
        i = int(round(u))
        if abs(u - i) < 1e-6:
            return float(self.values[min(max(i, 0), len(self.values) - 1)])
        return float(np.interp(t, self.t_s, self.values))


def detect_events(t_s: np.ndarray, values: np.ndarray, full_scale: float) -> dict[str, float]:
    """``tip_in`` and ``tip_out`` times of a trace (rule in the module docstring) [s]."""
    events = {}
    if not full_scale > 0:
        return events
    step, band = EVENT_STEP * full_scale, LEVEL_BAND * full_scale
    for label, sign in (("tip_in", 1.0), ("tip_out", -1.0)):
        v = sign * np.asarray(values, dtype=float)
        low = np.minimum.accumulate(v)
        hit = np.flatnonzero(v >= low + step)
        if hit.size:
            k = hit[0]
            level = np.flatnonzero(v[:k] <= low[k] + band)
            events[label] = float(t_s[level[-1] + 1 if level.size else 0])
    return dict(sorted(events.items(), key=lambda item: item[1]))


def is_log_reference(name) -> bool:
    """Whether a manoeuvre name is ``log:...``."""
    return isinstance(name, str) and name.startswith(PREFIX)


def replayed_channel(log) -> tuple[str, float]:
    """The channel of a :class:`~throttlectl.io.logs.VehicleLog` a replay drives (``pedal``, else
    ``torque_demand_Nm``) and its full scale for the event rule."""
    if "pedal" in log.channels:
        return "pedal", 1.0
    if "torque_demand_Nm" in log.channels:
        return "torque_demand_Nm", float(np.ptp(log.channels["torque_demand_Nm"]))
    raise LogFileError(log.source, "channels.pedal" if log.metadata["map"] else "pedal",
                       "the log has neither a pedal nor a torque_demand channel to replay")


def trace_events(log) -> dict[str, float]:
    """The events a replay of ``log`` detects (none if it has nothing to replay)."""
    if "pedal" not in log.channels and "torque_demand_Nm" not in log.channels:
        return {}
    kind, scale = replayed_channel(log)
    return detect_events(log.t_s, log.channels[kind], scale)


def log_manoeuvre(path: str | Path, channel_map: str | Path | None = None):
    """The manoeuvre replaying a log's pedal (or torque request); see the module docstring."""
    from throttlectl.io.logs import read_log
    from throttlectl.sim.phases import Manoeuvre, Phase

    log = read_log(path, channel_map)
    kind, scale = replayed_channel(log)
    values = log.channels[kind]
    events = detect_events(log.t_s, values, scale)
    trace = PedalTrace(log.t_s, values, kind, events)
    # Phases carry the events' labels and times only; the trace drives the pedal.
    times = [0.0, *events.values()]
    labels = ["", *events]
    phases = tuple(Phase("log", duration_s=(times[i + 1] - times[i]) if i + 1 < len(times)
                         else None, label=labels[i]) for i in range(len(times)))
    name = Path(path).name
    parameters = {"file": str(path), "file_sha256": log.metadata["file_sha256"],
                  "map": log.metadata["map"], "replayed": kind,
                  "sample_step_s": log.sample_step_s}
    if "engine_speed_rpm" in log.channels:
        parameters["initial_engine_speed_rpm"] = log.initial("engine_speed_rpm")
    events_text = ", ".join(f"{k} at {v:.3f} s" for k, v in events.items()) or "no events"
    return Manoeuvre(f"{PREFIX}{name}", phases, log.duration_s,
                     description=f"replay of the {kind} logged in {name} ({events_text})",
                     parameters=parameters, replay=trace)


def manoeuvre_from_reference(reference: str):
    """``log:FILE`` or ``log:FILE,map=MAP`` -> the replaying manoeuvre (memoised on the files'
    size and modification time)."""
    body = reference[len(PREFIX):]
    map_ref = None
    if ",map=" in body:
        body, map_ref = body.split(",map=", 1)
    path = resolve_log(body)
    if map_ref is None:
        sidecar = path.with_name(path.stem + ".map.toml")
        map_ref = sidecar if sidecar.is_file() else None
    key = (str(path.resolve()), _stamp(path), str(map_ref), _stamp(map_ref))
    if key not in _MEMO:
        if len(_MEMO) >= 8:
            _MEMO.pop(next(iter(_MEMO)))
        _MEMO[key] = log_manoeuvre(path, map_ref)
    return _MEMO[key]


_MEMO: dict = {}


def _stamp(path) -> tuple | None:
    if path is None or not Path(path).is_file():
        return None
    st = Path(path).stat()
    return (st.st_size, st.st_mtime_ns)


def resolve_log(name: str) -> Path:
    """A log file given as a path, or the name of a bundled log (``logs/<name>.csv|.mf4``)."""
    from throttlectl.io.bundled import bundled_dir

    path = Path(name)
    if path.is_file() or path.suffix or len(path.parts) > 1:
        if not path.is_file():
            raise LogFileError(path, "", "file not found")
        return path
    for suffix in LOG_SUFFIXES:
        candidate = bundled_dir("logs") / f"{name}{suffix}"
        if candidate.is_file():
            return candidate
    folder = bundled_dir("logs")
    names = sorted({p.stem for p in folder.glob("*") if p.suffix in LOG_SUFFIXES})
    raise LogFileError(name, "", "no such file and no bundled log of that name (bundled: "
                       f"{', '.join(names) or 'none'})")
