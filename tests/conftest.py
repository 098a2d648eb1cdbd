"""Shared fixtures: the bundled Example 31.1 plant and small synthetic networks."""

from __future__ import annotations

import os

import matplotlib
import pytest

matplotlib.use("Agg")
os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(scope="session", autouse=True)
def compiled_code_cache(tmp_path_factory):
    """The nonlinear plant's compiled-code cache in a temporary folder, never the user's
    ~/.cache (set in the environment, so CLI and notebook subprocesses use it too)."""
    previous = os.environ.get("THROTTLECTL_CACHE_DIR")
    folder = tmp_path_factory.mktemp("throttlectl-cache")
    os.environ["THROTTLECTL_CACHE_DIR"] = str(folder)
    yield folder
    if previous is None:
        os.environ.pop("THROTTLECTL_CACHE_DIR", None)
    else:
        os.environ["THROTTLECTL_CACHE_DIR"] = previous


@pytest.fixture(scope="session")
def ex31_1():
    from throttlectl.plant.driveline import load_plant

    return load_plant("genta_ex31_1")


@pytest.fixture(scope="session")
def ex31_2():
    from throttlectl.plant.driveline import load_plant

    return load_plant("genta_ex31_2")


class ExecutedNotebook:
    """A bundled notebook executed once for the session: ``nb`` (outputs included), what the
    execution wrote to the process's stderr (fd 2), or the error it raised."""

    def __init__(self, nb=None, stderr="", error=None):
        self.nb, self.stderr, self.error = nb, stderr, error


@pytest.fixture(scope="session")
def executed_notebook():
    """``executed_notebook(path) -> ExecutedNotebook``: each notebook is executed at most once
    per session (tests/test_notebooks.py and the report's notebook rendering share it); a
    notebook that failed re-raises its error in every test that asks for it."""
    import tempfile

    pytest.importorskip("nbclient")
    from throttlectl.reporting.notebooks import execute_notebook

    timeout_s = 300  # per cell: a hung kernel fails the test instead of the CI job
    cache: dict = {}

    def run(path) -> ExecutedNotebook:
        if path not in cache:
            # fd-level capture of stderr (the kernel's log once leaked there): a session
            # fixture cannot use capfd
            saved = os.dup(2)
            with tempfile.TemporaryFile(mode="w+b") as err:
                os.dup2(err.fileno(), 2)
                try:
                    cache[path] = ExecutedNotebook(execute_notebook(path, timeout_s=timeout_s))
                except Exception as exc:  # noqa: BLE001 - kept and re-raised per test
                    cache[path] = ExecutedNotebook(error=exc)
                finally:
                    os.dup2(saved, 2)
                    os.close(saved)
                err.seek(0)
                cache[path].stderr = err.read().decode(errors="replace")
        done = cache[path]
        if done.error is not None:
            raise done.error
        return done

    return run
