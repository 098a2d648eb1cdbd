"""Plant parameters addressed by name, and plants with some of them changed.

A parameter is named as it appears in the plant file (``plants/README.md``, "Parameter names"):

* a table path and a key: ``vehicle.mass_kg``, ``operating_point.gear``,
  ``engine.torque_path.delay_crank_deg``, ``tire.magic_formula.K``, ``nonlinear.<...>.<key>``;
* the ``name`` of a ``[[nodes]]`` or ``[[elements]]`` entry and a key: ``clutch.stiffness_Nm_per_rad``,
  ``clutch.damping_Nms_per_rad``, ``wheel_shaft_1.stiffness_Nm_per_rad``, ``engine.inertia_kgm2``;
* one value of an array of numbers, by its 0-based index: ``<name>[i]``, e.g.
  ``nonlinear.elements.clutch.drive_stiffness_Nm_per_rad[1]`` (the nonlinear clutch damper's main
  drive stage, which replaces ``clutch.stiffness_Nm_per_rad`` in the nonlinear plant: on a plant
  with a ``clutch_damper``, the linear element's stiffness changes the linear model only).

A name that could mean a table and an entry (``engine`` is a table and the engine node) means the
one that has the key (``engine.max_torque_Nm``: the table; ``engine.inertia_kgm2``: the node); if
both have it, or neither has it and both accept it, the name is ambiguous and an error. A key the
file leaves out but the format allows (``clutch.damping_Nms_per_rad``, default 0) can be set.

:func:`with_parameters` writes the values into a copy of the merged plant file
(:func:`throttlectl.plant.inheritance.read_plant_file`, kept by the spec as ``raw``) and reads it
again with :func:`throttlectl.plant.spec.parse_plant`, so every value is checked as if it had been
written in the file. The varied spec's ``file_hash`` is the SHA-256 of the base file's hash and
the changes (:func:`variation_hash`), so that a result names both the file and the variation.

:func:`parse_range` reads the command line's ``NAME=-30%:+30%`` (relative to the nominal value) and
``NAME=950:1400`` (absolute) into a :class:`ParameterRange`.
"""

from __future__ import annotations

import copy
import difflib
import hashlib
import json
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from throttlectl.errors import PlantFileError

__all__ = ["INTEGER_KEYS", "ParameterRange", "parameter_names", "parameter_value",
           "parse_range", "resolve", "variation_hash", "with_parameters"]

INTEGER_KEYS = ("gear", "wheels")
"""Keys whose values are integers (a range over them samples whole numbers)."""

_ENTRY_TABLES = ("nodes", "elements")


@dataclass(frozen=True)
class Address:
    """Where a named parameter lives in the merged plant file.

    Attributes
    ----------
    name : str
        The parameter's name as given (``clutch.stiffness_Nm_per_rad``).
    container : tuple
        ``("table", "engine", "torque_path")`` for a table path, ``("elements", 0)`` /
        ``("nodes", 3)`` for an entry by its index in the array of tables.
    key : str
        The key inside the container.
    """

    name: str
    container: tuple
    key: str
    index: int | None = None

    @property
    def field(self) -> str:
        """The dotted field as the plant-file errors spell it (``elements[0].stiffness_Nm_per_rad``)."""
        if self.container[0] == "table":
            return ".".join((*self.container[1:], self.key))
        return f"{self.container[0]}[{self.container[1]}].{self.key}"

    def value_in(self, data: Mapping[str, Any]):
        """The value at this address in ``data`` (the array's element for an indexed name)."""
        value = self.table_in(data)[self.key]
        return value if self.index is None else value[self.index]

    @property
    def integer(self) -> bool:
        return self.key in INTEGER_KEYS

    def table_in(self, data: Mapping[str, Any]) -> dict:
        """The container's dict in ``data`` (the same object: write through it on a copy)."""
        if self.container[0] == "table":
            node = data
            for part in self.container[1:]:
                node = node[part]
            return node
        return data[self.container[0]][self.container[1]]


