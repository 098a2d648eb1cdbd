"""The report page as data, rendered by a Jinja2 template (autoescaped; no markup in Python).

A :class:`Section` holds blocks (paragraphs, notes, sub-headings, tables, figures) as plain
dicts; :func:`render_page` passes them to ``templates/report.html.j2``, which owns every tag.
Figures are embedded as base64 PNG (the page is one self-contained file), the style sheet is
inlined from ``templates/report.css``.
"""

from __future__ import annotations

import base64
import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

TEMPLATE = "report.html.j2"


def cell(c) -> dict:
    """A table cell: ``{"text", "num"}`` (numbers to 4 significant digits, right-aligned;
    None and nan as ``n/a``)."""
    if isinstance(c, dict):  # already a cell (e.g. score_cell)
        return c
    if c is None or (isinstance(c, float) and math.isnan(c)):
        return {"text": "n/a", "num": False}
    if isinstance(c, bool):
        return {"text": "yes" if c else "no", "num": False}
    if isinstance(c, float):
        return {"text": f"{c:.4g}", "num": True}
    if isinstance(c, int):
        return {"text": str(c), "num": True}
    return {"text": str(c), "num": False}


def score_cell(key: str, value) -> dict:
    """A score as the tables print it (:func:`~throttlectl.evaluation.scores.format_score`:
    ``n/a``, ``< 0.001`` for a p2p below resolution), right-aligned."""
    from throttlectl.evaluation.scores import format_score

    return {"text": format_score(key, value), "num": True}


def _png_size(data: bytes) -> tuple[int, int]:
    """Width and height from a PNG's IHDR chunk [px]."""
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError("not a PNG file")
    return struct.unpack(">II", data[16:24])


@dataclass
class Section:
    """A titled, anchored block of the page."""

    id: str
    title: str
    blocks: list[dict] = field(default_factory=list)
    lead: str = ""

    @property
    def subsections(self) -> list[dict]:
        return [b for b in self.blocks if b["kind"] == "heading"]

    def heading(self, text: str) -> None:
        n = len(self.subsections) + 1
        self.blocks.append({"kind": "heading", "text": text, "id": f"{self.id}-{n}"})

    def text(self, s: str) -> None:
        self.blocks.append({"kind": "text", "text": s})

    def note(self, s: str) -> None:
        self.blocks.append({"kind": "note", "text": s})

    def table(self, header: Sequence[str], rows: Sequence[Sequence], caption: str = "",
              classes: Sequence[str] | None = None) -> None:
        """``classes``: one CSS class per row (``"unhealthy"``, ``"best"`` or ``""``)."""
        classes = list(classes) if classes is not None else [""] * len(rows)
        self.blocks.append({"kind": "table", "header": list(header), "caption": caption,
                            "rows": [{"cells": [cell(c) for c in r], "cls": k}
                                     for r, k in zip(rows, classes, strict=True)]})

    def figure(self, png: str | Path, caption: str) -> None:
        data = Path(png).read_bytes()
        w, h = _png_size(data)
        self.blocks.append({"kind": "figure", "caption": caption, "width": w, "height": h,
                            "data": base64.b64encode(data).decode("ascii")})


def environment():
    """The Jinja2 environment of the report templates (package data), autoescaping on."""
    import jinja2

    return jinja2.Environment(loader=jinja2.PackageLoader("throttlectl.reporting", "templates"),
                              autoescape=True, undefined=jinja2.StrictUndefined,
                              trim_blocks=False, lstrip_blocks=False)


def render_page(plant_name: str, subtitle: str, sections: Sequence[Section]) -> str:
    """The HTML page of ``sections``."""
    return environment().get_template(TEMPLATE).render(
        plant_name=plant_name, subtitle=subtitle, sections=list(sections))
