"""Every notebook runs top to bottom without error, within a time budget, and is stored
without outputs (they are reports to read, not results to trust)."""

from __future__ import annotations

import json

import pytest

from throttlectl.reporting.notebooks import execute_notebook, notebook_paths

NOTEBOOK_TIMEOUT_S = 300
"""Per cell: a hung kernel fails the test instead of the CI job (a safety net, not a speed claim;
speed is measured in benchmarks/)."""


def test_there_are_notebooks():
    names = [p.stem for p in notebook_paths()]
    assert names[0] == "01_genta_examples"


@pytest.mark.parametrize("path", notebook_paths(), ids=lambda p: p.stem)
def test_notebook_is_stored_without_outputs(path):
    nb = json.loads(path.read_text())
    for cell in nb["cells"]:
        if cell["cell_type"] == "code":
            assert cell["outputs"] == [] and cell["execution_count"] is None


MIN_IMAGES = {"02_feedforward_design": 2, "05_measured_data": 3}


@pytest.mark.parametrize("path", notebook_paths(), ids=lambda p: p.stem)
def test_notebook_executes(path):
    pytest.importorskip("nbclient")
    nb = execute_notebook(path, timeout_s=NOTEBOOK_TIMEOUT_S)
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors
    # Figures are shown inline, as PNG outputs (no notebook forces a non-displaying backend).
    images = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if "image/png" in o.get("data", {})]
    assert len(images) >= MIN_IMAGES.get(path.stem, 1), path.stem


def test_executing_a_notebook_writes_nothing_to_stderr(capfd):
    # The kernel's log (IPKernelApp's TCP warning) used to leak into the CLI's output.
    pytest.importorskip("nbclient")
    execute_notebook(notebook_paths()[0], timeout_s=NOTEBOOK_TIMEOUT_S)
    assert "IPKernelApp" not in capfd.readouterr().err