@dataclass(frozen=True)
class ParameterRange:
    """A parameter and the interval it is varied over.

    Attributes
    ----------
    name : str
        Parameter name (module docstring).
    low, high : float
        Bounds in the parameter's own unit (relative bounds already applied to the nominal value).
    nominal : float or None
        The plant file's value.
    integer : bool
        Whole numbers only (``operating_point.gear``).
    text : str
        The range as the user wrote it (``-30%:+30%``), for the record.
    """

    name: str
    low: float
    high: float
    nominal: float | None
    integer: bool = False
    text: str = ""

    def to_dict(self) -> dict:
        return {"parameter": self.name, "low": self.low, "high": self.high,
                "nominal": self.nominal, "integer": self.integer, "range": self.text}


# ---- naming ---------------------------------------------------------------------------------
def _spec_of(plant):
    from throttlectl.plant.spec import PlantSpec, load_plant_spec

    return plant if isinstance(plant, PlantSpec) else load_plant_spec(plant)


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def parameter_names(plant) -> list[str]:
    """Every numeric value the plant file states, by name (for listings and suggestions)."""
    data = _spec_of(plant).raw
    names: list[str] = []

    def walk(table: Mapping, prefix: tuple):
        for key, value in table.items():
            if isinstance(value, dict):
                walk(value, (*prefix, key))
            elif _is_number(value) and prefix:
                names.append(".".join((*prefix, key)))

    walk({k: v for k, v in data.items() if k not in _ENTRY_TABLES}, ())
    for array in _ENTRY_TABLES:
        for entry in data.get(array, []) or []:
            if isinstance(entry, dict) and isinstance(entry.get("name"), str):
                names += [f"{entry['name']}.{k}" for k, v in entry.items() if _is_number(v)]
    return names


def resolve(plant, name: str, value: Any = None) -> Address:
    """Where the parameter ``name`` lives in the plant file (module docstring).

    Parameters
    ----------
    plant : str, Path or PlantSpec
    name : str
    value : optional
        The value about to be written, used to ask the file format whether a key the file leaves
        out is accepted there (a trial read); without it, only keys present in the file resolve.

    Raises
    ------
    PlantFileError
        Naming the plant file and the parameter: unknown name or key (with the closest names),
        or ambiguous.
    """
    spec = _spec_of(plant)
    data = spec.raw
    if not isinstance(name, str) or "." not in name.strip(".") or not all(name.split(".")):
        raise PlantFileError(spec.path, str(name), "a parameter is named <table>.<key> or "
                             "<node or element name>.<key> (e.g. vehicle.mass_kg, "
                             "clutch.stiffness_Nm_per_rad)" + _suggest(spec, str(name)))
    *prefix, key = name.split(".")
    key, index = _split_index(key)
    candidates: list[Address] = []
    table = data
    for part in prefix:
        table = table.get(part) if isinstance(table, dict) else None
    if isinstance(table, dict) and prefix[0] not in _ENTRY_TABLES:
        candidates.append(Address(name, ("table", *prefix), key))
    if len(prefix) == 1:
        for array in _ENTRY_TABLES:
            for i, entry in enumerate(data.get(array, []) or []):
                if isinstance(entry, dict) and entry.get("name") == prefix[0]:
                    candidates.append(Address(name, (array, i), key))
    if not candidates:
        raise PlantFileError(spec.path, name, f"no table, node or element "
                             f"{'.'.join(prefix)!r} in the plant file" + _suggest(spec, name))
    present = [a for a in candidates if key in a.table_in(data)]
    if len(present) == 1:
        if index is not None:
            return _indexed(spec, present[0], index)
        return _numeric(spec, present[0])
    if len(present) > 1:
        raise PlantFileError(spec.path, name, "ambiguous: " + _where(present) + " all have "
                             f"{key!r}")
    accepted = [a for a in candidates if value is not None and _accepts(spec, a, value)]
    if len(accepted) == 1:
        return accepted[0]
    if len(accepted) > 1:
        raise PlantFileError(spec.path, name, "ambiguous: " + _where(accepted) + " all accept "
                             f"{key!r}")
    verb = "has" if len(candidates) == 1 else "have"
    raise PlantFileError(spec.path, name, f"{_where(candidates)} {verb} no {key!r}"
                         + _suggest(spec, name))


_INDEXED = re.compile(r"^(\w+)\[(\d+)\]$")


def _split_index(key: str) -> tuple[str, int | None]:
    """``drive_stiffness_Nm_per_rad[1]`` -> (``drive_stiffness_Nm_per_rad``, 1)."""
    match = _INDEXED.match(key)
    return (match.group(1), int(match.group(2))) if match else (key, None)


