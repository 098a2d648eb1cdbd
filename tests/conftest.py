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
