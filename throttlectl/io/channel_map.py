"""Channel maps: which channel of a measured log is which throttlectl quantity, in which unit.

A channel map is a small TOML file (format in ``logs/README.md``) read strictly (an unknown key
is an error with suggestions). For each quantity it names the log's channel (or channels, for
wheel speeds that are averaged), the channel's unit, a linear ``scale`` and ``offset`` applied to
the raw value first, and an optional sensor delay. Units convert through one small explicit table
per quantity (:data:`UNITS`); a unit not in it is an error naming the map file and the channel.

The throttlectl names and units the quantities are converted to (:data:`QUANTITIES`):

=================  ==========================  ==========================================
quantity           channel in a VehicleLog     meaning
=================  ==========================  ==========================================
``engine_speed``   ``engine_speed_rpm``        crank speed [rpm]
``wheel_speed``    ``wheel_speed_at_wheel_rpm`` the driven wheels' own speed [rpm] (not
                                               reduced to the engine shaft), mean of the
                                               channels named
``vehicle_accel``  ``vehicle_accel_mps2``      longitudinal acceleration [m/s^2]
``vehicle_speed``  ``vehicle_speed_mps``       vehicle speed [m/s]
``pedal``          ``pedal``                   accelerator pedal [0..1]
``torque_demand``  ``torque_demand_Nm``        the driver's torque request [N m]
``gear``           ``gear``                    gear engaged (integer; 0 neutral)
=================  ==========================  ==========================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from throttlectl.errors import LogFileError
from throttlectl.io.tablereader import TableReader, read_toml

QUANTITIES = {
    "engine_speed": "engine_speed_rpm",
    "wheel_speed": "wheel_speed_at_wheel_rpm",
    "vehicle_accel": "vehicle_accel_mps2",
    "vehicle_speed": "vehicle_speed_mps",
    "pedal": "pedal",
    "torque_demand": "torque_demand_Nm",
    "gear": "gear",
}
"""Map quantity -> the throttlectl channel name (unit in the name) it is converted to."""

_RPM_PER_RADPS = 30.0 / math.pi
_SPEED = {"rpm": 1.0, "1/min": 1.0, "rad/s": _RPM_PER_RADPS, "radps": _RPM_PER_RADPS,
          "rev/s": 60.0, "Hz": 60.0}
UNITS: dict[str, dict[str, float]] = {
    "engine_speed": _SPEED,
    "wheel_speed": _SPEED,
    "vehicle_accel": {"m/s^2": 1.0, "m/s2": 1.0, "mps2": 1.0, "g": 9.80665},
    "vehicle_speed": {"m/s": 1.0, "mps": 1.0, "km/h": 1 / 3.6, "kph": 1 / 3.6},
    "pedal": {"%": 0.01, "-": 1.0, "1": 1.0},
    "torque_demand": {"N m": 1.0, "Nm": 1.0, "N*m": 1.0, "N.m": 1.0},
    "gear": {"-": 1.0, "1": 1.0},
}
"""Supported units per quantity, each with its factor to the throttlectl unit
(value_throttlectl = factor * (scale * raw + offset)); ``g`` is the standard 9.80665 m/s^2."""

TIME_UNITS = {"s": 1.0, "ms": 1e-3}
"""Units of a CSV log's time column, with the factor to seconds."""

DEFAULT_MAX_GAP_SAMPLES = 5
DEFAULT_GEAR_RATIO_TOLERANCE = 0.05


@dataclass(frozen=True)
class ChannelSpec:
    """One mapped quantity.

    Attributes
    ----------
    quantity : str
        A key of :data:`QUANTITIES`.
    names : tuple of str
        The log's channel name(s); several (wheel speeds only) are averaged sample by sample.
    unit : str or None
        The raw channel's unit after ``scale``/``offset`` (a key of ``UNITS[quantity]``); None:
        the unit an MDF4 channel carries (a CSV needs it stated).
    scale, offset : float
        ``scale * raw + offset`` gives the value in ``unit`` (defaults 1 and 0).
    delay_s : float
        Sensor delay [s]: the channel shows the quantity ``delay_s`` late; the reader moves it
        that much earlier (default 0).
    """

    quantity: str
    names: tuple[str, ...]
    unit: str | None = None
    scale: float = 1.0
    offset: float = 0.0
    delay_s: float = 0.0

    @property
    def target(self) -> str:
        """The throttlectl channel name this quantity becomes (an own-names column: itself)."""
        return QUANTITIES.get(self.quantity, self.quantity)