def _indexed(spec, address: Address, index: int) -> Address:
    value = address.table_in(spec.raw)[address.key]
    if not isinstance(value, list) or not value or not all(_is_number(v) for v in value):
        raise PlantFileError(spec.path, address.name, f"{address.field} is {value!r}, not an "
                             "array of numbers to index")
    if index >= len(value):
        raise PlantFileError(spec.path, address.name, f"index {index} is past the end of "
                             f"{address.field} ({len(value)} values: 0..{len(value) - 1})")
    return Address(address.name, address.container, address.key, index)


def _numeric(spec, address: Address) -> Address:
    value = address.table_in(spec.raw)[address.key]
    if isinstance(value, list) and value and all(_is_number(v) for v in value):
        raise PlantFileError(spec.path, address.name, f"is an array in the file "
                             f"({address.field} = {value!r}), not a number that can be varied "
                             f"as a whole; name one value by its index, "
                             f"{address.name}[0] .. {address.name}[{len(value) - 1}]")
    if not _is_number(value):
        raise PlantFileError(spec.path, address.name, f"is {value!r} in the file "
                             f"({address.field}), not a number that can be varied")
    return address


def _where(addresses) -> str:
    words = {"table": "table", "nodes": "node", "elements": "element"}
    return " and ".join(f"the {words[a.container[0]]} {a.name.rsplit('.', 1)[0]!r}"
                        for a in addresses)


def _suggest(spec, name: str) -> str:
    close = difflib.get_close_matches(name, parameter_names(spec), n=3, cutoff=0.6)
    return f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""


def _accepts(spec, address: Address, value) -> bool:
    """Whether the format takes ``address.key`` where the file leaves it out: a trial read with
    the value written there fails on any key but an unknown one."""
    from throttlectl.plant.spec import parse_plant

    data = copy.deepcopy(dict(spec.raw))
    _write(data, address, value)
    try:
        parse_plant(data, source=spec.path)
    except PlantFileError as exc:
        return not (exc.field == address.field and exc.reason.startswith("unknown key"))
    return True


# ---- values ---------------------------------------------------------------------------------
#: Defaults of keys a file may leave out, as the parsed spec holds them: key -> how to read it.
_ELEMENT_DEFAULTS = {"stiffness_Nm_per_rad": "stiffness", "damping_Nms_per_rad": "damping",
                     "loss_factor": "loss_factor", "wheels": "wheels"}


def parameter_value(plant, name: str) -> float | int:
    """The value of a named parameter in the plant file, or the default the format gives a key
    the file leaves out (an element's ``damping_Nms_per_rad``: 0)."""
    spec = _spec_of(plant)
    try:
        address = resolve(spec, name)
    except PlantFileError:
        address = None
    if address is not None:
        return address.value_in(spec.raw)
    *prefix, key = name.split(".")
    if len(prefix) == 1 and key in _ELEMENT_DEFAULTS:
        element = next((e for e in spec.elements if e.name == prefix[0]), None)
        if element is not None:
            return getattr(element, _ELEMENT_DEFAULTS[key])
    return resolve(spec, name)  # raises with the reason and suggestions


