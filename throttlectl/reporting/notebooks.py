"""The bundled notebooks: find, execute (nbclient) and render them to HTML (nbconvert).

Needs the optional extra ``throttlectl[notebooks]``.
"""

from __future__ import annotations

import subprocess
from collections.abc import Callable
from pathlib import Path

from throttlectl.io.bundled import bundled_dir
from throttlectl.errors import ThrottlectlError

NOTEBOOK_TIMEOUT_S = 300


def notebook_paths() -> list[Path]:
    """The bundled notebooks, in reading order."""
    return sorted(bundled_dir("notebooks").glob("*.ipynb"))


def execute_notebook(path: Path, timeout_s: float = NOTEBOOK_TIMEOUT_S):
    """Run every cell of ``path`` in a fresh kernel (working folder: the notebook's); return it."""
    try:
        import nbclient
        import nbformat
    except ImportError:
        raise ThrottlectlError("executing notebooks needs the optional extra: "
                               "pip install 'throttlectl[notebooks]'") from None
    nb = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(nb, timeout=timeout_s, kernel_name="python3",
                                     resources={"metadata": {"path": str(path.parent)}})
    # The kernel's own log (e.g. IPKernelApp's warning about its TCP transport) is not the
    # notebook's output and must not leak into the CLI's; cell errors come through the protocol.
    client.execute(stderr=subprocess.DEVNULL)
    return nb


def notebook_html(nb) -> str:
    """An executed notebook as one self-contained HTML page (nbconvert's HTMLExporter: figures
    embedded as ``data:image/png`` images)."""
    try:
        from nbconvert import HTMLExporter
    except ImportError:
        raise ThrottlectlError("rendering notebooks needs the optional extra: "
                               "pip install 'throttlectl[notebooks]'") from None
    body, _ = HTMLExporter().from_notebook_node(nb)
    return body


def render_notebooks(folder: Path, execute: Callable[[Path], object] | None = None) -> list[Path]:
    """Execute every bundled notebook and write it as HTML into ``folder``.

    Parameters
    ----------
    folder : Path
        Created if missing; ``<stem>.html`` per notebook.
    execute : callable, optional
        ``execute(path) -> notebook`` (default :func:`execute_notebook`); the test suite passes
        the notebooks it has executed already, so that none runs twice.
    """
    execute = execute or execute_notebook
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for path in notebook_paths():
        out = folder / f"{path.stem}.html"
        out.write_text(notebook_html(execute(path)))
        written.append(out)
    return written
