"""Software in the loop: compile an exported strategy with gcc and run it through ctypes.

:func:`compile_export` builds a shared library from an export folder: throttlectl's own files
with ``gcc -std=c99 -Wall -Wextra -Werror`` (:data:`STRICT_FLAGS`); the MPC's vendored OSQP
sources (unmodified OSQP 1.1.3, not ours to change) with the same flags minus the five warnings
they raise (:data:`OSQP_RELAXED`). :class:`CompiledStrategy` is the compiled strategy as a
simulation strategy (``reset``/``step``/``sample_time_s``), so it runs in
:func:`throttlectl.sim.loop.simulate` like the Python one; :class:`LockStep` runs a compiled and
a Python strategy on the same inputs each sample and records how far their requests differ.
"""

from __future__ import annotations

import ctypes
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from throttlectl.errors import SimulationError, ThrottlectlError
from throttlectl.plant.torque_path import TorqueRequest

STRICT_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-O2", "-fPIC")
OSQP_RELAXED = ("-Wno-empty-body", "-Wno-missing-field-initializers", "-Wno-parentheses",
                "-Wno-unused-function", "-Wno-unused-parameter")
"""Warnings OSQP 1.1.3's own sources and generated workspace raise under -Wall -Wextra."""


MPC_COUNTERS = ("solver_failures", "fallback_shifted", "fallback_shaped", "constraint_violations",
                "projections", "max_violation_Nm", "last_iterations", "last_status")
"""The MPC state's counters :meth:`CompiledStrategy.counters` reads."""


class CompileError(ThrottlectlError, RuntimeError):
    """gcc refused an exported source (the message holds its diagnostics)."""


def gcc() -> str | None:
    """Path of gcc, or None."""
    return shutil.which("gcc")


def _run(cmd: list[str]) -> None:
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode:
        raise CompileError(f"{' '.join(cmd)}\n{done.stderr.strip()}")


def compile_export(directory: str | Path, prefix: str, float32: bool = False,
                   out: str | Path | None = None) -> Path:
    """Build ``lib<prefix>.so`` from the export in ``directory`` (plus a shim exporting
    ``sizeof(<prefix>_state)``); returns its path (in ``out``, default a new temporary folder)."""
    compiler = gcc()
    if compiler is None:
        raise CompileError("gcc not found")
    directory = Path(directory)
    build = Path(out) if out else Path(tempfile.mkdtemp(prefix="throttlectl-sil-"))
    build.mkdir(parents=True, exist_ok=True)
    defines = ["-DTHROTTLECTL_FLOAT32"] if float32 else []
    osqp = (directory / "osqp").is_dir()
    includes = [f"-I{directory}"]
    if osqp:
        includes += [f"-I{directory / 'osqp' / 'inc' / 'public'}",
                     f"-I{directory / 'osqp' / 'inc' / 'private'}", f"-I{directory / 'osqp'}"]
    shim = build / f"{prefix}_sil_shim.c"
    up = prefix.upper()
    counters = "".join(f"    case {i}: return (double)s->{name};\n"
                       for i, name in enumerate(MPC_COUNTERS))
    shim.write_text(f'#include <stddef.h>\n#include "{prefix}.h"\n'
                    f"size_t {prefix}_sil_state_size(void) {{ return sizeof({prefix}_state); }}\n"
                    f"#ifdef {up}_HORIZON\n"
                    f"double {prefix}_sil_counter(const {prefix}_state *s, int which)\n{{\n"
                    f"    switch (which) {{\n{counters}    default: return -1.0;\n    }}\n}}\n"
                    "#endif\n")
    objects = []
    ours = sorted(directory.glob("*.c")) + [shim]
    for src in ours:
        obj = build / (src.stem + ".o")
        _run([compiler, *STRICT_FLAGS, *defines, *includes, "-c", str(src), "-o", str(obj)])
        objects.append(obj)
    if osqp:
        for src in sorted((directory / "osqp").rglob("*.c")):
            obj = build / f"osqp_{src.stem}.o"
            _run([compiler, *STRICT_FLAGS, *OSQP_RELAXED, *defines, *includes, "-c", str(src),
                  "-o", str(obj)])
            objects.append(obj)
    lib = build / f"lib{prefix}.so"
    _run([compiler, "-shared", "-o", str(lib), *map(str, objects), "-lm"])
    return lib


