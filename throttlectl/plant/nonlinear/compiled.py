"""CasADi functions of the nonlinear plant as compiled C: generated, built once, cached on disk.

:func:`compile_functions` writes the functions as C with casadi's ``CodeGenerator``, builds a
shared library with the system C compiler and loads it with ``casadi.external``. The library is
cached under :func:`cache_dir` (``$THROTTLECTL_CACHE_DIR``, else ``$XDG_CACHE_HOME/throttlectl``,
else ``~/.cache/throttlectl``), in ``nonlinear/<key>.so`` beside its source ``<key>.c``. The key
is the SHA-256 of everything the library depends on: the generated source (it holds every number
of the plant -- file, gear, operating point, options -- and the structure of the integrator),
the casadi version, the compiler command and flags and :data:`FORMAT`. A plant seen before is
loaded in about a millisecond; a new one costs one compilation (~0.3 s with gcc -O2).

The library is written into a private temporary folder beside the cache entry and renamed into
place (``os.replace``, atomic on one file system): two processes building the same plant at once
both compile and the second rename replaces an identical file, and no process can load a
half-written library. Deleting the cache folder at any time is safe (the next run rebuilds).

Without a compiler (none on ``PATH``, or ``$THROTTLECTL_CC`` / ``$CC`` naming a missing program),
or when the build fails or the cache is not writable, :func:`compile_functions` returns None
after a one-line notice on stderr (once per process and cause), and the caller keeps the
interpreted functions: same results, about 5x slower.
"""

from __future__ import annotations

import hashlib
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import casadi as ca

from throttlectl.errors import ThrottlectlError

#: Bump when the way the source is generated or built changes (invalidates every cache entry).
FORMAT = 1
#: Compiler flags. Hidden visibility (casadi's API functions stay exported through
#: CASADI_SYMBOL_EXPORT, which GCC_HASCLASSVISIBILITY turns on): the helpers become local, so they
#: are inlined instead of called through the PLT (1.6x faster) and two libraries cannot clash. No
#: -march=native (a cache folder may be shared by different machines) and no -ffast-math (it
#: would change the arithmetic and the NaN rule of fmin/fmax).
FLAGS = ("-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-DGCC_HASCLASSVISIBILITY")
CACHE_ENV = "THROTTLECTL_CACHE_DIR"
COMPILER_ENV = "THROTTLECTL_CC"
_DEFAULT_COMPILERS = ("cc", "gcc", "clang")
_SOURCE_NAME = "throttlectl_nl"      # the generated file's name: fixes CASADI_PREFIX in the source

_loaded: dict[str, tuple[Path, dict[str, ca.Function]]] = {}
_notices: set[str] = set()


@dataclass(frozen=True)
class Library:
    """A loaded compiled library.

    Attributes
    ----------
    path : Path
        The shared library in the cache.
    key : str
        Its cache key (SHA-256, hex).
    built : bool
        Whether this call compiled it (False: found in the cache or already loaded).
    build_s : float
        Wall time of the code generation, compilation and installation [s] (0 if not built).
    functions : dict
        Function name -> ``casadi.external`` function.
    """

    path: Path
    key: str
    built: bool
    build_s: float
    functions: dict


def cache_dir() -> Path:
    """The cache folder: ``$THROTTLECTL_CACHE_DIR``, else ``$XDG_CACHE_HOME/throttlectl``, else
    ``~/.cache/throttlectl``."""
    explicit = os.environ.get(CACHE_ENV)
    if explicit:
        return Path(explicit).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg and os.path.isabs(os.path.expanduser(xdg)) \
        else Path.home() / ".cache"
    return base / "throttlectl"


def compiler_command() -> tuple[list[str] | None, str]:
    """The C compiler to run, as an argument list (``$THROTTLECTL_CC``, else ``$CC``, else the
    first of cc, gcc, clang on ``PATH``), and where it came from; None if it does not exist."""
    for env in (COMPILER_ENV, "CC"):
        value = os.environ.get(env)
        if value:
            argv = shlex.split(value)
            found = shutil.which(argv[0]) if argv else None
            return ([found, *argv[1:]] if found else None), f"${env}={value!r}"
    for name in _DEFAULT_COMPILERS:
        found = shutil.which(name)
        if found:
            return [found], name
    return None, "cc, gcc or clang on PATH"


def notice(message: str) -> None:
    """Print ``throttlectl: <message>`` on stderr, once per process."""
    if message not in _notices:
        _notices.add(message)
        print(f"throttlectl: {message}", file=sys.stderr)