def variation_hash(base_hash: str, changes: Mapping[str, Any]) -> str:
    """SHA-256 of the base file's hash and the changes (canonical JSON: sorted keys)."""
    text = base_hash + "\n" + json.dumps(dict(changes), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def with_parameters(plant, changes: Mapping[str, Any]):
    """The plant with the named parameters set, read again as if written in its file.

    Parameters
    ----------
    plant : str, Path or PlantSpec
        Plant file, bundled name or parsed spec (a varied spec can be varied again).
    changes : mapping
        ``{name: value}``; an integer key (:data:`INTEGER_KEYS`) takes a whole number only.

    Returns
    -------
    PlantSpec
        Same ``path`` (errors keep naming the file), ``file_hash`` from :func:`variation_hash`.

    Raises
    ------
    PlantFileError
        Naming the plant file and the parameter: an unknown or ambiguous name, or a value the
        file format rejects (the reason is the plant file's own, e.g. the plausible range).
    """
    from throttlectl.plant.spec import parse_plant

    spec = _spec_of(plant)
    data = copy.deepcopy(dict(spec.raw))
    clean: dict[str, Any] = {}
    fields: dict[str, str] = {}
    for name, value in changes.items():
        address = resolve(spec, name, value)
        value = _checked_value(spec, address, value)
        _write(data, address, value)
        clean[name] = value
        fields[address.field] = name
        if address.index is not None:
            fields[f"{address.field}[{address.index}]"] = name
    try:
        return parse_plant(data, source=spec.path,
                           file_hash=variation_hash(spec.file_hash, clean))
    except PlantFileError as exc:
        name = fields.get(exc.field)
        if name is None:  # a check between fields (e.g. the total delay): name every change
            name = ", ".join(f"{n} = {v!r}" for n, v in clean.items())
            raise PlantFileError(spec.path, exc.field, f"{exc.reason} (with {name})") from None
        raise PlantFileError(spec.path, name, f"= {clean[name]!r}: {exc.reason}") from None


def _write(data: dict, address: Address, value) -> None:
    """Write ``value`` where ``address`` says, as a user editing the file would: a ``spring``
    element given a viscous damping becomes a ``spring_damper`` (the format takes a damping only
    there); a damping of 0 leaves it a spring."""
    table = address.table_in(data)
    if address.index is not None:
        values = list(table[address.key])
        values[address.index] = value
        table[address.key] = values
        return
    if (address.container[0] == "elements" and address.key == "damping_Nms_per_rad"
            and table.get("type") in ("spring", "spring_damper")):
        if value == 0:
            table.pop(address.key, None)
            table["type"] = "spring"
            return
        table["type"] = "spring_damper"
    table[address.key] = value


def _checked_value(spec, address: Address, value):
    if not _is_number(value) or not math.isfinite(value):
        raise PlantFileError(spec.path, address.name, f"must be a finite number, found {value!r}")
    if address.integer:
        if float(value) != round(value):
            raise PlantFileError(spec.path, address.name, f"takes whole numbers, found {value!r}")
        return int(round(value))
    return float(value)


# ---- ranges ---------------------------------------------------------------------------------
_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_BOUND = re.compile(rf"^\s*({_NUMBER})\s*(%?)\s*$")


def parse_range(plant, text: str) -> ParameterRange:
    """``NAME=LO:HI`` as on the command line: absolute bounds (``vehicle.mass_kg=950:1400``) or
    relative to the nominal value (``clutch.stiffness_Nm_per_rad=-30%:+30%``, both bounds with
    ``%``). The name is resolved, and both bounds are checked by reading the plant with them."""
    spec = _spec_of(plant)
    name, sep, bounds = str(text).partition("=")
    name = name.strip()
    lo_text, colon, hi_text = bounds.partition(":")
    lo_m, hi_m = _BOUND.match(lo_text), _BOUND.match(hi_text)
    if not sep or not name or not colon or lo_m is None or hi_m is None:
        raise PlantFileError(spec.path, name or str(text), f"range {text!r} must be "
                             "NAME=LOW:HIGH (absolute, e.g. vehicle.mass_kg=950:1400) or "
                             "NAME=-P%:+P% (relative to the file's value)")
    if bool(lo_m.group(2)) != bool(hi_m.group(2)):
        raise PlantFileError(spec.path, name, f"range {bounds!r}: give both bounds relative "
                             "(with %) or both absolute")
    lo, hi = float(lo_m.group(1)), float(hi_m.group(1))
    nominal = None
    if lo_m.group(2):
        nominal = parameter_value(spec, name)
        # 12 significant digits: 360 * 1.4 is 504, not 503.99999999999994.
        lo, hi = (float(f"{nominal * (1 + p / 100):.12g}") for p in (lo, hi))
    else:
        try:
            nominal = parameter_value(spec, name)
        except PlantFileError:
            nominal = None  # resolved below with the bounds as trial values
    if not lo < hi:
        raise PlantFileError(spec.path, name, f"range {bounds!r} gives {lo:g}:{hi:g}; the low "
                             "bound must be below the high one")
    address = resolve(spec, name, lo)
    if address.integer:
        lo, hi = math.ceil(lo - 1e-9), math.floor(hi + 1e-9)
        if lo > hi:
            raise PlantFileError(spec.path, name, f"range {bounds!r} holds no whole number")
    for bound in (lo, hi):
        with_parameters(spec, {name: bound})  # a bound the file would reject fails now
    return ParameterRange(name, lo, hi, nominal, address.integer, bounds.strip())