class CompiledStrategy:
    """A compiled export as a simulation strategy (see the module docstring).

    Parameters
    ----------
    library : path
        From :func:`compile_export`.
    prefix : str
    n_requests : int
        1 (the air request, returned as a float) or 2 (a TorqueRequest).
    sample_time_s : float
    float32 : bool
        The library was built with THROTTLECTL_FLOAT32.
    """

    def __init__(self, library, prefix: str, n_requests: int, sample_time_s: float,
                 float32: bool = False, name: str | None = None):
        self._lib = ctypes.CDLL(str(library))
        self._prefix = prefix
        real = ctypes.c_float if float32 else ctypes.c_double
        size = getattr(self._lib, f"{prefix}_sil_state_size")
        size.restype = ctypes.c_size_t
        self._state = ctypes.create_string_buffer(int(size()) + 16)
        self._reset = getattr(self._lib, f"{prefix}_reset")
        self._step = getattr(self._lib, f"{prefix}_step")
        self._reset.argtypes = [ctypes.c_void_p, real, real, real]
        self._step.argtypes = [ctypes.c_void_p, real, real, real, ctypes.POINTER(real)]
        self._reset.restype = self._step.restype = ctypes.c_int
        self._out = (real * n_requests)()
        self.n_requests = n_requests
        self.sample_time_s = float(sample_time_s)
        self.name = name or f"{prefix} (C)"

    def counters(self) -> dict[str, float]:
        """The MPC's counters (:data:`MPC_COUNTERS`) from the C state; empty for the others."""
        fn = getattr(self._lib, f"{self._prefix}_sil_counter", None)
        if fn is None:
            return {}
        fn.restype = ctypes.c_double
        fn.argtypes = [ctypes.c_void_p, ctypes.c_int]
        return {name: fn(self._state, i) for i, name in enumerate(MPC_COUNTERS)}

    def _speeds(self, measurement):
        try:
            return float(measurement["engine_speed_radps"]), float(measurement["wheel_speed_radps"])
        except (KeyError, TypeError, ValueError):
            raise SimulationError(f"strategy {self.name!r}: the measurement must give "
                                  f"engine_speed_radps, wheel_speed_radps, got {measurement!r}") \
                from None

    def _check(self, code: int) -> None:
        if code:
            raise SimulationError(f"strategy {self.name!r}: the C step returned {code} "
                                  "(non-finite measurement)")

    def reset(self, demand_Nm, measurement):
        self._check(self._reset(self._state, float(demand_Nm), *self._speeds(measurement)))

    def raw_step(self, demand_Nm: float, engine: float, wheel: float) -> np.ndarray:
        """One C step on plain numbers; the requests [N m]."""
        self._check(self._step(self._state, demand_Nm, engine, wheel, self._out))
        return np.array(self._out[:], dtype=float)

    def step(self, demand_Nm, measurement):
        u = self.raw_step(float(demand_Nm), *self._speeds(measurement))
        return float(u[0]) if self.n_requests == 1 else TorqueRequest(float(u[0]), float(u[1]))


def as_requests(command) -> np.ndarray:
    """A strategy's command as an array of requests [N m]."""
    if isinstance(command, TorqueRequest):
        return np.array([command.air_Nm, command.total_Nm])
    return np.array([float(command)])


class LockStep:
    """Run ``compiled`` in the loop with ``reference`` fed the same inputs each sample; the
    command sent is the compiled one. ``differences_Nm`` holds each sample's largest request
    difference [N m]."""

    def __init__(self, compiled, reference):
        self.compiled, self.reference = compiled, reference
        self.sample_time_s = compiled.sample_time_s
        self.name = f"{reference.name} (C in the loop)"
        self.design_torque_path = getattr(reference, "design_torque_path", None)
        self.differences_Nm: list[float] = []

    def reset(self, demand_Nm, measurement):
        self.reference.reset(demand_Nm, measurement)
        self.compiled.reset(demand_Nm, measurement)
        self.differences_Nm = []

    def step(self, demand_Nm, measurement):
        expected = self.reference.step(demand_Nm, measurement)
        got = self.compiled.step(demand_Nm, measurement)
        self.differences_Nm.append(float(np.max(np.abs(as_requests(got)
                                                       - as_requests(expected)))))
        return got


def remove_build(library: str | Path) -> None:
    """Delete the temporary build folder of a library from :func:`compile_export`."""
    folder = Path(library).parent
    if folder.name.startswith("throttlectl-sil-"):
        shutil.rmtree(folder, ignore_errors=True)


__all__ = ["OSQP_RELAXED", "STRICT_FLAGS", "CompileError", "CompiledStrategy", "LockStep",
           "as_requests", "compile_export", "gcc", "remove_build"]
