"""Measured vehicle logs in: CSV or ASAM MDF4 -> :class:`VehicleLog` on one uniform time base.

:func:`read_log` reads a log through a channel map (:mod:`throttlectl.io.channel_map`) or, for a
CSV whose columns carry throttlectl's own names (``t_s``, ``engine_speed_rpm``, ``pedal``, ...,
as ``simulate --out`` writes ``timeseries.csv``), without one. Each mapped channel is

1. checked: its time strictly increasing, its NaN runs at most ``max_gap_samples`` long (shorter
   runs are bridged, linearly, the gear by the previous value, and counted in
   ``metadata["gaps_bridged"]``);
2. converted: ``factor(unit) * (scale * raw + offset)`` into throttlectl's unit;
3. moved earlier by its sensor delay ``delay_s``;
4. resampled onto the common base ``t_k = t_0 + k h`` over the span every channel covers
   (``h``: the map's ``sample_step_s``, else the median raw step of the engine speed): linear
   interpolation for the continuous channels, previous-value hold for the gear.

With a plant (``plant=``), the logged gear is checked against the engine/wheel speed ratio and the
wheel speed is also given reduced to the engine shaft as ``wheel_speed_rpm`` (the convention of
:class:`~throttlectl.evaluation.result.SimulationResult`), so a log compares with a run channel by
channel. The check: for every span of one gear (neutral and spans shorter than
:data:`MIN_GEAR_SPAN_S` skipped) the median of engine speed / wheel speed over its samples with
the wheel above :data:`MIN_WHEEL_RPM` must lie within ``gear_ratio_tolerance`` (relative, default
5 %) of ``1 / (tau_gear * tau_final)`` (Eq. 31.30) from the plant file's ``[gears]``.

Own-names CSV: ``pedal`` and ``torque_demand_Nm`` are held signals recorded as
``SimulationResult`` does (row i: the value held over the step *ending* at ``t_i``); they are
moved one row earlier so that every channel of a :class:`VehicleLog` is the value from its time
stamp on (a pedal replayed from it reproduces the run).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from throttlectl.errors import LogFileError
from throttlectl.io.channel_map import (QUANTITIES, TIME_UNITS, ChannelMap, ChannelSpec,
                                        check_unit, read_channel_map)
from throttlectl.io.log_formats import RawChannel, open_log

MIN_WHEEL_RPM = 30.0
"""Below this wheel speed [rpm] the engine/wheel ratio is not used for the gear check."""
MIN_GEAR_SPAN_S = 0.2
"""Gear spans shorter than this [s] (shifts) are not checked."""
OWN_NAMES = ("engine_speed_rpm", "wheel_speed_rpm", "wheel_speed_at_wheel_rpm",
             "vehicle_accel_mps2", "vehicle_speed_mps", "pedal", "torque_demand_Nm", "gear")
"""Columns an own-names CSV may carry (others are ignored and listed in the metadata)."""
HELD_OWN = ("pedal", "torque_demand_Nm")
"""Own-names columns recorded as held over the step ending at their row (moved one row)."""


@dataclass(frozen=True)
class VehicleLog:
    """A measured log on a uniform time base, in throttlectl's signal names and units.

    Attributes
    ----------
    source : str
        The log file.
    t_s : ndarray
        Common time base [s], uniform, from 0 (``metadata["time_origin_s"]``: where 0 lies in
        the file's own time).
    channels : dict of str -> ndarray
        Each channel on ``t_s``, named as in :data:`throttlectl.io.channel_map.QUANTITIES`
        (``engine_speed_rpm``, ``wheel_speed_at_wheel_rpm``, ``vehicle_accel_mps2``, ``pedal``,
        ``torque_demand_Nm`` ...) plus, with a plant, ``wheel_speed_rpm`` reduced to the engine
        shaft.
    gear : ndarray of int or None
        Gear on ``t_s`` (0 neutral), None if the log has no gear channel.
    metadata : dict
        ``format``, ``file_sha256``, ``map`` (file or None), ``header`` (the file's header text),
        ``sample_step_s``, ``time_origin_s``, ``delays_s`` and ``units`` per quantity,
        ``gaps_bridged`` (NaN samples interpolated per channel), ``notes``.
    """

    source: str
    t_s: np.ndarray
    channels: dict[str, np.ndarray]
    gear: np.ndarray | None = None
    metadata: dict = field(default_factory=dict)

    @property
    def sample_step_s(self) -> float:
        """Step of the time base [s]."""
        return float(self.metadata["sample_step_s"])

    @property
    def duration_s(self) -> float:
        """Length of the log [s]."""
        return float(self.t_s[-1])

    def channel(self, name: str) -> np.ndarray:
        """A channel by its throttlectl name; an error naming the file if the log lacks it."""
        if name not in self.channels:
            raise LogFileError(self.source, name, "the log has no such channel (it has: "
                               f"{', '.join(self.channels) or 'none'})")
        return self.channels[name]

    def initial(self, name: str, window_s: float = 0.05) -> float:
        """Mean of a channel over its first ``window_s`` [s] (at least one sample): the start
        level with the sensor noise averaged."""
        n = max(1, int(round(window_s / self.sample_step_s)))
        return float(np.mean(self.channel(name)[:n]))


def read_log(path: str | Path, channel_map: str | Path | ChannelMap | None = None,
             plant=None) -> VehicleLog:
    """Read a CSV or MDF4 log.

    Parameters
    ----------
    path : str or Path
        ``.mf4``/``.mdf``: MDF4 (asammdf); otherwise CSV.
    channel_map : path, ChannelMap or None
        None: the file's columns carry throttlectl's own names (:data:`OWN_NAMES`, time ``t_s``).
    plant : str, Path, PlantSpec or Plant, optional
        Check the gear channel against the plant's gear ratios and add ``wheel_speed_rpm``.
    """
    raw = open_log(path)
    source = str(path)
    meta = {"format": raw.format, "file_sha256": hashlib.sha256(Path(path).read_bytes()).hexdigest(),
            "header": raw.header, "gaps_bridged": {}, "notes": []}
    if channel_map is None:
        specs, cmap = _own_names(raw, source), ChannelMap(source, {}, "t_s")
        meta["map"] = None
    else:
        cmap = channel_map if isinstance(channel_map, ChannelMap) else read_channel_map(channel_map)
        specs, meta["map"] = list(cmap.channels.values()), cmap.source
    time_factor = TIME_UNITS[cmap.time_unit]
    loaded = []  # (spec, [converted RawChannel per name])
    for spec in specs:
        field_name = f"channels.{spec.quantity}" if meta["map"] else spec.names[0]
        chans = []
        for name in spec.names:
            ch = raw.channel(name, field_name, cmap.time, time_factor)
            chans.append(_checked(ch, spec, cmap, source, field_name, meta))
        loaded.append((spec, chans))
    own = meta["map"] is None
    t_common, step = _time_base(loaded, cmap, source)
    channels, gear = {}, None
    for spec, chans in loaded:
        series = [_resample(ch, spec, t_common, step, own and spec.target in HELD_OWN)
                  for ch in chans]
        if spec.quantity == "gear":
            gear = series[0].astype(int)
        else:
            channels[spec.target] = np.mean(series, axis=0) if len(series) > 1 else series[0]
    meta.update(sample_step_s=step, time_origin_s=float(t_common[0]),
                delays_s={s.quantity: s.delay_s for s, _ in loaded},
                units={s.quantity: s.unit for s, _ in loaded})
    log = VehicleLog(source, t_common - t_common[0], channels, gear, meta)
    if plant is not None:
        _with_plant(log, plant, cmap)
    return log


# ---- steps ------------------------------------------------------------------------------------
def _own_names(raw, source: str) -> list[ChannelSpec]:
    if raw.format != "csv" or "t_s" not in raw.names:
        raise LogFileError(source, "", "no channel map given and the columns are not "
                           "throttlectl's own (no 't_s' column); give a map (--map, or "
                           "<log name>.map.toml beside the log)")
    found = [n for n in OWN_NAMES if n in raw.names]
    if not found:
        raise LogFileError(source, "", f"no channel of throttlectl's own names "
                           f"({', '.join(OWN_NAMES)})")
    quantity = {v: k for k, v in QUANTITIES.items()}
    specs = [ChannelSpec(quantity.get(n, n), (n,), "own") for n in found]
    return specs


def _checked(ch: RawChannel, spec: ChannelSpec, cmap: ChannelMap, source: str, fld: str,
             meta: dict) -> RawChannel:
    """Time checked, NaN runs bridged, values converted."""
    where = f"channel {ch.name!r}"
    t = ch.t_s
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise LogFileError(source, fld, f"{where}: time ({ch.time_name}) is not finite at "
                           f"sample {bad[0]}")
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        i = back[0]
        raise LogFileError(source, fld, f"{where}: time ({ch.time_name}) is not increasing at "
                           f"sample {i + 1} ({t[i]:.6g} s then {t[i + 1]:.6g} s)")
    v = ch.values.copy()
    nan = np.isnan(v)
    if nan.all():
        raise LogFileError(source, fld, f"{where}: every sample is NaN")
    if nan.any():
        edges = np.diff(np.concatenate(([0], nan.astype(int), [0])))
        starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
        longest = int(np.argmax(stops - starts))
        if stops[longest] - starts[longest] > cmap.max_gap_samples:
            raise LogFileError(source, fld, f"{where}: {stops[longest] - starts[longest]} "
                               f"consecutive NaN samples from t = {t[starts[longest]]:.6g} s "
                               f"(runs of up to max_gap_samples = {cmap.max_gap_samples} are "
                               "interpolated)")
        good = ~nan
        if spec.quantity == "gear":  # previous value (the first valid one at the start)
            idx = np.maximum.accumulate(np.where(good, np.arange(len(v)), 0))
            idx[:np.argmax(good)] = np.argmax(good)
            v = v[idx]
        else:
            v[nan] = np.interp(t[nan], t[good], v[good])
        meta["gaps_bridged"][ch.name] = int(nan.sum())
        meta["notes"].append(f"{ch.name}: {int(nan.sum())} NaN samples in runs of at most "
                             f"{int(np.max(stops - starts))} interpolated")
    if spec.unit == "own":
        factor = 1.0
    else:
        unit = spec.unit
        if unit is None and spec.quantity == "gear" and not ch.unit:
            unit = "-"  # a gear has no unit to state
        if unit is None:
            if not ch.unit:
                raise LogFileError(source, f"{fld}.unit", f"{where}: no unit in the map and "
                                   "none in the log; state the unit")
            unit = ch.unit
        elif ch.unit and ch.unit != unit and not _same_unit(spec.quantity, unit, ch.unit):
            raise LogFileError(source, f"{fld}.unit", f"{where}: the map says {unit!r}, the "
                               f"log's channel carries {ch.unit!r}")
        factor = check_unit(spec.quantity, unit, source, f"{fld}.unit")
    v = factor * (spec.scale * v + spec.offset)
    if spec.quantity == "gear":
        off = np.flatnonzero(np.abs(v - np.round(v)) > 1e-9)
        if off.size or np.any(v < 0):
            i = off[0] if off.size else int(np.argmax(v < 0))
            raise LogFileError(source, fld, f"{where}: gear {v[i]:g} at t = {t[i]:.6g} s is "
                               "not a whole number >= 0")
    return RawChannel(ch.name, t - spec.delay_s, v, ch.unit, ch.time_name)


def _same_unit(quantity: str, a: str, b: str) -> bool:
    from throttlectl.io.channel_map import UNITS

    table = UNITS[quantity]
    return a in table and b in table and table[a] == table[b]


def _time_base(loaded, cmap: ChannelMap, source: str) -> tuple[np.ndarray, float]:
    chans = [ch for _, cs in loaded for ch in cs]
    start = max(ch.t_s[0] for ch in chans)
    stop = min(ch.t_s[-1] for ch in chans)
    step = cmap.sample_step_s
    if step is None:
        ref = next((cs[0] for s, cs in loaded if s.quantity == "engine_speed"), chans[0])
        step = float(np.median(np.diff(ref.t_s)))
    if stop - start < step:
        raise LogFileError(source, "", f"the channels share no common time span (from "
                           f"{start:.6g} s to {stop:.6g} s, after the sensor delays)")
    n = int(np.floor((stop - start) / step + 1e-9)) + 1
    return start + step * np.arange(n), step


def _resample(ch: RawChannel, spec: ChannelSpec, t: np.ndarray, step: float,
              held_record: bool) -> np.ndarray:
    v = ch.values
    if held_record:  # SimulationResult's held signal: row i acted over (t_{i-1}, t_i]
        v = np.append(v[1:], v[-1])
    if len(v) == len(t) and np.max(np.abs(ch.t_s - t)) < 1e-6 * step:
        return v.copy()  # already on the common base: no interpolation round-off
    if spec.quantity == "gear":
        idx = np.searchsorted(ch.t_s, t + 1e-9 * step, side="right") - 1
        return v[np.clip(idx, 0, len(v) - 1)]
    return np.interp(t, ch.t_s, v)


def _with_plant(log: VehicleLog, plant, cmap: ChannelMap) -> None:
    from throttlectl.plant.spec import PlantSpec, load_plant_spec

    spec = plant if isinstance(plant, PlantSpec) else getattr(plant, "spec", None)
    if not isinstance(spec, PlantSpec):
        spec = load_plant_spec(plant)
    ratios, final = spec.gearbox_ratios, spec.final_drive_ratio or 1.0
    wheel = log.channels.get("wheel_speed_at_wheel_rpm")
    gear = log.gear
    if gear is None:
        if spec.gear is None or wheel is None:
            return
        gear = np.full(len(log.t_s), spec.gear)
        log.metadata["notes"].append(f"no gear channel: the plant file's gear {spec.gear} assumed")
    if not ratios:
        log.metadata["notes"].append(f"plant {spec.name} has no [gears]: gear not checked")
        return
    field_name = "channels.gear" if log.metadata["map"] else "gear"
    bad = np.flatnonzero(gear > len(ratios))
    if bad.size:
        raise LogFileError(log.source, field_name, f"gear {gear[bad[0]]} at t = "
                           f"{log.t_s[bad[0]]:.3f} s: plant {spec.name} has {len(ratios)} gears")
    if wheel is None or "engine_speed_rpm" not in log.channels:
        log.metadata["notes"].append("gear not checked: needs engine and wheel speeds")
        return
    overall = np.array([np.nan, *(1.0 / (r * final) for r in ratios)])  # engine / wheel
    engine = log.channels["engine_speed_rpm"]
    edges = np.flatnonzero(np.diff(gear)) + 1
    for lo, hi in zip(np.r_[0, edges], np.r_[edges, len(gear)]):
        g = int(gear[lo])
        use = np.abs(wheel[lo:hi]) > MIN_WHEEL_RPM
        if g == 0 or (hi - lo) * log.sample_step_s < MIN_GEAR_SPAN_S or not use.any():
            continue
        ratio = float(np.median(engine[lo:hi][use] / wheel[lo:hi][use]))
        if abs(ratio / overall[g] - 1) > cmap.gear_ratio_tolerance:
            best = int(np.nanargmin(np.abs(overall - ratio)))
            raise LogFileError(log.source, field_name, f"gear {g} from t = {log.t_s[lo]:.3f} s "
                               f"to {log.t_s[hi - 1]:.3f} s disagrees with the speeds: engine/"
                               f"wheel speed ratio {ratio:.4g} (median), gear {g} of {spec.name} "
                               f"gives {overall[g]:.4g}, gear {best} {overall[best]:.4g} "
                               f"(tolerance {cmap.gear_ratio_tolerance:.0%})")
    if "wheel_speed_rpm" not in log.channels:
        log.channels["wheel_speed_rpm"] = wheel * overall[gear]
