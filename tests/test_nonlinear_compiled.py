"""The compiled nonlinear plant (issue 15, item 4): the same trajectories as the interpreted path,
the on-disk cache (location, reuse, damage, concurrent builds, atomic install) and the fallback
to the interpreted path without a working compiler.

The reference is the interpreted path (CasADi's virtual machine on the same SX step), which the
physics tests check against independent computations; the compiled one must reproduce it to
1e-9 relative on every state and every named signal.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from throttlectl.plant.nonlinear import compiled, load_nonlinear_plant
from throttlectl.sim.loop import simulate
from throttlectl.sim.manoeuvres import tip_out

PLANT = "genta_ex31_1_nonlinear"
REL = 1e-9

needs_compiler = pytest.mark.skipif(compiled.compiler_command()[0] is None,
                                    reason="no C compiler on this machine")


@pytest.fixture
def fresh(monkeypatch, tmp_path):
    """An empty cache folder and a process that has loaded nothing and said nothing yet."""
    cache = tmp_path / "cache"
    monkeypatch.setenv("THROTTLECTL_CACHE_DIR", str(cache))
    monkeypatch.delenv("THROTTLECTL_CC", raising=False)
    monkeypatch.setattr(compiled, "_loaded", {})
    monkeypatch.setattr(compiled, "_notices", set())
    return cache


def _rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return np.abs(a - b).max() / max(np.abs(a).max(), 1e-300)


def _compare(ref, res):
    assert _rel(ref.states, res.states) <= REL
    assert ref.signals.keys() == res.signals.keys()
    for name, values in ref.signals.items():
        assert _rel(values, res.signals[name]) <= REL, name


@needs_compiler
@pytest.mark.parametrize("options, manoeuvre", [
    ({}, "ex31_1"),                              # road load inside the integration (p = 1)
    ({"road_load": "held"}, "ex31_1"),          # drag from outside, held per ECU period
    ({}, tip_out(duration_s=3.0)),               # coast stage, backlash opening, friction sliding
])
def test_compiled_trajectories_equal_interpreted(fresh, options, manoeuvre):
    interpreted = load_nonlinear_plant(PLANT, backend="interpreted", **options)
    fast = load_nonlinear_plant(PLANT, **options)
    ref = simulate(interpreted, manoeuvre=manoeuvre)
    res = simulate(fast, manoeuvre=manoeuvre)
    assert (interpreted.backend_used, fast.backend_used) == ("interpreted", "compiled")
    _compare(ref, res)
    # The run did move (a tip-in or tip-out of several N m), not a steady state against itself.
    assert np.ptp(res.signals["clutch_torque_Nm"]) > 5.0


@needs_compiler
def test_cache_location_reuse_and_key(fresh):
    first = load_nonlinear_plant(PLANT)
    first.prepare(0.001, 10)
    lib = first.library
    assert lib.built and lib.build_s > 0
    assert lib.path.parent == fresh / "nonlinear"
    assert sorted(p.name for p in lib.path.parent.iterdir()) == [f"{lib.key}.c", f"{lib.key}.so"]
    # A new process (nothing loaded) finds it on disk: no compilation, same results.
    compiled._loaded.clear()
    again = load_nonlinear_plant(PLANT)
    again.prepare(0.001, 10)
    assert again.library.key == lib.key and not again.library.built
    _compare(simulate(first, manoeuvre="ex31_1"), simulate(again, manoeuvre="ex31_1"))
    # Other numbers (another gear), or another output grid: another entry.
    other = load_nonlinear_plant(PLANT, gear=3)
    other.prepare(0.001, 10)
    first.prepare(0.0005, 20)
    keys = {other.library.key, first.library.key, lib.key}
    assert len(keys) == 3
    assert len(list((fresh / "nonlinear").glob("*.so"))) == 3


def test_cache_folder_from_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("THROTTLECTL_CACHE_DIR", str(tmp_path / "mine"))
    assert compiled.cache_dir() == tmp_path / "mine"
    monkeypatch.delenv("THROTTLECTL_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert compiled.cache_dir() == tmp_path / "xdg" / "throttlectl"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/ignored")      # the XDG spec: absolute only
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert compiled.cache_dir() == tmp_path / "home" / ".cache" / "throttlectl"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert compiled.cache_dir() == tmp_path / "home" / ".cache" / "throttlectl"


def _one_notice(capsys, fragment):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("throttlectl: ") and fragment in err[0], err
    assert "runs interpreted" in err[0]


def test_missing_compiler_falls_back_with_one_notice(fresh, monkeypatch, capsys):
    monkeypatch.setenv("THROTTLECTL_CC", str(fresh.parent / "no" / "such-cc"))
    plant = load_nonlinear_plant(PLANT)
    res = simulate(plant, manoeuvre="ex31_1")
    assert plant.backend_used == "interpreted" and plant.library is None
    _one_notice(capsys, "no C compiler")
    assert "such-cc" in str(compiled._notices)
    # Once per process: another plant, another run, no second line.
    other = load_nonlinear_plant(PLANT, gear=3)
    simulate(other, manoeuvre="ex31_1")
    assert capsys.readouterr().err == ""
    assert not fresh.exists()                     # nothing was written
    ref = simulate(load_nonlinear_plant(PLANT, backend="interpreted"), manoeuvre="ex31_1")
    _compare(ref, res)


def test_failing_compiler_falls_back(fresh, monkeypatch, capsys):
    monkeypatch.setenv("THROTTLECTL_CC", "false")          # exists, exits 1, writes nothing
    plant = load_nonlinear_plant(PLANT)
    plant.prepare(0.001, 10)
    assert plant.backend_used == "interpreted"
    _one_notice(capsys, "failed (exit 1")
    assert list((fresh / "nonlinear").iterdir()) == []     # no temporary folder left behind


def test_unwritable_cache_falls_back(fresh, monkeypatch, capsys, tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("THROTTLECTL_CACHE_DIR", str(blocker))
    plant = load_nonlinear_plant(PLANT)
    plant.prepare(0.001, 10)
    assert plant.backend_used == "interpreted"
    _one_notice(capsys, "cannot write the compiled-code cache")


@needs_compiler
def test_damaged_cache_entry_is_rebuilt(fresh):
    # Built by another process (this one must not have the library mapped: dlopen would hand
    # back the loaded copy, and overwriting a mapped library in place crashes its users).
    build = ("from throttlectl.plant.nonlinear import load_nonlinear_plant as L; "
             f"p = L({PLANT!r}); p.prepare(0.001, 10); print(p.library.path)")
    path = Path(subprocess.run([sys.executable, "-c", build], capture_output=True, text=True,
                               check=True).stdout.strip())
    assert path.parent == fresh / "nonlinear"
    damaged = path.with_name("damaged")
    damaged.write_bytes(b"\x7fELF truncated")
    os.replace(damaged, path)
    plant = load_nonlinear_plant(PLANT)
    plant.prepare(0.001, 10)
    assert plant.backend_used == "compiled" and plant.library.built
    assert plant.library.path == path and path.stat().st_size > 1000
    ref = simulate(load_nonlinear_plant(PLANT, backend="interpreted"), manoeuvre="ex31_1")
    _compare(ref, simulate(plant, manoeuvre="ex31_1"))


@needs_compiler
def test_build_writes_aside_and_renames(fresh, monkeypatch, tmp_path):
    # A compiler wrapper that logs where it is told to write: never the cache entry itself.
    log = tmp_path / "outputs.log"
    wrapper = tmp_path / "logging-cc"
    real = compiled.compiler_command()[0][0]
    wrapper.write_text(textwrap.dedent(f"""\
        #!/bin/sh
        prev=""
        for a in "$@"; do [ "$prev" = "-o" ] && echo "$a" >> {log}; prev="$a"; done
        exec {real} "$@"
        """))
    wrapper.chmod(0o755)
    monkeypatch.setenv("THROTTLECTL_CC", str(wrapper))
    plant = load_nonlinear_plant(PLANT)
    plant.prepare(0.001, 10)
    out = Path(log.read_text().strip())
    assert out.parent.parent == fresh / "nonlinear" and out.parent.name.startswith(".build-")
    assert not out.parent.exists()                      # the temporary folder is gone
    assert plant.library.path.is_file()


_CONCURRENT = """
import hashlib, os, sys, time
from pathlib import Path
ready = Path(sys.argv[1])
(ready / str(os.getpid())).touch()
while len(list(ready.iterdir())) < 2:      # start building together
    time.sleep(0.01)
