"""Every notebook runs top to bottom without error and shows its figures, in the notebook and in
the HTML that ``report --notebooks`` renders, and is stored without outputs (they are reports to
read, not results to trust). Each notebook is executed once per session (the
``executed_notebook`` fixture of conftest.py), shared by every test here."""

from __future__ import annotations

import base64
import io
import json
import re

import pytest

from throttlectl.reporting.notebooks import notebook_paths

#: PNG figures each notebook shows today (issue 14: at least one per notebook that plots).
IMAGES = {"01_genta_examples": 1, "02_feedforward_design": 2, "03_feedback_mpc": 1,
          "04_robustness": 1, "05_measured_data": 3}


def _png_outputs(nb) -> list[str]:
    return [o["data"]["image/png"] for c in nb.cells if c.cell_type == "code"
            for o in c.get("outputs", []) if "image/png" in o.get("data", {})]


def test_there_are_notebooks():
    names = [p.stem for p in notebook_paths()]
    assert names[0] == "01_genta_examples"
    assert sorted(names) == sorted(IMAGES)  # a new notebook gets its figure count here


@pytest.mark.parametrize("path", notebook_paths(), ids=lambda p: p.stem)
def test_notebook_is_stored_without_outputs(path):
    nb = json.loads(path.read_text())
    for cell in nb["cells"]:
        if cell["cell_type"] == "code":
            assert cell["outputs"] == [] and cell["execution_count"] is None


@pytest.mark.parametrize("path", notebook_paths(), ids=lambda p: p.stem)
def test_notebook_executes(path, executed_notebook):
    nb = executed_notebook(path).nb
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors
    # Figures are shown inline, as PNG outputs (no notebook forces a non-displaying backend).
    assert len(_png_outputs(nb)) >= IMAGES[path.stem], path.stem


def test_executing_a_notebook_writes_nothing_to_stderr(executed_notebook):
    # The kernel's log (IPKernelApp's TCP warning) used to leak into the CLI's output.
    assert "IPKernelApp" not in executed_notebook(notebook_paths()[0]).stderr


def test_report_notebooks_html_shows_every_figure(tmp_path, executed_notebook):
    """What ``report --notebooks`` writes (render_notebooks), on the notebooks executed above:
    every PNG output of each notebook is an image of its HTML that decodes."""
    pytest.importorskip("nbconvert")
    from PIL import Image

    from throttlectl.reporting.notebooks import render_notebooks

    written = render_notebooks(tmp_path / "nb", execute=lambda p: executed_notebook(p).nb)
    assert [p.stem for p in written] == [p.stem for p in notebook_paths()]
    counts = {}
    for html, path in zip(written, notebook_paths()):
        page = html.read_text()
        imgs = re.findall(r'<img[^>]*src="data:image/png;base64,([^"]+)"', page)
        assert len(imgs) == len(_png_outputs(executed_notebook(path).nb)), path.stem
        for data in imgs:
            with Image.open(io.BytesIO(base64.b64decode(data))) as im:
                im.load()
                assert im.size[0] > 100 and im.size[1] > 100
        counts[path.stem] = len(imgs)
    assert all(counts[k] >= n for k, n in IMAGES.items()), counts
    first = written[0].read_text()
    assert "Example 31.1" in first and "J_v* = 0.6956" in first  # executed, outputs included
