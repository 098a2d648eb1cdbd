"""A fitted plant as a plant file: ``extends`` the original and states only what the fit changed.

:func:`fitted_plant_text` writes TOML that a user could have written by hand
(``plants/README.md``): ``extends`` names the original (a bundled name, or its path relative to
the folder the new file is written into), then

* each member of a tied group (``a+b``, :mod:`throttlectl.studies.grey_box`) where it lives;
* a fitted key of a table (``nonlinear.elements.clutch.friction_torque_Nm``, an indexed array
  value ``...drive_stiffness_Nm_per_rad[1]``) under that table's header: tables deep-merge over
  the base, so the rest of the table is inherited;
* a fitted key of a ``[[nodes]]`` or ``[[elements]]`` entry (``clutch.stiffness_Nm_per_rad``): the
  whole array of tables again, as the merged file holds it with the fitted values in, because
  inheritance replaces arrays of tables whole.

Each fitted value carries a comment with its standard error and the original value.
:func:`throttlectl.plant.inheritance.read_plant_file` reads the text back to the fitted values
(tested).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

__all__ = ["fitted_plant_text", "toml_value"]


def toml_value(value) -> str:
    """A number, string, boolean, array or inline table as TOML."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string: JSON escapes are TOML's
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{k} = {toml_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(f"cannot write {type(value).__name__} as TOML")


def _comment(p) -> str:
    tied = f" (tied: {p.name})" if "+" in p.name else ""
    return (f"  # fitted{tied}: {p.fitted:.6g} +- {p.std_error:.3g} (1 sigma), was {p.initial:.6g}"
            + ("" if p.identifiable else "; NOT IDENTIFIABLE from the log"))


def fitted_plant_text(spec, base_reference: str, parameters: Sequence, out_folder: Path,
                      name: str, source: str, notes: str = "") -> str:
    """The plant file of a fit (module docstring).

    Parameters
    ----------
    spec : PlantSpec
        The fitted plant (its ``raw`` has the fitted values in).
    base_reference : str
        The original plant as the user named it: a bundled name or a path.
    parameters : sequence of FitParameter
        ``name``, ``initial``, ``fitted``, ``std_error``, ``identifiable``.
    out_folder : Path
        Where the file will live (an ``extends`` path is relative to it).
    name, source, notes : str
        The new file's own ``name``, ``source`` and ``notes``.
    """
    from throttlectl.io.bundled import resolve_bundled
    from throttlectl.errors import PlantFileError
    from throttlectl.plant.variation import resolve

    ref = str(base_reference)
    as_path = Path(ref)
    if as_path.suffix == ".toml" or len(as_path.parts) > 1:
        target = as_path.resolve()
        try:
            ref = os.path.relpath(target, Path(out_folder).resolve())
        except ValueError:  # another drive
            ref = str(target)
        if Path(ref).suffix != ".toml":
            ref = str(target)
    else:
        resolve_bundled(ref, "plants", PlantFileError)  # a bundled name stays a name
    lines = [f"# Plant fitted by `throttlectl fit` ({source}).",
             "# Only the fitted values differ from the base plant; each carries its standard",
             "# error from the fit's Jacobian (J^T J)^-1 s^2 and the base value.",
             f"extends = {toml_value(ref)}",
             f"name = {toml_value(name)}",
             f"source = {toml_value(source)}"]
    if notes:
        lines.append(f'notes = """\n{notes.strip()}\n"""')
    tables: dict[tuple, list[str]] = {}
    arrays: dict[str, dict[int, dict[str, object]]] = {}
    cells = [(member.strip(), p) for p in parameters for member in p.name.split("+")]
    for member, p in cells:
        address = resolve(spec, member, p.fitted)
        if address.container[0] == "table":
            value = address.table_in(spec.raw)[address.key]
            tables.setdefault(tuple(address.container[1:]), []).append(
                f"{address.key} = {toml_value(value)}{_comment(p)}")
        else:
            arrays.setdefault(address.container[0], {}).setdefault(
                address.container[1], {})[address.key] = p
    for path, keys in tables.items():
        lines += ["", f"[{'.'.join(path)}]", *keys]
    for array, changed in arrays.items():
        lines += ["", f"# The whole [[{array}]] array, as inheritance replaces it whole; fitted "
                      "values marked."]
        for i, entry in enumerate(spec.raw[array]):
            lines += ["", f"[[{array}]]"]
            for key, value in entry.items():
                p = changed.get(i, {}).get(key)
                lines.append(f"{key} = {toml_value(value)}{_comment(p) if p else ''}")
    return "\n".join(lines) + "\n"
