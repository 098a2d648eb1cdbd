"""Raw channels out of a measured log file: CSV (one time column) and ASAM MDF4 (through asammdf).

This module only gets named arrays out of the file, each with its own time stamps and its unit
(MDF4) as found; :mod:`throttlectl.io.logs` checks, converts and resamples them.

CSV: optional ``#`` comment lines first (kept as the log's header text), then one header row of
column names, then numeric rows; an empty cell or ``nan`` is a missing sample.
MDF4: every channel comes with its own master (time) channel; the header comment is the log's
header text. asammdf is imported only when an MDF4 file is read (it is heavy: pandas).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from throttlectl.errors import LogFileError

MDF_SUFFIXES = (".mf4", ".mdf", ".mf4z")


@dataclass(frozen=True)
class RawChannel:
    """One channel as stored: time stamps [s], values, the unit the file gives ("" if none) and
    the name of its time channel (for messages)."""

    name: str
    t_s: np.ndarray
    values: np.ndarray
    unit: str
    time_name: str


class RawLog:
    """An opened log: ``header`` text, ``names`` of its channels and :meth:`channel` by name."""

    def __init__(self, path: Path, fmt: str, header: str, names: list[str]):
        self.path, self.format, self.header, self.names = path, fmt, header, names

    # Subclasses give channel(name, field, time_column=None, time_factor=1.0) -> RawChannel.

    def missing(self, name: str, field: str) -> LogFileError:
        import difflib

        close = difflib.get_close_matches(name, self.names, n=3, cutoff=0.5)
        hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
        return LogFileError(self.path, field, f"channel {name!r} not in the log{hint} "
                            f"({len(self.names)} channels: {', '.join(self.names[:12])}"
                            f"{', ...' if len(self.names) > 12 else ''})")


def open_log(path: str | Path) -> RawLog:
    """Open a CSV or MDF4 log (by its suffix: ``.mf4``/``.mdf`` are MDF4, anything else CSV)."""
    from throttlectl.io.atomic import note_input

    path = Path(path)
    if path.is_dir():
        raise LogFileError(path, "", "is a folder, not a log file")
    if not path.is_file():
        raise LogFileError(path, "", "file not found")
    note_input(path)
    if path.suffix.lower() in MDF_SUFFIXES:
        return _MdfLog(path)
    return _CsvLog(path)


class _CsvLog(RawLog):
    def __init__(self, path: Path):
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError as exc:
            raise LogFileError(path, "", f"is not UTF-8 text (byte {exc.start}); an MDF4 log "
                                         "needs the suffix .mf4") from None
        except OSError as exc:
            raise LogFileError(path, "", f"cannot be read: {exc.strerror}") from None
        lines = text.splitlines()
        header = []
        while lines and lines[0].startswith("#"):
            header.append(lines.pop(0)[1:].strip())
        rows = list(csv.reader(lines))
        if not rows or not rows[0]:
            raise LogFileError(path, "", "no header row of column names")
        names = [c.strip() for c in rows[0]]
        first = len(header) + 2  # line number of the first data row (1-based)
        data = np.full((len(rows) - 1, len(names)), np.nan)
        for i, row in enumerate(rows[1:]):
            if len(row) != len(names):
                raise LogFileError(path, "", f"line {first + i}: {len(row)} values, the header "
                                             f"has {len(names)} columns")
            for j, cell in enumerate(row):
                cell = cell.strip()
                if cell and cell.lower() != "nan":
                    try:
                        data[i, j] = float(cell)
                    except ValueError:
                        raise LogFileError(path, names[j], f"line {first + i}: {cell!r} is not "
                                                           "a number") from None
        if len(data) < 2:
            raise LogFileError(path, "", f"{len(data)} data rows: a log needs at least 2")
        super().__init__(path, "csv", "\n".join(header), names)
        self._data = data

    def channel(self, name, field, time_column=None, time_factor=1.0):
        if time_column not in self.names:
            raise self.missing(time_column, "log.time")
        if name not in self.names:
            raise self.missing(name, field)
        t = self._data[:, self.names.index(time_column)] * time_factor
        return RawChannel(name, t, self._data[:, self.names.index(name)].copy(), "",
                          time_column)


class _MdfLog(RawLog):
    def __init__(self, path: Path):
        try:
            from asammdf import MDF
        except ImportError:  # pragma: no cover - asammdf is a dependency
            raise LogFileError(path, "", "reading MDF4 needs the asammdf package "
                                         "(pip install asammdf)") from None
        try:
            self._mdf = MDF(str(path))
        except Exception as exc:  # asammdf raises many kinds for a broken file
            raise LogFileError(path, "", f"not a readable MDF4 file: {exc}") from None
        names = [n for n in self._mdf.channels_db if not n.startswith("time")]
        super().__init__(path, "mdf4", _comment_text(self._mdf.header.comment), sorted(names))

    def channel(self, name, field, time_column=None, time_factor=1.0):
        occurrences = self._mdf.channels_db.get(name)
        if not occurrences:
            raise self.missing(name, field)
        if len(occurrences) > 1:
            raise LogFileError(self.path, field, f"channel {name!r} occurs in "
                               f"{len(occurrences)} groups; the map must name a unique channel")
        group, index = occurrences[0]
        sig = self._mdf.get(name, group=group, index=index, raw=False)
        values = np.asarray(sig.samples)
        if values.dtype.kind not in "fiub":
            raise LogFileError(self.path, field, f"channel {name!r} is not numeric "
                               f"({values.dtype})")
        return RawChannel(name, np.asarray(sig.timestamps, dtype=float),
                          values.astype(float), str(sig.unit or "").strip(),
                          f"master of {name!r}")


def _comment_text(comment) -> str:
    """The text of an MDF4 comment (plain, or the ``<TX>`` of an XML ``<HDcomment>``)."""
    text = str(comment or "")
    if text.lstrip().startswith("<"):
        import xml.etree.ElementTree as ET

        try:
            tx = ET.fromstring(text).find(".//TX")
        except ET.ParseError:
            return text
        return tx.text or "" if tx is not None else text
    return text
