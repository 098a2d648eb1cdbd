"""The plant file as a parameter table: every numeric field with its unit and its provenance.

Units come from the field names (the project's one spelling, :func:`throttlectl.reporting.labels.
unit_of`). Provenance comes from the marks the plant files carry for each value (plants/README.md,
"Provenance marks"): a mark is one of the upper-case words of :data:`MARKS`, written

* in a TOML comment on the field's line (``air_density_kgpm3 = 1.29  # BACK-COMPUTED``), on a
  continuation line of a multi-line value, or in the comment lines directly above the field
  (after a table header or a blank line they still count: the block right above the key); a
  comment on an inline table (``magic_formula = { ... }  # ASSUMED``) marks each of its keys;
* in a bullet of the file's ``notes`` that names the field as ``key = value``: the bullet's whole
  text, its continuation lines included (not its sub-bullets), and every field it names so. A
  bullet naming a table (``- spark fast path, [engine.torque_path.spark]:``) scopes its
  sub-bullets to that table; a scoped bullet takes precedence over an unscoped one with the same
  key (``delay_crank_deg`` of the air path and of the spark path);
* ``assumed_gears = [1, 3]`` in ``[gears]``: which of ``gearbox_ratios`` are assumed.

A field is read from the file of the ``extends`` chain that sets it (the file given, else the
nearest base): an inherited value carries its base file's marks and, unmarked, its base's
``source``.
"""

from __future__ import annotations

import re
import tomllib
from collections.abc import Iterator
from pathlib import Path

from throttlectl.reporting.labels import unit_of

DESCRIPTIVE = ("name", "source", "notes", "extends")
MARKS = ("TYPICAL", "ASSUMED", "BACK-COMPUTED", "MEASURED", "ESTIMATED")
_MARK = re.compile(r"(?<![A-Za-z-])(" + "|".join(re.escape(m) for m in MARKS) + r")(?![A-Za-z-])")
_NAMED = re.compile(r"(?<![A-Za-z0-9_.])([A-Za-z_][A-Za-z0-9_]*)\s*=\s*[-+.0-9]")
_SCOPE = re.compile(r"\[([A-Za-z_][A-Za-z0-9_]*(?:\.[A-Za-z_][A-Za-z0-9_]*)*)\]")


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


def _mark(text: str) -> str | None:
    m = _MARK.search(text)
    return m.group(1).lower() if m else None


# ---- notes -----------------------------------------------------------------------------------
def _bullets(notes: str) -> Iterator[tuple[str | None, str]]:
    """``(scope table or None, own text)`` of every bullet of ``notes``."""
    open_bullets: list[tuple[int, str | None, list[str]]] = []  # (indent, scope, own lines)
    done: list[tuple[str | None, str]] = []

    def close_to(indent: int) -> None:
        while open_bullets and open_bullets[-1][0] >= indent:
            _i, scope, lines = open_bullets.pop()
            done.append((scope, " ".join(lines)))

    for line in notes.splitlines():
        m = re.match(r"(\s*)-\s+(.*)", line)
        if m:
            indent = len(m.group(1))
            close_to(indent)
            outer = next((s for _i, s, _l in reversed(open_bullets) if s), None)
            found = _SCOPE.search(m.group(2))
            open_bullets.append((indent, found.group(1) if found else outer, [m.group(2)]))
        elif open_bullets and line.strip():
            indent = len(line) - len(line.lstrip())
            if indent > open_bullets[-1][0]:
                open_bullets[-1][2].append(line.strip())
            else:
                close_to(indent)  # prose after the list
        elif not line.strip():
            continue
    close_to(-1)
    yield from done


def notes_marks(notes: str) -> tuple[dict[tuple[str, str], str | None], dict[str, str | None]]:
    """Marks of the notes' bullets: ``({(scope, key): mark}, {key: mark})``, scoped and
    unscoped; a bullet without a mark gives None (it still names the field)."""
    scoped: dict[tuple[str, str], str | None] = {}
    unscoped: dict[str, str | None] = {}
    for scope, text in _bullets(notes):
        mark = _mark(text)
        for key in _NAMED.findall(text):
            if scope:
                scoped.setdefault((scope, key), mark)
            else:
                unscoped.setdefault(key, mark)
    return scoped, unscoped


# ---- comments --------------------------------------------------------------------------------
def _strip_strings(line: str) -> str:
    return re.sub(r'"(?:[^"\\]|\\.)*"|\'[^\']*\'', '""', line)