@dataclass(frozen=True)
class ChannelMap:
    """A parsed channel map.

    Attributes
    ----------
    source : str
        The map file (for messages).
    channels : dict of str -> ChannelSpec
        By quantity.
    time : str or None
        A CSV log's time column (MDF4 channels carry their own time); default ``"time"``.
    time_unit : str
        Unit of the CSV time column (``s`` or ``ms``).
    sample_step_s : float or None
        Step of the common time base [s]; None: the median raw step of the engine-speed channel
        (else of the first mapped one).
    max_gap_samples : int
        Longest run of NaN samples in a channel that is bridged (interpolated) [samples]; a longer
        run is an error. Default 5.
    gear_ratio_tolerance : float
        Relative tolerance between the logged gear's ratio and the engine/wheel speed ratio
        (default 0.05).
    """

    source: str
    channels: dict[str, ChannelSpec]
    time: str | None = "time"
    time_unit: str = "s"
    sample_step_s: float | None = None
    max_gap_samples: int = DEFAULT_MAX_GAP_SAMPLES
    gear_ratio_tolerance: float = DEFAULT_GEAR_RATIO_TOLERANCE


def read_channel_map(path: str | Path) -> ChannelMap:
    """Read and check a channel map file (TOML, format in ``logs/README.md``)."""
    path = Path(path)
    return parse_channel_map(read_toml(path, LogFileError), str(path))


def parse_channel_map(data: dict, source: str = "<dict>") -> ChannelMap:
    """Check a parsed channel map; every error names ``source`` and the field."""
    top = TableReader(data, "", source, LogFileError)
    options = {}
    log = top.subtable("log", None)
    if log is not None:
        options["time"] = log.string("time", "time")
        options["time_unit"] = log.string("time_unit", "s", choices=tuple(TIME_UNITS))
        options["sample_step_s"] = log.number("sample_step_s", None, positive=True)
        options["max_gap_samples"] = log.integer("max_gap_samples", DEFAULT_MAX_GAP_SAMPLES,
                                                 minimum=0)
        options["gear_ratio_tolerance"] = log.number(
            "gear_ratio_tolerance", DEFAULT_GEAR_RATIO_TOLERANCE, positive=True, maximum=1.0)
        log.done()
    table = top.subtable("channels")
    channels = {}
    for quantity in QUANTITIES:
        if table.has(quantity):
            channels[quantity] = _channel(table.subtable(quantity), quantity, source)
    table.done()
    if not channels:
        table.fail("", f"maps no channel (quantities: {', '.join(QUANTITIES)})")
    top.done()
    return ChannelMap(source, channels, **options)


def _channel(r: TableReader, quantity: str, source: str) -> ChannelSpec:
    names = r.raw("name")
    if isinstance(names, str):
        names = (names,)
    elif (isinstance(names, list) and names and all(isinstance(n, str) for n in names)
          and quantity == "wheel_speed"):
        names = tuple(names)
    else:
        r.fail("name", "must be a channel name (wheel_speed: or a list of names, averaged), "
                       f"found {names!r}")
    unit = r.string("unit", None)
    if unit is not None:
        check_unit(quantity, unit, source, r.field("unit"))
    spec = ChannelSpec(quantity, names, unit, r.number("scale", 1.0), r.number("offset", 0.0),
                       r.number("delay_s", 0.0, nonnegative=True))
    if spec.scale == 0:
        r.fail("scale", "must not be 0")
    r.done()
    return spec


def check_unit(quantity: str, unit: str, source: str, field: str) -> float:
    """The factor from ``unit`` to the throttlectl unit of ``quantity``; an error naming
    ``source`` and ``field`` if the unit is not in :data:`UNITS`."""
    table = UNITS[quantity]
    if unit not in table:
        raise LogFileError(source, field, f"unit {unit!r} does not convert to "
                           f"{QUANTITIES[quantity]} (supported for {quantity}: "
                           f"{', '.join(repr(u) for u in table)})")
    return table[unit]
