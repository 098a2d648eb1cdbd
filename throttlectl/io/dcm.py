"""Calibration maps in the DCM text format (ASAM calibration data exchange, KONSERVIERUNG_FORMAT 2.0).

A DCM file is what the usual calibration tools import: a ``KONSERVIERUNG_FORMAT 2.0`` line, then
one block per calibration object. Here only the map block is written::

    KENNFELD name NX NY
       LANGNAME "long name"
       EINHEIT_X "rpm"
       EINHEIT_Y "-"
       EINHEIT_W "Hz"
       ST/X x_1 ... x_NX          (at most 6 numbers per line, repeated keyword)
       ST/Y y_1
       WERT w_11 ... w_1NX
       ST/Y y_2
       WERT ...
    END

Lines starting with ``*``, ``!`` or ``.`` are comments. Numbers are written as the shortest text
that reads back as the same double.

* :class:`DcmMap` - one map (axes, values, units);
* :func:`format_dcm` - the text of a file of maps with a comment header;
* :func:`write_dcm` - the same, written atomically with mode 0644;
* :func:`read_dcm` - a minimal reader of the maps (``KENNFELD`` blocks) of a DCM text.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from throttlectl.errors import InputFileError, OutputError

#: Numbers per ``ST/X`` or ``WERT`` line (the calibration tools' own layout).
PER_LINE = 6
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_.\[\]]*$")


class DcmFileError(InputFileError):
    """A DCM text this reader cannot read."""


@dataclass(frozen=True)
class DcmMap:
    """A map (``KENNFELD``): ``values[j][i]`` at ``x[i]``, ``y[j]``.

    Attributes
    ----------
    name : str
        Identifier (letters, digits, ``_``, ``.``, ``[]``).
    long_name : str
    x, y : tuple of float
        Axis points, strictly increasing.
    values : tuple of tuple of float
        One row per ``y`` point, one column per ``x`` point.
    unit_x, unit_y, unit_w : str
        Units of the axes and the values.
    """

    name: str
    long_name: str
    x: tuple[float, ...]
    y: tuple[float, ...]
    values: tuple[tuple[float, ...], ...]
    unit_x: str = ""
    unit_y: str = ""
    unit_w: str = ""

    def __post_init__(self):
        if not _NAME.match(self.name):
            raise ValueError(f"DCM name {self.name!r}: not an identifier")
        for label, axis in (("x", self.x), ("y", self.y)):
            if not axis or any(b <= a for a, b in zip(axis, axis[1:])):
                raise ValueError(f"DCM map {self.name}: axis {label} must be non-empty and "
                                 f"strictly increasing, got {list(axis)}")
        if len(self.values) != len(self.y) or any(len(r) != len(self.x) for r in self.values):
            raise ValueError(f"DCM map {self.name}: values must be {len(self.y)} rows of "
                             f"{len(self.x)}")
        for v in (*self.x, *self.y, *(w for r in self.values for w in r)):
            if not math.isfinite(v):
                raise ValueError(f"DCM map {self.name}: non-finite number {v!r}")
        for text in (self.long_name, self.unit_x, self.unit_y, self.unit_w):
            if '"' in text or "\n" in text:
                raise ValueError(f"DCM map {self.name}: text {text!r} holds a quote or newline")


def _number(v: float) -> str:
    # The shortest text that reads back as the same double (repr); whole numbers without ".0".
    v = float(v)
    return str(int(v)) if v.is_integer() and abs(v) < 1e15 else repr(v)


def _numbers(keyword: str, values: Sequence[float]) -> list[str]:
    return [f"   {keyword} " + " ".join(_number(v) for v in values[k:k + PER_LINE])
            for k in range(0, len(values), PER_LINE)]


def format_dcm(maps: Iterable[DcmMap], header: Iterable[str] = ()) -> str:
    """The DCM text of ``maps``, after ``header`` lines written as ``*`` comments."""
    lines = [f"* {h}".rstrip() for h in header]
    lines += ["", "KONSERVIERUNG_FORMAT 2.0", ""]
    for m in maps:
        lines.append(f"KENNFELD {m.name} {len(m.x)} {len(m.y)}")
        lines.append(f'   LANGNAME "{m.long_name}"')
        lines.append(f'   EINHEIT_X "{m.unit_x}"')
        lines.append(f'   EINHEIT_Y "{m.unit_y}"')
        lines.append(f'   EINHEIT_W "{m.unit_w}"')
        lines += _numbers("ST/X", m.x)
        for yj, row in zip(m.y, m.values):
            lines.append(f"   ST/Y {_number(yj)}")
            lines += _numbers("WERT", row)
        lines += ["END", ""]
    return "\n".join(lines)


def write_dcm(path: str | Path, maps: Iterable[DcmMap], header: Iterable[str] = ()) -> Path:
    """Write :func:`format_dcm` to ``path`` atomically, mode 0644 (a deliverable others read)."""
    from throttlectl.io.atomic import atomic_write_text

    path = Path(path)
    atomic_write_text(path, format_dcm(maps, header))
    try:
        os.chmod(path, 0o644)
    except OSError as exc:
        raise OutputError(str(path), f"cannot set its mode to 0644: {exc.strerror}") from None
    return path


def read_dcm(text: str, source: str = "<dcm>") -> dict[str, DcmMap]:
    """The maps (``KENNFELD`` blocks) of a DCM text, by name; other blocks are skipped.

    Raises :class:`DcmFileError` (naming ``source`` and the line) on a malformed map.
    """
    maps: dict[str, DcmMap] = {}
    block = None
    for number, raw in enumerate(text.splitlines(), 1):
        line = raw.strip()
        if not line or line[0] in "*!.":
            continue
        word, _, rest = line.partition(" ")
        rest = rest.strip()

        def fail(why):
            raise DcmFileError(source, f"line {number}", why)

        try:
            if block is None:
                if word == "KENNFELD":
                    name, nx, ny = rest.split()
                    block = {"name": name, "nx": int(nx), "ny": int(ny), "x": [], "y": [],
                             "rows": [], "text": {}}
            elif word == "END":
                if len(block["x"]) != block["nx"] or len(block["rows"]) != block["ny"] \
                        or any(len(r) != block["nx"] for r in block["rows"]):
                    fail(f"map {block['name']}: axis or value count differs from "
                         f"{block['nx']} x {block['ny']}")
                t = block["text"]
                maps[block["name"]] = DcmMap(
                    block["name"], t.get("LANGNAME", ""), tuple(block["x"]), tuple(block["y"]),
                    tuple(tuple(r) for r in block["rows"]), t.get("EINHEIT_X", ""),
                    t.get("EINHEIT_Y", ""), t.get("EINHEIT_W", ""))
                block = None
            elif word == "ST/X":
                block["x"] += [float(v) for v in rest.split()]
            elif word == "ST/Y":
                block["y"].append(float(rest))
                block["rows"].append([])
            elif word == "WERT":
                if not block["rows"]:
                    fail("WERT before the first ST/Y")
                block["rows"][-1] += [float(v) for v in rest.split()]
            elif word in ("LANGNAME", "EINHEIT_X", "EINHEIT_Y", "EINHEIT_W"):
                if len(rest) < 2 or rest[0] != '"' or rest[-1] != '"':
                    fail(f"{word}: expected a quoted text, got {rest!r}")
                block["text"][word] = rest[1:-1]
        except DcmFileError:
            raise
        except ValueError as exc:
            fail(f"{word}: {exc}")
    if block is not None:
        raise DcmFileError(source, f"map {block['name']}", "no END")
    return maps


__all__ = ["DcmFileError", "DcmMap", "PER_LINE", "format_dcm", "read_dcm", "write_dcm"]