def compile_functions(functions: list[ca.Function], what: str = "the nonlinear plant"
                      ) -> Library | None:
    """Compiled, cached equivalents of ``functions`` (same names, inputs and outputs), or None
    (with a notice) when they cannot be compiled; see the module docstring."""
    t0 = time.perf_counter()
    cg = ca.CodeGenerator(f"{_SOURCE_NAME}.c", {"with_header": False})
    for f in functions:
        cg.add(f)
    source = inline_min_max(cg.dump())
    argv, origin = compiler_command()
    fallback = f"{what} runs interpreted (same results, about 5x slower)"
    if argv is None:
        notice(f"no C compiler ({origin} not found): {fallback}")
        return None
    key = hashlib.sha256("\0".join([str(FORMAT), ca.__version__, *argv, *FLAGS, source])
                         .encode()).hexdigest()
    names = [f.name() for f in functions]
    if key in _loaded:
        path, loaded = _loaded[key]
        return Library(path, key, False, 0.0, loaded)
    path = _library_path(key)
    built = False
    loaded = None
    if path.exists():
        try:
            loaded = _load(path, names)
        except RuntimeError:           # damaged or foreign file under our name: rebuild it
            loaded = None
    if loaded is None:
        try:
            _build(source, argv, path)
            loaded = _load(path, names)
        except (_BuildError, RuntimeError) as exc:
            notice(f"{exc}: {fallback}".replace("\n", " "))
            return None
        built = True
    _loaded[key] = (path, loaded)
    return Library(path, key, built, time.perf_counter() - t0 if built else 0.0, loaded)


#: casadi's C99 helpers call libm's fmin/fmax, which gcc does not inline (x86-64 has no
#: instruction with their NaN rule): a function call for each of the ~26 per right-hand side
#: evaluation of the driveline, 30 % of the compiled run time. The replacements return the same
#: value for every input, NaN included (a NaN argument gives the other one); ties between +0 and
#: -0 may give the other zero.
_MIN_MAX = {"  return fmax(x, y);": "  return (x > y || y != y) ? x : y;",
            "  return fmin(x, y);": "  return (x < y || y != y) ? x : y;"}


def inline_min_max(source: str) -> str:
    """``source`` with casadi's ``casadi_fmax``/``casadi_fmin`` computed inline (see
    :data:`_MIN_MAX`); unchanged where the generator wrote them differently."""
    for old, new in _MIN_MAX.items():
        source = source.replace(old, new)
    return source


def _library_path(key: str) -> Path:
    return cache_dir() / "nonlinear" / f"{key}.so"


def _load(path: Path, names: list[str]) -> dict[str, ca.Function]:
    return {name: ca.external(name, str(path)) for name in names}


def _remove_abandoned_builds(folder: Path, age_s: float = 3600.0) -> None:
    """Remove temporary build folders a killed process left (older than any build takes)."""
    now = time.time()
    for entry in folder.glob(".build-*"):
        try:
            if now - entry.stat().st_mtime > age_s:
                shutil.rmtree(entry, ignore_errors=True)
        except OSError:
            pass


class _BuildError(ThrottlectlError, RuntimeError):
    """The library could not be built (caught here: the caller falls back to interpreting)."""


def _build(source: str, argv: list[str], path: Path) -> None:
    """Compile ``source`` into ``path`` through a private temporary folder and a rename."""
    folder = path.parent
    try:
        folder.mkdir(parents=True, exist_ok=True)
        _remove_abandoned_builds(folder)
        tmp = Path(tempfile.mkdtemp(prefix=".build-", dir=folder))
    except OSError as exc:
        raise _BuildError(f"cannot write the compiled-code cache {folder} ({exc.strerror}; "
                          f"set {CACHE_ENV})") from None
    try:
        src = tmp / f"{_SOURCE_NAME}.c"
        lib = tmp / f"{_SOURCE_NAME}.so"
        src.write_text(source)
        try:
            run = subprocess.run([*argv, *FLAGS, "-o", str(lib), str(src), "-lm"],
                                 capture_output=True, text=True, timeout=600)
        except (OSError, subprocess.TimeoutExpired) as exc:
            raise _BuildError(f"the C compiler {argv[0]} failed to run ({exc})") from None
        if run.returncode != 0 or not lib.exists():
            lines = [ln.strip() for ln in (run.stderr or "").splitlines() if ln.strip()]
            last = lines[-1] if lines else "no message"
            first = next((ln for ln in lines if "error" in ln), last)
            raise _BuildError(f"the C compiler {argv[0]} failed (exit {run.returncode}: "
                              f"{first[:200]})")
        os.replace(src, path.with_suffix(".c"))
        os.replace(lib, path)
    except OSError as exc:
        raise _BuildError(f"cannot write the compiled-code cache {folder} ({exc}; "
                          f"set {CACHE_ENV})") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
