"""The plant file as a parameter table: every numeric field with its unit and its provenance.

Units come from the field names (the project's one spelling, :func:`throttlectl.reporting.labels.
unit_of`). Provenance: the plant files mark values that are not from the cited source in their
``notes`` with ``TYPICAL`` or ``ASSUMED`` on the line that names the field (plants/README.md); a
field so marked gets that word, every other field the file's ``source``.
"""

from __future__ import annotations

import re

from throttlectl.reporting.labels import unit_of

DESCRIPTIVE = ("name", "source", "notes")
MARKS = ("TYPICAL", "ASSUMED", "MEASURED", "ESTIMATED")


def _leaves(obj, prefix=""):
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _leaves(v, f"{prefix}.{k}" if prefix else k)
    elif isinstance(obj, list) and obj and all(isinstance(v, dict) for v in obj):
        for v in obj:  # nodes and elements: addressed by their name
            name = v.get("name", "?")
            yield from _leaves({k: x for k, x in v.items() if k != "name"}, f"{prefix}.{name}")
    else:
        yield prefix, obj


def _marks(notes: str) -> dict[str, str]:
    """``{field leaf name: mark}`` from the notes' ``- name = value: ..., MARK`` lines."""
    out = {}
    for line in notes.splitlines():
        m = re.match(r"\s*-\s*([A-Za-z_0-9]+)\s*=", line)
        if not m:
            continue
        for mark in MARKS:
            if mark in line:
                out[m.group(1)] = mark.lower()
                break
    return out


def parameter_rows(spec) -> list[tuple[str, str, str, str]]:
    """``(field, value, unit, provenance)`` for every number (and numeric list) of the file."""
    raw = {k: v for k, v in spec.raw.items() if k not in DESCRIPTIVE}
    marks = _marks(str(spec.raw.get("notes", "")))
    rows = []
    for key, value in _leaves(raw):
        if isinstance(value, bool) or not isinstance(value, (int, float, list)):
            continue
        if isinstance(value, list):
            if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
                continue
            text = ", ".join(f"{v:.6g}" for v in value)
        else:
            text = f"{value:.6g}"
        leaf = key.rsplit(".", 1)[-1]
        where = marks.get(leaf)
        provenance = f"{where} (plant notes)" if where else "source"
        rows.append((key, text, unit_of(key) or "-", provenance))
    return rows