from throttlectl.plant.nonlinear import load_nonlinear_plant
from throttlectl.sim.loop import simulate
plant = load_nonlinear_plant("genta_ex31_1_nonlinear")
res = simulate(plant, manoeuvre="ex31_1")
print(plant.backend_used, plant.library.built, hashlib.sha256(res.states.tobytes()).hexdigest())
"""


@needs_compiler
def test_two_processes_building_at_once(fresh, tmp_path):
    ready = tmp_path / "ready"
    ready.mkdir()
    # A slow compiler makes the two builds overlap.
    slow = tmp_path / "slow-cc"
    slow.write_text(f"#!/bin/sh\nsleep 1\nexec {compiled.compiler_command()[0][0]} \"$@\"\n")
    slow.chmod(0o755)
    env = dict(os.environ, THROTTLECTL_CACHE_DIR=str(fresh), THROTTLECTL_CC=str(slow))
    procs = [subprocess.Popen([sys.executable, "-c", _CONCURRENT, str(ready)], env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for _ in range(2)]
    outs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], [o[1][-2000:] for o in outs]
    lines = [o[0].split() for o in outs]
    assert all(ln[0] == "compiled" for ln in lines)
    assert lines[0][2] == lines[1][2]                  # the same states, bit for bit
    entries = sorted(p.name for p in (fresh / "nonlinear").iterdir())
    assert len(entries) == 2 and entries[0].endswith(".c") and entries[1].endswith(".so")


def test_output_map_never_keeps_pointers_into_freed_arrays(fresh):
    # signals() points the buffered output map at temporary arrays chunk by chunk; afterwards
    # it must point at its own arrays again (a stale pointer wrote into freed memory: segfault).
    import gc

    plant = load_nonlinear_plant(PLANT)
    res = simulate(plant, manoeuvre="ex31_1")
    gc.collect()
    call = plant._stepping.outputs
    k = len(call.args[0])
    torque = res.signals["engine_torque_Nm"][:k]
    call.args[0][:] = res.states[:k]
    call.args[1][:, 0] = torque
    call.args[1][:, 1] = plant.drag_torque(res.states[0])
    call.args[2][0] = plant._internal_drag
    call()
    y = plant.signals(res.states[:k], torque)
    for i, name in enumerate(plant.output_names):
        assert np.array_equal(call.results[0][:, i], y[name]), name


def test_one_plant_shared_by_threads(fresh):
    # A Dask worker with several threads may run cases of one memoised plant at once: each
    # thread must step in its own buffers.
    import sys
    import threading

    plant = load_nonlinear_plant(PLANT)
    manoeuvres = ["ex31_1", tip_out(duration_s=3.0)]
    serial = [simulate(plant, manoeuvre=m) for m in manoeuvres]
    results = [None, None]

    def run(i):
        results[i] = [simulate(plant, manoeuvre=manoeuvres[i]) for _ in range(3)]

    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-5)               # switch threads often
    try:
        threads = [threading.Thread(target=run, args=(i,)) for i in range(2)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        sys.setswitchinterval(interval)
    for ref, runs in zip(serial, results):
        for res in runs:
            assert np.array_equal(ref.states, res.states)