def comment_marks(text: str) -> dict[str, str]:
    """``{field path or inline-table path: mark}`` from the TOML comments of one file."""
    out: dict[str, str] = {}
    table: list[str] = []
    entry: dict | None = None  # the [[array]] entry being read: its name and marked keys
    block: list[str] = []  # comment lines right above the next key
    lines = text.splitlines()

    def flush_entry() -> None:
        nonlocal entry
        if entry is not None:
            base = ".".join(entry["table"] + [entry.get("name", "?")])
            for key, mark in entry["marks"].items():
                out[f"{base}.{key}"] = mark
        entry = None

    i = 0
    while i < len(lines):
        line = lines[i]
        bare = _strip_strings(line)
        stripped = line.strip()
        if stripped.startswith("#"):
            block.append(stripped)
            i += 1
            continue
        header = re.match(r"\s*(\[\[?)\s*([^\]]+?)\s*\]\]?", bare)
        if header:
            flush_entry()
            table = [p.strip().strip('"') for p in header.group(2).split(".")]
            if header.group(1) == "[[":
                entry = {"table": table, "marks": {}}
            block = []
            i += 1
            continue
        kv = re.match(r"\s*([A-Za-z0-9_.\"-]+)\s*=\s*(.*)", bare)
        if not kv:
            block = [] if not stripped else block
            i += 1
            continue
        key = kv.group(1).strip('"')
        comments = list(block)
        value = kv.group(2)
        if value.lstrip().startswith(('"""', "'''")):  # multi-line string: skip to its end
            quote = value.lstrip()[:3]
            rest = line.split(quote, 1)[1]
            while quote not in rest and i + 1 < len(lines):
                i += 1
                rest = lines[i]
            block = []
            i += 1
            continue
        depth = value.count("[") + value.count("{") - value.count("]") - value.count("}")
        comments.append(bare.split("#", 1)[1] if "#" in bare else "")
        while depth > 0 and i + 1 < len(lines):  # a multi-line array
            i += 1
            more = _strip_strings(lines[i])
            body = more.split("#", 1)[0]
            depth += body.count("[") + body.count("{") - body.count("]") - body.count("}")
            comments.append(more.split("#", 1)[1] if "#" in more else "")
        mark = _mark(" ".join(comments))
        if entry is not None:
            if key == "name":
                found = re.match(r'\s*name\s*=\s*"([^"]*)"', line)
                entry["name"] = found.group(1) if found else "?"
            elif mark:
                entry["marks"][key] = mark
        elif mark:
            out[".".join(table + [key])] = mark
        block = []
        i += 1
    flush_entry()
    return out


# ---- the table -------------------------------------------------------------------------------
def _file_provenance(path: Path, content: bytes):
    """What one file of the chain says: its own leaves, comment marks, notes marks, name."""
    text = content.decode("utf-8", errors="replace")
    data = tomllib.loads(text)
    own = {k: v for k, v in data.items() if k not in DESCRIPTIVE}
    return {"path": path, "leaves": {p for p, _ in _leaves(own)},
            "comments": comment_marks(text), "notes": notes_marks(str(data.get("notes", ""))),
            "assumed_gears": (data.get("gears") or {}).get("assumed_gears")}


def provenance_of(key: str, info: dict, own_file: bool) -> str:
    """The provenance text of field ``key`` from the file ``info`` that sets it."""
    where = info["path"].name
    mark = None
    for prefix in _prefixes(key):  # the field, then an inline table holding it
        if prefix in info["comments"]:
            mark, how = info["comments"][prefix], "comment"
            break
    if mark is None:
        scoped, unscoped = info["notes"]
        table, _, leaf = key.rpartition(".")
        if (table, leaf) in scoped:
            mark, how = scoped[(table, leaf)], "notes"
        elif leaf in unscoped:
            mark, how = unscoped[leaf], "notes"
    if key == "gears.gearbox_ratios" and info["assumed_gears"]:
        gears = ", ".join(str(g) for g in info["assumed_gears"])
        return f"assumed: gears {gears} ({where} assumed_gears)"
    if mark:
        return f"{mark} ({where} {how})"
    return "source" if own_file else f"source of {where}"


def _prefixes(key: str) -> list[str]:
    parts = key.split(".")
    return [".".join(parts[:n]) for n in range(len(parts), 1, -1)]


def parameter_rows(spec) -> list[tuple[str, str, str, str]]:
    """``(field, value, unit, provenance)`` for every number (and numeric list) of the file."""
    from throttlectl.plant.inheritance import read_plant_file

    _merged, chain = read_plant_file(Path(spec.path))
    files = [_file_provenance(p, c) for p, c in chain]
    raw = {k: v for k, v in spec.raw.items() if k not in DESCRIPTIVE}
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
        setter = next((k for k, f in enumerate(files) if key in f["leaves"]), 0)
        rows.append((key, text, unit_of(key) or "-",
                     provenance_of(key, files[setter], setter == 0)))
    return rows
